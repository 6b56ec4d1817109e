r"""A fitted hybrid model, physics step included, as a differentiable torch module.

:meth:`sklearn_piesn.HybridESNRegressor.to_torch` returns a
:class:`HybridModule` when the model steps the plant's physics (a hybrid, or
the physics alone that the rule chose).  Every step advances the physics
:math:`\Phi` on tensors, from the same equations that ``predict`` steps in
numpy (a plant's ``rhs`` is written once for both), then the reservoir and
the readout's correction, so that a rollout equals ``predict`` to round-off
and gradients flow through the physics too.
"""

import copy
from typing import NamedTuple

import numpy as np
import torch
from sklearn.utils.validation import check_is_fitted

from .._rollout import MAX_CHORD, plant_step, projecting_plant
from ..physics._step import _TOL
from ..training._hybrid_start import require_history
from ._common import check_scenarios, export_dtype_and_device

__all__ = ["HybridModule", "HybridState"]


class HybridState(NamedTuple):
    r"""What a hybrid model carries from one step to the next: ``(x[n], s[n], u[n])``.

    The next step computes :math:`p[n+1] = \Phi(s[n], u[n])` and the
    reservoir update from them (see :class:`HybridModule`).

    Parameters
    ----------
    reservoir : torch.Tensor of shape (B, N_x)
        The reservoir state ``x[n]`` (no columns for the physics alone).
    states : torch.Tensor of shape (B, n_states)
        Every state at step ``n``, physical units: the model's own (its
        measured entries corrected by the network, the unmeasured ones the
        physics'), or the measurement where one was fed back.  For the
        parallel hybrid, the physics simulation's state.
    input : torch.Tensor of shape (B, n_inputs)
        The input ``u[n]``, which drives the next physics step.

    Examples
    --------
    >>> import torch
    >>> from sklearn_piesn.control import HybridState
    >>> s = HybridState(torch.zeros(2, 5), torch.ones(2, 4), torch.zeros(2, 2))
    >>> s.states.shape, s._replace(input=s.input + 1).input[0].tolist()
    (torch.Size([2, 4]), [1.0, 1.0])
    """

    reservoir: torch.Tensor
    states: torch.Tensor
    input: torch.Tensor


class _TorchPhysics:
    r"""The :class:`~sklearn_piesn.physics._step.PhysicsStep` of a model, on tensors.

    Explicit schemes: the plant's own step (or ``x - F(x, x, u)``), one
    evaluation.  Implicit ones: the chord iteration of ``predict`` with its
    matrix ``A^{-1}`` and its stopping rule per row, unrolled, so that
    autograd differentiates the converged step; a row that ``predict``
    solves in full after ``MAX_CHORD`` chord steps takes that solve's value
    ``s*`` and the derivative of the implicit function there,
    :math:`ds^*/d(x, u) = -J^{-1}\, \partial F / \partial (x, u)`,
    :math:`J = \partial F / \partial x_{next}` at ``s*``.
    """

    def __init__(self, step, dtype, device):
        self.step = step
        self.residual = step.residual
        self.explicit = step.explicit
        self.plant_step = plant_step(step.residual) if step.explicit else None
        # an implicit plant residual's solve is projected, as predict's is
        self.projecting = None if step.explicit else projecting_plant(step.residual)
        self.A_inv_T = torch.as_tensor(step.A_inv.T, dtype=dtype, device=device).clone()
        self.scale = torch.as_tensor(step.scale, dtype=dtype, device=device).clone()
        # predict's tolerance, or what the dtype can resolve (float32: 1e-9 of a
        # state is below its rounding, and every row would take the full solve)
        self.tol = max(_TOL, 16.0 * torch.finfo(dtype).eps)

    def _residual(self, x_next, x, u):
        r = self.residual(x_next, x, u)
        if not isinstance(r, torch.Tensor):
            raise TypeError(
                "to_torch() steps the physics on torch tensors, and the residual returned "
                f"{type(r).__name__} for tensor inputs: write it with the functions of "
                "sklearn_piesn.systems.namespace (or torch's), as the physics loss needs too.")
        return r

    def __call__(self, x, u):
        if self.plant_step is not None:
            return self.plant_step(x, u)
        if self.explicit:
            return x - self._residual(x, x, u)
        nxt = self._solved(x, u)
        return nxt if self.projecting is None else self.projecting.project(nxt)

    def _solved(self, x, u):
        # PhysicsStep.rows on tensors: each row stops once converged (the others
        # may need more), and rows the chord iteration leaves unconverged take
        # the full solve's value, with one Newton step there for the gradient
        nxt = x
        going = torch.ones(x.shape[:-1], dtype=torch.bool, device=x.device)
        stray = torch.zeros_like(going)   # an iterate outside the residual's domain
        for _ in range(MAX_CHORD):
            r = self._residual(nxt, x, u)
            with torch.no_grad():
                finite = torch.isfinite(r).all(dim=-1)
                stray = stray | (going & ~finite)
                going = going & finite & ~(r.abs() <= self.tol * (nxt.abs() + self.scale)
                                           ).all(dim=-1)
            if not bool(going.any()):
                if bool(stray.any()):
                    break
                # one more chord step, of value zero, so that a row converged
                # at its first check (a plant at rest) has a derivative too
                return nxt - (r - r.detach()) @ self.A_inv_T
            nxt = torch.where(going[..., None], nxt - r @ self.A_inv_T, nxt)
        with torch.no_grad():
            # as in PhysicsStep: the full solve, NaN where it finds no root
            going = going | stray
            rows = going.reshape(-1).nonzero().reshape(-1).cpu().numpy()
            flat = lambda a: a.detach().reshape(-1, a.shape[-1]).cpu().numpy()  # noqa: E731
            solved = self.step._solve_rows(flat(x)[rows], flat(u)[rows])
            star = flat(nxt).copy()
            star[rows] = solved
            star = torch.as_tensor(star, dtype=x.dtype, device=x.device).reshape(x.shape)
        # the solve's value, and the implicit function's derivative through x
        # and u: one Newton step at the solution, with the Jacobian there (the
        # chord matrix is the Jacobian at another state, and an unrolled chord
        # iteration differentiates to the exact derivative only as it converges)
        n = x.shape[-1]
        x2, u2, s2 = x.reshape(-1, n), u.reshape(-1, u.shape[-1]), star.reshape(-1, n)
        r = self._residual(nxt, x, u)
        out = list((nxt - (r - r.detach()) @ self.A_inv_T).reshape(-1, n).unbind(0))
        for i in rows:
            xi, ui, si = x2[i:i + 1], u2[i:i + 1], s2[i:i + 1]
            J = torch.autograd.functional.jacobian(
                lambda z: self._residual(z, xi.detach(), ui.detach())[0], si[0])
            r = self._residual(si, xi, ui)
            out[i] = si[0] - torch.linalg.solve(J, (r - r.detach())[0])
        return torch.stack(out).reshape(x.shape)


class HybridModule(torch.nn.Module):
    r"""A fitted hybrid model as a differentiable torch module, its physics step inside.

    With ``z = (v - o) / c`` the scaling of states and inputs, ``C`` the
    selection of the measured states and :math:`\Phi` the physics step, one
    step from :math:`(x[n-1], \hat s[n-1], u[n-1])` under ``u[n]`` is

    .. math::

        p[n] = \Phi(\hat s[n-1], u[n-1]), \\
        x[n] = (1 - \alpha) x[n-1] + \alpha \tanh\big(W^{in} z(u[n]) + W x[n-1]
               + W^{fb} C z(\hat s[n-1]) + W^{p} z(p[n]) + W^{b}\big), \\
        C z(\hat s[n]) = C z(p[n]) + W^{out} [x[n]; z(p[n]); z(u[n]); 1],
        \qquad (I - C)\, \hat s[n] = (I - C)\, p[n]

    (:mod:`sklearn_piesn.training._hybrid_network`; ``W^p = 0`` for the
    output hybrid, ``W^{fb} = 0`` and :math:`\hat s = p` for the parallel
    hybrid, no backbone term for the input hybrid).  When the rule chose
    the physics alone, a step is :math:`\hat s[n] = \Phi(\hat s[n-1],
    u[n-1])`.  Build it with :meth:`sklearn_piesn.HybridESNRegressor.to_torch`.

    Parameters
    ----------
    estimator : HybridESNRegressor
        Fitted, its rule having chosen a hybrid or the physics alone; its
        arrays are copied into buffers, and its physics and history
        estimate into the module, so that a later fit does not change it.
    dtype : {"float64", "float32"} or torch.dtype, default="float64"
        Floating-point type of the buffers and of the computation; float64
        reproduces ``predict`` to round-off.
    device : str or torch.device, default="cpu"
        Where the buffers live.

    Attributes
    ----------
    kind : {"hybrid", "physics"}
        What the rule chose.
    variant : str or None
        The hybrid variant (``"output"``, ``"full"``, ``"input"``,
        ``"parallel"``); None for the physics alone.
    n_inputs, n_outputs, n_states, n_reservoir : int
        ``n_outputs`` are the measured states (the columns of ``Y``),
        ``n_states`` every state of the physics.
    observed : torch.Tensor of int
        The state of each measured column.
    sensor_lo, sensor_hi : torch.Tensor
        The estimator's ``sensor_range`` (+-inf where none): the outputs of
        :meth:`step` and :meth:`rollout` are clipped to it, the states are not.
    leak_rate : float

    Examples
    --------
    A four-tank whose true plant has a leak from the two lower tanks that its
    physics lacks; the rollout equals ``predict`` and is differentiable with
    respect to the inputs:

    >>> import numpy as np, torch
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> from sklearn_piesn.systems import FourTank, namespace
    >>> class LeakyFourTank(FourTank):
    ...     def rhs(self, y, u):
    ...         leak = 0.003 * namespace(y, u).stack([y[..., 0], y[..., 1], 0 * y[..., 2],
    ...                                               0 * y[..., 3]])
    ...         return super().rhs(y, u) - leak
    >>> d = make_four_tank(plant=LeakyFourTank(), n_train=600, n_val=0, n_colloc=0,
    ...                    n_test=100)
    >>> est = HybridESNRegressor(60, residual=FourTank().residual(d.dt), hybrid="output",
    ...                          validation_fraction=0, random_state=0)
    >>> est = est.fit(d.U_train, d.Y_train)
    >>> net = est.to_torch()
    >>> U = torch.tensor(d.U_test, requires_grad=True)
    >>> Y = net.rollout(U[None], d.U_train, d.Y_train)          # (1, 100, 4)
    >>> bool(np.allclose(Y[0].detach(), est.predict(d.U_test, U_past=d.U_train,
    ...                                              Y_past=d.Y_train), atol=1e-8))
    True
    >>> Y[..., 0].sum().backward()
    >>> U.grad.shape
    torch.Size([100, 2])
    """

    def __init__(self, estimator, dtype="float64", device="cpu"):
        super().__init__()
        check_is_fitted(estimator, "model_choice_")
        winner = estimator.model_choice_.winner
        if winner.kind not in ("hybrid", "physics"):
            raise ValueError(
                f"The rule chose {winner.label}, which has no physics step: export it with "
                "est.to_torch(), which gives the network's NetworkModule.")
        dtype, device = export_dtype_and_device(dtype, device)
        # a frozen copy: a later fit of the estimator replaces its physics
        self._history = copy.deepcopy(estimator._history_start())
        hs = self._history
        self.kind = winner.kind
        self.variant = winner.variant if self.kind == "hybrid" else None
        net = hs.network
        u_off, u_sc = estimator.input_scaler_.offset_, estimator.input_scaler_.scale_
        step = estimator._physics_alone_step(hs)
        if net is None:
            s_off, s_sc = np.zeros(hs.n_states), np.ones(hs.n_states)
            n_x = 0
        else:
            s_off, s_sc = net.s_offset, net.s_scale
            n_x = net.reservoir.n_units
        self.n_inputs = len(u_off)
        self.n_states = int(hs.n_states)
        self.n_outputs = len(hs.observed)
        self.n_reservoir = n_x
        self._physics = _TorchPhysics(step, dtype, device)
        #: the same step in numpy (the controller's horizon runs there)
        self.numpy_physics = step

        def buffer(name, value, kind=dtype):
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(value), dtype=kind,
                                                       device=device).clone())

        buffer("u_offset", u_off)
        buffer("u_scale", u_sc)
        buffer("s_offset", s_off)
        buffer("s_scale", s_sc)
        buffer("observed", hs.observed, torch.long)
        sensor = hs.sensor
        buffer("sensor_lo", np.full(self.n_outputs, -np.inf) if sensor is None else sensor.lo)
        buffer("sensor_hi", np.full(self.n_outputs, np.inf) if sensor is None else sensor.hi)
        if net is None:
            self.leak_rate, self.backbone, self.feedback, self.drives = 1.0, True, True, False
            return
        r = net.reservoir
        self.leak_rate = float(r.leak_rate)
        self.backbone, self.feedback = net.backbone, net.feedback
        self.drives = net.physics_drives_reservoir
        W = estimator.W_correction_
        n_s, n_o = self.n_states, self.n_outputs
        cut = n_x + (n_s if self.backbone else 0)
        buffer("W_T", r.W.T)
        buffer("W_in_T", r.W_in.T)
        buffer("W_fb_T", r.W_fb.T)
        buffer("W_b", r.W_b)
        buffer("W_p_T", net.W_p.T)
        buffer("W_x_T", W[:, :n_x].T)
        buffer("W_z_T", W[:, n_x:cut].T if self.backbone else np.zeros((n_s, n_o)))
        buffer("W_u_T", W[:, cut:cut + self.n_inputs].T if net.readout_input
               else np.zeros((self.n_inputs, n_o)))
        buffer("c", W[:, -1] if net.fit_intercept else np.zeros(n_o))

    # ------------------------------------------------------------ checks
    @property
    def _like(self):
        return self.u_offset

    def _tensor(self, value, name):
        t = torch.as_tensor(value, dtype=self._like.dtype, device=self._like.device)
        if not torch.all(torch.isfinite(t)):
            raise ValueError(f"{name} contains NaN or infinity.")
        return t

    def _inputs(self, U, name="U"):
        U = self._tensor(U, name)
        if U.ndim not in (2, 3) or U.shape[-1] != self.n_inputs:
            raise ValueError(
                f"{name} must have shape (B, T, {self.n_inputs}) or (T, {self.n_inputs}) "
                f"(n_inputs={self.n_inputs}); got {tuple(U.shape)}.")
        if U.shape[-2] == 0:
            raise ValueError(f"{name} has no steps (shape {tuple(U.shape)}); pass at least one.")
        return U

    def _check_state(self, state, n_rows, what):
        """A state of ``n_rows`` rows, or an error naming ``what`` it must match."""
        check_scenarios(state.states.shape[0] if state.states.ndim == 2 else 1, n_rows, what)

    # ------------------------------------------------------------- steps
    def physics_step(self, s, u):
        r"""The physics alone for one step, :math:`\Phi(s, u)`, differentiable.

        Parameters
        ----------
        s : torch.Tensor of shape (B, n_states)
            States, physical units.
        u : torch.Tensor of shape (B, n_inputs)
            Inputs held over the step.

        Returns
        -------
        s_next : torch.Tensor of shape (B, n_states)
            The states one step later, physical units.

        Examples
        --------
        The four-tank's Euler step from 10 cm in every tank, both pumps off:
        the plant's own ``step``, on tensors.

        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=10)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> net = est.fit(d.U_train, d.Y_train).to_torch()
        >>> s, u = torch.full((1, 4), 10.0, dtype=torch.float64), torch.zeros(1, 2)
        >>> expected = d.plant.step(np.full(4, 10.0), np.zeros(2), d.dt)
        >>> bool(np.allclose(net.physics_step(s, u)[0], expected))
        True
        """
        return self._physics(s, u)

    def step(self, u, state, y_measured=None):
        r"""Advance one step: the input ``u[n]`` and the state after step ``n - 1``.

        Parameters
        ----------
        u : tensor of shape (B, n_inputs)
            Input at step ``n``, physical units.
        state : HybridState
            From :meth:`initial_state` or a previous :meth:`step`.
        y_measured : tensor of shape (B, n_outputs), optional
            The measured states at step ``n``: they replace the model's own
            in the returned state (teacher forcing); a reading saturated at
            the sensor's range only where the model's state is inside it.  The parallel hybrid
            feeds nothing measured back; its state is left unchanged.

        Returns
        -------
        y : tensor of shape (B, n_outputs)
            The prediction of the measured states at step ``n``.
        state : HybridState
            The state after step ``n``.

        Examples
        --------
        Ten steps equal the rollout from the same state:

        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=10)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> net = est.fit(d.U_train, d.Y_train).to_torch()
        >>> state = net.initial_state(d.U_train, d.Y_train)
        >>> U = torch.tensor(d.U_test)
        >>> steps = []
        >>> for u in U:
        ...     y, state = net.step(u[None], state)
        ...     steps.append(y)
        >>> bool(torch.allclose(torch.cat(steps), net.rollout(U, d.U_train, d.Y_train)))
        True
        """
        u = self._tensor(u, "u")
        if u.ndim != 2 or u.shape[-1] != self.n_inputs:
            raise ValueError(f"u must have shape (B, {self.n_inputs}) (n_inputs="
                             f"{self.n_inputs}); got {tuple(u.shape)}.")
        self._check_state(state, u.shape[0], "u holds")
        s, out = self._advance(u, state)
        own = out[..., self.observed]
        y = self._read(own)
        if y_measured is not None and self.feedback:
            y_measured = self._tensor(y_measured, "y_measured")
            if y_measured.numel() != y.numel():
                raise ValueError(
                    f"y_measured must hold the {self.n_outputs} measured outputs of each "
                    f"scenario, shape {tuple(y.shape)}; got {tuple(y_measured.shape)}.")
            y_measured = y_measured.reshape(y.shape)
            # a saturated reading says the state is at the bound or beyond it
            y_measured = torch.where(y_measured >= self.sensor_hi,
                                     torch.maximum(own, y_measured), y_measured)
            y_measured = torch.where(y_measured <= self.sensor_lo,
                                     torch.minimum(own, y_measured), y_measured)
            s = HybridState(s.reservoir, s.states.index_copy(-1, self.observed, y_measured),
                            s.input)
        return y, s

    def _advance(self, u, state):
        """One step; returns the new state and the model's states at this step."""
        p = self._physics(state.states, state.input)
        obs = self.observed
        if self.kind == "physics":
            return HybridState(state.reservoir, p, u), p
        z_p = (p - self.s_offset) / self.s_scale
        u_s = (u - self.u_offset) / self.u_scale
        drive = torch.addmm(u_s @ self.W_in_T + self.W_b, state.reservoir, self.W_T)
        if self.feedback:
            z_fed = (state.states[..., obs] - self.s_offset[obs]) / self.s_scale[obs]
            drive = drive + z_fed @ self.W_fb_T
        if self.drives:
            drive = drive + z_p @ self.W_p_T
        act = torch.tanh(drive)
        a = self.leak_rate
        x = act if a == 1.0 else torch.lerp(state.reservoir, act, a)
        corr = x @ self.W_x_T + u_s @ self.W_u_T + self.c
        if self.backbone:
            corr = corr + z_p @ self.W_z_T + z_p[..., obs]
        y = corr * self.s_scale[obs] + self.s_offset[obs]
        out = p.index_copy(-1, obs, y)
        return HybridState(x, out if self.feedback else p, u), out

    def initial_state(self, U_past, Y_past, batch_size=None):
        """The state after a measured history, as ``predict`` continues from it.

        The history enters as the estimator's ``predict`` takes it, in
        numpy: the reservoir is teacher-forced through it (the parallel
        hybrid warms up over its last steps) and unmeasured states are
        estimated from it by the physics.  The state is not differentiable
        with respect to the history.

        Parameters
        ----------
        U_past : array-like or tensor of shape (T_p, n_inputs) or (B, T_p, n_inputs)
            The inputs of the history, physical units.
        Y_past : array-like or tensor of shape (T_p, n_outputs) or (B, T_p, n_outputs)
            The measured outputs of the same steps (the columns of ``Y`` in
            ``fit``).  A 2-D history is shared by ``batch_size`` scenarios.
        batch_size : int, optional
            Scenarios sharing a 2-D history; default 1, or the number of
            histories of a 3-D one.

        Returns
        -------
        HybridState
            One row per scenario; the state ``predict`` continues from.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(observed=("h1", "h2"), n_train=400, n_val=0, n_colloc=0,
        ...                    n_test=10)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          observed_states=[0, 1], validation_fraction=0,
        ...                          random_state=0).fit(d.U_train, d.Y_train)
        >>> s = est.to_torch().initial_state(d.U_train, d.Y_train, batch_size=3)
        >>> s.states.shape                          # h3, h4 estimated from h1, h2
        torch.Size([3, 4])
        """
        require_history(U_past, Y_past)
        U = self._inputs(U_past, "U_past").detach().cpu().numpy().astype(float)
        Y = self._tensor(Y_past, "Y_past").detach().cpu().numpy().astype(float)
        if Y.ndim == U.ndim - 1 and self.n_outputs == 1:
            Y = Y[..., None]
        if Y.shape != U.shape[:-1] + (self.n_outputs,):
            raise ValueError(
                f"Y_past must have shape {U.shape[:-1] + (self.n_outputs,)} (the measured "
                f"outputs of the same steps as U_past); got {Y.shape}.")
        B = len(U) if U.ndim == 3 else (1 if batch_size is None else int(batch_size))
        if U.ndim == 3 and batch_size is not None and batch_size != B:
            raise ValueError(f"U_past holds {B} scenario histories but batch_size is "
                             f"{batch_size}; pass one history per scenario or one shared.")
        start = self._history.batch(U, Y, B)
        t = lambda a: torch.as_tensor(a, dtype=self._like.dtype,  # noqa: E731
                                      device=self._like.device)
        return HybridState(t(start.x), t(start.s), t(start.u))

    # ----------------------------------------------------------- rollouts
    def rollout_states(self, U, U_past=None, Y_past=None, state=None):
        """Run the model free over ``U`` and return every state, differentiably.

        Like :meth:`~sklearn_piesn.HybridESNRegressor.predict_states`.

        Parameters
        ----------
        U : tensor of shape (B, T, n_inputs) or (T, n_inputs)
            Future inputs, physical units.
        U_past, Y_past : optional
            Measured history, as in :meth:`initial_state` (2-D: shared).
        state : HybridState, optional
            Start from this state instead of a history.

        Returns
        -------
        S : tensor of shape (B, T, n_states) or (T, n_states)
            Every state at the steps of ``U``, physical units; 2-D for a
            2-D ``U``.

        Examples
        --------
        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(observed=("h1", "h2"), n_train=400, n_val=0, n_colloc=0,
        ...                    n_test=20)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          observed_states=[0, 1], validation_fraction=0,
        ...                          random_state=0).fit(d.U_train, d.Y_train)
        >>> S = est.to_torch().rollout_states(torch.tensor(d.U_test), d.U_train, d.Y_train)
        >>> bool(np.allclose(S, est.predict_states(d.U_test, U_past=d.U_train,
        ...                                        Y_past=d.Y_train), atol=1e-8))
        True
        """
        U = self._inputs(U)
        single = U.ndim == 2
        U = U[None] if single else U
        if state is None:
            state = self.initial_state(U_past, Y_past, batch_size=U.shape[0])
        elif U_past is not None or Y_past is not None:
            raise ValueError("Give either a history (U_past, Y_past) or a state, not both.")
        else:
            self._check_state(state, U.shape[0], "U holds")
        out = []
        for u in U.unbind(1):
            state, s = self._advance(u, state)
            out.append(s)
        S = torch.stack(out, dim=1)
        return S[0] if single else S

    def rollout(self, U, U_past=None, Y_past=None, state=None):
        """Run the model free over ``U`` and return the measured outputs, differentiably.

        Like :meth:`~sklearn_piesn.HybridESNRegressor.predict`: the columns
        ``observed`` of :meth:`rollout_states`, as the sensors read them
        (clipped to the estimator's ``sensor_range``, where it has one: the
        gradient through a saturated reading is zero).

        Parameters
        ----------
        U : tensor of shape (B, T, n_inputs) or (T, n_inputs)
            Future inputs, physical units.
        U_past, Y_past : optional
            Measured history, as in :meth:`initial_state`.
        state : HybridState, optional
            Start from this state instead of a history.

        Returns
        -------
        Y : tensor of shape (B, T, n_outputs) or (T, n_outputs)
            The measured states at the steps of ``U``, physical units.

        Examples
        --------
        Two scenarios from one shared history:

        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="full",
        ...                          validation_fraction=0, random_state=0)
        >>> net = est.fit(d.U_train, d.Y_train).to_torch()
        >>> U = torch.tensor(np.stack([d.U_test, d.U_test[::-1]]))
        >>> net.rollout(U, d.U_train, d.Y_train).shape
        torch.Size([2, 20, 4])
        """
        return self._read(self.rollout_states(U, U_past, Y_past, state)[..., self.observed])

    def _read(self, y):
        """Measured states as the sensors read them (the estimator's ``sensor_range``)."""
        return torch.minimum(torch.maximum(y, self.sensor_lo), self.sensor_hi)
