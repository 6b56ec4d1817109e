"""Hyperparameter search that respects time order.

One sequence cannot be cross-validated like independent samples: a reservoir
is driven through consecutive rows, and a validation block is scored as a
free run continuing from the measured rows before it.

- :class:`ContiguousSplit`, :class:`ForwardChainingSplit`: splitters to pass
  as ``cv`` to ``GridSearchCV``, ``cross_validate``, ``OptunaSearchCV`` or the
  helpers below; :func:`check_time_cv` refuses splitters that break time
  order (``KFold``, shuffling, mid-sequence ``PredefinedSplit``).
- :func:`dissertation_grid`, :func:`dissertation_space`: the dissertation's
  search spaces, as published; :func:`recommended_grid`,
  :func:`recommended_space`: smaller or wider ones that also cover the leak
  rate and the feedback noise.
- :func:`grid_search`: a checked ``GridSearchCV`` (any joblib backend, dask
  included), with ``n_jobs`` and ``fit_params`` such as ``u_colloc``.
- :func:`optuna_search`: a checked ``OptunaSearchCV`` whose study lives in
  memory, in an SQLite or journal file, or in a database server shared by
  worker processes on many machines; :func:`open_storage` opens the same
  storages for Optuna's own functions (``optuna.load_study``).
- :func:`make_free_run_scorer`: free-run versions of any metric;
  :func:`make_physics_scorer`: how closely a PI-ESN's free run follows the
  physics, for choosing its hyperparameters without more measured data.
- :class:`ModelChoice`, :class:`CandidateScore`: what the hybrid's own
  selection chose and every score that decided
  (:attr:`~sklearn_piesn.HybridESNRegressor.model_choice_`).
"""

from ._grid import grid_search
from ._optuna import optuna_search
from ._scoring import make_free_run_scorer, make_physics_scorer
from ._storage import open_storage
from ._spaces import dissertation_grid, dissertation_space, recommended_grid, recommended_space
from ._split import ContiguousSplit, ForwardChainingSplit, check_time_cv
from ..training._rule import CandidateScore, ModelChoice

__all__ = [
    "ContiguousSplit",
    "ForwardChainingSplit",
    "check_time_cv",
    "dissertation_grid",
    "dissertation_space",
    "recommended_grid",
    "recommended_space",
    "grid_search",
    "optuna_search",
    "open_storage",
    "make_free_run_scorer",
    "make_physics_scorer",
    "ModelChoice",
    "CandidateScore",
]
