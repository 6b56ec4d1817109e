r"""Internal models of a predictive controller: a network or a plant's own physics.

A predictor answers one question, differentiably in torch: given the measured
output ``y[k]`` now and the planned inputs ``u[k], ..., u[k+H-1]``, what will
the outputs ``y[k+1], ..., y[k+H]`` be?  Between two questions the measured
row ``(u[k], y[k])`` joins its history (:meth:`advance`).

Both predictors can add a constant disturbance estimate ``d`` to their
one-step map (``disturbance=True``), the standard device for offset-free
tracking with a model that is not exact: ``d`` is the model's error on the
latest measurement, so the corrected model reproduces it, and a steady state
of the corrected model is a steady state of the measurements.
"""

import numpy as np
import torch

__all__ = ["NetworkPredictor", "PhysicsPredictor"]


class _Predictor:
    """What both internal models share: sizes, disturbance switch, history check.

    The sizes are read from the wrapped plant or network when the predictor
    is made.
    """

    def __init__(self, n_inputs, n_outputs, disturbance):
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self.disturbance = disturbance

    def _history(self, U_past, Y_past):
        U = np.asarray(U_past, dtype=float).reshape(-1, self.n_inputs)
        Y = np.asarray(Y_past, dtype=float).reshape(-1, self.n_outputs)
        if len(U) != len(Y) or len(U) == 0:
            raise ValueError(
                f"U_past and Y_past must hold the same positive number of steps (the inputs and "
                f"the measured outputs of the history); got {len(U)} and {len(Y)}."
            )
        return U, Y


class PhysicsPredictor(_Predictor):
    r"""Predicts with a plant's right-hand side from the measured state.

    .. math::

        \hat y[k] = y[k], \qquad
        \hat y[k+j+1] = \hat y[k+j] + \Delta t\, f(\hat y[k+j], u[k+j]) + d

    (explicit Euler, or the plant's RK4 step), with
    ``d = y[k] - (y[k-1] + dt f(y[k-1], u[k-1]))`` when ``disturbance`` is
    set and 0 otherwise.  The plant's state must be measured in full (every
    state an output, in order).  The levels are not clipped at zero as
    :meth:`~sklearn_piesn.systems.Plant.simulate` does (the clip is not
    differentiable); the plant's guarded right-hand side keeps them finite.

    Parameters
    ----------
    plant : Plant
        The model: the true plant, or one with wrong parameters.
    dt : float
        Sampling time.
    scheme : {"euler", "rk4"}, default="euler"
    disturbance : bool, default=False
        Add the constant disturbance estimate ``d``.

    Attributes
    ----------
    n_inputs, n_outputs : int
        The plant's inputs and states (every state is an output).

    Examples
    --------
    >>> import numpy as np, torch
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.control import PhysicsPredictor
    >>> plant = FourTank()
    >>> U = np.full((50, 2), 3.0)
    >>> Y = plant.simulate(U, y0=[5, 5, 1, 1], dt=1.0)
    >>> model = PhysicsPredictor(plant, dt=1.0)
    >>> model.reset(U[:40], Y[:40])
    >>> Y_hat = model.predict(torch.tensor(U[40:49]), Y[40])
    >>> bool(np.allclose(Y_hat.numpy(), Y[41:50]))
    True
    """

    def __init__(self, plant, dt, scheme="euler", disturbance=False):
        super().__init__(plant.n_inputs, plant.n_states, disturbance)
        self.plant = plant
        self.dt = dt
        self.scheme = scheme

    def _step(self, y, u):
        return self.plant.step(y, u, self.dt, self.scheme)

    def reset(self, U_past, Y_past):
        """Start from a measured history (its last row sets the first disturbance estimate)."""
        U, Y = self._history(U_past, Y_past)
        self._last = (U[-1], Y[-1])

    def advance(self, u, y):
        """The applied input ``u[k]`` and the measured ``y[k]`` join the history."""
        self._last = (np.asarray(u, dtype=float), np.asarray(y, dtype=float))

    def _offset(self, y_now):
        if not self.disturbance:
            return np.zeros(self.n_outputs)
        u_prev, y_prev = self._last
        return y_now - self._step(y_prev, u_prev)

    def predict(self, U_h, y_now):
        """Outputs ``y[k+1..k+H]`` (tensor (H, n_outputs)) under inputs ``U_h`` (H, n_inputs)."""
        y = torch.as_tensor(np.asarray(y_now, dtype=float), dtype=U_h.dtype)
        d = torch.as_tensor(self._offset(np.asarray(y_now, dtype=float)), dtype=U_h.dtype)
        out = []
        for j in range(U_h.shape[0]):
            y = self._step(y, U_h[j]) + d
            out.append(y)
        return torch.stack(out)


class NetworkPredictor(_Predictor):
    r"""Predicts with a fitted network, its reservoir teacher-forced by the measurements.

    The reservoir follows the plant through the measured history (the state
    of :meth:`NetworkModule.initial_state`, advanced by every measured row).
    For a prediction at step ``k`` the network first steps with ``u[k]`` and
    the measurement ``y[k]`` fed back, then runs free:

    .. math::

        \hat y[k+j] = \mathrm{net}(u[k+j] \mid \text{history}, y[k], \hat y[k+1..k+j-1]) + d,
        \qquad j = 1..H,

    with ``d = y[k] - \hat y_{net}[k]`` (the network's error on the newest
    measurement, fed back with the prediction) when ``disturbance`` is set,
    and 0 otherwise.  The network's state at step ``n`` sees ``u[n]`` (the
    package's time convention), so ``y[k+H]`` reads ``u[k+H]``, taken equal
    to the last planned ``u[k+H-1]``, and ``\hat y_{net}[k]`` reads
    ``u[k]``, taken equal to the input held so far, ``u[k-1]``: the plant's
    ``y[k]`` cannot depend on ``u[k]``, and ``d`` must not move with the plan.

    Parameters
    ----------
    module : NetworkModule
        ``est.to_torch()`` of a fitted estimator (float64 recommended).
    disturbance : bool, default=False

    Attributes
    ----------
    n_inputs, n_outputs : int
        The network's inputs and measured outputs.

    Examples
    --------
    An ESN of the four-tank levels, its history ending at step ``k = 400``:

    >>> import numpy as np, torch
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.control import NetworkPredictor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
    >>> est = ESNRegressor(n_reservoir=50, random_state=0).fit(d.U_train, d.Y_train)
    >>> model = NetworkPredictor(est.to_torch())
    >>> model.reset(d.U_train, d.Y_train)                 # steps 0..k-1
    >>> plan = torch.tensor(d.U_test[:10])                # u[k..k+9]
    >>> Y_hat = model.predict(plan, d.Y_test[0])          # y[k+1..k+10] after y[k]
    >>> U_next = np.vstack([d.U_test[1:10], d.U_test[9]])  # u[k+1..k+10], the last held
    >>> ref = est.predict(U_next, U_past=d.U[:401], Y_past=d.Y[:401])
    >>> bool(np.allclose(Y_hat.numpy(), ref))
    True
    """

    def __init__(self, module, disturbance=False):
        super().__init__(module.n_inputs, module.n_outputs, disturbance)
        self.module = module

    def _tensor(self, v):
        return torch.as_tensor(np.asarray(v, dtype=float).reshape(1, -1),
                               dtype=self.module.W_T.dtype, device=self.module.W_T.device)

    def reset(self, U_past, Y_past):
        """Teacher-force the reservoir through a measured history."""
        U, Y = self._history(U_past, Y_past)
        with torch.no_grad():
            self._state = self.module.initial_state(U, Y)
        self._u_prev = U[-1]

    def advance(self, u, y):
        """The applied input ``u[k]`` and the measured ``y[k]`` join the history."""
        with torch.no_grad():
            _, self._state = self.module.step(self._tensor(u), self._state, self._tensor(y))
        self._u_prev = np.asarray(u, dtype=float)

    def predict(self, U_h, y_now):
        """Outputs ``y[k+1..k+H]`` (tensor (H, n_outputs)) under inputs ``U_h`` (H, n_inputs)."""
        m = self.module
        obs = m.observed
        y_now_s = (self._tensor(y_now) - m.y_offset[obs]) / m.y_scale[obs]
        U_s = ((U_h - m.u_offset) / m.u_scale)[None]
        x, y_s = m._advance(U_s[:, 0], self._state.reservoir, m._scaled(self._state.output))
        offset = None
        if self.disturbance:
            with torch.no_grad():
                u_held = (self._tensor(self._u_prev) - m.u_offset) / m.u_scale
                _, y_held = m._advance(u_held, self._state.reservoir,
                                       m._scaled(self._state.output))
                offset = torch.zeros_like(y_s[0]).index_copy(0, obs,
                                                             (y_now_s - y_held[:, obs])[0])
        fb_s = y_s.index_copy(-1, obs, y_now_s)
        # y[k+H] reads u[k+H]: the last planned input, held
        U_next = torch.cat([U_s[:, 1:], U_s[:, -1:]], dim=1)
        Y_s = m._free_run(U_next, x, fb_s, offset)[0][:, obs]
        return Y_s * m.y_scale[obs] + m.y_offset[obs]
