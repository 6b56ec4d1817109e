"""Scorers that score a free run continuing from measured history."""

from sklearn.metrics import (
    mean_absolute_error,
    mean_squared_error,
    r2_score,
    root_mean_squared_error,
)

from .._free_run import penalised_score

__all__ = ["make_free_run_scorer", "resolve_scoring"]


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
