"""A grid search that keeps time order."""

from collections.abc import Mapping, Sequence

import numpy as np
from sklearn.model_selection import GridSearchCV

from ._common import check_param_names, prepare_cv, probed_refit, searched_washouts
from ._scoring import resolve_scoring
from ._spaces import dissertation_grid

__all__ = ["grid_search"]


def check_param_grid(estimator, param_grid):
    """Refuse empty grids and parameters the estimator lacks."""
    grids = [param_grid] if isinstance(param_grid, Mapping) else param_grid
    if not isinstance(grids, Sequence) or isinstance(grids, str) or len(grids) == 0:
        raise ValueError(
            f"param_grid must be a non-empty dict or list of dicts, got {param_grid!r}."
        )
    for grid in grids:
        if not isinstance(grid, Mapping) or len(grid) == 0:
            raise ValueError(
                f"param_grid contains {grid!r}; every grid must be a non-empty dict "
                "mapping parameter names to lists of values."
            )
        for name, values in grid.items():
            if isinstance(values, str) or not hasattr(values, "__len__") or len(values) == 0:
                raise ValueError(
                    f"param_grid[{name!r}] is {values!r}; give a non-empty list of "
                    "values to try."
                )
        check_param_names(estimator, list(grid), "param_grid")


def grid_search(estimator, U, y, *, param_grid=None, cv=None, scoring=None, n_jobs=None,
                refit=True, fit_params=None, error_score=np.nan, verbose=0,
                pre_dispatch="2*n_jobs"):
    """Exhaustive grid search on one sequence, in time order.

    A checked front end to :class:`sklearn.model_selection.GridSearchCV`:
    the grid and the ``cv`` are validated before any fit is run (an unknown
    parameter, an empty grid or a ``cv`` that breaks time order raise at
    once), the default ``cv`` is the dissertation's contiguous split, and
    every candidate is scored as a free run over each validation block,
    continuing from the measured rows before it.  The best candidate is refit
    on all of ``U, y`` (train and validation), as in the dissertation.

    Parameters
    ----------
    estimator : ESNRegressor or PhysicsInformedESNRegressor
        The estimator to tune (any estimator with the same ``fit`` and
        ``score`` conventions works).
    U : array-like of shape (n_steps, n_inputs)
        One input sequence: the training rows followed by the validation rows.
    y : array-like of shape (n_steps,) or (n_steps, n_outputs)
        The measured outputs of the same steps.
    param_grid : dict or list of dicts, default=None
        As in ``GridSearchCV``; None uses :func:`dissertation_grid`.
    cv : splitter, default=None
        None: ``ContiguousSplit(history=estimator.washout)`` (the last 3/8 of
        the rows validate).  Checked by :func:`check_time_cv`.
    scoring : None, str or callable, default=None
        None: the estimator's ``score`` (free-run R^2).  A name among "r2",
        "neg_mean_squared_error", "neg_root_mean_squared_error",
        "neg_mean_absolute_error" gives the free-run version of that metric
        (see :func:`make_free_run_scorer`).
    n_jobs : int or None, default=None
        Parallel fits (joblib; processes by default, any joblib backend such
        as ``dask`` through ``joblib.parallel_backend``).
    refit : bool, default=True
        Refit the best candidate on all of ``U, y``.
    fit_params : dict or None, default=None
        Extra arguments of ``fit``, e.g. ``{"u_colloc": [U_f]}`` for the
        physics-informed estimator.  Pass collocation inputs as a *list*: an
        array as long as ``U`` would be cut by the CV indices.
    error_score : "raise" or float, default=np.nan
        Score of a candidate whose fit or free run fails (for example a free
        run that diverges).
    verbose : int, default=0
        Verbosity of ``GridSearchCV``.
    pre_dispatch : int or str, default="2*n_jobs"
        As in ``GridSearchCV``.

    Returns
    -------
    search : sklearn.model_selection.GridSearchCV
        The fitted search: ``best_params_``, ``best_score_``, ``cv_results_``
        and (with ``refit``) ``best_estimator_``.  The refit on all of ``U,
        y`` is a new readout whose free run may diverge where the folds' did
        not, so it is probed (:func:`~sklearn_piesn.model_selection._common.probed_refit`):
        when it leaves its output envelope the next-ranked candidate is refit
        instead, and ``best_*`` name the one kept; ``rejected_refits_`` lists
        the parameters passed over.

    See Also
    --------
    optuna_search : Bayesian search over a continuous space.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.model_selection import ContiguousSplit, grid_search
    >>> rng = np.random.default_rng(0)
    >>> U = np.repeat(rng.uniform(0, 1, 40), 20)[:, None]
    >>> Y = np.zeros(len(U))
    >>> for n in range(len(U) - 1):
    ...     Y[n + 1] = 0.9 * Y[n] + 0.1 * U[n, 0]
    >>> search = grid_search(ESNRegressor(n_reservoir=30, washout=20, random_state=0),
    ...                      U, Y, param_grid={"ridge": [1e-6, 1e-2]},
    ...                      cv=ContiguousSplit(500, 300, history=20))
    >>> sorted(search.best_params_)
    ['ridge']
    """
    if param_grid is None:
        param_grid = dissertation_grid()
    check_param_grid(estimator, param_grid)
    cv = prepare_cv(cv, estimator, U, searched_washouts(param_grid))
    search = GridSearchCV(estimator, param_grid, scoring=resolve_scoring(scoring), n_jobs=n_jobs,
                          refit=refit, cv=cv, verbose=verbose, pre_dispatch=pre_dispatch,
                          error_score=error_score)
    search.fit(U, y, **(fit_params or {}))
    search.rejected_refits_ = []
    if refit:
        scores = np.asarray(search.cv_results_["mean_test_score"], dtype=float)
        order = [int(i) for i in np.argsort(-np.where(np.isfinite(scores), scores, -np.inf),
                                             kind="stable")]
        ranked = [(i, search.cv_results_["params"][i]) for i in order]
        est, i, params, rejected = probed_refit(estimator, U, y, cv, ranked, fit_params,
                                                first=search.best_estimator_)
        if est is not search.best_estimator_:
            search.best_estimator_, search.best_index_ = est, i
            search.best_params_, search.best_score_ = params, float(scores[i])
        search.rejected_refits_ = rejected
    return search
