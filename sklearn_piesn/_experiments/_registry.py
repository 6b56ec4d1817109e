"""The registry of ``reproduce``'s experiments: name -> function, and how one is run.

The experiments live in their own modules (the dissertation's in
:mod:`._definitions` and :mod:`._sweeps`, the studies beyond it in
:mod:`._greybox` and :mod:`._mpc`); only this module imports them all, so no
experiment module imports another's registry.
"""

import time

from ._definitions import PROFILES, esp, four_tank, vdp_forced, vdp_unforced
from ._greybox import hidden_states, mismatch
from ._mpc import mpc
from ._sweeps import data_size, mu_robustness, reservoir_size

__all__ = ["EXPERIMENTS", "run_experiment"]

EXPERIMENTS = {
    "vdp-unforced": vdp_unforced,
    "vdp-forced": vdp_forced,
    "reservoir-size": reservoir_size,
    "data-size": data_size,
    "mu-robustness": mu_robustness,
    "four-tank": four_tank,
    "esp": esp,
    "mismatch": mismatch,
    "hidden-states": hidden_states,
    "mpc": mpc,
}


def run_experiment(name, ctx):
    """Run one experiment by name and time it.

    Parameters
    ----------
    name : str
        A key of :data:`EXPERIMENTS`.
    ctx : Context

    Returns
    -------
    ExperimentResult
    """
    if ctx.profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {ctx.profile!r}.")
    if name not in EXPERIMENTS:
        raise KeyError(name)
    t0 = time.perf_counter()
    result = EXPERIMENTS[name](ctx)
    result.wall_time = time.perf_counter() - t0
    return result
