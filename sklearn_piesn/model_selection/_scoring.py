"""Scorers that score a free run continuing from measured history."""

from sklearn.metrics import (
    mean_absolute_error,
    mean_squared_error,
    r2_score,
    root_mean_squared_error,
)

from .._free_run import penalised_score

__all__ = ["make_free_run_scorer", "make_physics_scorer", "resolve_scoring"]


class _FreeRunScorer:
    """Picklable scorer ``scorer(estimator, U, y) -> float``."""

    def __init__(self, score_func, sign, kwargs):
        self._score_func = score_func
        self._sign = sign
        self._kwargs = kwargs

    def __call__(self, estimator, U, y):
        if not hasattr(estimator, "_evaluate_free_run"):
            raise TypeError(
                f"make_free_run_scorer scores ESNRegressor-like estimators; got "
                f"{type(estimator).__name__}, which cannot continue a measured history."
            )
        ev = estimator._evaluate_free_run(U, y)
        return self._sign * penalised_score(ev, self._score_func, **self._kwargs)

    def __repr__(self):
        name = getattr(self._score_func, "__name__", repr(self._score_func))
        sign = "" if self._sign > 0 else ", greater_is_better=False"
        return f"make_free_run_scorer({name}{sign})"


def make_free_run_scorer(score_func, *, greater_is_better=True, **kwargs):
    """Make a scorer that scores a free run after measured history.

    scikit-learn's string scorers (``"neg_mean_squared_error"`` ...) call
    ``estimator.predict(U)`` on the whole validation fold, which starts the
    free run from a zero reservoir state and scores the history rows too.  The
    scorer made here does what :meth:`ESNRegressor.score
    <sklearn_piesn.ESNRegressor.score>` does with R^2: the first ``washout``
    rows of the fold are measured history (teacher forcing), and
    ``score_func`` compares the free run over the remaining rows with the
    measurements.  The free run then continues over the fold's inputs
    replayed (a stability probe ten times the fold's length), and wherever it
    leaves the estimator's ``output_envelope_`` the distance outside counts
    as error (added to the squared or absolute errors of R^2, MSE, RMSE and
    MAE; appended as rows for other metrics), so a candidate whose feedback
    loop diverges after the fold ranks below a stable one.

    Parameters
    ----------
    score_func : callable
        ``score_func(y_true, y_pred, **kwargs) -> float``, e.g.
        :func:`sklearn.metrics.mean_squared_error`.
    greater_is_better : bool, default=True
        False for a loss: the scorer then returns its negative, so that
        search utilities can maximise it.
    **kwargs
        Extra arguments for ``score_func``.

    Returns
    -------
    scorer : callable
        ``scorer(estimator, U, y) -> float``, usable as ``scoring=`` in
        ``GridSearchCV``, ``cross_validate``, ``OptunaSearchCV``,
        :func:`grid_search` and :func:`optuna_search`.

    Examples
    --------
    >>> from sklearn.metrics import mean_squared_error
    >>> from sklearn_piesn.model_selection import make_free_run_scorer
    >>> neg_mse = make_free_run_scorer(mean_squared_error, greater_is_better=False)
    >>> neg_mse
    make_free_run_scorer(mean_squared_error, greater_is_better=False)
    """
    if not callable(score_func):
        raise ValueError(f"score_func must be callable, got {score_func!r}.")
    return _FreeRunScorer(score_func, 1.0 if greater_is_better else -1.0, kwargs)


class _PhysicsScorer:
    """Picklable scorer: the free run's agreement with the physics, not the data."""

    def __call__(self, estimator, U, y):
        if getattr(estimator, "residual", None) is None or not hasattr(
                estimator, "predict_physics"):
            raise TypeError(
                "make_physics_scorer scores a PhysicsInformedESNRegressor with a residual; "
                f"got {type(estimator).__name__}."
            )
        import numpy as np

        U = np.asarray(U, dtype=float)
        Y = np.asarray(y, dtype=float).reshape(len(U), -1)
        w = int(estimator._fitted_washout)
        if len(U) <= max(w, 1):
            raise ValueError(
                f"The scored fold has {len(U)} rows but washout={w} of them are history; "
                "give longer validation folds."
            )
        h = max(w, 1)
        phys = estimator.predict_physics(U[h:], U_past=U[:h], Y_past=Y[:h])
        target = np.vstack([Y[:h], np.asarray(phys).reshape(len(U) - h, -1)])
        ev = estimator._evaluate_free_run(U, target)
        scale = estimator.output_envelope_.span
        return -float(penalised_score(ev, _scaled_mse(scale)))

    def __repr__(self):
        return "make_physics_scorer()"


class _scaled_mse:
    """MSE of outputs divided by ``scale`` (picklable)."""

    def __init__(self, scale):
        self.scale = scale

    def __call__(self, y_true, y_pred, sample_weight=None):
        import numpy as np

        d = (np.asarray(y_true) - np.asarray(y_pred)) / self.scale
        return float(np.average(np.mean(d ** 2, axis=1), weights=sample_weight))


def make_physics_scorer():
    r"""Make a scorer that rates a PI-ESN by how well its free run follows the physics.

    The first ``washout`` rows of the fold are history; the physics alone
    (:meth:`PhysicsInformedESNRegressor.predict_physics`, with the estimated
    parameters) is solved forward from their last state over the rest of the
    fold, and the score is minus the mean squared deviation of the network's
    free run from it, on outputs divided by the span of the output envelope,
    with the stability probe's excursions charged as in
    :func:`make_free_run_scorer`:

    .. math::

        \text{score} = -\frac{1}{n}\sum_n \Big\|
        \frac{\hat y[n] - y^{phys}[n]}{hi - lo}\Big\|^2 - \text{probe penalty}

    Only the fold's inputs and its first ``washout`` measured rows are used,
    so hyperparameters can be chosen for the physics-informed network on
    inputs whose outputs were never measured (e.g. collocation inputs with a
    short measured history), and the long-horizon comparison is against the
    physics rather than against a few hundred noisy measurements.  Use it for
    a physics you trust (exact, or with estimated parameters that
    ``physics_check_`` confirms): it rewards following the physics, right or
    wrong.

    Returns
    -------
    scorer : callable
        ``scorer(estimator, U, y) -> float`` (greater is better), for
        ``scoring=`` of :func:`grid_search`, :func:`optuna_search` or
        ``GridSearchCV``.

    Examples
    --------
    >>> from sklearn_piesn.model_selection import make_physics_scorer
    >>> make_physics_scorer()
    make_physics_scorer()
    """
    return _PhysicsScorer()


_NAMED = {
    "r2": (r2_score, True),
    "neg_mean_squared_error": (mean_squared_error, False),
    "neg_root_mean_squared_error": (root_mean_squared_error, False),
    "neg_mean_absolute_error": (mean_absolute_error, False),
}


def resolve_scoring(scoring):
    """None, a callable, or one of a few names turned into a free-run scorer."""
    if scoring is None or callable(scoring):
        return scoring
    if isinstance(scoring, str):
        if scoring in _NAMED:
            func, better = _NAMED[scoring]
            return make_free_run_scorer(func, greater_is_better=better)
        raise ValueError(
            f"scoring={scoring!r} is not supported here: scikit-learn's string scorers "
            "predict without the measured history. Use one of "
            f"{sorted(_NAMED)}, None (the estimator's free-run R^2), or "
            "make_free_run_scorer(your_metric)."
        )
    raise ValueError(f"scoring must be None, a string or a callable, got {scoring!r}.")
