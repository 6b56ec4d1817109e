"""The ``--search`` option: rerun the ESN hyperparameter search.

The dissertation searched delta_in, delta_fb and gamma by grid search on a
contiguous split of the training data (500 steps to fit, the next 300 to
validate, for the Van der Pol and four-tank plants) and then retrained on all
of it.  This module does the same with the package's time-respecting
:func:`~sklearn_piesn.model_selection.grid_search` and one contiguous split,
scoring the free run on the validation steps (:meth:`ESNRegressor.score`),
and searches the leak rate alpha too: the dissertation kept alpha = 1 for
Van der Pol and the four-tank, but a slower reservoir fits the four-tank's
slow levels far better (on the fig. 35 setting, reservoir seeds 0-2, the
ESN's test MSE is 2.2-8.6 cm^2 at alpha = 1, 0.59-5.0 at 0.5 and 0.26-1.5 at
0.3; read off the test data, so not a fair choice, but the range clearly
matters).  The experiment's own leak rate is always a candidate.
"""

import warnings

import numpy as np
from sklearn.model_selection import GridSearchCV

from .._esn import ESNRegressor

#: Grid of the full search (a coarse version of the dissertation's 19 x 19 x 6,
#: with the leak rate added).
FULL_GRID = {
    "input_scaling": [0.05, 0.1, 0.2, 0.4],
    "feedback_scaling": [0.05, 0.1, 0.2, 0.4],
    "ridge": [1e-7, 1e-5, 1e-3],
    "leak_rate": [0.3, 0.5, 1.0],
}
#: Grid of ``--quick`` runs.
QUICK_GRID = {
    "input_scaling": [0.1, 0.3],
    "feedback_scaling": [0.1, 0.3],
    "ridge": [1e-6, 1e-4],
    "leak_rate": [0.3, 1.0],
}


def grid_search_esn(esn_params, U, Y, n_val, grid=None):
    """Grid search of delta_in, delta_fb, gamma and alpha on a contiguous split.

    Parameters
    ----------
    esn_params : dict
        Parameters of :class:`ESNRegressor`; the searched ones are overridden.
    U, Y : ndarray
        The training data; its first ``len(U) - n_val`` steps fit, the last
        ``n_val`` steps validate (their first ``washout`` steps are the
        measured history of the free run).
    n_val : int
        Number of validation steps.
    grid : dict, optional
        Parameter grid; default :data:`FULL_GRID`.  A parameter whose value
        in ``esn_params`` is 0 (no input weights, as in the unforced Van der
        Pol) is not searched.  The leak rate of ``esn_params`` is added to
        the leak rates of the grid.

    Returns
    -------
    best : dict
        ``esn_params`` updated with the best values.
    info : dict
        ``best_score`` (validation R^2), ``n_candidates``, ``searched``
        (the parameter names) and ``best_params``.
    """
    grid = {k: list(v) for k, v in (FULL_GRID if grid is None else grid).items()}
    for name in list(grid):
        if esn_params.get(name, None) == 0:
            del grid[name]
    if "leak_rate" in grid and esn_params.get("leak_rate") is not None:
        grid["leak_rate"] = sorted(set(grid["leak_rate"]) | {float(esn_params["leak_rate"])})
    n = len(U)
    n_fit = n - n_val
    estimator = ESNRegressor(**esn_params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:  # the package's time-respecting search helpers
            from ..model_selection import ContiguousSplit, grid_search
        except ImportError:  # pragma: no cover - older package layout
            cv = [(np.arange(n_fit), np.arange(n_fit, n))]
            search = GridSearchCV(estimator, grid, cv=cv, refit=False, error_score=-np.inf)
            search.fit(U, Y)
        else:
            cv = ContiguousSplit(n_train=n_fit, n_val=n_val, history=estimator.washout)
            search = grid_search(estimator, U, Y, param_grid=grid, cv=cv, refit=False,
                                 error_score=-np.inf, n_jobs=1)
    best = dict(esn_params)
    best.update(search.best_params_)
    n_candidates = int(np.prod([len(v) for v in grid.values()])) if grid else 1
    return best, dict(best_score=float(search.best_score_), n_candidates=n_candidates,
                      searched=list(grid), best_params=dict(search.best_params_))
