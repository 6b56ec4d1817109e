"""Reproduction of the dissertation's experiments (private; used by the command line).

``python -m sklearn_piesn reproduce EXPERIMENT`` runs one of
:data:`EXPERIMENT_NAMES` (or ``all``) through :func:`run_experiment`; each
experiment fits the package's estimators through their public API, so its
numbers follow any improvement of the estimators.
"""

from ._core import ExperimentResult, format_table, mean_std, reduction_pct, summarize
from ._definitions import PROFILES, Context
from ._registry import EXPERIMENTS, run_experiment
from ._published import PUBLISHED

#: The experiments, in the order of ``reproduce all``.
EXPERIMENT_NAMES = tuple(EXPERIMENTS)
#: The studies beyond the dissertation (imperfect physics, hidden states):
#: no published numbers, targets of their own.
STUDY_NAMES = ("mismatch", "hidden-states", "mpc")
#: The dissertation's experiments.
DISSERTATION_EXPERIMENTS = tuple(n for n in EXPERIMENT_NAMES if n not in STUDY_NAMES)

__all__ = [
    "Context",
    "EXPERIMENTS",
    "EXPERIMENT_NAMES",
    "DISSERTATION_EXPERIMENTS",
    "STUDY_NAMES",
    "ExperimentResult",
    "PROFILES",
    "PUBLISHED",
    "format_table",
    "mean_std",
    "reduction_pct",
    "run_experiment",
    "summarize",
]
