"""Hyperparameter search that respects time order.

One sequence cannot be cross-validated like independent samples: a reservoir
is driven through consecutive rows, and a validation block is scored as a
free run continuing from the measured rows before it.

- :class:`ContiguousSplit`, :class:`ForwardChainingSplit`: splitters to pass
  as ``cv`` to ``GridSearchCV``, ``cross_validate``, ``OptunaSearchCV`` or the
  helpers below; :func:`check_time_cv` refuses splitters that break time
  order (``KFold``, shuffling, mid-sequence ``PredefinedSplit``).
- :func:`dissertation_grid` and :func:`grid_search`: the dissertation's grid
  search, with ``n_jobs`` and ``fit_params`` such as ``u_colloc``.
- :func:`dissertation_space` and :func:`optuna_search`: Bayesian search with
  Optuna, in memory, on an SQLite/journal file or on a shared database.
- :func:`make_free_run_scorer`: free-run versions of any metric.
"""

from ._grid import dissertation_grid, grid_search
from ._optuna import OptunaSearchResult, dissertation_space, optuna_search
from ._scoring import make_free_run_scorer
from ._split import ContiguousSplit, ForwardChainingSplit, check_time_cv

__all__ = [
    "ContiguousSplit",
    "ForwardChainingSplit",
    "check_time_cv",
    "dissertation_grid",
    "grid_search",
    "dissertation_space",
    "optuna_search",
    "OptunaSearchResult",
    "make_free_run_scorer",
]
