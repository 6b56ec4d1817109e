"""Execution time of a trained network against numerical solutions of the ESP DAE.

The dissertation (sec. 5.3.2) reports the PI-ESN at 3.9 s against Gekko at
98.5 s on the ESP data set.  Here the trained network's free run over the test
inputs is timed against the package's own solution of the same DAE (the
algebraic part substituted): explicit Euler at the data's time step,
vectorised over scenarios (:func:`euler_rollout`, the scheme of the physics
loss itself), scipy's stiff ``Radau`` and the plant's default ``LSODA``, and,
when the optional ``gekko`` package is importable, Gekko in local mode (IMODE
4, simultaneous dynamic simulation), all in the same process and session, so
the ratios are measured in one run.
"""

import math
import time
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits


def euler_rollout(plant, U, y0, dt):
    r"""Explicit Euler over many input scenarios at once.

    .. math::

        y_{k}[n+1] = \operatorname{project}\bigl(y_{k}[n] + \Delta t\, f(y_{k}[n], u_{k}[n])\bigr)

    for every scenario ``k`` in one array operation per step: the plant's
    ``rhs`` broadcasts over leading dimensions.  For one scenario this is
    ``plant.simulate(U, y0, dt, method="euler")`` (same steps, same
    projection), without the divergence checks.

    Parameters
    ----------
    plant : Plant
    U : ndarray of shape (n_scenarios, n_steps, n_inputs)
        Inputs; ``U[k, n]`` is held over step ``n`` (the last row never acts).
    y0 : ndarray of shape (n_scenarios, n_states) or (n_states,)
        Initial states.
    dt : float

    Returns
    -------
    Y : ndarray of shape (n_scenarios, n_steps, n_states)
        ``Y[:, 0] = y0``.

    Examples
    --------
    Three constant forcings of the Van der Pol oscillator at once:

    >>> import numpy as np
    >>> from sklearn_piesn.systems import VanDerPol
    >>> from sklearn_piesn._experiments._runtime import euler_rollout
    >>> U = np.linspace(0.0, 2.0, 3)[:, None, None] * np.ones((3, 200, 1))
    >>> Y = euler_rollout(VanDerPol(), U, [2.0, 2.0], 0.03)
    >>> Y.shape, np.allclose(Y[2], VanDerPol().simulate(U[2], [2.0, 2.0], 0.03, method="euler"))
    ((3, 200, 2), True)
    """
    U = np.asarray(U, dtype=float)
    n_scen, n_steps = U.shape[:2]
    Y = np.empty((n_scen, n_steps, plant.n_states))
    Y[:, 0] = np.broadcast_to(np.asarray(y0, dtype=float), (n_scen, plant.n_states))
    y = Y[:, 0]
    with np.errstate(all="ignore"):
        for n in range(n_steps - 1):
            y = plant.advance(y, U[:, n], dt, "euler")
            Y[:, n + 1] = y
    return Y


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


#: APRBS hold lengths of the ESP data set (steps), used for the extra scenarios.
ESP_HOLD = (500, 800)
#: The network's name in the runtime rows.
NETWORK = "{label} free run"
EULER = "explicit Euler, vectorised"


@dataclass
class Runtime:
    """Rows, note and raw timings of a runtime comparison."""

    rows: list
    note: str
    extra: dict


def input_scenarios(U_test, input_range, n_scenarios, seed):
    """Input scenarios: the test inputs, then APRBS sequences over the same input box.

    Parameters
    ----------
    U_test : ndarray of shape (n_steps, n_inputs)
    input_range : tuple of two ndarrays
        Low and high input bounds.
    n_scenarios : int
    seed : int
        Scenario ``k >= 1`` uses ``aprbs(..., random_state=seed + k)``.

    Returns
    -------
    ndarray of shape (n_scenarios, n_steps, n_inputs)
    """
    from ..datasets import aprbs

    n, n_in = U_test.shape
    out = [U_test]
    for k in range(1, n_scenarios):
        out.append(aprbs(n, input_range[0], input_range[1], *ESP_HOLD, n_inputs=n_in,
                         random_state=seed + k).reshape(n, n_in))
    return np.stack(out)


def _time_methods(est, plant, U, y0, dt, history, repeats, with_gekko):
    """``name -> (median s, std s, outputs, repeats)`` for every method on scenarios ``U``.

    Timed on one BLAS thread, every method alike.
    """
    U_past, Y_past = history

    def each(fn):
        return lambda: [fn(u) for u in U]

    methods = {
        # one batched call: every scenario's free run advances in one matrix
        # product per step, as the Euler rollout advances them in one array op
        "network": lambda: list(est.predict(U, U_past=U_past, Y_past=Y_past)),
        EULER: lambda: euler_rollout(plant, U, y0, dt),
        "scipy LSODA": each(lambda u: plant.simulate(u, y0, dt, method="LSODA")),
        "scipy Radau": each(lambda u: plant.simulate(u, y0, dt, method="Radau")),
    }
    if with_gekko:
        methods["Gekko"] = each(lambda u: gekko_simulate(plant, u, y0, dt))
    out = {}
    # one BLAS thread for every method: a batched free run is a loop of small
    # matrix products, which extra threads on a busy machine slow down (20
    # scenarios took 5.7 s against 0.08 s for one with the default threads)
    with threadpool_limits(1):
        for name, fn in methods.items():
            n = 1 if name == "Gekko" else repeats
            out[name] = (*median_time(fn, n), n)
    return out


def esp_runtime(kept, est, label, *, seed, repeats=3, scenarios=(1, 100)):
    """Time the trained network's free run against the DAE solvers at 1 and many scenarios.

    Every method runs the same input scenarios from the same measured state
    (the first step of the test region); the network free-runs after the
    measured history before it, all scenarios in one batched ``predict``
    call, explicit Euler advances all scenarios in one array operation per
    step (:func:`euler_rollout`), the
    scipy solvers and Gekko (one scenario only) solve one scenario after the
    other.

    Parameters
    ----------
    kept : dict
        The kept data of a run (:func:`~sklearn_piesn._experiments._runs.run_one`).
    est : estimator
        The fitted network.
    label : str
        Its row name (``"PI-ESN-a"``).
    seed : int
        Base seed of the extra scenarios.
    repeats : int, default=3
        Timings per method at one scenario (median reported); many scenarios
        are timed once.
    scenarios : tuple of int, default=(1, 100)
        Numbers of scenarios to time.

    Returns
    -------
    Runtime
    """
    from ._published import PUBLISHED

    d = kept["data"]
    start = d["n_train"] + d["n_colloc"]
    U, Y, dt, plant = d["U"], d["Y"], d["dt"], d["plant"]
    w = est.washout
    history = (U[start - w:start], Y[start - w:start])
    y0 = Y[start]
    U_all = input_scenarios(U[start:], d["input_range"], max(scenarios), seed)
    network = NETWORK.format(label=label)
    rows, timings, euler_dev = [], {}, math.nan
    gekko_msg = "Gekko not installed (pip install 'sklearn-piesn[gekko]'): not timed."
    for n_scen in scenarios:
        cond = "1 scenario" if n_scen == 1 else f"{n_scen} scenarios"
        with_gekko = n_scen == 1 and gekko_available()
        try:
            t = _time_methods(est, plant, U_all[:n_scen], y0, dt, history,
                              repeats if n_scen == 1 else 1, with_gekko)
        except Exception as exc:  # pragma: no cover - depends on gekko's solver binaries
            if not with_gekko:
                raise
            gekko_msg = f"Gekko failed: {type(exc).__name__}: {exc}"
            t = _time_methods(est, plant, U_all[:n_scen], y0, dt, history,
                              repeats if n_scen == 1 else 1, False)
        if with_gekko and "Gekko" in t:
            ref = t["scipy LSODA"][2][0]
            dev = float(np.max(np.abs(t["Gekko"][2][0] - ref) / _span(ref)))
            gekko_msg = f"Gekko (local, IMODE 4): max deviation from LSODA {dev:.2e} of range."
        lsoda = np.stack(t["scipy LSODA"][2])
        euler_dev = float(np.max(np.abs(t[EULER][2] - lsoda)
                                 / _span(lsoda.reshape(-1, lsoda.shape[-1]))))
        t = {(network if k == "network" else k): v for k, v in t.items()}
        if n_scen == 1 and "Gekko" not in t:  # keep the published row visible
            t["Gekko"] = (math.nan, math.nan, None, 0)
        timings[cond] = {k: [v[0], v[1], v[3]] for k, v in t.items()}
        t_net = t[network][0]
        for name, (sec, std, _, n) in t.items():
            rows.append(_row(cond, name, "seconds", "wall time", "s", sec, std, n, PUBLISHED))
        for name, (sec, _, _, n) in t.items():
            if name != network:
                rows.append(_row(cond, name, "speed-up", "speed-up", "x",
                                 sec / t_net, math.nan, n, PUBLISHED))
    n_steps = U_all.shape[1]
    note = (f"runtime: {n_steps} test steps ({n_steps * dt:g} s of plant time) per scenario, "
            f"from the measured state at the start of the test region; scenario 1 is the test "
            f"inputs, the others APRBS inputs over the same input box (seed --seed + k). The "
            f"network free-runs after a {w}-step measured history, all scenarios in one "
            f"batched predict call; explicit Euler at dt = {dt:g} s advances all scenarios at once "
            f"(max deviation from LSODA {euler_dev:.1e} of each output's range); LSODA, Radau "
            f"and Gekko solve one scenario after the other. Median of {repeats} at one "
            f"scenario, one timing at more; speed-up = method time / network time (above 1: "
            f"the network is faster). {gekko_msg} Published: PI-ESN 3.9 s against Gekko 98.5 s "
            f"(i7-9750H): only the speed-up is comparable across machines.")
    return Runtime(rows, note, dict(timings=timings, n_steps=n_steps,
                                    euler_max_deviation=euler_dev))


def _span(Y):
    return Y.max(axis=0) - Y.min(axis=0) + 1e-30


def _row(cond, model, region, quantity, unit, mean, std, n, published):
    return dict(table="runtime", condition=cond, model=model, region=region, quantity=quantity,
                unit=unit, mean=mean, std=std, n_runs=n, n_excluded=0,
                published=published.get(("runtime", cond, model, region), math.nan),
                reduction_pct=math.nan, published_reduction_pct=math.nan)
