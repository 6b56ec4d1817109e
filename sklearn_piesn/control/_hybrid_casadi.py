r"""A fitted hybrid model, physics step included, as a CasADi ``Function`` of one step.

The physics step is written from the same equations that ``predict`` steps:
the plant's ``rhs`` evaluated on CasADi symbols through
:func:`sklearn_piesn.systems.namespace` (or the user's residual, written with
it).  Explicit schemes give the step in closed form; implicit ones solve
``F(x_next, x, u) = 0`` with CasADi's Newton ``rootfinder`` at every step.
The physics is one small scalar (``SX``) function, called from the matrix
(``MX``) expression of the reservoir, so a 400-unit reservoir stays a handful
of matrix-vector nodes.
"""

import numpy as np
from sklearn.utils.validation import check_is_fitted

from .._backend import symbolic
from .._rollout import projecting_plant
from ..physics._compiled import explicit_step_function, on_symbols, symbolic_residual
from ..training._hybrid_start import require_history
from ._common import import_casadi

__all__ = ["hybrid_casadi_step", "hybrid_state"]


def _symbolic_residual(residual, x_next, x, u, ca):
    """``F(x_next, x, u)`` on CasADi symbols, as one SX column."""
    try:
        return ca.vertcat(*symbolic_residual(residual, x_next, x, u).tolist())
    except TypeError as err:
        raise TypeError(f"to_casadi(): {err}") from err.__cause__


def _physics_function(step, n_states, n_inputs, ca):
    """The physics step ``(s, u) -> Phi(s, u)`` as a CasADi function (SX)."""
    if step.explicit:
        # the function predict's compiled physics step evaluates, too
        try:
            return explicit_step_function(step.residual, n_states, n_inputs, ca)
        except TypeError as err:
            raise TypeError(f"to_casadi(): {err}") from err.__cause__
    s, u = ca.SX.sym("s", n_states), ca.SX.sym("u", n_inputs)
    # implicit: Newton on F(s_next, s, u) = 0, from s (as predict's chord solve starts)
    s_next = ca.SX.sym("s_next", n_states)
    F = ca.Function("F", [s_next, ca.vertcat(s, u)],
                    [_symbolic_residual(step.residual, s_next, s, u, ca)])
    solve = ca.rootfinder("physics_solve", "newton", F, {"abstol": 1e-13})
    s_m, u_m = ca.MX.sym("s", n_states), ca.MX.sym("u", n_inputs)
    root = solve(s_m, ca.vertcat(s_m, u_m))
    plant = projecting_plant(step.residual)
    if plant is not None:
        # projected as predict's solve is (a tank that runs empty stops at 0)
        root = _projected(plant, root, n_states, ca)
    return ca.Function("physics", [s_m, u_m], [root], ["s", "u"], ["s_next"])


def _projected(plant, root, n_states, ca):
    """``plant.project`` of a CasADi column, through an SX function of it."""
    z = ca.SX.sym("z", n_states)
    try:
        out = on_symbols(lambda: plant.project(symbolic(z)))
    except TypeError as err:
        raise TypeError(f"to_casadi(): {err}") from err.__cause__
    return ca.Function("project", [z], [ca.vertcat(*out.tolist())])(root)


def _pieces(estimator):
    check_is_fitted(estimator, "model_choice_")
    winner = estimator.model_choice_.winner
    if winner.kind not in ("hybrid", "physics"):
        raise ValueError(f"The rule chose {winner.label}, which has no physics step: "
                         "est.to_casadi() exports the network alone.")
    hs = estimator._history_start()
    step = estimator._physics_alone_step(hs)
    return hs, step


def hybrid_casadi_step(estimator):
    r"""Build a fitted hybrid's step as a CasADi ``Function`` ``(state, u) -> (next_state, y)``.

    The state vector is ``[x; s; u_prev]``: the reservoir state (``N_x``
    entries; none for the physics alone), every state of the physics in
    physical units (``n_states``, the unmeasured ones included; for the
    parallel hybrid the physics simulation's) and the last input, which
    drives the next physics step.  One step under ``u[n]`` computes

    .. math::

        p = \Phi(s, u_{prev}), \quad
        x' = (1 - \alpha) x + \alpha \tanh\big(W^{in} z(u[n]) + W x
             + W^{fb} C z(s) + W^{p} z(p) + W^{b}\big), \\
        C z(\hat s) = C z(p) + W^{out} [x'; z(p); z(u[n]); 1], \quad
        (I - C) \hat s = (I - C) p

    and returns ``next_state = [x'; s'; u[n]]`` with ``s' = \hat s`` (``p``
    for the parallel hybrid) and ``y = C \hat s``, as
    :meth:`~sklearn_piesn.HybridESNRegressor.predict` does (read through the
    sensors, ``fmin(fmax(y, lo), hi)``, where the estimator has a
    ``sensor_range``).

    Parameters
    ----------
    estimator : HybridESNRegressor
        Fitted, its rule having chosen a hybrid or the physics alone.

    Returns
    -------
    step : casadi.Function
        Inputs ``state`` and ``u`` (``n_inputs``, physical units); outputs
        ``next_state`` and ``y``, the prediction of the measured states.

    Raises
    ------
    TypeError
        When the residual does not evaluate on CasADi symbols.

    Examples
    --------
    Stepping the CasADi function from the state after a history reproduces
    ``predict``:

    >>> import numpy as np
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.control import network_state
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
    >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
    ...                          validation_fraction=0, random_state=0)
    >>> est = est.fit(d.U_train, d.Y_train)
    >>> step = est.to_casadi()
    >>> s = network_state(est, d.U_train, d.Y_train)   # 30 + 4 + 2 entries
    >>> Y = []
    >>> for u in d.U_test:
    ...     s, y = step(s, u)
    ...     Y.append(y.full().ravel())
    >>> bool(np.allclose(Y, est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)))
    True
    """
    ca = import_casadi()
    hs, step = _pieces(estimator)
    net = hs.network
    n_s, n_u = int(hs.n_states), len(estimator.input_scaler_.offset_)
    obs = [int(j) for j in hs.observed]
    physics = _physics_function(step, n_s, n_u, ca)
    n_x = 0 if net is None else net.reservoir.n_units
    state = ca.MX.sym("state", n_x + n_s + n_u)
    u = ca.MX.sym("u", n_u)
    x, s, u_prev = state[:n_x], state[n_x:n_x + n_s], state[n_x + n_s:]
    p = physics(s, u_prev)
    if net is None:
        return ca.Function("hybrid_step", [state, u], [ca.vertcat(p, u), _read(hs, p[obs], ca)],
                           ["state", "u"], ["next_state", "y"])
    r = net.reservoir
    W = estimator.W_correction_
    s_off, s_sc = ca.DM(net.s_offset), ca.DM(net.s_scale)
    z_p = (p - s_off) / s_sc
    u_s = (u - ca.DM(net.u_offset)) / ca.DM(net.u_scale)
    drive = ca.mtimes(ca.DM(r.W_in), u_s) + ca.mtimes(ca.DM(r.W), x) + ca.DM(r.W_b)
    if net.feedback:
        z_fed = (s[obs] - s_off[obs]) / s_sc[obs]
        drive = drive + ca.mtimes(ca.DM(r.W_fb), z_fed)
    if net.physics_drives_reservoir:
        drive = drive + ca.mtimes(ca.DM(net.W_p), z_p)
    a = float(r.leak_rate)
    x_next = ca.tanh(drive) if a == 1.0 else (1.0 - a) * x + a * ca.tanh(drive)
    cut = n_x + (n_s if net.backbone else 0)
    corr = ca.mtimes(ca.DM(W[:, :n_x]), x_next)
    if net.backbone:
        corr = corr + ca.mtimes(ca.DM(W[:, n_x:cut]), z_p) + z_p[obs]
    if net.readout_input:
        corr = corr + ca.mtimes(ca.DM(W[:, cut:cut + n_u]), u_s)
    if net.fit_intercept:
        corr = corr + ca.DM(W[:, -1])
    y = corr * s_sc[obs] + s_off[obs]
    # the measured entries corrected, the others the physics' own
    C = np.zeros((len(obs), n_s))
    C[np.arange(len(obs)), obs] = 1.0
    out = ca.mtimes(ca.DM(np.eye(n_s) - C.T @ C), p) + ca.mtimes(ca.DM(C.T), y)
    s_next = out if net.feedback else p
    return ca.Function("hybrid_step", [state, u],
                       [ca.vertcat(x_next, s_next, u), _read(hs, y, ca)],
                       ["state", "u"], ["next_state", "y"])


def _read(hs, y, ca):
    """Outputs as the sensors read them: ``fmin(fmax(y, lo), hi)`` where a bound is finite."""
    if hs.sensor is None:
        return y
    lo, hi = hs.sensor.lo, hs.sensor.hi
    rows = []
    for j in range(y.shape[0]):
        v = y[j]
        if np.isfinite(lo[j]):
            v = ca.fmax(v, float(lo[j]))
        if np.isfinite(hi[j]):
            v = ca.fmin(v, float(hi[j]))
        rows.append(v)
    return ca.vertcat(*rows)


def hybrid_state(estimator, U_past, Y_past):
    """The state vector ``[x; s; u_prev]`` of :func:`hybrid_casadi_step` after a measured history.

    The same start as ``predict`` continues from: the reservoir
    teacher-forced through the history (the parallel hybrid warmed up over
    its last steps) and the unmeasured states estimated from it.

    Parameters
    ----------
    estimator : HybridESNRegressor
        Fitted, its rule having chosen a hybrid or the physics alone.
    U_past : array-like of shape (n_past, n_inputs) or (n_scenarios, n_past, n_inputs)
        The inputs of the history, physical units; a 3-D array holds one
        history per scenario.
    Y_past : array-like of shape (n_past, n_outputs) or (n_scenarios, n_past, n_outputs)
        The measured outputs of the same steps.

    Returns
    -------
    state : ndarray of shape (N_x + n_states + n_inputs,) or (n_scenarios, ...)
        The reservoir state, every physics state and the last input.

    Examples
    --------
    With ``h3, h4`` unmeasured, their entries are estimated from the
    history:

    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.control import network_state
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> d = make_four_tank(observed=("h1", "h2"), n_train=400, n_val=0, n_colloc=0,
    ...                    n_test=10)
    >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
    ...                          observed_states=[0, 1], validation_fraction=0,
    ...                          random_state=0).fit(d.U_train, d.Y_train)
    >>> network_state(est, d.U_train, d.Y_train).shape
    (36,)
    """
    require_history(U_past, Y_past)
    U, Y = estimator._validated_history(U_past, Y_past, warn_short=False)
    hs = estimator._history_start()
    start = hs.batch(U, Y, len(U)) if U.ndim == 3 else hs(U, Y)
    state = np.concatenate([start.x, start.s, start.u], axis=-1)
    return state if U.ndim == 3 else state[0]
