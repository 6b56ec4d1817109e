"""Execution time of a trained network against numerical solutions of the ESP DAE.

The dissertation (sec. 5.3.2) reports the PI-ESN at 3.9 s against Gekko at
98.5 s on the ESP data set.  Here the trained network's free run over the test
inputs is timed against the package's own solution of the same DAE (the
algebraic part substituted, scipy's stiff ``Radau`` and the plant's default
``LSODA``) and, when the optional ``gekko`` package is importable, against
Gekko in local mode (IMODE 4, simultaneous dynamic simulation), all in the same
process and session, so the ratios are measured in one run.
"""

import time

import numpy as np


def median_time(func, repeats):
    """Median and standard deviation of the wall time of ``func()`` over ``repeats`` calls."""
    times = []
    result = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.std(times)), result


def gekko_available():
    """Whether the optional ``gekko`` package can be imported."""
    try:
        import gekko  # noqa: F401
    except Exception:
        return False
    return True


def gekko_simulate(plant, U, y0, dt):
    """Simulate the ESP DAE with Gekko (local mode) for piecewise-constant inputs.

    The algebraic variables of eq. 43-44 are Gekko intermediates and the three
    differential equations of eq. 42 are solved by Gekko's simultaneous
    simulation (``IMODE=4``).  Gekko holds an input value over the interval
    that *ends* at its time point, so ``U[n]`` (held over ``[n dt, (n+1) dt)``
    in this package) is given at time point ``n + 1``.

    Parameters
    ----------
    plant : ElectricSubmersiblePump
    U : ndarray of shape (n_steps, 2)
    y0 : array-like of shape (3,)
    dt : float

    Returns
    -------
    Y : ndarray of shape (n_steps, 3)
    """
    from gekko import GEKKO

    p = plant
    n = len(U)
    m = GEKKO(remote=False)
    m.time = dt * np.arange(n)
    shifted = np.vstack([U[:1], U[:-1]])
    f = m.Param(value=shifted[:, 0])
    z = m.Param(value=shifted[:, 1])
    p_bh = m.Var(value=float(y0[0]))
    p_wh = m.Var(value=float(y0[1]))
    q = m.Var(value=float(y0[2]), lb=0.0)
    K1, K2 = (0.158 * p.rho * L / (D * A * A) * (p.mu / (p.rho * D)) ** 0.25
              for L, D, A in ((p.L1, p.D1, p.A1), (p.L2, p.D2, p.A2)))
    C_H = 1.0 - 0.03 * p.mu
    C_Q = 2.7944 * p.mu**4 - 6.8104 * p.mu**3 + 6.0032 * p.mu**2 - 2.6266 * p.mu + 1.0
    q_r = m.Intermediate(p.PI * (p.p_r - p_bh))
    q_c = m.Intermediate(p.C_c * z * m.sqrt(p_wh - p.p_m))
    F = m.Intermediate((K1 + K2) * q ** 1.75)
    fr = m.Intermediate(f / p.f0)
    qq = m.Intermediate(q / C_Q)
    H = m.Intermediate(C_H * (p.c0 * fr * fr + p.c1 * qq * fr - p.c2 * qq * qq))
    rho_g = p.rho * p.g
    m.Equation(p_bh.dt() == (p.beta1 / p.V1) * (q_r - q))
    m.Equation(p_wh.dt() == (p.beta2 / p.V2) * (q - q_c))
    m.Equation(q.dt() == (p_bh - p_wh - rho_g * (p.h1 + p.h2) - F + rho_g * H) / p.M)
    m.options.IMODE = 4
    m.options.NODES = 2
    m.solve(disp=False)
    Y = np.column_stack([np.array(list(v.value), dtype=float) for v in (p_bh, p_wh, q)])
    m.cleanup()
    return Y
