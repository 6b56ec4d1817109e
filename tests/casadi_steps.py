"""Stepping a fitted model's CasADi export, as a controller would: the tests' one loop."""

import numpy as np


def casadi_run(est, U_past, Y_past, U):
    """The outputs of ``est.to_casadi()`` stepped over ``U`` from the state after a history."""
    from sklearn_piesn.control import network_state

    step, s = est.to_casadi(), network_state(est, U_past, Y_past)
    out = []
    for u in U:
        s, y = step(s, u)
        out.append(y.full().ravel())
    return np.array(out)
