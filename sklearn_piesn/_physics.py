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

This module holds the frozen collocation design, evaluates residuals with torch
(so any differentiable residual works), and returns the per-row Jacobians that
the Gauss-Newton optimizer needs.
"""

from dataclasses import dataclass

import numpy as np
import torch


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
        r = self.residual(y_next, y, u)
        if not isinstance(r, torch.Tensor):
            raise TypeError(
                "residual must return a torch tensor computed from its torch "
                f"arguments (got {type(r).__name__}); write it with torch "
                "operations so that it can be differentiated."
            )
        n = y_s.shape[0]
        if r.ndim == 1 and n != 1:
            r = r[:, None]
        if r.ndim != 2 or r.shape[0] != n:
            raise ValueError(
                f"residual returned shape {tuple(r.shape)} for {n} collocation rows; "
                f"it must return one row per transition, shape ({n}, k). Check that "
                "it works row-wise on inputs of shape (n, n_outputs), (n, n_outputs), "
                "(n, n_inputs)."
            )
        return r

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


def _call_numpy(residual, y_next, y, u):
    """Evaluate a residual on numpy arrays when it supports them, else via torch."""
    try:
        r = residual(y_next, y, u)
        if isinstance(r, np.ndarray):
            return r
    except Exception:  # noqa: BLE001 - a torch-only residual may fail on numpy input
        pass
    with torch.no_grad():
        t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
        return residual(t(y_next), t(y), t(u)).cpu().numpy()


def _jacobian_next(residual, y_next, y, u, r, h):
    """Finite-difference ``dr/dy_next`` of one row."""
    cols = []
    for i in range(y_next.shape[1]):
        e = y_next.copy()
        e[0, i] += h[i]
        cols.append((_call_numpy(residual, e, y, u) - r)[0] / h[i])
    return np.column_stack(cols)


def _newton_step(residual, y, u, A_inv, h, y_scale, tol, max_newton):
    """Solve one row ``residual(y_next, y, u) = 0`` by Newton from ``y``."""
    guess = y.copy()
    r = _call_numpy(residual, guess, y, u)
    for _ in range(max_newton):
        if np.all(np.abs(r[0]) <= tol * (np.abs(guess[0]) + y_scale)):
            return guess, A_inv
        A_inv = np.linalg.inv(_jacobian_next(residual, guess, y, u, r, h))
        guess = guess - r @ A_inv.T
        r = _call_numpy(residual, guess, y, u)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(guess))):
            break
    raise FloatingPointError("the residual's forward solve did not converge")


def solve_trajectory(residual, y0, U_drive, y_scale, *, tol=1e-9, max_newton=20):
    """The trajectory with zero residual, solved forward from a measured state.

    ``y[0] = y0`` and ``y[n+1]`` solves ``residual(y[n+1], y[n], U_drive[n]) = 0``.
    Each step takes one chord-Newton update with a finite-difference
    ``dr/dy_next`` taken at the first step (exact for explicit schemes such as
    Euler and RK4, whose residual is ``y_next`` minus a function of ``y``); the
    whole trajectory is then checked in one batched residual evaluation, and
    the steps from the first one off by more than ``tol`` are redone with full
    Newton iterations.  This is the output sequence on which the physics loss
    (eq. 30) vanishes; the PI-ESN uses it to teacher-force its collocation
    states.

    Parameters
    ----------
    residual : callable
        One-step residual in physical units, one component per output.
    y0 : ndarray (n_outputs,)
    U_drive : ndarray (n_steps, n_inputs)
        ``U_drive[n]`` drives the transition ``y[n] -> y[n+1]``.
    y_scale : ndarray (n_outputs,)
        Typical magnitude of each output (tolerances, finite-difference steps).

    Returns
    -------
    Y : ndarray (n_steps, n_outputs)
        ``y[1], ..., y[n_steps]``.

    Raises
    ------
    FloatingPointError
        If a step does not converge or leaves the finite numbers.
    ValueError
        If the residual does not have one component per output.
    """
    n_out = y0.shape[0]
    n_steps = len(U_drive)
    h = 1e-7 * y_scale
    y = np.asarray(y0, dtype=float)[None, :]
    u = U_drive[:1]
    r = _call_numpy(residual, y, y, u)
    if r.shape != (1, n_out):
        raise ValueError(
            f"residual returned shape {r.shape} for one row; solving the physics "
            "trajectory needs one component per output."
        )
    A_inv = np.linalg.inv(_jacobian_next(residual, y.copy(), y, u, r, h))
    Y = np.empty((n_steps, n_out))
    for n in range(n_steps):
        u = U_drive[n:n + 1]
        y = y - _call_numpy(residual, y, y, u) @ A_inv.T
        Y[n] = y[0]
    start = 0
    for _ in range(3):
        prev = np.vstack([np.asarray(y0, dtype=float)[None, :], Y[:-1]])
        r = _call_numpy(residual, Y, prev, U_drive)
        bad = ~np.all(np.abs(r) <= tol * (np.abs(Y) + y_scale), axis=1)
        bad[:start] = False
        if not bad.any():
            return Y
        start = int(np.argmax(bad))
        y = prev[start:start + 1].copy()
        for n in range(start, n_steps):
            try:
                y, A_inv = _newton_step(residual, y, U_drive[n:n + 1], A_inv, h,
                                        y_scale, tol, max_newton)
            except FloatingPointError as exc:
                raise FloatingPointError(f"{exc} at step {n}") from None
            Y[n] = y[0]
    if not np.all(np.isfinite(Y)):
        raise FloatingPointError("the residual's forward solve left the finite numbers")
    return Y
