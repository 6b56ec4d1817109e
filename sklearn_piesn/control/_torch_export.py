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

from ._common import fitted_network

__all__ = ["NetworkModule", "NetworkState"]

_DTYPES = {"float64": torch.float64, "float32": torch.float32}


class NetworkState(NamedTuple):
    """What a network carries from one step to the next.

    Attributes
    ----------
    reservoir : torch.Tensor of shape (B, N_x)
        The reservoir state ``x[n]``.
    output : torch.Tensor of shape (B, n_network_outputs)
        The output fed back at the next step, ``y[n]``, in physical units:
        the measurement where one was given (teacher forcing), else the
        network's own prediction.  For a PI-ESN it covers all ``n_states_``
        network outputs in state order.
    """

    reservoir: torch.Tensor
    output: torch.Tensor


def _as_dtype(dtype):
    if isinstance(dtype, torch.dtype) and dtype in _DTYPES.values():
        return dtype
    if dtype in _DTYPES:
        return _DTYPES[dtype]
    raise ValueError(f"dtype must be 'float64' or 'float32' (or the torch dtype); got {dtype!r}.")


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
    device : str or torch.device, default="cpu"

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
        dtype = _as_dtype(dtype)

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

        Parameters
        ----------
        U_past : array-like or tensor of shape (T_p, n_inputs) or (B, T_p, n_inputs), optional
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
        """Advance one step: the input ``u[n]`` and the state after step ``n - 1``.

        Parameters
        ----------
        u : tensor of shape (B, n_inputs)
            Input at step ``n``, physical units.
        state : NetworkState
            From :meth:`initial_state` or a previous :meth:`step`.
        y_measured : tensor of shape (B, n_outputs), optional
            The measured output at step ``n``: it, not the prediction, is fed
            back at the next step (teacher forcing, as over a history).

        Returns
        -------
        y : tensor of shape (B, n_outputs)
            The network's prediction of the measured outputs at step ``n``
            (all outputs: ``state.output`` of the returned state, before any
            measurement replaced them).
        state : NetworkState
            The state after step ``n``.
        """
        u = self._tensor(u, "u")
        u_s = (u - self.u_offset) / self.u_scale
        x, y_s = self._advance(u_s, state.reservoir, self._scaled(state.output))
        state = NetworkState(x, self._physical(y_s))
        y = state.output[..., self.observed]
        return y, (state if y_measured is None else self.observe(state, y_measured))

    def observe(self, state, y_measured):
        """The state with a measurement fed back instead of the prediction (teacher forcing).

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
        """
        y_measured = self._measured(y_measured, state.output.shape[:-1], "y_measured")
        return state._replace(output=state.output.index_copy(-1, self.observed, y_measured))

    # ----------------------------------------------------------- rollouts
    def rollout_states(self, U, U_past=None, Y_past=None, state=None):
        """Free run of every network output (like ``predict_states``), differentiable.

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
        """Free run of the measured outputs (like ``predict``), differentiable w.r.t. ``U``.

        Parameters and shapes as in :meth:`rollout_states`; returns the
        ``n_outputs`` measured columns, (B, T, n_outputs) or (T, n_outputs).
        """
        return self.rollout_states(U, U_past, Y_past, state)[..., self.observed]

    def forward(self, U, U_past=None, Y_past=None):
        """:meth:`rollout`."""
        return self.rollout(U, U_past, Y_past)

    def extra_repr(self):
        return (f"n_inputs={self.n_inputs}, n_reservoir={self.n_reservoir}, "
                f"n_outputs={self.n_outputs}, n_network_outputs={self.n_network_outputs}, "
                f"leak_rate={self.leak_rate:g}, dtype={self.W_T.dtype}")
