"""The physics loss of a PI-ESN over collocation points (dissertation eq. 29-30).

With the collocation states ``X_f`` frozen (Algorithm 1), the network's
collocation outputs are linear in the readout, ``Y_f = Phi_f W_out^T``, and the
physics residual of each transition is

.. math::

    r[n] = \\mathcal{F}(y[n], y[n-1], u[n-1]) / \\sigma_r

where :math:`\\mathcal{F}` is the user's one-step residual in physical units
(explicit Euler: :math:`y[n] - y[n-1] - \\Delta t\\, f(y[n-1], u[n-1])`, eq. 29)
and :math:`\\sigma_r` a per-component scale that puts the residual in the same
normalised units as the data loss.  The first transition of a collocation
segment starts from the last *measured* output, so it does not depend on
``W_out``.  ``J_phy`` is the mean of :math:`r^2` (eq. 30).

This module holds the collocation segments and the frozen collocation design,
evaluates residuals with torch (so any differentiable residual works), and
returns the per-row Jacobians that the Gauss-Newton step needs.
"""

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Segment:
    """Where a collocation free run starts, and its inputs.

    Attributes
    ----------
    x0 : ndarray of shape (N_x,)
        Reservoir state before the first step.
    y0 : ndarray of shape (n_outputs,)
        Scaled output fed back at the first step (the measured or
        reconstructed state before the segment).
    start : ndarray of shape (n_outputs,)
        The same state in physical units, from which the physics is solved.
    u_before : ndarray of shape (n_inputs,) or None
        Physical input that drives the first transition (from ``start``),
        None when the segment has no measured predecessor.
    U_s, U_phys : ndarray of shape (n_steps, n_inputs)
        The segment's inputs, scaled and physical.
    """

    x0: np.ndarray
    y0: np.ndarray
    start: np.ndarray
    u_before: object
    U_s: np.ndarray
    U_phys: np.ndarray

    @property
    def drive(self):
        """The physical input of each transition: ``u_before``, then ``U_phys[:-1]``."""
        first = self.u_before if self.u_before is not None else self.U_phys[0]
        return np.vstack([first[None, :], self.U_phys[:-1]])


@dataclass
class CollocationDesign:
    """Collocation rows of one outer iteration, stacked over segments.

    Attributes
    ----------
    Phi : ndarray (n, p)
        Readout features of the free-run states (frozen).
    prev : ndarray (n,) of int
        Row of ``Phi`` that predicts the previous output, or -1 where the
        previous output is the measured ``y_meas`` row.
    y_meas : ndarray (n, n_outputs)
        Scaled measured previous outputs (used where ``prev == -1``).
    u : ndarray (n, n_inputs)
        Physical input driving each transition (row ``n-1`` of the inputs).
    mask : ndarray (n,) of bool
        Rows that count in the loss.
    """

    Phi: np.ndarray
    prev: np.ndarray
    y_meas: np.ndarray
    u: np.ndarray
    mask: np.ndarray

    @property
    def n_rows(self):
        return int(self.mask.sum())

    def outputs(self, W_out):
        """Scaled collocation outputs and their predecessors for a readout."""
        Y = self.Phi @ W_out.T
        has_prev = self.prev >= 0
        Y_prev = np.where(has_prev[:, None], Y[np.maximum(self.prev, 0)], self.y_meas)
        return Y, Y_prev


def residual_rows(r, n):
    """Check a residual's output for ``n`` rows and return it as (n, k).

    Raises a TypeError for a non-tensor (the residual must be written with
    torch operations to be differentiated) and a ValueError for a shape that
    is not one row per transition.
    """
    if not isinstance(r, torch.Tensor):
        raise TypeError(
            "residual must return a torch tensor computed from its torch "
            f"arguments (got {type(r).__name__}); write it with torch "
            "operations so that it can be differentiated."
        )
    if r.ndim == 1 and n != 1:
        r = r[:, None]
    if r.ndim != 2 or r.shape[0] != n:
        raise ValueError(
            f"residual returned shape {tuple(r.shape)} for {n} rows; it must return one "
            f"row per transition, shape ({n}, k), working row-wise on inputs of shape "
            "(n, n_states), (n, n_states), (n, n_inputs)."
        )
    return r


class PhysicsLoss:
    """Evaluate the normalised residual and its Jacobians in torch.

    Parameters
    ----------
    residual : callable
        ``r = residual(y_next, y, u)`` on torch tensors in physical units,
        shapes (n, n_outputs), (n, n_outputs), (n, n_inputs) -> (n, k).
    y_offset, y_scale : ndarray (n_outputs,)
        The output scaling, ``y = y_offset + y_scale * y_scaled``.
    residual_scale : ndarray (k,) or None
        Divides each residual component; None until calibrated.
    device, dtype : torch device and dtype
    """

    def __init__(self, residual, y_offset, y_scale, residual_scale, device, dtype):
        self.residual = residual
        self.device, self.dtype = device, dtype
        self.y_offset = self._t(y_offset)
        self.y_scale = self._t(y_scale)
        self.residual_scale = None if residual_scale is None else self._t(residual_scale)

    def _t(self, a):
        return torch.as_tensor(np.asarray(a, dtype=float), dtype=self.dtype, device=self.device)

    def raw(self, y_next_s, y_s, u):
        """Residual in physical units for scaled outputs (torch in, torch out)."""
        y_next = self.y_offset + self.y_scale * y_next_s
        y = self.y_offset + self.y_scale * y_s
        return residual_rows(self.residual(y_next, y, u), y_s.shape[0])

    def scaled(self, y_next_s, y_s, u):
        r = self.raw(y_next_s, y_s, u)
        return r if self.residual_scale is None else r / self.residual_scale

    def evaluate(self, design, W_out):
        """Normalised residual rows (numpy) for a readout, or raise on bad output."""
        Y, Y_prev = design.outputs(W_out)
        with torch.no_grad():
            r = self.scaled(self._t(Y), self._t(Y_prev), self._t(design.u))
        return r.cpu().numpy()[design.mask]

    def jacobians(self, design, W_out):
        """Residual rows and their Jacobians w.r.t. the scaled outputs.

        Returns ``r`` (n, k), ``A = dr/dy_next`` and ``B = dr/dy`` (n, k, n_outputs),
        with masked rows zeroed.  Rows are independent, so ``k`` reverse passes
        give every row's Jacobian.
        """
        Y, Y_prev = design.outputs(W_out)
        yn = self._t(Y).requires_grad_(True)
        yp = self._t(Y_prev).requires_grad_(True)
        r = self.scaled(yn, yp, self._t(design.u))
        k = r.shape[1]
        A = np.empty((r.shape[0], k, Y.shape[1]))
        B = np.empty_like(A)
        for c in range(k):
            ga, gb = torch.autograd.grad(
                r[:, c].sum(), (yn, yp), retain_graph=c < k - 1, allow_unused=True
            )
            A[:, c] = 0.0 if ga is None else ga.detach().cpu().numpy()
            B[:, c] = 0.0 if gb is None else gb.detach().cpu().numpy()
        r = r.detach().cpu().numpy()
        m = design.mask
        r[~m] = 0.0
        A[~m] = 0.0
        B[~m] = 0.0
        B[design.prev < 0] = 0.0  # measured predecessors do not move with W_out
        return r, A, B

    def torch_loss(self, design_t, W_out_t):
        """J_phy as a differentiable torch scalar (for Adam and L-BFGS)."""
        Phi, prev, y_meas, u, mask = design_t
        Y = Phi @ W_out_t.T
        has_prev = (prev >= 0)[:, None]
        Y_prev = torch.where(has_prev, Y[prev.clamp(min=0)], y_meas)
        r = self.scaled(Y, Y_prev, u)[mask]
        return (r ** 2).mean()

    def to_torch(self, design):
        return (
            self._t(design.Phi),
            torch.as_tensor(design.prev, device=self.device),
            self._t(design.y_meas),
            self._t(design.u),
            torch.as_tensor(design.mask, device=self.device),
        )
