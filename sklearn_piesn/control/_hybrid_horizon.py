r"""A hybrid's prediction over a control horizon, and its input gradient, in numpy.

An MPC solve evaluates the horizon's prediction and its gradient with respect
to the plan some ten to thirty times per control step.  In torch every step of
a hybrid is some sixty small tensor operations, each paying autograd's
overhead, where the ESN's free run folds into two; numpy pays about a tenth
of that per operation.  So the predictor runs the horizon here: the forward
pass with the scalings folded into the matrices, and the backward pass as
the adjoint recursion of the same equations, with the physics' Jacobians
from central differences at the visited states (one batched physics call for
the whole horizon).  The equations are those of
:class:`~sklearn_piesn.control.HybridModule`, stepped from its state, written
with affine maps in physical units:

.. math::

    p_n = \Phi(s_{n-1}, u_{n-1}), \quad
    a_n = \tanh(M_x x_{n-1} + M_v v_n + M_f C s_{n-1} + M_p p_n + b), \quad
    x_n = (1 - \alpha) x_{n-1} + \alpha a_n, \\
    y_n = O_x x_n + O_p p_n + O_v v_n + c, \qquad
    s_n = (I - C^\top C) p_n + C^\top (y_n + d)

(``s_n = p_n`` for the parallel hybrid, which feeds nothing measured back),
with ``v_n`` the input that drives step ``n`` and ``u_{n-1} = v_{n-1}`` the
one the physics holds over it.  The adjoint, with
:math:`\bar y = \partial L / \partial o_n + C \bar s_n` and
:math:`\bar p = O_p^\top \bar y + (I - C^\top C) \bar s_n`:

.. math::

    \bar x_n \mathrel{+}= O_x^\top \bar y, \quad
    \bar z = \alpha \bar x_n \odot (1 - a_n^2), \quad
    \bar x_{n-1} = (1 - \alpha) \bar x_n + M_x^\top \bar z, \quad
    \bar p \mathrel{+}= M_p^\top \bar z, \\
    \bar s_{n-1} = C^\top M_f^\top \bar z + \Phi_s^\top \bar p, \quad
    \bar v_n \mathrel{+}= O_v^\top \bar y + M_v^\top \bar z, \quad
    \bar v_{n-1} \mathrel{+}= \Phi_u^\top \bar p.
"""

from dataclasses import dataclass

import numpy as np
import torch

from .._sensor import SensorRange

__all__ = ["HorizonModel"]

#: Central-difference step of the physics' Jacobians, relative to each
#: state's and input's scale: truncation ~1e-12 and round-off ~1e-10 of the
#: derivative for the smooth right-hand sides of the plants.
_FD_STEP = 1e-6


@dataclass
class _Tape:
    """What the backward pass needs from a forward pass."""

    A: np.ndarray        # (H + 1, N) the activations a_n of steps 0..H
    S_prev: np.ndarray   # (H, n_s) the states the physics of steps 1..H started from
    U_prev: np.ndarray   # (H, n_u) the inputs it held
    read: np.ndarray     # (H, n_o) where the sensors read the outputs unsaturated


class HorizonModel:
    """The folded affine maps of a :class:`HybridModule`, and its horizon run with adjoint.

    Parameters
    ----------
    module : HybridModule
        A float64 module; its buffers are copied into numpy arrays.

    Examples
    --------
    The horizon run equals the module's own steps, and its gradient the
    torch one:

    >>> import numpy as np, torch
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.control._hybrid_horizon import HorizonModel
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
    >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="full",
    ...                          validation_fraction=0, random_state=0)
    >>> net = est.fit(d.U_train, d.Y_train).to_torch()
    >>> state = net.initial_state(d.U_train, d.Y_train)
    >>> V = d.U_test[:10]
    >>> Y, _ = HorizonModel(net).run(state, V, y_now=None, offset=None)
    >>> after_step_0 = net.step(torch.tensor(V[:1]), state)[1]
    >>> drive = torch.tensor(np.vstack([V[1:], V[-1:]]))   # the last input held
    >>> bool(np.allclose(Y, net.rollout(drive, state=after_step_0).numpy()))
    True
    """

    def __init__(self, module):
        m = module
        self.physics = m.numpy_physics
        self.feedback = m.feedback
        self.obs = m.observed.numpy()
        # the outputs are the sensors' readings; +-inf bounds read everything
        self.sensor = SensorRange(m.sensor_lo.numpy().astype(float),
                                  m.sensor_hi.numpy().astype(float))
        n_s, n_u, n_o = m.n_states, m.n_inputs, m.n_outputs
        self.C = np.zeros((n_o, n_s))
        self.C[np.arange(n_o), self.obs] = 1.0
        self.E = np.eye(n_s) - self.C.T @ self.C
        self.alpha = m.leak_rate
        self.fd = _FD_STEP * np.concatenate([np.asarray(self.physics.scale, dtype=float),
                                             m.u_scale.numpy()])
        N = m.n_reservoir
        if m.kind == "physics":
            self.M_x, self.M_v = np.zeros((N, 0)), np.zeros((N, n_u))
            self.M_f, self.M_p, self.b = np.zeros((N, n_o)), np.zeros((N, n_s)), np.zeros(N)
            self.O_x, self.O_p = np.zeros((n_o, 0)), self.C.copy()
            self.O_v, self.c = np.zeros((n_o, n_u)), np.zeros(n_o)
            return
        b = lambda t: t.numpy().astype(float)  # noqa: E731
        u_off, u_sc, s_off, s_sc = b(m.u_offset), b(m.u_scale), b(m.s_offset), b(m.s_scale)
        o_off, o_sc = s_off[self.obs], s_sc[self.obs]
        # drive: W_in z(v) + W x + W_fb z(C s) + W_p z(p) + W_b, scalings folded in
        W_in, W_fb, W_p = b(m.W_in_T).T, b(m.W_fb_T).T, b(m.W_p_T).T
        if not m.feedback:
            W_fb = np.zeros_like(W_fb)
        if not m.drives:
            W_p = np.zeros_like(W_p)
        self.M_x, self.M_v = b(m.W_T).T, W_in / u_sc
        self.M_f, self.M_p = W_fb / o_sc, W_p / s_sc
        self.b = b(m.W_b) - self.M_v @ u_off - self.M_f @ o_off - self.M_p @ s_off
        # output: the correction and the backbone, in physical units
        W_x, W_z, W_u, c = b(m.W_x_T).T, b(m.W_z_T).T, b(m.W_u_T).T, b(m.c)
        if m.backbone:
            W_z = W_z + self.C
        else:
            W_z = np.zeros_like(W_z)
        self.O_x = o_sc[:, None] * W_x
        self.O_p = o_sc[:, None] * W_z / s_sc
        self.O_v = o_sc[:, None] * W_u / u_sc
        self.c = o_sc * (c - W_z @ (s_off / s_sc) - W_u @ (u_off / u_sc)) + o_off

    def _step(self, x, s, u, v, d):
        p = self.physics(s[None], u[None])[0]
        a = np.tanh(self.M_x @ x + self.M_v @ v + self.M_f @ s[self.obs] + self.M_p @ p
                    + self.b)
        x = a if self.alpha == 1.0 else (1.0 - self.alpha) * x + self.alpha * a
        y = self.O_x @ x + self.O_p @ p + self.O_v @ v + self.c + d
        return x, p, a, y

    @staticmethod
    def _numpy(state):
        return tuple(t.detach().numpy()[0].astype(float) for t in state)

    def held_output(self, state):
        """The model's output at the next step with the last input held (no plan yet).

        Parameters
        ----------
        state : HybridState

        Returns
        -------
        ndarray of shape (n_outputs,)
        """
        x, s, u = self._numpy(state)
        return self.sensor.read(self._step(x, s, u, u, 0.0)[3])

    def run(self, state, V, y_now, offset):
        """The outputs of steps 1..H after a step 0 with ``V[0]`` and ``y_now`` put in.

        Parameters
        ----------
        state : HybridState
            The module's state after the history (float64 tensors, one row).
        V : ndarray of shape (H, n_inputs)
            The plan ``u[k..k+H-1]``; step ``n`` is driven by ``V[n]`` (the
            last one held for step ``H``).
        y_now : ndarray of shape (n_outputs,) or None
            The measurement of step 0, put in the fed-back state (None: the
            model's own).
        offset : ndarray of shape (n_outputs,) or None
            The disturbance estimate ``d`` added to steps 1..H.

        Returns
        -------
        Y : ndarray of shape (H, n_outputs)
            As the sensors read them (the module's ``sensor_lo``,
            ``sensor_hi``); the fed-back states are the model's own, and a
            saturated ``y_now`` is put in only where it contradicts them
            (:meth:`~sklearn_piesn._sensor.SensorRange.put_back`).
        tape : _Tape
        """
        x, s, u = self._numpy(state)
        H = len(V)
        d = np.zeros(len(self.obs)) if offset is None else offset
        A = np.empty((H + 1, len(x)))
        S_prev, U_prev = np.empty((H, len(s))), np.empty((H, len(u)))
        Y = np.empty((H, len(self.obs)))
        x, p, A[0], y = self._step(x, s, u, V[0], 0.0)
        if self.feedback:
            s = self.E @ p + self.C.T @ (y if y_now is None else self.sensor.put_back(y, y_now))
        else:
            s = p
        drive = np.vstack([V[1:], V[-1:]])
        u = V[0]
        for n in range(H):
            S_prev[n], U_prev[n] = s, u
            x, p, A[n + 1], Y[n] = self._step(x, s, u, drive[n], d)
            s = self.E @ p + self.C.T @ Y[n] if self.feedback else p
            u = drive[n]
        read = ~self.sensor.saturated(Y)
        return self.sensor.read(Y), _Tape(A, S_prev, U_prev, read)

    def _jacobians(self, S, U):
        """``dPhi/ds`` (H, n_s, n_s) and ``dPhi/du`` (H, n_s, n_u) by central differences."""
        H, n_s = S.shape
        Z = np.hstack([S, U])
        k = Z.shape[1]
        step = np.diag(self.fd)
        pts = np.concatenate([Z[:, None, :] + step[None], Z[:, None, :] - step[None]], axis=1)
        out = self.physics(pts[..., :n_s].reshape(-1, n_s), pts[..., n_s:].reshape(-1, k - n_s))
        out = out.reshape(H, 2, k, n_s)
        J = (out[:, 0] - out[:, 1]) / (2.0 * self.fd[None, :, None])   # (H, k, n_s): dPhi_j/dz_i
        J = J.transpose(0, 2, 1)
        return J[..., :n_s], J[..., n_s:]

    def gradient(self, tape, grad_Y):
        """The gradient of a loss with respect to the plan, from its gradient on ``Y``.

        Parameters
        ----------
        tape : _Tape
            From :meth:`run` with the same plan.
        grad_Y : ndarray of shape (H, n_outputs)

        Returns
        -------
        ndarray of shape (H, n_inputs)
        """
        H = len(grad_Y)
        J_s, J_u = self._jacobians(tape.S_prev, tape.U_prev)
        g_v = np.zeros((H + 1, self.M_v.shape[1]))   # by the step the input drives
        lam_x = np.zeros(self.M_x.shape[0])
        lam_s = np.zeros(self.E.shape[0])
        keep = 1.0 - self.alpha
        for n in range(H, 0, -1):
            a = tape.A[n]
            # a saturated reading does not move with the plan
            y_bar = grad_Y[n - 1] * tape.read[n - 1] + (self.C @ lam_s if self.feedback else 0.0)
            x_bar = lam_x + self.O_x.T @ y_bar
            p_bar = self.O_p.T @ y_bar + (self.E @ lam_s if self.feedback else lam_s)
            z_bar = self.alpha * x_bar * (1.0 - a * a)
            lam_x = keep * x_bar + self.M_x.T @ z_bar
            p_bar = p_bar + self.M_p.T @ z_bar
            g_v[n] += self.O_v.T @ y_bar + self.M_v.T @ z_bar
            lam_s = self.C.T @ (self.M_f.T @ z_bar) + J_s[n - 1].T @ p_bar
            g_v[n - 1] += J_u[n - 1].T @ p_bar
        # step 0: the plan's first input drives it; its state is then replaced
        # by the measurement (feedback) or is the physics' (parallel)
        a = tape.A[0]
        g_v[0] += self.M_v.T @ (self.alpha * lam_x * (1.0 - a * a))
        # drive n = V[n] for n < H, and step H holds the last planned input
        g = g_v[:H].copy()
        g[H - 1] += g_v[H]
        return g


class _HorizonRun(torch.autograd.Function):
    """``Y = run(V)`` with the numpy adjoint as its backward pass."""

    @staticmethod
    def forward(ctx, V, model, state, y_now, offset):
        Y, tape = model.run(state, V.detach().numpy().astype(float), y_now, offset)
        ctx.model, ctx.tape = model, tape
        return torch.as_tensor(Y, dtype=V.dtype)

    @staticmethod
    def backward(ctx, grad_Y):
        g = ctx.model.gradient(ctx.tape, grad_Y.detach().numpy().astype(float))
        return torch.as_tensor(g, dtype=grad_Y.dtype), None, None, None, None


def horizon_prediction(model, state, V, y_now, offset):
    """The predictions of steps 1..H as a tensor differentiable with respect to ``V``."""
    return _HorizonRun.apply(V, model, state, y_now, offset)
