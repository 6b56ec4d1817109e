"""The fitted network as a CasADi ``Function`` of one step (``est.to_casadi()``).

The step is built from CasADi's matrix expressions (``MX``) with the fitted
arrays as constants, so a 400-unit reservoir is a handful of matrix-vector
nodes rather than 160,000 scalar ones, and it plugs into do-mpc's discrete-time
models or any CasADi NLP.
"""

import numpy as np

from ._common import fitted_network, import_casadi

__all__ = ["casadi_step", "network_state"]


def casadi_step(estimator):
    r"""Build a fitted network's step as a CasADi ``Function`` ``(state, u) -> (next_state, y)``.

    With the scaling ``z = (v - offset) / scale`` (eq. 28):

    .. math::

        x[n] = (1 - \alpha)\, x[n-1]
               + \alpha \tanh\big(W^{in} u_s[n] + W x[n-1] + W^{fb} y_s[n-1] + W^{b}\big),
        \qquad y_s[n] = W^{out} [x[n]; u_s[n]; 1]

    (eq. 20-21).  The state vector is ``[x; y]``: the reservoir state
    (``N_x`` entries) and, after it, every network output fed back at the
    next step in physical units (``n_network_outputs`` entries; for a PI-ESN
    all ``n_states_`` states, in state order).  A free run feeds
    ``next_state`` back as the next ``state``; to teacher-force a measurement
    instead, overwrite the measured entries of ``next_state[N_x:]`` with it.

    Parameters
    ----------
    estimator : ESNRegressor or PhysicsInformedESNRegressor
        Fitted.

    Returns
    -------
    step : casadi.Function
        Inputs ``state`` (``N_x + n_network_outputs``) and ``u``
        (``n_inputs``, physical units); outputs ``next_state`` and ``y``,
        the prediction of the measured outputs (the columns of ``Y``) at
        this step, physical units.

    Raises
    ------
    ImportError
        Without casadi (install ``sklearn-piesn[control]``).
    sklearn.exceptions.NotFittedError
        Before ``fit``.

    See Also
    --------
    network_state : The state after a measured history.
    sklearn_piesn.ESNRegressor.to_torch : The same network in torch.

    Examples
    --------
    A first-order plant ``y[n+1] = 0.9 y[n] + 0.1 u[n]``, stepped in CasADi
    from the state after its measured history:

    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.control import network_state
    >>> U = np.repeat(np.random.default_rng(0).uniform(0, 1, 30), 20)[:, None]
    >>> Y = lfilter([0.0, 0.1], [1.0, -0.9], U[:, 0])
    >>> est = ESNRegressor(n_reservoir=50, random_state=0).fit(U[:400], Y[:400])
    >>> step = est.to_casadi()
    >>> step.size1_in(0), step.name_out()
    (51, ['next_state', 'y'])
    >>> s = network_state(est, U[:400], Y[:400])
    >>> y_hat = []
    >>> for u in U[400:410]:
    ...     s, y = step(s, u)
    ...     y_hat.append(float(y))
    >>> expected = est.predict(U[400:410], U_past=U[:400], Y_past=Y[:400])
    >>> bool(np.allclose(y_hat, expected, atol=1e-10))
    True
    """
    ca = import_casadi()
    net, W_out, observed = fitted_network(estimator)
    r, ro = net.reservoir, net.readout(W_out)
    N, n_out = net.n_units, net.n_outputs
    state = ca.MX.sym("state", N + n_out)
    u = ca.MX.sym("u", net.n_inputs)
    x, fb = state[:N], state[N:]
    u_s = (u - ca.DM(net.u_offset)) / ca.DM(net.u_scale)
    fb_s = (fb - ca.DM(net.y_offset)) / ca.DM(net.y_scale)
    act = ca.tanh(ca.mtimes(ca.DM(r.W_in), u_s) + ca.mtimes(ca.DM(r.W), x)
                  + ca.mtimes(ca.DM(r.W_fb), fb_s) + ca.DM(r.W_b))
    a = float(r.leak_rate)
    x_next = act if a == 1.0 else (1.0 - a) * x + a * act
    y_s = ca.mtimes(ca.DM(ro.W_x), x_next)
    if ro.W_u is not None:
        y_s = y_s + ca.mtimes(ca.DM(ro.W_u), u_s)
    if ro.c is not None:
        y_s = y_s + ca.DM(ro.c)
    y_all = y_s * ca.DM(net.y_scale) + ca.DM(net.y_offset)
    y = ca.vertcat(*[y_all[int(j)] for j in observed])
    return ca.Function("network_step", [state, u], [ca.vertcat(x_next, y_all), y],
                       ["state", "u"], ["next_state", "y"])


def network_state(estimator, U_past=None, Y_past=None):
    """Compute the state vector ``[x; y]`` of :func:`casadi_step` after a measured history.

    The reservoir is driven through the history by teacher forcing exactly as
    :meth:`~sklearn_piesn.ESNRegressor.predict` does before its free run
    (measured outputs fed back; a PI-ESN supplies its unmeasured states
    itself), so stepping :func:`casadi_step` from this state reproduces
    ``predict(U, U_past=U_past, Y_past=Y_past)``.  Needs no casadi.

    Parameters
    ----------
    estimator : ESNRegressor, PhysicsInformedESNRegressor or HybridESNRegressor
        Fitted.  For a hybrid (or the physics alone) that steps the physics,
        the state of :func:`~sklearn_piesn.control._hybrid_casadi.hybrid_casadi_step`
        instead: ``[x; s; u_prev]``, the reservoir, every physics state (the
        unmeasured ones estimated from the history) and the last input.
    U_past : array-like of shape (n_past, n_inputs) or (n_scenarios, n_past, n_inputs), optional
        The inputs of the history, physical units; a 3-D array holds one
        history per scenario.
    Y_past : array-like of shape (n_past, n_outputs) or (n_scenarios, n_past, n_outputs), optional
        The measured outputs of the same steps (the columns of ``Y`` in
        ``fit``).  Without a history: the zero state of the scaled space.

    Returns
    -------
    state : ndarray of shape (N_x + n_network_outputs,) or (n_scenarios, N_x + n_network_outputs)
        The reservoir state, then the fed-back outputs in physical units.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.control import network_state
    >>> U = np.linspace(0, 1, 300)[:, None]
    >>> est = ESNRegressor(n_reservoir=20, random_state=0).fit(U, U[:, 0] ** 2)
    >>> s = network_state(est, U[:100], U[:100, 0] ** 2)
    >>> s.shape, bool(np.isclose(s[-1], U[99, 0] ** 2))
    ((21,), True)
    """
    if getattr(estimator, "_uses_physics", False):
        from ._hybrid_casadi import hybrid_state

        return hybrid_state(estimator, U_past, Y_past)
    fitted_network(estimator)  # NotFittedError first
    n_scenarios = None
    if U_past is not None and Y_past is not None:
        U_past, Y_past = estimator._validated_history(U_past, Y_past)
        n_scenarios = len(U_past) if U_past.ndim == 3 else None
    # validated here (half a history is refused there): no history is this
    # function's documented zero state, not a prediction missing its history
    x, y_s = estimator._history(U_past, Y_past, n_scenarios, validated=True)
    return np.concatenate([x, estimator.output_scaler_.inverse_transform(y_s)], axis=-1)
