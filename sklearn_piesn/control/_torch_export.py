"""The fitted network as a differentiable ``torch.nn.Module`` (``est.to_torch()``).

The module runs the state update of :mod:`sklearn_piesn._reservoir` (eq. 20-21)
on tensors, in the estimator's scaled space, with the scaling applied at its
edges so that inputs and outputs are in physical units.  Everything is a
buffer: the module has no trainable parameters, and gradients flow to the
inputs (for a controller) or to anything the caller builds from them.
"""

from typing import NamedTuple

import numpy as np
import torch

from ._common import check_scenarios, export_dtype_and_device, fitted_network

__all__ = ["NetworkModule", "NetworkState"]


class NetworkState(NamedTuple):
    r"""What a network carries from one step to the next: ``(x[n], y[n])``.

    The next step computes
    :math:`x[n+1] = (1 - \alpha) x[n] + \alpha \tanh(W^{in} u_s[n+1] + W x[n]
    + W^{fb} y_s[n] + W^b)` from it (see :class:`NetworkModule`).  Each
    field is an attribute of the same name; ``B`` is the number of
    scenarios.

    Parameters
    ----------
    reservoir : torch.Tensor of shape (B, N_x)
        The reservoir state ``x[n]`` (dimensionless, in ``(-1, 1)``).
    output : torch.Tensor of shape (B, n_network_outputs)
        The output fed back at the next step, ``y[n]``, in physical units:
        the measurement where one was given (teacher forcing), else the
        network's own prediction.  For a PI-ESN it covers all ``n_states_``
        network outputs in state order.

    Examples
    --------
    A named tuple: it unpacks, and ``_replace`` swaps one part (as
    :meth:`NetworkModule.observe` does with a measurement):

    >>> import torch
    >>> from sklearn_piesn.control import NetworkState
    >>> state = NetworkState(reservoir=torch.zeros(2, 5), output=torch.tensor([[1.0], [2.0]]))
    >>> x, y = state
    >>> x.shape, state._replace(output=y + 1).output.ravel().tolist()
    (torch.Size([2, 5]), [2.0, 3.0])
    """

    reservoir: torch.Tensor
    output: torch.Tensor


class NetworkModule(torch.nn.Module):
    r"""A fitted echo state network as a differentiable torch module.

    One step, with the scaling ``z = (v - offset) / scale`` of inputs and
    outputs (eq. 28) at the edges:

    .. math::

        x[n] = (1 - \alpha)\, x[n-1]
               + \alpha \tanh\big(W^{in} u_s[n] + W x[n-1] + W^{fb} y_s[n-1] + W^{b}\big),
        \qquad y_s[n] = W^{out} [x[n]; u_s[n]; 1]

    (eq. 20-21; the input and the constant only where the readout has them).
    A free run feeds ``y[n]`` back; after a measured history (teacher
    forcing) the fed-back outputs are the measurements, and for a PI-ESN with
    unmeasured states the network supplies those itself, exactly as
    :meth:`~sklearn_piesn.ESNRegressor.predict` does.  Build it with
    :meth:`sklearn_piesn.ESNRegressor.to_torch`.

    Parameters
    ----------
    estimator : ESNRegressor or PhysicsInformedESNRegressor
        A fitted estimator; its arrays are copied into buffers.
    dtype : {"float64", "float32"} or torch.dtype, default="float64"
        Floating-point type of every buffer, and so of the computation and
        of the inputs it expects; float64 reproduces ``predict`` to
        round-off.
    device : str or torch.device, default="cpu"
        Where the buffers live (e.g. ``"cuda"``); inputs are moved there.

    Attributes
    ----------
    W_T, W_in_T, W_fb_T, W_x_T, W_u_T : torch.Tensor
        Buffers: the transposed reservoir, input and feedback matrices and
        the readout's state and input parts (zeros where the readout has
        none); ``W_b`` the bias and ``c`` the readout's constant;
        ``W_free_T`` the transposed free-run matrix ``W + W_fb W_x``.
    u_offset, u_scale, y_offset, y_scale : torch.Tensor
        Buffers: the scaling of inputs and network outputs.
    n_inputs, n_outputs, n_network_outputs, n_reservoir : int
        ``n_outputs`` are the measured outputs (the columns of ``Y`` in
        ``fit``, what :meth:`rollout` returns); ``n_network_outputs`` every
        output the network predicts (``n_states_`` for a PI-ESN).
    observed : torch.Tensor of int
        The network output of each measured column.
    leak_rate : float

    Examples
    --------
    An ESN of the forced Van der Pol oscillator; its rollout equals
    :meth:`~sklearn_piesn.ESNRegressor.predict` and is differentiable with
    respect to the inputs:

    >>> import numpy as np, torch
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.datasets import make_van_der_pol
    >>> d = make_van_der_pol(n_train=400, n_val=0, n_colloc=0, n_test=100, washout=20,
    ...                      min_hold=50, max_hold=100)
    >>> est = ESNRegressor(n_reservoir=50, washout=20, random_state=0).fit(d.U_train, d.Y_train)
    >>> net = est.to_torch()
    >>> U_future = torch.tensor(d.U_test, requires_grad=True)
    >>> Y_hat = net.rollout(U_future[None], d.U_train, d.Y_train)   # (1, 100, 2)
    >>> expected = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    >>> bool(np.allclose(Y_hat[0].detach(), expected, atol=1e-8))
    True
    >>> Y_hat[..., 0].sum().backward()        # d(sum of h1) / d(inputs)
    >>> U_future.grad.shape
    torch.Size([100, 1])

    Receding-horizon use, one step at a time:

    >>> state = net.initial_state(d.U_train, d.Y_train)
    >>> y, state = net.step(torch.tensor([[1.0]], dtype=torch.float64), state)
    >>> y.shape, state.reservoir.shape
    (torch.Size([1, 2]), torch.Size([1, 50]))
    """

    def __init__(self, estimator, dtype="float64", device="cpu"):
        super().__init__()
        net, W_out, observed = fitted_network(estimator)
        readout = net.readout(W_out)
        self.leak_rate = float(net.reservoir.leak_rate)
        self.n_reservoir = net.n_units
        self.n_inputs = net.n_inputs
        self.n_network_outputs = net.n_outputs
        self.n_outputs = len(observed)
        dtype, device = export_dtype_and_device(dtype, device)

        def buffer(name, value, kind=dtype):
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(value), dtype=kind,
                                                       device=device).clone())

        # Kept transposed, contiguous: ``x @ W_T`` on a row batch is one plain
        # GEMM, while ``x @ W.T`` on a view took several times longer (forward
        # and backward) in torch's CPU kernels.
        r = net.reservoir
        buffer("W_T", r.W.T)
        buffer("W_in_T", r.W_in.T)
        buffer("W_fb_T", r.W_fb.T)
        buffer("W_b", r.W_b)
        buffer("W_x_T", readout.W_x.T)
        buffer("W_u_T", np.zeros((net.n_inputs, net.n_outputs)) if readout.W_u is None
               else readout.W_u.T)
        buffer("c", np.zeros(net.n_outputs) if readout.c is None else readout.c)
        buffer("u_offset", net.u_offset)
        buffer("u_scale", net.u_scale)
        buffer("y_offset", net.y_offset)
        buffer("y_scale", net.y_scale)
        buffer("observed", observed, torch.long)
        # the free run's recurrent matrix, feedback of the own output folded in
        self.register_buffer("W_free_T", self.W_T + self.W_x_T @ self.W_fb_T)

    # ------------------------------------------------------------ checks
    def _tensor(self, value, name):
        t = torch.as_tensor(value, dtype=self.W_T.dtype, device=self.W_T.device)
        if not torch.all(torch.isfinite(t)):
            raise ValueError(f"{name} contains NaN or infinity.")
        return t

    def _inputs(self, U, name="U"):
        U = self._tensor(U, name)
        if U.ndim not in (2, 3) or U.shape[-1] != self.n_inputs:
            raise ValueError(
                f"{name} must have shape (B, T, {self.n_inputs}) or (T, {self.n_inputs}) "
                f"(n_inputs={self.n_inputs}); got {tuple(U.shape)}."
            )
        return U

    def _measured(self, Y, n_steps, name="Y_past"):
        Y = self._tensor(Y, name)
        if Y.ndim == len(n_steps) and self.n_outputs == 1:
            Y = Y[..., None]
        elif name == "y_measured" and Y.ndim == 1 and tuple(n_steps) == (1,):
            Y = Y[None]  # one scenario's measurement read as a row, as HybridModule takes it
        if tuple(Y.shape) != tuple(n_steps) + (self.n_outputs,):
            raise ValueError(
                f"{name} must have shape {tuple(n_steps) + (self.n_outputs,)} (the measured "
                f"outputs of the same steps and scenarios as the inputs); got {tuple(Y.shape)}."
            )
        return Y

    # ------------------------------------------------------------- steps
    def _advance(self, u_s, x, fb_s):
        """One update in the scaled space; returns the new state and all scaled outputs."""
        pre = u_s @ self.W_in_T + x @ self.W_T + fb_s @ self.W_fb_T + self.W_b
        act = torch.tanh(pre)
        x = act if self.leak_rate == 1.0 else (1.0 - self.leak_rate) * x + self.leak_rate * act
        return x, x @ self.W_x_T + u_s @ self.W_u_T + self.c

    def _free_run(self, U_s, x, fb_s, offset_s=None):
        """Scaled outputs of a free run over ``U_s`` (B, T, n_inputs) from ``(x, fb_s)``.

        The readout is affine in the state, so the feedback of the network's
        own output folds into one recurrent matrix ``W + W_fb W_x`` (as in
        :func:`sklearn_piesn._reservoir.free_run_states`): each step after the
        first is one GEMM and a ``tanh``, and the outputs are read out after
        the loop.  ``offset_s`` (n_network_outputs,) is added to every output,
        fed back with it.
        """
        if U_s.shape[1] == 0:
            return U_s.new_zeros(U_s.shape[:2] + (self.n_network_outputs,))
        drive = U_s @ self.W_in_T + self.W_b
        affine = U_s @ self.W_u_T + self.c
        if offset_s is not None:
            affine = affine + offset_s
        fed = torch.cat([fb_s[:, None], affine[:, :-1]], dim=1) @ self.W_fb_T
        drive = drive + fed
        a = self.leak_rate
        states = []
        # unbind once (one backward node) and fuse the product with the add
        for n, d_n in enumerate(drive.unbind(1)):
            act = torch.tanh(torch.addmm(d_n, x, self.W_T if n == 0 else self.W_free_T))
            x = act if a == 1.0 else torch.lerp(x, act, a)
            states.append(x)
        return torch.stack(states, dim=1) @ self.W_x_T + affine

    def _physical(self, y_s):
        return y_s * self.y_scale + self.y_offset

    def _scaled(self, y):
        return (y - self.y_offset) / self.y_scale

    def initial_state(self, U_past=None, Y_past=None, batch_size=None):
        """The state after a measured history (teacher forcing), or the zero state.

        Teacher forcing: from the zero state, :meth:`step` with ``U_past[n]``
        and :meth:`observe` with ``Y_past[n]`` for ``n = 0..T_p-1``.

        Parameters
        ----------
        U_past : array-like or tensor of shape (T_p, n_inputs) or (B, T_p, n_inputs), optional
            The inputs of the history, physical units; a 3-D array holds one
            history per scenario.
        Y_past : array-like or tensor of shape (T_p, n_outputs) or (B, T_p, n_outputs), optional
            The measured outputs of the same steps (the columns of ``Y`` in
            ``fit``).  A 2-D history is shared by ``batch_size`` scenarios.
        batch_size : int, optional
            Number of scenarios for a shared (2-D) or absent history; default
            1, or the number of histories of a 3-D one.

        Returns
        -------
        state : NetworkState
            Equal to the state :meth:`~sklearn_piesn.ESNRegressor.predict`
            continues from; without history the zero state of the scaled
            space (the fed-back output is then ``y_offset``).

        Examples
        --------
        The zero state of two scenarios, and two scenarios sharing the last
        50 steps of a four-tank record:

        >>> import torch
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> tank = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=10)
        >>> net = ESNRegressor(n_reservoir=30, random_state=3).fit(tank.U_train, tank.Y_train)
        >>> net = net.to_torch()
        >>> zero = net.initial_state(batch_size=2)
        >>> bool(torch.all(zero.reservoir == 0)), bool(torch.equal(zero.output[1], net.y_offset))
        (True, True)
        >>> shared = net.initial_state(tank.U_train[-50:], tank.Y_train[-50:], batch_size=2)
        >>> shared.reservoir.shape, bool(torch.equal(shared.reservoir[0], shared.reservoir[1]))
        (torch.Size([2, 30]), True)
        """
        if (U_past is None) != (Y_past is None):
            raise ValueError("Pass U_past and Y_past together (the inputs and the measured "
                             "outputs of the history), or neither.")
        if U_past is None:
            B = 1 if batch_size is None else int(batch_size)
            x = self.W_b.new_zeros((B, self.n_reservoir))
            return NetworkState(x, self._physical(self.W_b.new_zeros((B, self.n_network_outputs))))
        U_past = self._inputs(U_past, "U_past")
        Y_past = self._measured(Y_past, U_past.shape[:-1])
        if U_past.ndim == 2:
            U_past, Y_past = U_past[None], Y_past[None]
        B = U_past.shape[0]
        if batch_size is not None and B not in (1, batch_size):
            raise ValueError(f"U_past holds {B} scenario histories but batch_size is "
                             f"{batch_size}; pass one history per scenario or one shared.")
        state = self.initial_state(batch_size=B)
        for n in range(U_past.shape[1]):
            _, state = self.step(U_past[:, n], state, Y_past[:, n])
        if batch_size is not None and B == 1 and batch_size > 1:
            state = NetworkState(*(s.expand(batch_size, -1).clone() for s in state))
        return state

    def step(self, u, state, y_measured=None):
        r"""Advance one step: the input ``u[n]`` and the state after step ``n - 1``.

        :math:`x[n] = (1 - \alpha) x[n-1] + \alpha \tanh(W^{in} u_s[n] + W x[n-1]
        + W^{fb} y_s[n-1] + W^b)`, :math:`y_s[n] = W^{out} [x[n]; u_s[n]; 1]`.

        Parameters
        ----------
        u : tensor of shape (B, n_inputs) or (n_inputs,)
            Input at step ``n``, physical units: one row per scenario of
            ``state`` (a 1-D ``u`` is every scenario's).
        state : NetworkState
            From :meth:`initial_state` or a previous :meth:`step`.
        y_measured : tensor of shape (B, n_outputs), optional
            The measured output at step ``n``: it, not the prediction, is fed
            back at the next step (teacher forcing, as over a history).  One
            scenario's may be 1-D, ``(n_outputs,)``.

        Returns
        -------
        y : tensor of shape (B, n_outputs)
            The network's prediction of the measured outputs at step ``n``
            (all outputs: ``state.output`` of the returned state, before any
            measurement replaced them).
        state : NetworkState
            The state after step ``n``.

        Examples
        --------
        Ten free steps equal the rollout from the same state; an ESN of the
        second-order filter ``y[n] = 1.5 y[n-1] - 0.6 y[n-2] + 0.05 u[n-1]
        + 0.04 u[n-2]``:

        >>> import torch
        >>> from scipy.signal import lfilter
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.datasets import aprbs
        >>> U = aprbs(300, 0.0, 1.0, 10, 30, random_state=4)
        >>> Y = lfilter([0.0, 0.05, 0.04], [1.0, -1.5, 0.6], U[:, 0])
        >>> net = ESNRegressor(n_reservoir=40, random_state=4).fit(U[:250], Y[:250]).to_torch()
        >>> start = net.initial_state(U[:250], Y[:250])
        >>> state, steps = start, []
        >>> for u in torch.tensor(U[250:260]):
        ...     y, state = net.step(u[None], state)
        ...     steps.append(y)
        >>> bool(torch.allclose(torch.cat(steps), net.rollout(U[250:260], state=start)))
        True
        """
        u = self._tensor(u, "u")
        if u.ndim not in (1, 2) or u.shape[-1] != self.n_inputs:
            # broadcasting would take one column for every input
            raise ValueError(f"u must have shape (B, {self.n_inputs}) (n_inputs="
                             f"{self.n_inputs}); got {tuple(u.shape)}.")
        if u.ndim == 2:
            check_scenarios(state.reservoir.shape[0] if state.reservoir.ndim == 2 else 1,
                            u.shape[0], "u holds")
        u_s = (u - self.u_offset) / self.u_scale
        x, y_s = self._advance(u_s, state.reservoir, self._scaled(state.output))
        state = NetworkState(x, self._physical(y_s))
        y = state.output[..., self.observed]
        return y, (state if y_measured is None else self.observe(state, y_measured))

    def observe(self, state, y_measured):
        """Feed a measurement back instead of the prediction (teacher forcing).

        The returned state's output is :math:`y[n]_{observed} = y^{meas}[n]`,
        the other network outputs and the reservoir unchanged.

        Parameters
        ----------
        state : NetworkState
            After a :meth:`step`.
        y_measured : tensor of shape (B, n_outputs)
            The measured outputs of that step, physical units.

        Returns
        -------
        state : NetworkState
            ``state.output`` with its measured columns replaced; unmeasured
            network outputs stay the network's own.

        Examples
        --------
        A PI-ESN of the Van der Pol oscillator that measures ``h1`` only:
        the measurement replaces the predicted ``h1``, the network keeps its
        own ``h2``:

        >>> import torch
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_van_der_pol
        >>> v = make_van_der_pol(observed=("h1",), n_train=300, n_val=0, n_colloc=300,
        ...                      n_test=5, washout=20, min_hold=50, max_hold=100)
        >>> est = PhysicsInformedESNRegressor(
        ...     30, washout=20, residual=v.plant.residual(v.dt), observed_states=[0],
        ...     random_state=0).fit(v.U_train, v.Y_train, u_colloc=[v.u_colloc])
        >>> net = est.to_torch()
        >>> before = net.initial_state(v.U_train[:-1], v.Y_train[:-1])
        >>> _, predicted = net.step(torch.tensor(v.U_train[-1:]), before)
        >>> fed = net.observe(predicted, torch.tensor(v.Y_train[-1:]))
        >>> float(fed.output[0, 0]) == float(v.Y_train[-1, 0])
        True
        >>> bool(torch.equal(fed.output[:, 1], predicted.output[:, 1]))
        True
        """
        y_measured = self._measured(y_measured, state.output.shape[:-1], "y_measured")
        return state._replace(output=state.output.index_copy(-1, self.observed, y_measured))

    # ----------------------------------------------------------- rollouts
    def rollout_states(self, U, U_past=None, Y_past=None, state=None):
        """Run the network free over ``U`` and return every network output, differentiably.

        Like ``predict_states``: from the state after the history (or
        ``state``), :math:`y[n]` of :meth:`step` for each row of ``U``, the
        network's own outputs fed back.

        Parameters
        ----------
        U : tensor of shape (B, T, n_inputs) or (T, n_inputs)
            Future inputs, physical units.
        U_past, Y_past : optional
            Measured history, as in :meth:`initial_state` (2-D: shared).
        state : NetworkState, optional
            Start from this state instead of a history.

        Returns
        -------
        Y : tensor of shape (B, T, n_network_outputs) or (T, n_network_outputs)
            Every network output (for a PI-ESN every state, in state order)
            at the steps of ``U``, physical units; 2-D for a 2-D ``U``.

        Examples
        --------
        A four-tank PI-ESN that measures ``h1, h2`` also predicts the hidden
        ``h3, h4``, as ``predict_states`` does:

        >>> import numpy as np, torch
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> f = make_four_tank(observed=("h1", "h2"), n_train=300, n_val=0, n_colloc=300,
        ...                    n_test=50)
        >>> est = PhysicsInformedESNRegressor(
        ...     40, feedback_scaling=0.2, input_range=f.input_range,
        ...     residual=f.plant.residual(f.dt), observed_states=[0, 1],
        ...     random_state=0).fit(f.U_train, f.Y_train, u_colloc=[f.u_colloc])
        >>> X = est.to_torch().rollout_states(torch.tensor(f.U_test), f.U_train, f.Y_train)
        >>> X.shape
        torch.Size([50, 4])
        >>> expected = est.predict_states(f.U_test, U_past=f.U_train, Y_past=f.Y_train)
        >>> bool(np.allclose(X.numpy(), expected))
        True
        """
        U = self._inputs(U)
        single = U.ndim == 2
        U = U[None] if single else U
        if state is None:
            state = self.initial_state(U_past, Y_past, batch_size=U.shape[0])
        elif U_past is not None or Y_past is not None:
            raise ValueError("Give either a history (U_past, Y_past) or a state, not both.")
        Y_s = self._free_run((U - self.u_offset) / self.u_scale, state.reservoir,
                             self._scaled(state.output))
        Y = self._physical(Y_s)
        return Y[0] if single else Y

    def rollout(self, U, U_past=None, Y_past=None, state=None):
        """Run the network free over ``U`` and return the measured outputs, differentiably.

        Like ``predict``: the columns ``observed`` of :meth:`rollout_states`.

        Parameters
        ----------
        U : tensor of shape (B, T, n_inputs) or (T, n_inputs)
            Future inputs, physical units.
        U_past : array-like or tensor of shape (T_p, n_inputs) or (B, T_p, n_inputs), optional
            Inputs of the measured history, as in :meth:`initial_state`
            (2-D: shared by the scenarios).
        Y_past : array-like or tensor of shape (T_p, n_outputs) or (B, T_p, n_outputs), optional
            Measured outputs of the same steps.
        state : NetworkState, optional
            Start from this state instead of a history.

        Returns
        -------
        Y : tensor of shape (B, T, n_outputs) or (T, n_outputs)
            The predicted measured outputs (the columns of ``Y`` in ``fit``)
            at the steps of ``U``, physical units, differentiable with
            respect to ``U``.

        Examples
        --------
        Two scenarios at once, each after its own history; a two-input plant
        ``y[n+1] = 0.9 y[n] + 0.1 (u1[n] + 0.5 u2[n])``:

        >>> import numpy as np, torch
        >>> from scipy.signal import lfilter
        >>> from sklearn_piesn import ESNRegressor
        >>> from sklearn_piesn.datasets import aprbs
        >>> U = aprbs(500, [0.0, -1.0], [1.0, 1.0], 20, 40, random_state=5)
        >>> Y = lfilter([0.0, 0.1], [1.0, -0.9], U @ [1.0, 0.5])
        >>> est = ESNRegressor(n_reservoir=30, random_state=5).fit(U[:400], Y[:400])
        >>> U_hist, Y_hist = np.stack([U[:200], U[200:400]]), np.stack([Y[:200], Y[200:400]])
        >>> future = np.stack([U[400:450], U[450:500]])
        >>> Y_hat = est.to_torch().rollout(torch.tensor(future), U_hist, Y_hist)
        >>> Y_hat.shape
        torch.Size([2, 50, 1])
        >>> expected = est.predict(future, U_past=U_hist, Y_past=Y_hist)
        >>> bool(np.allclose(Y_hat[..., 0].numpy(), expected))
        True
        """
        return self.rollout_states(U, U_past, Y_past, state)[..., self.observed]

    def forward(self, U, U_past=None, Y_past=None):
        """Run :meth:`rollout`: ``module(U, U_past, Y_past)``.

        Parameters
        ----------
        U : tensor of shape (B, T, n_inputs) or (T, n_inputs)
            Future inputs, physical units.
        U_past : array-like or tensor of shape (T_p, n_inputs) or (B, T_p, n_inputs), optional
            Inputs of the measured history (2-D: shared by the scenarios).
        Y_past : array-like or tensor of shape (T_p, n_outputs) or (B, T_p, n_outputs), optional
            Measured outputs of the same steps; without a history the run
            starts from the zero state.

        Returns
        -------
        Y : tensor of shape (B, T, n_outputs) or (T, n_outputs)
            The predicted measured outputs at the steps of ``U``, physical
            units.

        Examples
        --------
        Calling the module is its rollout; here from the zero state of an
        ESN of ``y = u^2`` on a ramp:

        >>> import numpy as np, torch
        >>> from sklearn_piesn import ESNRegressor
        >>> ramp = np.linspace(0.0, 1.0, 200)[:, None]
        >>> esn = ESNRegressor(n_reservoir=20, random_state=6).fit(ramp, ramp[:, 0] ** 2)
        >>> net = esn.to_torch()
        >>> U = torch.tensor(ramp[::20])
        >>> bool(torch.equal(net(U), net.rollout(U)))
        True
        """
        return self.rollout(U, U_past, Y_past)

    def extra_repr(self):
        r"""Summarise the module's sizes, leak rate and dtype for ``repr``.

        Returns
        -------
        summary : str
            ``"n_inputs=..., n_reservoir=..., n_outputs=...,
            n_network_outputs=..., leak_rate=..., dtype=..."``.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> wave = np.sin(np.linspace(0.0, 12.0, 240))[:, None]
        >>> esn = ESNRegressor(n_reservoir=25, leak_rate=0.5, random_state=7).fit(wave, wave)
        >>> print(*esn.to_torch(dtype="float32").extra_repr().split(", "), sep="\n")
        n_inputs=1
        n_reservoir=25
        n_outputs=1
        n_network_outputs=1
        leak_rate=0.5
        dtype=torch.float32
        """
        return (f"n_inputs={self.n_inputs}, n_reservoir={self.n_reservoir}, "
                f"n_outputs={self.n_outputs}, n_network_outputs={self.n_network_outputs}, "
                f"leak_rate={self.leak_rate:g}, dtype={self.W_T.dtype}")
