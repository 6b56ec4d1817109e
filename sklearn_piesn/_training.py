"""Physics-informed training of the readout (dissertation Algorithm 1).

The readout starts from the ridge solution.  Each outer iteration regenerates
the collocation states ``X_f`` by a free run with the current ``W_out``, then
improves ``W_out`` (and, for PI-ESN-a, the self-adaptive weights) with ``X_f``
frozen.  The total loss is

- ``"fixed"`` weighting (eq. 31): ``L = lambda_d J_data + lambda_phy J_phy + R``;
- ``"adaptive"`` weighting (eq. 37):
  ``L = 1/2 exp(-s_d) J_data + 1/2 exp(-s_f) J_phy + s_d + s_f + R``,

with ``J_data = mean((Phi W^T - Y)^2)`` (eq. 22) and ``R = gamma ||W||^2 /
(N_t N_y)`` the ridge prior of the pretraining (eq. 23) at the weight it had
there.  ``R`` keeps a zero physics weight at exactly the ridge readout; it sits
outside the balance because inside it the adaptive weight ``1 / J_data``
(about 1e8 for a well-fitted ESN) would freeze ``W_out``.

For fixed ``W_out`` the adaptive loss is minimised in closed form by
``s_d = log(J_data / 2)`` and ``s_f = log(J_phy / 2)``; the Gauss-Newton
optimizer alternates this update with a Levenberg-Marquardt step on
``W_out``, which amounts to minimising ``log J_data + log J_phy``.  Left
alone, that objective gains as much from fitting the training data ever more
closely as from satisfying the physics, and readily overfits the data; so the
data variance is bounded below by the pretrained readout's ``J_data``
(``s_d >= log(J_data(W_ridge) / 2)``): under the bound the data term keeps a
fixed weight and only the physics can lower the loss further.

Every step is judged on the *regenerated* free run: a step that makes the
physics loss or the total loss worse, raises the free run's deviation from
the physics-solved trajectory (when the estimator has one, see
:meth:`TrainingProblem.deviation`), or gives anything non-finite, is rejected
(the damping grows, or the learning rate shrinks) and the best readout seen is
kept, so training never returns NaN weights.
"""

import time

import numpy as np
import torch
from scipy import linalg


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
    """Ridge-regularised data loss on the teacher-forced training rows."""

    def __init__(self, Phi, T, ridge, penalty_mask):
        self.Phi, self.T = Phi, T
        self.norm = T.size
        self.G = Phi.T @ Phi
        self.C = Phi.T @ T
        self.ridge = ridge
        self.pen = penalty_mask.astype(float)

    def mse(self, W):
        return float(np.mean((self.Phi @ W.T - self.T) ** 2))

    def penalty(self, W):
        return self.ridge * float(np.sum((W * self.pen) ** 2)) / self.norm


class TrainingProblem:
    """Everything the optimizers need: data, physics, collocation generator."""

    def __init__(self, data, physics, regenerate, weighting, lambda_data,
                 lambda_physics, s_init, data_floor=0.0, reference=None):
        self.data_floor = data_floor
        # (row mask, scaled outputs) of the physics-solved trajectory, or None
        self.reference = reference
        self.data = data
        self.physics = physics
        self.regenerate = regenerate  # W_out -> CollocationDesign
        self.weighting = weighting
        self.lambda_data = lambda_data
        self.lambda_physics = lambda_physics
        self.s_init = s_init
        self._recent = []  # the last two (W, result), newest first

    def evaluate(self, W):
        """Regenerate the free run for ``W``; return (design, J_data, J_phy, R).

        The last two results are kept: the estimator judges its starting
        readout against the ridge readout and the optimizer then starts from
        either, and a free run over thousands of collocation steps is the most
        expensive part of an iteration.
        """
        for W_seen, result in self._recent:
            if np.array_equal(W_seen, W):
                return result
        design = self.regenerate(W)
        r = self.physics.evaluate(design, W)
        j_phy = float(np.mean(r ** 2)) if r.size else 0.0
        result = design, self.data.mse(W), j_phy, self.data.penalty(W)
        self._recent = [(np.array(W, copy=True), result)] + self._recent[:1]
        return result

    def deviation(self, W):
        """Mean squared deviation of the free run from the reference trajectory.

        The reference is the physics-solved trajectory over the collocation
        inputs (zero residual at every step), so this is the physics error of
        the whole free run, phase drift included, which the one-step residual
        of ``J_phy`` barely sees.  NaN without a reference.
        """
        if self.reference is None:
            return np.nan
        mask, Y_ref = self.reference
        Y = self.evaluate(W)[0].outputs(W)[0]
        d = float(np.mean((Y[mask] - Y_ref) ** 2))
        return d if np.isfinite(d) else np.inf

    def no_worse(self, dev_new, dev):
        """Whether a step keeps the free run's deviation (when there is one)."""
        return self.reference is None or dev_new <= dev * (1 + 1e-12)

    def weights(self, j_data, j_phy):
        """Effective (lambda_data, lambda_physics) at the current losses."""
        if self.weighting == "fixed":
            return self.lambda_data, self.lambda_physics
        s_d, s_f = optimal_log_variances(j_data, j_phy, self.data_floor)
        return 0.5 * np.exp(-s_d), 0.5 * np.exp(-s_f)

    def objective(self, j_data, j_phy, penalty):
        """Total loss; adaptive: eq. 37 at the closed-form optimum of s."""
        if self.weighting == "fixed":
            return self.lambda_data * j_data + self.lambda_physics * j_phy + penalty
        s_opt = optimal_log_variances(j_data, j_phy, self.data_floor)
        return adaptive_loss(j_data, j_phy, *s_opt) + penalty


class History(dict):
    """Per-iteration training record; a dict of equal-length lists."""

    KEYS = ("iteration", "j_data", "j_physics", "penalty", "loss",
            "lambda_data", "lambda_physics", "s_d", "s_f", "accepted", "damping",
            "deviation", "time")

    def __init__(self):
        super().__init__({k: [] for k in self.KEYS})

    def add(self, **row):
        for k in self.KEYS:
            self[k].append(row.get(k, np.nan))


class _Reporter:
    def __init__(self, problem, history, t0, verbose, callback):
        self.problem, self.history, self.t0 = problem, history, t0
        self.verbose, self.callback = verbose, callback

    def __call__(self, it, W, j_data, j_phy, loss, s, accepted, damping, deviation):
        penalty = self.problem.data.penalty(W)
        s_pair = (optimal_log_variances(j_data, j_phy, self.problem.data_floor) if s is None
                  else (float(s[0]), float(s[1])))
        lam = self.problem.weights(j_data, j_phy) if s is None else (
            0.5 * np.exp(-s[0]), 0.5 * np.exp(-s[1]))
        self.history.add(
            iteration=it, j_data=j_data, j_physics=j_phy, penalty=penalty, loss=loss, lambda_data=lam[0], lambda_physics=lam[1],
            s_d=np.nan if self.problem.weighting == "fixed" else s_pair[0],
            s_f=np.nan if self.problem.weighting == "fixed" else s_pair[1],
            accepted=accepted, damping=damping, deviation=deviation,
            time=time.perf_counter() - self.t0,
        )
        if self.verbose:
            print(f"[PI-ESN] iter {it:4d}  J_data {j_data:10.3e}  J_phy {j_phy:10.3e}  "
                  f"loss {loss:11.4e}  {'accepted' if accepted else 'rejected'}")
        return bool(self.callback(self.history)) if self.callback is not None else False


def _check_initial(j_phy):
    if not np.isfinite(j_phy):
        raise FloatingPointError(
            "The physics residual is not finite on the free run of the pretrained "
            "ESN. Check that `residual` is defined (and guarded) for the outputs "
            "the network predicts, e.g. negative levels under a square root."
        )


# --------------------------------------------------------------- Gauss-Newton
def _gn_system(problem, design, W, w_d, w_p):
    """Matrix-free normal equations of one Levenberg-Marquardt step."""
    data, physics = problem.data, problem.physics
    r, A, B = physics.jacobians(design, W)
    n_res = max(r.size, 1)
    c_d = w_d / data.norm
    c_p = w_p / n_res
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
    grad = (c_d * (W @ data.G - data.C.T) + c_r * ridge_diag * W + c_p * vjp(r))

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
    base = c_d * data.G + c_r * np.diag(ridge_diag)

    def hess(V, mu):
        return c_d * (V @ data.G) + c_r * ridge_diag * V + c_p * vjp(jvp(V)) + mu * V

    def make_precond(mu):
        factors = [linalg.cho_factor(base + c_p * a2[i] * DtD + mu * np.eye(len(DtD)),
                                     check_finite=False) for i in range(len(a2))]

        def apply(R):
            return np.vstack([linalg.cho_solve(f, R[i], check_finite=False)
                              for i, f in enumerate(factors)])
        return apply

    scale = float(np.mean(np.diag(base)) + c_p * np.mean(a2) * np.mean(np.diag(DtD)))
    return grad, hess, make_precond, scale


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


def gauss_newton(problem, W0, *, max_iter, tol, damping, n_iter_no_change, verbose, callback):
    """Levenberg-Marquardt on ``W_out`` with frozen ``X_f`` per outer iteration."""
    t0 = time.perf_counter()
    history = History()
    report = _Reporter(problem, history, t0, verbose, callback)
    W = W0.copy()
    design, j_d, j_p, pen = problem.evaluate(W)
    _check_initial(j_p)
    dev = problem.deviation(W)
    loss = problem.objective(j_d, j_p, pen)
    report(0, W, j_d, j_p, loss, None, True, np.nan, dev)
    mu_rel = damping
    n_iter = 0
    rejected = 0
    system = None
    for it in range(1, max_iter + 1):
        n_iter = it
        if system is None:
            w_d, w_p = problem.weights(j_d, j_p)
            grad, hess, make_precond, scale = _gn_system(problem, design, W, w_d, w_p)
        system = (grad, hess, make_precond, scale)
        mu = mu_rel * scale
        step = _pcg(lambda V: hess(V, mu), -grad, make_precond(mu))
        W_new = W + step
        accepted = False
        if np.all(np.isfinite(W_new)):
            design_new, j_d_new, j_p_new, pen_new = problem.evaluate(W_new)
            loss_new = problem.objective(j_d_new, j_p_new, pen_new)
            dev_new = problem.deviation(W_new)
            accepted = (np.isfinite(loss_new) and np.isfinite(j_p_new)
                        and loss_new < loss and j_p_new <= j_p
                        and problem.no_worse(dev_new, dev))
        if accepted:
            improvement = loss - loss_new
            W, design, j_d, j_p, loss, dev = W_new, design_new, j_d_new, j_p_new, loss_new, dev_new
            mu_rel = max(mu_rel / 3.0, 1e-9)
            system = None
            rejected = 0
        else:
            mu_rel *= 4.0
            rejected += 1
        stop = report(it, W, j_d, j_p, loss, None, accepted, mu_rel, dev)
        if stop:
            break
        if accepted and improvement <= tol * max(1.0, abs(loss)):
            break
        if rejected >= n_iter_no_change or mu_rel > 1e8:
            break
    return W, None, history, n_iter


# ------------------------------------------------------- first-order (torch)
def first_order(problem, W0, *, optimizer, max_iter, inner_iter, learning_rate, tol,
                n_iter_no_change, verbose, callback):
    """Adam or L-BFGS on the frozen-state loss, as in the dissertation."""
    t0 = time.perf_counter()
    history = History()
    report = _Reporter(problem, history, t0, verbose, callback)
    physics, data = problem.physics, problem.data
    dev, dt = physics.device, physics.dtype
    Phi_t = torch.as_tensor(data.Phi, dtype=dt, device=dev)
    T_t = torch.as_tensor(data.T, dtype=dt, device=dev)
    pen_t = torch.as_tensor(data.pen, dtype=dt, device=dev)
    adaptive = problem.weighting == "adaptive"

    def total(W_t, design_t, s_t):
        j_d = ((Phi_t @ W_t.T - T_t) ** 2).mean()
        j_p = physics.torch_loss(design_t, W_t)
        pen = data.ridge * ((W_t * pen_t) ** 2).sum() / data.norm
        if adaptive:
            return adaptive_loss(j_d, j_p, s_t[0], s_t[1]) + pen
        return problem.lambda_data * j_d + problem.lambda_physics * j_p + pen

    def loss_value(j_d, j_p, pen, s):
        if adaptive:
            return adaptive_loss(j_d, j_p, float(s[0]), float(s[1])) + pen
        return problem.objective(j_d, j_p, pen)

    W = W0.copy()
    s = np.array(problem.s_init, dtype=float)
    design, j_d, j_p, pen = problem.evaluate(W)
    _check_initial(j_p)
    stray = problem.deviation(W)
    best = (W.copy(), s.copy(), design, j_d, j_p, loss_value(j_d, j_p, pen, s))
    report(0, W, j_d, j_p, best[5], s if adaptive else None, True, learning_rate, stray)
    lr = learning_rate
    n_iter = 0
    rejected = 0
    for it in range(1, max_iter + 1):
        n_iter = it
        W_t = torch.as_tensor(W, dtype=dt, device=dev).clone().requires_grad_(True)
        s_t = torch.as_tensor(s, dtype=dt, device=dev).clone().requires_grad_(adaptive)
        params = [W_t, s_t] if adaptive else [W_t]
        design_t = physics.to_torch(design)
        if optimizer == "adam":
            opt = torch.optim.Adam(params, lr=lr)
            for _ in range(inner_iter):
                opt.zero_grad()
                L = total(W_t, design_t, s_t)
                L.backward()
                opt.step()
        else:
            opt = torch.optim.LBFGS(params, lr=lr, max_iter=inner_iter,
                                    line_search_fn="strong_wolfe",
                                    tolerance_grad=1e-12, tolerance_change=1e-14)

            def closure():
                opt.zero_grad()
                L = total(W_t, design_t, s_t)
                L.backward()
                return L
            opt.step(closure)
        W_new = W_t.detach().cpu().numpy()
        s_new = s_t.detach().cpu().numpy()
        accepted = False
        if np.all(np.isfinite(W_new)) and np.all(np.isfinite(s_new)):
            design_new, j_d_new, j_p_new, pen_new = problem.evaluate(W_new)
            loss_new = loss_value(j_d_new, j_p_new, pen_new, s_new)
            stray_new = problem.deviation(W_new)
            accepted = bool(np.isfinite(loss_new) and np.isfinite(j_p_new)
                            and j_p_new <= best[4] * (1 + 1e-12)
                            and (adaptive or loss_new <= best[5])
                            and problem.no_worse(stray_new, stray))
        if accepted:
            improvement = best[5] - loss_new
            W, s, design, j_d, j_p, stray = W_new, s_new, design_new, j_d_new, j_p_new, stray_new
            best = (W.copy(), s.copy(), design, j_d, j_p, loss_new)
            rejected = 0
        else:
            W, s, design, j_d, j_p = best[0].copy(), best[1].copy(), best[2], best[3], best[4]
            lr *= 0.5
            rejected += 1
        stop = report(it, W, j_d, j_p, best[5], s if adaptive else None, accepted, lr, stray)
        if stop:
            break
        if accepted and abs(improvement) <= tol * max(1.0, abs(best[5])):
            break
        if rejected >= n_iter_no_change or lr < learning_rate * 1e-6:
            break
    return best[0], (best[1] if adaptive else None), history, n_iter
