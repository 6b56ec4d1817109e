"""Refinement of the readout by the physics loss (dissertation Algorithm 1).

Each outer iteration regenerates the collocation states ``X_f`` by a free run
with the current ``W_out``, then proposes a new ``W_out`` (and, for PI-ESN-a
with a gradient optimizer, new self-adaptive weights) with ``X_f`` frozen.  The
total loss is

- ``"fixed"`` weighting (eq. 31): ``L = lambda_d J_data + lambda_phy J_phy + R``;
- ``"adaptive"`` weighting (eq. 37):
  ``L = 1/2 exp(-s_d) J_data + 1/2 exp(-s_f) J_phy + s_d + s_f + R``,

with ``J_data`` the mean squared error of the measured outputs on the
teacher-forced training rows (eq. 22) and ``R = gamma ||W||^2 / (N_t N_y)``
the ridge prior of the pretraining (eq. 23) at the weight it had there.  ``R``
keeps a zero physics weight at exactly the ridge readout; it sits outside the
balance because inside it the adaptive weight ``1 / J_data`` (about 1e8 for a
well-fitted ESN) would freeze ``W_out``.

For fixed ``W_out`` the adaptive loss is minimised in closed form by
``s_d = log(J_data / 2)`` and ``s_f = log(J_phy / 2)``.  The Gauss-Newton step
alternates this update with a Levenberg-Marquardt step on ``W_out``, which
amounts to minimising ``log J_data + log J_phy``; the data variance is bounded
below by the pretrained readout's ``J_data`` so that the step cannot gain by
overfitting the training data.  The gradient steps (Adam, L-BFGS) train
``s`` with ``W_out`` as the dissertation does, from ``s_init``.

**One outer loop, one acceptance rule.**  Whatever the step, the proposal is
judged on the regenerated free run, and accepted only if

1. everything is finite;
2. the total loss (eq. 31, or eq. 37 at its closed-form ``s``) decreases;
3. the physics loss ``J_phy`` does not increase;
4. the collocation free run does not stray further from the physics-solved
   trajectory (when there is one), a multi-step physics error that also sees
   phase drift;
5. the free run over the held-out end of the measured training record, from
   the history before it, does not get worse (measured data: the physics can
   be wrong).

A rejected proposal leaves the readout unchanged and tightens the step (more
damping, a smaller learning rate); ``n_iter_no_change`` rejections in a row
stop the loop.  So refinement can only improve on its start by all five
measures at once, and never returns NaN weights.
"""

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from ._physics import CollocationDesign

__all__ = ["adaptive_loss", "optimal_log_variances", "DataTerm", "CollocationRunner",
           "HeldOutCheck", "TrainingProblem", "GaussNewtonStep", "GradientStep", "refine",
           "HISTORY_KEYS"]


def adaptive_loss(j_data, j_phy, s_d, s_f):
    """Eq. 37: ``1/2 exp(-s_d) J_data + 1/2 exp(-s_f) J_phy + s_d + s_f``.

    Works on floats (numpy) and torch tensors alike.
    """
    exp = np.exp if isinstance(s_d, (float, np.floating)) else type(s_d).exp
    return 0.5 * exp(-s_d) * j_data + 0.5 * exp(-s_f) * j_phy + s_d + s_f


def optimal_log_variances(j_data, j_phy, data_floor=0.0):
    """Closed-form minimiser of :func:`adaptive_loss` for fixed losses.

    ``d/ds (1/2 exp(-s) J + s) = 0`` gives ``s = log(J / 2)``, where the loss
    weights ``1/2 exp(-s)`` become ``1 / J``.  With ``data_floor`` the data
    variance is bounded below, ``s_d >= log(data_floor / 2)``, and the bound is
    the minimiser whenever ``J_data`` lies under it.
    """
    tiny = np.finfo(float).tiny
    return (float(np.log(max(j_data, data_floor, tiny) / 2)),
            float(np.log(max(j_phy, tiny) / 2)))


class DataTerm:
    """Ridge-regularised data loss on the teacher-forced training rows.

    Only the measured outputs (``measured``) count in ``J_data``; the rows of
    ``W_out`` of unmeasured states are shaped by the physics and the ridge
    prior alone.
    """

    def __init__(self, Phi, T, ridge, penalty_mask, measured):
        self.Phi, self.T = Phi, T
        self.measured = np.asarray(measured, dtype=bool)
        self.norm = T.shape[0] * int(self.measured.sum())
        self.G = Phi.T @ Phi
        self.C = Phi.T @ T
        self.ridge = ridge
        self.pen = penalty_mask.astype(float)

    def mse(self, W):
        E = (self.Phi @ W.T - self.T)[:, self.measured]
        return float(np.mean(E ** 2))

    def penalty(self, W):
        return self.ridge * float(np.sum((W * self.pen) ** 2)) / self.norm


class CollocationRunner:
    """Free runs over the collocation segments, as a :class:`CollocationDesign`."""

    def __init__(self, network, segments):
        self.network = network
        self.segments = segments

    def design(self, W_out):
        Phis, prevs, ymeas, us, masks = [], [], [], [], []
        offset = 0
        for seg in self.segments:
            X, _ = self.network.free_run(seg.U_s, seg.x0, seg.y0, W_out)
            n = len(seg.U_s)
            Phis.append(self.network.features(X, seg.U_s))
            prev = np.arange(offset - 1, offset + n - 1)
            prev[0] = -1
            prevs.append(prev)
            ym = np.zeros((n, len(seg.y0)))
            ym[0] = seg.y0
            ymeas.append(ym)
            us.append(seg.drive)
            m = np.ones(n, dtype=bool)
            m[0] = seg.u_before is not None
            masks.append(m)
            offset += n
        return CollocationDesign(np.vstack(Phis), np.concatenate(prevs), np.vstack(ymeas),
                                 np.vstack(us), np.concatenate(masks))

    def outputs(self, W_out):
        """Scaled free-run outputs of every segment, stacked."""
        return np.vstack([self.network.free_run(s.U_s, s.x0, s.y0, W_out)[1]
                          for s in self.segments])


@dataclass(frozen=True)
class HeldOutRun:
    """A readout's free run over a held-out stretch and its probe.

    Attributes
    ----------
    stretch_error : float
        Mean squared error of the measured outputs over the stretch (scaled).
    error : float
        ``stretch_error`` charged for every output's distance outside the
        envelope along the stretch and the probe:
        ``(SSE + sum d^2) / (n_steps n_measured)``, the penalty of
        :mod:`sklearn_piesn._free_run`.
    deviation : float
        Mean squared deviation from the physics-solved reference over the
        steps it covers (NaN without one).
    max_excess : float
        Largest excursion outside the envelope, in spans.
    restart_from : tuple of ndarray or None
        Reservoir state and fed-back output where the restarted probe
        segments begin (:meth:`HeldOutCheck.restart_excess`); None for a run
        without the probe or a check without restarts.
    """

    stretch_error: float
    error: float
    deviation: float
    max_excess: float
    restart_from: object = None


@dataclass(frozen=True)
class HeldOutCheck:
    """The free run over a held-out measured stretch, from the history before it.

    Attributes
    ----------
    network : Network
    U_history, Y_history : ndarray
        Scaled inputs and outputs (unmeasured columns arbitrary) of the
        history; the network's warm-up over it (see :meth:`Network.warm_up`)
        gives the state the free run starts from.
    U_held_out, Y_held_out : ndarray
        Scaled inputs and measured outputs (all network columns; unmeasured
        ones ignored) of the held-out stretch.
    U_probe : ndarray
        Scaled inputs over which the free run continues after the stretch,
        checked against the envelope.
    lo, hi : ndarray of shape (n_outputs,)
        The envelope of every network output, scaled.
    reference : ndarray or None
        Scaled physics-solved trajectory over the first steps of the stretch
        and the probe.
    U_restarts : ndarray of shape (n_steps, n_segments, n_inputs) or None
        Scaled probe segments, each run from the state after the stretch and
        the first ``restart_at`` rows of ``U_probe``
        (:func:`~sklearn_piesn._free_run._probe_segments`).
    restart_at : int
        Where in ``U_probe`` the restarts begin (after the collocation inputs).
    """

    network: object
    U_history: np.ndarray
    Y_history: np.ndarray
    U_held_out: np.ndarray
    Y_held_out: np.ndarray
    U_probe: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    reference: object = None
    U_restarts: object = None
    restart_at: int = 0
    # the warm-up, once: with every output measured it does not depend on the
    # readout (teacher forcing), so every candidate's run starts from it
    _warm: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def _start(self, W_out):
        """State after the history: readout-independent when all is measured."""
        net = self.network
        if net.all_measured:
            if "start" not in self._warm:
                self._warm["start"] = net.warm_up(self.U_history, self.Y_history, W_out)
            return self._warm["start"]
        return net.warm_up(self.U_history, self.Y_history, W_out)

    def run(self, W_out, with_probe=True):
        """The :class:`HeldOutRun` of a readout (the probe skipped on request)."""
        x, y = self._start(W_out)
        X, Y = self.network.free_run(self._inputs(with_probe), x, y, W_out)
        restart_from = None
        if with_probe and self.U_restarts is not None:
            k = len(self.U_held_out) + self.restart_at - 1
            restart_from = (X[k], Y[k]) if k >= 0 else (x, y)
        return self._scored(Y, with_probe, restart_from)

    def restart_excess(self, W_out, run):
        """Largest excursion (in spans) of each restarted probe segment's free run.

        Every segment of :attr:`U_restarts` starts from the state that
        ``run`` (the readout's :meth:`run` with its probe) reached after the
        stretch and the first :attr:`restart_at` probe rows; the segments run
        one after another (stepped together as one matrix-matrix product,
        BLAS threads it, and on busy cores that took many times as long).
        ``inf`` where a run is not finite.

        Returns
        -------
        excess : ndarray of shape (n_segments,)
        """
        if run.restart_from is None or self.U_restarts.shape[1] == 0:
            return np.zeros(0)
        x, y = run.restart_from
        excess = []
        for k in range(self.U_restarts.shape[1]):
            _, Y = self.network.free_run(self.U_restarts[:, k], x, y, W_out)
            with np.errstate(all="ignore"):
                outside = np.maximum(np.maximum(self.lo - Y, Y - self.hi), 0.0)
                excess.append(float(np.max(outside / (self.hi - self.lo))))
        excess = np.array(excess)
        return np.where(np.isfinite(excess), excess, np.inf)

    def _inputs(self, with_probe):
        return (np.concatenate([self.U_held_out, self.U_probe]) if with_probe
                else self.U_held_out)

    def _scored(self, Y, with_probe, restart_from=None):
        """The :class:`HeldOutRun` of a free run's outputs ``Y`` over the stretch (and probe)."""
        n = len(self.U_held_out)
        m = self.network.measured
        with np.errstate(all="ignore"):
            sq = (Y[:n, m] - self.Y_held_out[:, m]) ** 2
            stretch = float(np.mean(sq))
            outside = np.maximum(np.maximum(self.lo - Y, Y - self.hi), 0.0)
            error = (float(np.sum(sq)) + float(np.sum(outside ** 2))) / sq.size
            excess = float(np.max(outside / (self.hi - self.lo)))
            dev = np.nan
            if self.reference is not None and with_probe:
                k = min(len(self.reference), len(Y))
                dev = float(np.mean((Y[:k] - self.reference[:k]) ** 2))
        fin = lambda v: v if np.isfinite(v) else np.inf  # noqa: E731
        return HeldOutRun(fin(stretch), fin(error), dev if np.isnan(dev) else fin(dev),
                          fin(excess), restart_from)

    def error(self, W_out, with_probe=True):
        """The penalised held-out error of a readout (see :class:`HeldOutRun`)."""
        run = self.run(W_out, with_probe)
        return run.error if with_probe else run.stretch_error


@dataclass(frozen=True)
class Evaluation:
    """A readout judged on its regenerated free run."""

    design: CollocationDesign
    j_data: float
    j_phy: float
    penalty: float


class TrainingProblem:
    """The refinement problem: data, physics, free runs and the checks.

    Parameters
    ----------
    data : DataTerm
    physics : PhysicsLoss
    collocation : CollocationRunner
    weighting : {"adaptive", "fixed"}
    lambda_data, lambda_physics : float
    s_init : tuple of float
    data_floor : float
        Lower bound of the data variance of the closed-form adaptive weights.
    reference : ndarray or None
        Scaled physics-solved trajectory over the collocation segments
        (stacked as :meth:`CollocationRunner.outputs`), or None.
    held_out : HeldOutCheck or None
    held_out_gates : bool, default=True
        Whether a step that raises the held-out error is rejected; False
        only records the error (early stopping chooses on it afterwards).
    """

    def __init__(self, data, physics, collocation, weighting, lambda_data, lambda_physics,
                 s_init, data_floor=0.0, reference=None, held_out=None, held_out_gates=True):
        self.data = data
        self.physics = physics
        self.collocation = collocation
        self.weighting = weighting
        self.lambda_data = lambda_data
        self.lambda_physics = lambda_physics
        self.s_init = s_init
        self.data_floor = data_floor
        self.reference = reference
        self.held_out = held_out
        self.held_out_gates = held_out_gates
        self._recent = []  # the last two (W, Evaluation), newest first

    def evaluate(self, W):
        """Regenerate the free run for ``W`` and evaluate the losses (cached x2)."""
        for W_seen, result in self._recent:
            if np.array_equal(W_seen, W):
                return result
        design = self.collocation.design(W)
        r = self.physics.evaluate(design, W)
        j_phy = float(np.mean(r ** 2)) if r.size else 0.0
        result = Evaluation(design, self.data.mse(W), j_phy, self.data.penalty(W))
        self._recent = [(np.array(W, copy=True), result)] + self._recent[:1]
        return result

    def deviation(self, W):
        """Mean squared deviation of the collocation free run from the reference."""
        if self.reference is None:
            return np.nan
        Y, _ = self.evaluate(W).design.outputs(W)
        d = float(np.mean((Y - self.reference) ** 2))
        return d if np.isfinite(d) else np.inf

    def held_out_error(self, W):
        return np.nan if self.held_out is None else self.held_out.error(W)

    def weights(self, j_data, j_phy):
        """Effective (lambda_data, lambda_physics) at the current losses."""
        if self.weighting == "fixed":
            return self.lambda_data, self.lambda_physics
        s_d, s_f = optimal_log_variances(j_data, j_phy, self.data_floor)
        return 0.5 * np.exp(-s_d), 0.5 * np.exp(-s_f)

    def objective(self, ev):
        """Total loss; adaptive: eq. 37 at the closed-form optimum of s."""
        if self.weighting == "fixed":
            return self.lambda_data * ev.j_data + self.lambda_physics * ev.j_phy + ev.penalty
        s_opt = optimal_log_variances(ev.j_data, ev.j_phy, self.data_floor)
        return adaptive_loss(ev.j_data, ev.j_phy, *s_opt) + ev.penalty


# ------------------------------------------------------------------- steps
def _gn_system(problem, design, W, w_d, w_p):
    """Matrix-free normal equations of one Levenberg-Marquardt step."""
    data, physics = problem.data, problem.physics
    r, A, B = physics.jacobians(design, W)
    n_res = max(r.size, 1)
    c_d = w_d / data.norm
    c_p = w_p / n_res
    m = data.measured.astype(float)[:, None]
    Phi, prev = design.Phi, design.prev
    has_prev = prev >= 0
    src = np.nonzero(has_prev)[0]
    dst = prev[has_prev]

    def jvp(V):
        dY = Phi @ V.T
        dY_prev = np.zeros_like(dY)
        dY_prev[src] = dY[dst]
        return np.einsum("nki,ni->nk", A, dY) + np.einsum("nki,ni->nk", B, dY_prev)

    def vjp(g):
        gY = np.einsum("nki,nk->ni", A, g)
        gY[dst] += np.einsum("nki,nk->ni", B[src], g[src])
        return gY.T @ Phi

    c_r = 1.0 / data.norm
    ridge_diag = data.ridge * data.pen
    grad = (c_d * m * (W @ data.G - data.C.T) + c_r * ridge_diag * W + c_p * vjp(r))

    # Preconditioner: the exact data block plus the physics block of an
    # explicit scheme with unit diagonal sensitivities, r ~ a (y[n] - y[n-1]).
    D = Phi.copy()
    D[src] -= Phi[dst]
    D[~design.mask] = 0.0
    DtD = D.T @ D
    k = A.shape[1]
    a2 = np.einsum("nki,nki->i", A, A) / max(design.n_rows, 1)
    if k == A.shape[2]:
        a2 = np.mean(np.einsum("nii->ni", A) ** 2, axis=0) * design.mask.size / max(design.n_rows, 1)

    def hess(V, mu):
        return (c_d * m * (V @ data.G) + c_r * ridge_diag * V + c_p * vjp(jvp(V)) + mu * V)

    def make_precond(mu):
        eye = np.eye(len(DtD))
        factors = [linalg.cho_factor(c_d * m[i, 0] * data.G + c_r * np.diag(ridge_diag)
                                     + c_p * a2[i] * DtD + mu * eye, check_finite=False)
                   for i in range(len(a2))]

        def apply(R):
            return np.vstack([linalg.cho_solve(f, R[i], check_finite=False)
                              for i, f in enumerate(factors)])
        return apply

    scale = float(c_d * np.mean(m) * np.mean(np.diag(data.G)) + c_r * np.mean(ridge_diag)
                  + c_p * np.mean(a2) * np.mean(np.diag(DtD)))
    return grad, hess, make_precond, max(scale, np.finfo(float).tiny)


def _pcg(hess_mu, rhs, precond, tol=1e-6, maxiter=60):
    x = np.zeros_like(rhs)
    res = rhs.copy()
    z = precond(res)
    p = z.copy()
    rz = np.vdot(res, z)
    bnorm = np.linalg.norm(rhs)
    if bnorm == 0:
        return x
    for _ in range(maxiter):
        Ap = hess_mu(p)
        pAp = np.vdot(p, Ap)
        if pAp <= 0:
            break
        alpha = rz / pAp
        x += alpha * p
        res -= alpha * Ap
        if np.linalg.norm(res) <= tol * bnorm:
            break
        z = precond(res)
        rz_new = np.vdot(res, z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x


class GaussNewtonStep:
    """Levenberg-Marquardt proposals on ``W_out`` with frozen ``X_f``.

    ``s`` follows its closed-form optimum, so ``s_init`` plays no part.
    ``control`` is the relative damping (recorded in the history): divided
    by 3 after an accepted step, multiplied by 4 after a rejected one.
    """

    adaptive_s = False

    def __init__(self, damping):
        self.control = damping
        self._system = None

    def propose(self, problem, W, s, ev):
        if self._system is None:
            w_d, w_p = problem.weights(ev.j_data, ev.j_phy)
            self._system = _gn_system(problem, ev.design, W, w_d, w_p)
        grad, hess, make_precond, scale = self._system
        mu = self.control * scale
        return W + _pcg(lambda V: hess(V, mu), -grad, make_precond(mu)), s

    def accepted(self):
        self.control = max(self.control / 3.0, 1e-9)
        self._system = None

    def rejected(self):
        self.control *= 4.0

    @property
    def exhausted(self):
        return self.control > 1e8


class GradientStep:
    """Adam or L-BFGS on the frozen-state loss, as in the dissertation.

    ``control`` is the learning rate (recorded in the history), halved after
    a rejected step.
    """

    def __init__(self, optimizer, learning_rate, inner_iter, adaptive):
        self.optimizer = optimizer
        self.lr0 = self.control = learning_rate
        self.inner_iter = inner_iter
        self.adaptive_s = adaptive

    def propose(self, problem, W, s, ev):
        import torch

        physics, data = problem.physics, problem.data
        dev, dt = physics.device, physics.dtype
        Phi_t = torch.as_tensor(data.Phi, dtype=dt, device=dev)
        T_t = torch.as_tensor(data.T, dtype=dt, device=dev)
        pen_t = torch.as_tensor(data.pen, dtype=dt, device=dev)
        meas = torch.as_tensor(data.measured, device=dev)
        W_t = torch.as_tensor(W, dtype=dt, device=dev).clone().requires_grad_(True)
        s_t = torch.as_tensor(s, dtype=dt, device=dev).clone().requires_grad_(self.adaptive_s)
        params = [W_t, s_t] if self.adaptive_s else [W_t]
        design_t = physics.to_torch(ev.design)

        def total():
            j_d = ((Phi_t @ W_t.T - T_t)[:, meas] ** 2).mean()
            j_p = physics.torch_loss(design_t, W_t)
            pen = data.ridge * ((W_t * pen_t) ** 2).sum() / data.norm
            if self.adaptive_s:
                return adaptive_loss(j_d, j_p, s_t[0], s_t[1]) + pen
            return problem.lambda_data * j_d + problem.lambda_physics * j_p + pen

        if self.optimizer == "adam":
            opt = torch.optim.Adam(params, lr=self.control)
            for _ in range(self.inner_iter):
                opt.zero_grad()
                total().backward()
                opt.step()
        else:
            opt = torch.optim.LBFGS(params, lr=self.control, max_iter=self.inner_iter,
                                    line_search_fn="strong_wolfe",
                                    tolerance_grad=1e-12, tolerance_change=1e-14)

            def closure():
                opt.zero_grad()
                L = total()
                L.backward()
                return L
            opt.step(closure)
        return W_t.detach().cpu().numpy(), s_t.detach().cpu().numpy()

    def accepted(self):
        pass

    def rejected(self):
        self.control *= 0.5

    @property
    def exhausted(self):
        return self.control < self.lr0 * 1e-6


#: Keys of the refinement history, every one recorded at every iteration.
HISTORY_KEYS = ("iteration", "j_data", "j_physics", "penalty", "loss", "lambda_data",
                "lambda_physics", "s_d", "s_f", "accepted", "step_control", "deviation",
                "held_out_error", "time")


@dataclass
class Refinement:
    """The result of :func:`refine`."""

    W: np.ndarray
    s: object
    history: dict
    n_iter: int


def refine(problem, W0, step, *, max_iter, tol, n_iter_no_change, verbose=False,
           callback=None):
    """Run the outer loop of Algorithm 1 from ``W0`` with proposals from ``step``.

    Returns
    -------
    Refinement
        The best readout (the start if nothing was accepted), the adaptive
        weights the gradient step trained (None otherwise), the history (one
        row per iteration, row 0 the start) and the number of iterations.
    """
    t0 = time.perf_counter()
    history = {k: [] for k in HISTORY_KEYS}
    W = np.array(W0, copy=True)
    s = np.array(problem.s_init, dtype=float)
    ev = problem.evaluate(W)
    if not np.isfinite(ev.j_phy):
        raise FloatingPointError(
            "The physics residual is not finite on the free run of the starting "
            "readout. Check that `residual` is defined (and guarded) for the outputs "
            "the network predicts, e.g. negative levels under a square root."
        )
    loss = problem.objective(ev)
    dev = problem.deviation(W)
    held = problem.held_out_error(W)

    def record(it, accepted):
        s_pair = (tuple(float(v) for v in s) if step.adaptive_s
                  else optimal_log_variances(ev.j_data, ev.j_phy, problem.data_floor))
        lam = ((0.5 * np.exp(-s_pair[0]), 0.5 * np.exp(-s_pair[1])) if step.adaptive_s
               else problem.weights(ev.j_data, ev.j_phy))
        fixed = problem.weighting == "fixed"
        row = dict(iteration=it, j_data=ev.j_data, j_physics=ev.j_phy, penalty=ev.penalty,
                   loss=loss, lambda_data=lam[0], lambda_physics=lam[1],
                   s_d=np.nan if fixed else s_pair[0], s_f=np.nan if fixed else s_pair[1],
                   accepted=accepted, step_control=step.control, deviation=dev,
                   held_out_error=held, time=time.perf_counter() - t0)
        for k in HISTORY_KEYS:
            history[k].append(row[k])
        if verbose:
            print(f"[PI-ESN] iter {it:4d}  J_data {ev.j_data:10.3e}  J_phy {ev.j_phy:10.3e}  "
                  f"loss {loss:11.4e}  {'accepted' if accepted else 'rejected'}")
        return bool(callback(history)) if callback is not None else False

    if record(0, True):
        return Refinement(W, s if step.adaptive_s else None, history, 0)
    n_iter, rejected = 0, 0
    for it in range(1, max_iter + 1):
        n_iter = it
        W_new, s_new = step.propose(problem, W, s, ev)
        accepted = False
        if np.all(np.isfinite(W_new)) and np.all(np.isfinite(s_new)):
            ev_new = problem.evaluate(W_new)
            loss_new = problem.objective(ev_new)
            accepted = bool(np.isfinite(loss_new) and np.isfinite(ev_new.j_phy)
                            and loss_new < loss and ev_new.j_phy <= ev.j_phy * (1 + 1e-12))
            if accepted and problem.reference is not None:
                dev_new = problem.deviation(W_new)
                accepted = dev_new <= dev * (1 + 1e-12)
            if accepted and problem.held_out is not None and problem.held_out_gates:
                held_new = problem.held_out_error(W_new)
                accepted = held_new <= held * (1 + 1e-12)
        if accepted:
            improvement = loss - loss_new
            W, s, ev, loss = W_new, s_new, ev_new, loss_new
            dev = problem.deviation(W)
            held = problem.held_out_error(W)
            step.accepted()
            rejected = 0
        else:
            step.rejected()
            rejected += 1
        if record(it, accepted):
            break
        if accepted and improvement <= tol * max(1.0, abs(loss)):
            break
        if rejected >= n_iter_no_change or step.exhausted:
            break
    return Refinement(W, s if step.adaptive_s else None, history, n_iter)
