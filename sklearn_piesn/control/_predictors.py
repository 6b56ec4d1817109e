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

from ._hybrid_horizon import HorizonModel, horizon_prediction
from ..training._hybrid_start import SMOOTHING_STEPS

__all__ = ["NetworkPredictor", "PhysicsPredictor", "HybridPredictor"]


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
        for name, value, width, what in (("U_past", U_past, self.n_inputs, "inputs"),
                                         ("Y_past", Y_past, self.n_outputs,
                                          "measured outputs")):
            shape = np.shape(value)
            # a row of 1-D values is one column only when the model has one
            if len(shape) != 2 and not (len(shape) == 1 and width == 1):
                raise ValueError(f"{name} must be 2-D, (n_steps, {width}); got shape {shape}.")
            if len(shape) == 2 and shape[1] != width:
                raise ValueError(
                    f"{name} has {shape[1]} columns but the model has {width} {what}; got "
                    f"shape {shape}.")
        U = np.asarray(U_past, dtype=float).reshape(-1, self.n_inputs)
        Y = np.asarray(Y_past, dtype=float).reshape(-1, self.n_outputs)
        if len(U) != len(Y) or len(U) == 0:
            raise ValueError(
                f"U_past and Y_past must hold the same positive number of steps (the inputs and "
                f"the measured outputs of the history); got {len(U)} and {len(Y)}."
            )
        return U, Y


class PhysicsPredictor(_Predictor):
    r"""Internal model from a plant's right-hand side, started at the measured state.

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
        The model: the true plant, or one with wrong parameters.  Its
        ``rhs`` is ``f``; every state is a measured output.
    dt : float
        Sampling time :math:`\Delta t` of the controller, in the plant's time
        unit (s for the built-in plants).
    scheme : {"euler", "rk4"}, default="euler"
        The one-step map of :meth:`~sklearn_piesn.systems.Plant.advance`:
        explicit Euler, as above, or the classical Runge-Kutta step, projected
        into the plant's domain as the simulator does.
    disturbance : bool, default=False
        Add the constant disturbance estimate ``d`` (output units) to every
        predicted step; False predicts with ``d = 0``.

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
        return self.plant.advance(y, u, self.dt, self.scheme)

    def reset(self, U_past, Y_past):
        r"""Start from a measured history; its last row sets the first disturbance estimate.

        With the history ending at row ``k - 1``, the next :meth:`predict`
        from ``y[k]`` uses
        :math:`d = y[k] - \mathrm{advance}(y[k-1], u[k-1])` (when
        ``disturbance`` is set; ``step`` is the ``scheme``'s, for Euler
        :math:`y + \Delta t\, f(y, u)`); the earlier rows are only checked,
        the physics needs no more.

        Parameters
        ----------
        U_past : array-like of shape (n_past, n_inputs)
            Inputs applied over the history, in the plant's input units;
            ``U_past[n]`` acts over ``[n, n+1)``.
        Y_past : array-like of shape (n_past, n_outputs)
            The measured states of the same steps, in the plant's state units.

        Examples
        --------
        A Van der Pol model with the wrong damping (1.5 instead of 1): its
        first prediction after the history is its own Euler step from
        ``y[k]`` plus its error on the step into ``y[k]``:

        >>> import numpy as np, torch
        >>> from sklearn_piesn.systems import VanDerPol
        >>> from sklearn_piesn.control import PhysicsPredictor
        >>> U = np.ones((21, 1))
        >>> Y = VanDerPol(mu=1.0).simulate(U, y0=[2.0, 0.0], dt=0.03)
        >>> wrong = VanDerPol(mu=1.5)
        >>> model = PhysicsPredictor(wrong, dt=0.03, disturbance=True)
        >>> model.reset(U[:20], Y[:20])                     # rows 0..19, k = 20
        >>> d = Y[20] - wrong.step(Y[19], U[19], 0.03)
        >>> y_next = model.predict(torch.tensor(U[20:]), Y[20])[0]
        >>> bool(np.allclose(y_next.numpy(), wrong.step(Y[20], U[20], 0.03) + d))
        True
        """
        U, Y = self._history(U_past, Y_past)
        self._last = (U[-1], Y[-1])

    def advance(self, u, y):
        """Append the applied input ``u[k]`` and the measured ``y[k]`` to the history.

        The next disturbance estimate is then
        ``d = y[k+1] - step(y[k], u[k])``, with ``y[k+1]`` the measurement
        the next :meth:`predict` starts from.

        Parameters
        ----------
        u : array-like of shape (n_inputs,)
            The input applied over ``[k, k+1)``, in the plant's input units.
        y : array-like of shape (n_outputs,)
            The measured state at step ``k``, in the plant's state units.

        Examples
        --------
        Advancing by one row is a reset over the history one row longer; a
        four-tank model with a wrong split ``gamma1`` and the disturbance
        estimate on:

        >>> import numpy as np, torch
        >>> from sklearn_piesn.systems import FourTank
        >>> from sklearn_piesn.control import PhysicsPredictor
        >>> U = np.tile([3.0, 2.0], (14, 1))
        >>> Y = FourTank().simulate(U, y0=[6.0, 6.0, 2.0, 2.0], dt=1.0)
        >>> model = PhysicsPredictor(FourTank(gamma1=0.6), 1.0, disturbance=True)
        >>> model.reset(U[:10], Y[:10])
        >>> model.advance(U[10], Y[10])
        >>> stepped = model.predict(torch.tensor(U[11:]), Y[11])
        >>> model.reset(U[:11], Y[:11])
        >>> bool(torch.equal(stepped, model.predict(torch.tensor(U[11:]), Y[11])))
        True
        """
        self._last = (np.asarray(u, dtype=float), np.asarray(y, dtype=float))

    def _offset(self, y_now):
        if not self.disturbance:
            return np.zeros(self.n_outputs)
        u_prev, y_prev = self._last
        return y_now - self._step(y_prev, u_prev)

    def predict(self, U_h, y_now):
        r"""Predict the outputs ``y[k+1..k+H]`` under the planned inputs, differentiably.

        :math:`\hat y[k] = y[k]` and
        :math:`\hat y[k+j+1] = \mathrm{step}(\hat y[k+j], u[k+j]) + d` for
        ``j = 0..H-1``, with ``d`` from the newest history row (see the class).

        Parameters
        ----------
        U_h : torch.Tensor of shape (H, n_inputs)
            The planned inputs ``u[k..k+H-1]``, in the plant's input units;
            its dtype is that of the prediction.
        y_now : array-like of shape (n_outputs,)
            The measured state ``y[k]``, in the plant's state units.

        Returns
        -------
        Y_hat : torch.Tensor of shape (H, n_outputs)
            The predicted states ``y[k+1..k+H]``, in the plant's state units,
            differentiable with respect to ``U_h``.

        Examples
        --------
        Offset-free prediction: at a measured steady state of the four-tank,
        a model with a wrong outlet ``a1`` corrected by ``d`` predicts that
        the levels stay, and the gradient of ``h1[k+5]`` says how each
        planned input moves it:

        >>> import numpy as np, torch
        >>> from sklearn_piesn.systems import FourTank
        >>> from sklearn_piesn.control import PhysicsPredictor
        >>> y_ss = FourTank().steady_state(3.0, 2.0)
        >>> model = PhysicsPredictor(FourTank(a1=0.08), dt=1.0, disturbance=True)
        >>> model.reset([[3.0, 2.0]], [y_ss])
        >>> plan = torch.tensor([[3.0, 2.0]] * 5, dtype=torch.float64, requires_grad=True)
        >>> Y_hat = model.predict(plan, y_ss)
        >>> bool(np.allclose(Y_hat.detach().numpy(), y_ss))
        True
        >>> Y_hat[-1, 0].backward()
        >>> plan.grad.shape, bool(torch.all(plan.grad[:, 0] > 0))
        (torch.Size([5, 2]), True)
        """
        y = torch.as_tensor(np.asarray(y_now, dtype=float), dtype=U_h.dtype)
        d = torch.as_tensor(self._offset(np.asarray(y_now, dtype=float)), dtype=U_h.dtype)
        out = []
        for j in range(U_h.shape[0]):
            y = self._step(y, U_h[j]) + d
            out.append(y)
        return torch.stack(out)


class NetworkPredictor(_Predictor):
    r"""Internal model from a fitted network, its reservoir teacher-forced by the measurements.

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
        Add the constant disturbance estimate ``d`` (output units) to every
        predicted output and feed it back with it; False predicts with
        ``d = 0``.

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
        """Teacher-force the reservoir through a measured history, forgetting any earlier one.

        The state is :meth:`NetworkModule.initial_state` of the history, the
        one :meth:`~sklearn_piesn.ESNRegressor.predict` continues from with
        ``U_past=U_past, Y_past=Y_past``; ``U_past[-1]`` is the input held
        when the next disturbance estimate is taken.

        Parameters
        ----------
        U_past : array-like of shape (n_past, n_inputs)
            Inputs applied over the history, physical units.
        Y_past : array-like of shape (n_past, n_outputs)
            The measured outputs of the same steps (the columns of ``Y`` in
            ``fit``), physical units.

        Examples
        --------
        A first-order plant ``y[n+1] = 0.8 y[n] + 0.2 u[n]``; a second reset
        on the same history undoes the rows advanced in between:

        >>> import numpy as np, torch
        >>> from scipy.signal import lfilter
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.control import NetworkPredictor
        >>> U = np.random.default_rng(1).uniform(0, 2, (500, 1))   # white, not held
        >>> Y = lfilter([0.0, 0.2], [1.0, -0.8], U[:, 0])
        >>> est = ESNRegressor(n_reservoir=40, random_state=1).fit(U[:400], Y[:400])
        >>> model = NetworkPredictor(est.to_torch())
        >>> plan = torch.tensor(U[400:405])
        >>> model.reset(U[:400], Y[:400])
        >>> first = model.predict(plan, Y[400])
        >>> model.advance(U[400], Y[400])
        >>> model.reset(U[:400], Y[:400])
        >>> bool(torch.equal(first, model.predict(plan, Y[400])))
        True
        """
        U, Y = self._history(U_past, Y_past)
        with torch.no_grad():
            self._state = self.module.initial_state(U, Y)
        self._u_prev = U[-1]

    def advance(self, u, y):
        """Append the applied input ``u[k]`` and the measured ``y[k]`` to the history.

        One teacher-forced network step,
        ``x[k] = step(x[k-1], u[k], y[k-1])`` with the measurement ``y[k]``
        fed back at the next step (:meth:`NetworkModule.step`).

        Parameters
        ----------
        u : array-like of shape (n_inputs,)
            The input applied over ``[k, k+1)``, physical units.
        y : array-like of shape (n_outputs,)
            The measured outputs at step ``k``, physical units.

        Examples
        --------
        One-step-ahead predictions in a loop, each row joining the history
        after its prediction; an ESN of ``y[n+1] = 0.7 y[n] + 0.3 u[n]``
        misses by much less than the steps the plant takes:

        >>> import numpy as np, torch
        >>> from scipy.signal import lfilter
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.control import NetworkPredictor
        >>> u = np.repeat(np.random.default_rng(2).uniform(0, 1, 24), 20)
        >>> y = lfilter([0.0, 0.3], [1.0, -0.7], u)
        >>> esn = ESNRegressor(n_reservoir=30, random_state=2).fit(u[:400, None], y[:400])
        >>> predictor = NetworkPredictor(esn.to_torch())
        >>> predictor.reset(u[:400, None], y[:400])
        >>> misses = []
        >>> for k in range(400, 420):
        ...     y_next = float(predictor.predict(torch.tensor([[u[k]]]), [y[k]])[0, 0])
        ...     misses.append(abs(y_next - y[k + 1]))
        ...     predictor.advance([u[k]], [y[k]])
        >>> bool(max(misses) < 0.1 * np.abs(np.diff(y[400:421])).max())
        True
        """
        with torch.no_grad():
            _, self._state = self.module.step(self._tensor(u), self._state, self._tensor(y))
        self._u_prev = np.asarray(u, dtype=float)

    def predict(self, U_h, y_now):
        r"""Predict the outputs ``y[k+1..k+H]`` under the planned inputs, differentiably.

        The network steps once with ``u[k]`` from the history's state with
        ``y[k]`` fed back, then runs free over ``u[k+1..k+H]`` (the last one
        held), every output plus ``d`` (see the class).

        Parameters
        ----------
        U_h : torch.Tensor of shape (H, n_inputs)
            The planned inputs ``u[k..k+H-1]``, physical units, of the
            module's dtype.
        y_now : array-like of shape (n_outputs,)
            The measured outputs ``y[k]``, physical units.

        Returns
        -------
        Y_hat : torch.Tensor of shape (H, n_outputs)
            The predicted outputs ``y[k+1..k+H]``, physical units,
            differentiable with respect to ``U_h``.

        Examples
        --------
        Ten steps of the forced Van der Pol oscillator predicted by an ESN
        with the disturbance estimate, and the gradient of the sum of the
        predicted ``h1`` with respect to the plan:

        >>> import numpy as np, torch
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.control import NetworkPredictor
        >>> from sklearn_piesn.datasets import make_van_der_pol
        >>> vdp = make_van_der_pol(n_train=300, n_val=0, n_colloc=0, n_test=30, washout=20,
        ...                        min_hold=50, max_hold=100)
        >>> est = ESNRegressor(n_reservoir=50, washout=20, random_state=2)
        >>> model = NetworkPredictor(est.fit(vdp.U_train, vdp.Y_train).to_torch(),
        ...                          disturbance=True)
        >>> model.reset(vdp.U_train, vdp.Y_train)
        >>> plan = torch.tensor(vdp.U_test[:10], requires_grad=True)
        >>> Y_hat = model.predict(plan, vdp.Y_test[0])
        >>> bool(np.abs(Y_hat.detach().numpy() - vdp.Y_test[1:11]).max() < 0.01)
        True
        >>> Y_hat[:, 0].sum().backward()
        >>> plan.grad.shape
        torch.Size([10, 1])
        """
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


class HybridPredictor(_Predictor):
    r"""Internal model from a fitted hybrid: the physics steps, the network corrects it.

    The model follows the plant through the measured history as
    :meth:`~sklearn_piesn.HybridESNRegressor.predict` does: the reservoir
    teacher-forced, every measured state fed back, unmeasured ones the
    physics' own after the history's estimate.  For a prediction at step
    ``k`` the model steps once with ``u[k]`` and the measurement ``y[k]``
    put in its state, then runs free (as :class:`NetworkPredictor`, whose
    time convention it shares):

    .. math::

        \hat s[k] = y[k], \qquad
        \hat s[k+j] = \mathrm{hybrid}(\hat s[k+j-1], u[k+j-1], u[k+j]) + d,
        \qquad j = 1..H,

    with ``u[k+H]`` the last planned input held, and ``d = y[k] - \hat
    y[k]`` (the model's error on the newest measurement, added to every
    measured state and fed back with it) when ``disturbance`` is set.  With
    the estimator's ``sensor_range``, ``\hat y`` and the horizon are the
    sensor's readings of the model's states, and a saturated ``y[k]``
    replaces a state only where that state lies inside the sensor's range
    (beyond it, the model's own is kept).  The
    parallel hybrid feeds nothing measured back: before every prediction it
    warms up again over the newest rows of the history, as ``predict`` would
    from that history, so the measurements still enter.

    The horizon runs in numpy, with its gradient from the adjoint of the
    same equations (:mod:`sklearn_piesn.control._hybrid_horizon`): an MPC
    solve evaluates it tens of times per step, and numpy does a hybrid's
    small operations several times faster than torch's autograd.  It
    equals the module's torch rollout to round-off, and the gradient
    torch's to the accuracy of the physics' central-difference Jacobians
    (about 1e-9 relative).

    Parameters
    ----------
    module : HybridModule
        ``est.to_torch()`` of a fitted :class:`~sklearn_piesn.HybridESNRegressor`
        whose rule chose a hybrid or the physics alone (float64 recommended).
    disturbance : bool, default=False
        Add the constant disturbance estimate ``d`` (output units) to every
        predicted step; False predicts with ``d = 0``.

    Attributes
    ----------
    n_inputs, n_outputs : int
        The model's inputs and measured states.

    Examples
    --------
    A hybrid of the four-tank; ten steps predicted from the end of its
    record equal its own free run from there:

    >>> import numpy as np, torch
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.control import HybridPredictor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
    >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
    ...                          validation_fraction=0, random_state=0)
    >>> est = est.fit(d.U_train, d.Y_train)
    >>> model = HybridPredictor(est.to_torch())
    >>> model.reset(d.U_train[:-1], d.Y_train[:-1])
    >>> U_h = torch.tensor(d.U_test[:10])
    >>> Y_hat = model.predict(torch.cat([torch.tensor(d.U_train[-1:]), U_h[:-1]]),
    ...                       d.Y_train[-1])
    >>> free = est.predict(np.vstack([d.U_test[:9], d.U_test[8:9]]), U_past=d.U_train,
    ...                    Y_past=d.Y_train)
    >>> bool(np.allclose(Y_hat, free))
    True
    """

    def __init__(self, module, disturbance=False):
        super().__init__(module.n_inputs, module.n_outputs, disturbance)
        self.module = module
        self._horizon = HorizonModel(module)

    def _tensor(self, v):
        like = self.module.u_offset
        return torch.as_tensor(np.asarray(v, dtype=float).reshape(1, -1), dtype=like.dtype,
                               device=like.device)

    def reset(self, U_past, Y_past):
        """Follow a measured history, forgetting any earlier one.

        Parameters
        ----------
        U_past : array-like of shape (n_past, n_inputs)
            Inputs applied over the history, physical units.
        Y_past : array-like of shape (n_past, n_outputs)
            The measured states of the same steps (the columns of ``Y`` in
            ``fit``), physical units.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.control import HybridPredictor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=5)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> model = HybridPredictor(est.fit(d.U_train, d.Y_train).to_torch())
        >>> model.reset(d.U_train, d.Y_train)
        >>> model.n_inputs, model.n_outputs
        (2, 4)
        """
        U, Y = self._history(U_past, Y_past)
        with torch.no_grad():
            self._state = self.module.initial_state(U, Y)
        # the parallel hybrid warms up again before each prediction, over
        # the newest rows: keep as many as its warm-up needs, and a smoothed
        # start, or a sensor whose saturated readings are reconstructed, the
        # rows that reconstruction takes (all measured: the last
        # SMOOTHING_STEPS, so it starts as predict does)
        history = self.module._history
        keep = getattr(history.network, "warm_up_steps", 1)
        if history.start.startswith("smoothed") or history.sensor is not None:
            keep = max(keep, SMOOTHING_STEPS)
        self._recent = (list(U[-keep:]), list(Y[-keep:]), keep)

    def advance(self, u, y):
        """Append the applied input ``u[k]`` and the measured ``y[k]`` to the history.

        Parameters
        ----------
        u : array-like of shape (n_inputs,)
            The input applied over ``[k, k+1)``, physical units.
        y : array-like of shape (n_outputs,)
            The measured states at step ``k``, physical units.

        Examples
        --------
        Advancing by the record's last row is a reset over the whole record:

        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.control import HybridPredictor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=5)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> a = HybridPredictor(est.fit(d.U_train, d.Y_train).to_torch())
        >>> b = HybridPredictor(a.module)
        >>> a.reset(d.U_train[:-1], d.Y_train[:-1])
        >>> a.advance(d.U_train[-1], d.Y_train[-1])
        >>> b.reset(d.U_train, d.Y_train)
        >>> bool(np.allclose(a._state.reservoir, b._state.reservoir))
        True
        """
        U, Y, keep = self._recent
        U.append(np.asarray(u, dtype=float))
        Y.append(np.asarray(y, dtype=float).reshape(-1))
        del U[:-keep], Y[:-keep]
        with torch.no_grad():
            _, self._state = self.module.step(self._tensor(u), self._state, self._tensor(y))

    def predict(self, U_h, y_now):
        r"""Predict the outputs ``y[k+1..k+H]`` under the planned inputs, differentiably.

        Parameters
        ----------
        U_h : torch.Tensor of shape (H, n_inputs)
            The planned inputs ``u[k..k+H-1]``, physical units, of the
            module's dtype.
        y_now : array-like of shape (n_outputs,)
            The measured outputs ``y[k]``, physical units.

        Returns
        -------
        Y_hat : torch.Tensor of shape (H, n_outputs)
            The predicted measured states ``y[k+1..k+H]``, physical units,
            differentiable with respect to ``U_h``.

        Examples
        --------
        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.control import HybridPredictor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=5)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> model = HybridPredictor(est.fit(d.U_train, d.Y_train).to_torch(), disturbance=True)
        >>> model.reset(d.U_train[:-1], d.Y_train[:-1])
        >>> U_h = torch.full((10, 2), 3.0, dtype=torch.float64, requires_grad=True)
        >>> Y_hat = model.predict(U_h, d.Y_train[-1])
        >>> Y_hat[-1, 0].backward()
        >>> Y_hat.shape, bool(U_h.grad[:, 0].abs().sum() > 0)
        (torch.Size([10, 4]), True)
        """
        m = self.module
        state = self._state
        if not m.feedback:  # the parallel hybrid: warmed up on the newest rows
            U, Y, _ = self._recent
            with torch.no_grad():
                state = m.initial_state(np.array(U), np.array(Y))
        y_now = np.asarray(y_now, dtype=float).reshape(-1)
        offset = y_now - self._horizon.held_output(state) if self.disturbance else None
        return horizon_prediction(self._horizon, state, U_h, y_now if m.feedback else None,
                                  offset)
