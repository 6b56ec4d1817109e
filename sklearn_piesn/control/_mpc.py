r"""Set-point tracking MPC over a differentiable internal model, and its closed loop.

At every step ``k`` the controller solves

.. math::

    \min_{u[k..k+H-1] \in [u_{lo}, u_{hi}]}\;
    \sum_{j=1}^{H} \lVert \hat y_c[k+j] - r[k] \rVert^2_{Q}
    + \sum_{j=0}^{H-1} \lVert u[k+j] - u[k+j-1] \rVert^2_{R}

(single shooting: the predictions ``hat y`` are a differentiable function of
the inputs, from a :class:`~sklearn_piesn.control.NetworkPredictor` or
:class:`~sklearn_piesn.control.PhysicsPredictor`), applies ``u[k]`` and
starts again at ``k + 1`` from the new measurement (receding horizon).  The
box-constrained problem is solved by scipy's L-BFGS-B with the gradient from
torch's reverse mode, warm-started from the previous plan shifted by one step.
"""

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from .._arguments import store_arguments

__all__ = ["TrackingMPC", "ClosedLoopResult", "closed_loop"]


def _weights(value, n, name):
    w = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"{name} must be non-negative and finite (one value or one per "
                         f"column, {n}); got {value!r}.")
    return w


class TrackingMPC:
    r"""Receding-horizon set-point tracking with input bounds and a move penalty.

    At every step :meth:`control` minimises :meth:`cost`, the squared
    tracking error of the predicted controlled outputs plus the squared input
    moves, over the plan ``u[k..k+H-1]`` inside ``input_bounds``, and applies
    its first input ``u[k]``.

    Parameters
    ----------
    model : NetworkPredictor, HybridPredictor or PhysicsPredictor
        The internal model.
    input_bounds : array-like of shape (2, n_inputs)
        Lows and highs of the inputs (e.g. ``plant.input_bounds``); every
        planned and applied input lies inside.
    horizon : int, default=20
        Prediction horizon ``H`` in steps (every step a free move).
    controlled : sequence of int, default=(0,)
        The model outputs that track the set points.
    output_weight : float or array-like of shape (n_controlled,), default=1.0
        ``Q``: weight of the squared tracking error, per (output unit)^2.
    move_weight : float or array-like of shape (n_inputs,), default=1.0
        ``R``: weight of the squared input move, per (input unit)^2.
    max_iter : int, default=100
        Most L-BFGS-B iterations per step.
    tol : float, default=1e-6
        L-BFGS-B's ``ftol`` (relative decrease of the cost to stop at).  On
        the four-tank staircase of ``reproduce mpc`` the IAE moved by less
        than 0.1% between 1e-9 and 1e-5, while the iterations per step halved
        from 1e-9 to 1e-6.

    Attributes
    ----------
    plan_ : ndarray of shape (horizon, n_inputs)
        The inputs planned at the last step.
    n_iter_ : int
        Iterations of the last solve.
    iterations_ : list of int
        Iterations of every solve since :meth:`reset`.

    Examples
    --------
    Take the four-tank's lower levels to a new steady state with the true
    physics as the model; after 40 steps of 1 s both are within 0.05 cm:

    >>> import numpy as np
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC, closed_loop
    >>> plant = FourTank()
    >>> U0 = np.full((5, 2), 2.0)
    >>> Y0 = plant.simulate(U0, y0=plant.steady_state(2.0, 2.0), dt=1.0)
    >>> mpc = TrackingMPC(PhysicsPredictor(plant, 1.0), plant.input_bounds,
    ...                   horizon=10, controlled=(0, 1))
    >>> target = plant.steady_state(3.0, 2.5)[:2]
    >>> res = closed_loop(plant, mpc, np.tile(target, (40, 1)), U0, Y0, dt=1.0)
    >>> bool(np.all(np.abs(res.Y[-1, :2] - target) < 0.05))
    True
    """

    def __init__(self, model, input_bounds, horizon=20, controlled=(0,), output_weight=1.0,
                 move_weight=1.0, max_iter=100, tol=1e-6):
        store_arguments(self, locals())

    def _check(self):
        n_in = self.model.n_inputs
        bounds = np.asarray(self.input_bounds, dtype=float)
        if bounds.shape != (2, n_in) or not np.all(bounds[1] >= bounds[0]):
            raise ValueError(f"input_bounds must be (lows, highs) of shape (2, {n_in}) with "
                             f"highs >= lows; got {self.input_bounds!r}.")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise ValueError(f"horizon must be a positive integer; got {self.horizon!r}.")
        controlled = np.asarray(self.controlled, dtype=int).reshape(-1)
        if controlled.size == 0 or np.any(controlled < 0) or np.any(
                controlled >= self.model.n_outputs):
            raise ValueError(f"controlled must name outputs 0..{self.model.n_outputs - 1} of "
                             f"the model; got {self.controlled!r}.")
        return (bounds, int(self.horizon), controlled,
                _weights(self.output_weight, controlled.size, "output_weight"),
                _weights(self.move_weight, n_in, "move_weight"))

    def reset(self, U_past, Y_past):
        """Start from a measured history; the last input is the reference of the first move.

        Checks the settings, resets the model on the history and sets the
        plan to ``U_past[-1]`` (clipped to ``input_bounds``) held over the
        horizon, the warm start of the first solve.

        Parameters
        ----------
        U_past : array-like of shape (n_past, n_inputs)
            Inputs applied over the history, in the plant's input units;
            ``U_past[-1]`` is ``u[k-1]`` of the first move penalty.
        Y_past : array-like of shape (n_past, n_outputs)
            The measured outputs of the same steps, in the model's output
            units.

        Returns
        -------
        self : TrackingMPC
            With ``plan_`` set and ``iterations_`` emptied.

        Examples
        --------
        A Van der Pol history held at ``u = 2.5``, above the input bound 2:
        the first plan starts at the bound.

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC
        >>> vdp = VanDerPol()
        >>> U = np.full((3, 1), 2.5)
        >>> Y = vdp.simulate(U, y0=[2.5, 0.0], dt=0.03)
        >>> mpc = TrackingMPC(PhysicsPredictor(vdp, 0.03), vdp.input_bounds, horizon=4)
        >>> mpc.reset(U, Y).plan_.ravel().tolist(), mpc.iterations_
        ([2.0, 2.0, 2.0, 2.0], [])
        """
        self._bounds, H, self._controlled, self._q, self._r = self._check()
        self.model.reset(U_past, Y_past)
        self._u_prev = np.asarray(U_past, dtype=float).reshape(-1, self.model.n_inputs)[-1]
        self.plan_ = np.tile(np.clip(self._u_prev, *self._bounds), (H, 1))
        self.n_iter_ = 0
        self.iterations_ = []
        return self

    def cost(self, U_h, y_now, set_point):
        r"""Compute the cost of a plan, differentiably.

        .. math::

            J = \sum_{j=1}^{H} (\hat y_c[k+j] - r)^\top Q\, (\hat y_c[k+j] - r)
              + \sum_{j=0}^{H-1} (u[k+j] - u[k+j-1])^\top R\, (u[k+j] - u[k+j-1])

        with ``Q = diag(output_weight)``, ``R = diag(move_weight)``, the
        predictions :math:`\hat y_c` of the controlled outputs from the
        model's :meth:`~NetworkPredictor.predict`, and ``u[k-1]`` the input
        applied last.  Needs :meth:`reset` first.

        Parameters
        ----------
        U_h : torch.Tensor of shape (H, n_inputs)
            The plan ``u[k..k+H-1]``, in the plant's input units.
        y_now : array-like of shape (n_outputs,)
            The measured outputs ``y[k]``, in the model's output units.
        set_point : array-like of shape (n_controlled,)
            The target ``r`` of the controlled outputs.

        Returns
        -------
        J : torch.Tensor of shape ()
            The cost, of ``U_h``'s dtype, differentiable with respect to it.

        Examples
        --------
        One step ahead, from ``(h1, h2) = (1, 0.5)`` with ``u[k-1] = 1``:
        Euler predicts ``h1 = 1 + 0.1 * 0.5 = 1.05``, so
        ``J = 2 (1.05 - 1.2)^2 + 0.5 (1.4 - 1)^2 = 0.125``:

        >>> import torch
        >>> from sklearn_piesn.systems import VanDerPol
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC
        >>> mpc = TrackingMPC(PhysicsPredictor(VanDerPol(), dt=0.1), [[0.0], [2.0]],
        ...                   horizon=1, output_weight=2.0, move_weight=0.5)
        >>> _ = mpc.reset([[1.0]], [[1.0, 0.5]])
        >>> J = mpc.cost(torch.tensor([[1.4]], dtype=torch.float64), [1.0, 0.5], [1.2])
        >>> round(float(J), 12)
        0.125
        """
        q = torch.as_tensor(self._q, dtype=U_h.dtype)
        r = torch.as_tensor(self._r, dtype=U_h.dtype)
        Y_hat = self.model.predict(U_h, y_now)[:, self._controlled]
        e = Y_hat - torch.as_tensor(set_point, dtype=U_h.dtype)
        moves = torch.diff(U_h, dim=0, prepend=torch.as_tensor(self._u_prev,
                                                               dtype=U_h.dtype)[None])
        return (q * e * e).sum() + (r * moves * moves).sum()

    def control(self, y_now, set_point):
        r"""Compute the input to apply now, ``u[k]``, from ``y[k]`` and the set point.

        Solves :math:`\min_{u_{lo} \le u[k..k+H-1] \le u_{hi}} J` (:meth:`cost`)
        with L-BFGS-B, warm-started from the previous plan shifted by one
        step, and returns the plan's first input.

        Parameters
        ----------
        y_now : array-like of shape (n_outputs,)
            The measured outputs ``y[k]``, in the model's output units.
        set_point : array-like of shape (n_controlled,)
            The target ``r`` of the controlled outputs at this step.

        Returns
        -------
        u : ndarray of shape (n_inputs,)
            Inside ``input_bounds``.  The row ``(u, y_now)`` joins the model's
            history.

        Examples
        --------
        The Van der Pol oscillator rests at ``h1 = u = 1.5``; asked for
        ``h1 = 1.8`` the controller raises the input:

        >>> from sklearn_piesn.systems import VanDerPol
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC
        >>> plant = VanDerPol()
        >>> rest = plant.steady_state(1.5)
        >>> mpc = TrackingMPC(PhysicsPredictor(plant, 0.03), plant.input_bounds,
        ...                   horizon=15, move_weight=0.1).reset([[1.5]], [rest])
        >>> u = mpc.control(rest, [1.8])
        >>> bool(1.5 < u[0] <= 2.0), len(mpc.iterations_)
        (True, 1)
        """
        y_now = np.asarray(y_now, dtype=float)
        set_point = np.asarray(set_point, dtype=float)
        H, n_in = self.plan_.shape

        def fun(z):
            U_h = torch.tensor(z.reshape(H, n_in), dtype=torch.float64, requires_grad=True)
            J = self.cost(U_h, y_now, set_point)
            (grad,) = torch.autograd.grad(J, U_h)
            return float(J.detach()), grad.numpy().ravel()

        start = np.vstack([self.plan_[1:], self.plan_[-1:]])
        lo, hi = self._bounds
        res = minimize(fun, start.ravel(), jac=True, method="L-BFGS-B",
                       bounds=list(zip(np.tile(lo, H), np.tile(hi, H))),
                       options=dict(maxiter=self.max_iter, ftol=self.tol, gtol=1e-10))
        # L-BFGS-B keeps its iterates in the box; the clip only guards round-off
        self.plan_ = np.clip(res.x.reshape(H, n_in), lo, hi)
        self.n_iter_ = int(res.nit)
        self.iterations_.append(self.n_iter_)
        u = self.plan_[0].copy()
        self.model.advance(u, y_now)
        self._u_prev = u
        return u


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop run: the plant's measurements, the inputs applied, the set points.

    :func:`closed_loop` returns it; each field is an attribute of the same
    name (the record is frozen).

    Parameters
    ----------
    t : ndarray of shape (n_steps + 1,)
        Time of each measurement (0 at the start of the loop), in the plant's
        time unit: ``t[k] = k dt``.
    Y : ndarray of shape (n_steps + 1, n_outputs)
        Measured plant outputs, in the plant's state units; ``Y[0]`` before
        the first move.
    U : ndarray of shape (n_steps, n_inputs)
        Inputs applied, in the plant's input units; ``U[k]`` acts over
        ``[t[k], t[k+1])``.
    set_points : ndarray of shape (n_steps + 1, n_controlled)
        ``set_points[k]`` is the target of ``Y[k, controlled]`` (the last
        row repeats the final target).
    controlled : tuple of int
        The columns of ``Y`` that track the set points.
    input_bounds : ndarray of shape (2, n_inputs)
        Lows and highs the inputs had to respect.
    output_bounds : ndarray of shape (2, n_outputs)
        Lows and highs the outputs had to stay in.
    cpu_time, wall_time : ndarray of shape (n_steps,)
        Process CPU time and wall-clock time of each control step, in
        seconds (the solve and the model update; not the plant).
    dt : float
        Sampling time, in the plant's time unit.

    Examples
    --------
    A hand-written record of two steps of a one-input, one-output loop
    (the second measurement is above its bound 1.55):

    >>> import numpy as np
    >>> from sklearn_piesn.control import ClosedLoopResult
    >>> run = ClosedLoopResult(
    ...     t=np.array([0.0, 0.5, 1.0]), Y=np.array([[1.0], [1.3], [1.6]]),
    ...     U=np.array([[2.0], [2.0]]), set_points=np.full((3, 1), 1.5), controlled=(0,),
    ...     input_bounds=np.array([[0.0], [2.0]]), output_bounds=np.array([[0.0], [1.55]]),
    ...     cpu_time=np.zeros(2), wall_time=np.zeros(2), dt=0.5)
    >>> run.iae(), run.input_violations(), run.output_violations()
    (array([0.15]), 0, 1)
    """

    t: np.ndarray
    Y: np.ndarray
    U: np.ndarray
    set_points: np.ndarray
    controlled: tuple
    input_bounds: np.ndarray
    output_bounds: np.ndarray
    cpu_time: np.ndarray
    wall_time: np.ndarray
    dt: float

    def iae(self):
        r"""Compute the integral of the absolute tracking error of each controlled output.

        :math:`\mathrm{IAE}_c = \Delta t \sum_{k=1}^{n} |y_c[k] - r_c[k]|`,
        over the measurements after the first move.

        Returns
        -------
        iae : ndarray of shape (n_controlled,)
            One value per controlled output, in output unit times time unit
            (e.g. cm s for the four-tank levels).

        Examples
        --------
        The sum written out for a short Van der Pol run, ``h1`` from its rest
        at 1.2 towards 1.4:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC, closed_loop
        >>> vdp = VanDerPol()
        >>> hist_u = np.full((4, 1), 1.2)
        >>> hist_y = vdp.simulate(hist_u, y0=vdp.steady_state(1.2))
        >>> mpc = TrackingMPC(PhysicsPredictor(vdp, 0.03), vdp.input_bounds, horizon=3)
        >>> run = closed_loop(vdp, mpc, np.full((15, 1), 1.4), hist_u, hist_y)
        >>> by_hand = run.dt * np.abs(run.Y[1:, 0] - 1.4).sum()
        >>> bool(np.isclose(run.iae()[0], by_hand))
        True
        """
        e = self.Y[1:, list(self.controlled)] - self.set_points[1:]
        return self.dt * np.abs(e).sum(axis=0)

    def input_violations(self, tol=1e-9):
        r"""Count the applied input values outside ``input_bounds`` by more than ``tol``.

        :math:`\#\{(k, i) : U[k, i] < lo_i - tol \text{ or } U[k, i] > hi_i + tol\}`.

        Parameters
        ----------
        tol : float, default=1e-9
            Allowance beyond each bound, in the input's units; the default
            forgives round-off at an active bound.

        Returns
        -------
        n : int
            Number of entries of ``U`` outside the bounds.

        Examples
        --------
        Asked for ``h2 = 9`` cm, the four-tank controller holds ``V2`` at its
        upper bound 5 V; inputs 0.5 V higher would break it wherever they
        were above 4.5 V:

        >>> import dataclasses
        >>> import numpy as np
        >>> from sklearn_piesn.systems import FourTank
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC, closed_loop
        >>> plant = FourTank()
        >>> U_past = np.full((3, 2), 2.5)
        >>> Y_past = plant.simulate(U_past, y0=plant.steady_state(2.5, 2.5))
        >>> mpc = TrackingMPC(PhysicsPredictor(plant, 1.0), plant.input_bounds, horizon=4,
        ...                   controlled=(1,))
        >>> res = closed_loop(plant, mpc, np.full((20, 1), 9.0), U_past, Y_past)
        >>> res.input_violations(), float(res.U[:, 1].max())
        (0, 5.0)
        >>> shifted = dataclasses.replace(res, U=res.U + 0.5)
        >>> shifted.input_violations() == int(np.sum(res.U > 4.5))
        True
        """
        lo, hi = self.input_bounds
        return int(np.sum((self.U < lo - tol) | (self.U > hi + tol)))

    def output_violations(self, tol=0.0):
        r"""Count the measured output values outside ``output_bounds`` by more than ``tol``.

        :math:`\#\{(k, i) : Y[k, i] < lo_i - tol \text{ or } Y[k, i] > hi_i + tol\}`;
        the controller does not enforce these bounds, so this says whether
        the run kept to them.

        Parameters
        ----------
        tol : float, default=0.0
            Allowance beyond each bound, in the output's units.

        Returns
        -------
        n : int
            Number of entries of ``Y`` outside the bounds (each output at
            each measurement counts once).

        Examples
        --------
        A four-tank set point of 12 cm for ``h1`` above a declared limit of
        11 cm: the measurements that pass 11 cm are counted.

        >>> import numpy as np
        >>> from sklearn_piesn.systems import FourTank
        >>> from sklearn_piesn.control import PhysicsPredictor, TrackingMPC, closed_loop
        >>> tanks = FourTank()
        >>> rest = tanks.steady_state(2.0, 2.0)
        >>> mpc = TrackingMPC(PhysicsPredictor(tanks, 1.0), tanks.input_bounds, horizon=5)
        >>> res = closed_loop(tanks, mpc, np.full((40, 1), 12.0), [[2.0, 2.0]], [rest],
        ...                   output_bounds=[[0, 0, 0, 0], [11, 20, 20, 20]])
        >>> res.output_violations() == int(np.sum(res.Y[:, 0] > 11)) > 0
        True
        >>> res.output_violations(tol=2.0)
        0
        """
        lo, hi = self.output_bounds
        return int(np.sum((self.Y < lo - tol) | (self.Y > hi + tol)))


@contextmanager
def _threads(n):
    """torch's, BLAS's and OpenMP's threads limited to ``n`` in the block, restored after.

    ``None`` leaves them as they are.
    """
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        with threadpool_limits(limits=int(n)):
            yield
    finally:
        torch.set_num_threads(before)


def closed_loop(plant, controller, set_points, U_past, Y_past, dt=None, method=None,
                output_bounds=None, n_threads=None):
    r"""Run a controller against a plant's simulator.

    The plant continues its history ``U_past, Y_past`` (rows ``(u[n], y[n])``
    as in ``predict``; ``u[n]`` acts over ``[n, n+1)``): the first measurement
    of the loop is the step after the last row, and the history warms up the
    controller's model.  At every step the controller sees the measurement
    and the set point, its input is held over one sampling period of
    :meth:`~sklearn_piesn.systems.Plant.simulate`, and the next measurement
    follows:

    .. math::

        u[k] = \mathrm{controller}(y[k], r[k]), \qquad
        y[k+1] = \mathrm{simulate}(y[k], u[k] \text{ held over } \Delta t).

    Parameters
    ----------
    plant : Plant
        Plays the real plant; every state is measured.
    controller : TrackingMPC
        Reset on the history, then asked for ``u[k]`` at every step.
    set_points : array-like of shape (n_steps, n_controlled)
        Target of the controlled outputs at each control step.
    U_past, Y_past : array-like of shape (n_past, n_inputs), (n_past, n_states)
        The plant's history before the loop; ``U_past[-1]`` is also the
        reference of the first move.
    dt : float, optional
        Sampling time (default ``plant.default_dt``).
    method : str, optional
        The simulator's integrator (default the plant's).
    output_bounds : array-like of shape (2, n_states), optional
        Range the outputs must stay in (default ``plant.state_bounds``).
    n_threads : int or None, default=None
        Threads of torch, BLAS and OpenMP while the loop runs, restored
        afterwards; None leaves them as they are.  The limit is the
        process's, so it also holds other threads' work while the loop runs:
        opt in only where nothing else computes meanwhile.  A solve is many
        small products on one scenario, for which threads cost more than they
        give: on a shared 2-core machine a step of the 400-unit ESN's MPC
        took 0.149 s of CPU with the default threads against 0.027 s with
        ``n_threads=1`` (benchmarks/bench_mpc.py).

    Returns
    -------
    ClosedLoopResult
        The ``n_steps + 1`` measurements, the ``n_steps`` inputs applied,
        the set points and the time each control step took.

    Examples
    --------
    An ESN of the four-tank as the model, offset-free (``disturbance``),
    taking the lower levels towards a new steady state; the loop continues
    the training record, so its first measurement is the plant's step from
    the record's last row:

    >>> import numpy as np
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.control import NetworkPredictor, TrackingMPC, closed_loop
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> data = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=40)
    >>> esn = ESNRegressor(n_reservoir=50, random_state=0).fit(data.U_train, data.Y_train)
    >>> mpc = TrackingMPC(NetworkPredictor(esn.to_torch(), disturbance=True),
    ...                   data.plant.input_bounds, horizon=5, controlled=(0, 1))
    >>> target = data.plant.steady_state(3.0, 3.0)[:2]
    >>> res = closed_loop(data.plant, mpc, np.tile(target, (60, 1)), data.U_train,
    ...                   data.Y_train, dt=data.dt)
    >>> first = data.plant.step(data.Y_train[-1], data.U_train[-1], data.dt)
    >>> bool(np.allclose(res.Y[0], first)), res.U.shape, res.input_violations()
    (True, (60, 2), 0)
    >>> gap = np.abs(res.Y[:, :2] - target)
    >>> bool(np.all(gap[-1] < 0.3 * gap[0]))
    True
    """
    dt = plant.default_dt if dt is None else dt
    set_points = np.asarray(set_points, dtype=float)
    set_points = set_points.reshape(len(set_points), -1)
    U_past = np.asarray(U_past, dtype=float)
    Y_past = np.asarray(Y_past, dtype=float)
    n = len(set_points)
    controller.reset(U_past, Y_past)

    def advance(y, u):
        return plant.simulate(np.vstack([u, u]), y, dt, method=method)[1]

    Y = np.empty((n + 1, plant.n_states))
    U = np.empty((n, plant.n_inputs))
    cpu, wall = np.empty(n), np.empty(n)
    Y[0] = advance(Y_past[-1], U_past[-1])
    with _threads(n_threads):
        for k in range(n):
            c0, w0 = time.process_time(), time.perf_counter()
            U[k] = controller.control(Y[k], set_points[k])
            cpu[k], wall[k] = time.process_time() - c0, time.perf_counter() - w0
            Y[k + 1] = advance(Y[k], U[k])
    bounds = plant.state_bounds if output_bounds is None else output_bounds
    return ClosedLoopResult(
        t=dt * np.arange(n + 1), Y=Y, U=U,
        set_points=np.vstack([set_points, set_points[-1:]]),
        controlled=tuple(int(c) for c in controller.controlled),
        input_bounds=np.asarray(controller.input_bounds, dtype=float),
        output_bounds=np.asarray(bounds, dtype=float), cpu_time=cpu, wall_time=wall, dt=dt)
