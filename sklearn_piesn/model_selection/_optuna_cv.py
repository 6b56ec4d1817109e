"""``OptunaSearchCV`` whose returned model is a probed, stable refit.

Imported only when a search runs (Optuna is an optional extra).
"""

from optuna_integration import OptunaSearchCV

__all__ = ["ProbedOptunaSearchCV"]


class ProbedOptunaSearchCV(OptunaSearchCV):
    """``OptunaSearchCV`` that may keep a trial other than the best-scored one.

    :func:`~sklearn_piesn.model_selection.optuna_search` probes the refit of
    the best trial (:func:`~sklearn_piesn.model_selection._common.probed_refit`)
    and, when its free run leaves the output envelope, keeps the next-best
    trial whose refit stays in it.  ``best_trial_``, ``best_params_``,
    ``best_score_`` and ``best_index_`` then name the trial kept
    (``chosen_trial_``), so that they agree with ``best_estimator_``.

    Parameters
    ----------
    estimator, param_distributions, cv, ...
        As in :class:`optuna_integration.OptunaSearchCV`.

    Attributes
    ----------
    chosen_trial_ : optuna.trial.FrozenTrial or None
        The trial kept when it is not the best-scored one.
    rejected_refits_ : list of dict
        Parameters of the better-scored trials whose refit diverged.

    Examples
    --------
    >>> from sklearn_piesn.model_selection._optuna_cv import ProbedOptunaSearchCV
    >>> ProbedOptunaSearchCV.chosen_trial_ is None
    True
    """

    chosen_trial_ = None

    @property
    def best_trial_(self):
        """The trial kept: the best-scored one unless its refit was unstable."""
        if self.chosen_trial_ is not None:
            return self.chosen_trial_
        return super().best_trial_

    @property
    def best_params_(self):
        """Parameters of :attr:`best_trial_`."""
        return self.best_trial_.params

    @property
    def best_score_(self):
        """Mean cross-validated score of :attr:`best_trial_`."""
        return self.best_trial_.value
