"""Physical parameters and unmeasured states estimated from the measured record.

Grey-box identification by **multiple shooting** (Bock and Plitt 1984): the
training record is cut into windows of ``L`` steps; each window ``k`` starts
from its own full state ``s_k`` (measured and unmeasured components) and is
solved forward with the physics (:mod:`sklearn_piesn._rollout`).  The unknowns
``z = (theta, s_1, ..., s_K)`` (the residual's trainable parameters in their
unconstrained coordinates, and the window states) minimise

.. math::

    \\sum_k \\sum_{t} \\Big\\| \\frac{C x_k(t; s_k, \\theta) - y(a_k + t)}
                            {\\sigma_y} \\Big\\|^2
    + \\sum_k \\Big\\| \\frac{x_k(L; s_k, \\theta) - s_{k+1}}{\\sigma_c} \\Big\\|^2

where ``C`` picks the measured states, ``sigma_y`` is the measurement noise
(estimated from the data, per output) and ``sigma_c`` a tighter tolerance on
the continuity of consecutive windows.  Why this method:

- it is an *output-error* fit: the measurement noise enters only the first
  sum, so noisy data do not bias the parameters as they bias a one-step
  (equation-error) fit, whose regressors are noisy too;
- short windows keep the problem well conditioned where a single shooting
  over the whole record is not (an oscillator's phase drifts, an unstable
  mode grows);
- the window states reconstruct the unmeasured states along the record, so
  parameters are estimated together with the hidden states, the classic
  grey-box problem (the hidden states need no initial values from the user);
- Levenberg-Marquardt on a few dozen unknowns converges in a few iterations.

When every state is measured, a one-step equation-error fit (one batched
residual evaluation per iteration) gives the starting parameters.

The Jacobian comes from forward-mode differentiation of the batched rollout:
one pass with every window's states perturbed at once (the windows are
independent, so window ``k``'s trajectory depends only on ``s_k``), and one
pass per parameter.  At the optimum, ``sigma^2 (J^T J)^{-1}`` gives the
parameters' standard errors, and a near-singular ``J`` names the parameters
the data cannot determine.
"""

import copy
import numbers
import warnings
from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import numpy as np

from .physics._shooting import ShootingRecord, _Problem, parameter_batches, parameter_steps
from .exceptions import IdentifiabilityWarning
from ._warn import user_stacklevel

__all__ = ["ParameterEstimate", "PhysicsEstimate", "IdentifiabilityWarning",
           "trainable_parameters", "estimate_physics", "noise_level"]


class ParameterEstimate(NamedTuple):
    """A fitted physical parameter.

    Attributes
    ----------
    value : float or ndarray
        The estimate, in physical units.
    std_error : float or ndarray
        Its standard error from the Gauss-Newton covariance at the optimum
        (NaN when the data do not determine it).
    initial : float or ndarray
        The value the residual started from.
    """

    value: object
    std_error: object
    initial: object


@dataclass
class PhysicsEstimate:
    """What the estimation found.

    Attributes
    ----------
    residual : callable
        The residual with the estimated parameters (a fitted copy of a module;
        the residual itself when nothing was estimated).
    parameters : dict of str to ParameterEstimate
    states : list of ndarray of shape (n_steps, n_states)
        The reconstructed full state along each training sequence (physical
        units): the window trajectories, measured components included
        (smoothed by the physics).
    noise_std : ndarray of shape (n_observed,)
        Estimated measurement noise of each measured output.
    n_iter : int
        Levenberg-Marquardt iterations.
    unidentified : tuple of str
        Parameters the data do not determine.
    """

    residual: object
    parameters: dict
    states: list
    noise_std: np.ndarray
    n_iter: int = 0
    unidentified: tuple = field(default_factory=tuple)


def trainable_parameters(residual):
    """``[(name, parameter)]`` of a module residual that require gradients."""
    named = getattr(residual, "named_parameters", None)
    if named is None:
        return []
    return [(n, p) for n, p in named() if p.requires_grad]


#: The noise floor of :func:`noise_level`, as a fraction of each output's span:
#: below it, noise is indistinguishable from the physics' own discretisation
#: error on noise-free data.
NOISE_FLOOR = 1e-3


def noise_level(Y, span, saturated=None):
    """Measurement noise per column from second differences, floored.

    For a signal smooth on the sampling scale, ``y[n+1] - 2 y[n] + y[n-1]``
    is dominated by white noise of variance ``6 sigma^2``; a robust scale (the
    median absolute deviation) ignores the input steps.  The floor,
    ``1e-3`` of the span, stands for the physics' own discretisation error
    on noise-free data.  ``saturated`` (bool, ``Y``'s shape) marks readings
    at a sensor's bound, which carry no noise: differences touching one are
    left out.
    """
    floor = NOISE_FLOOR * span
    if len(Y) < 5:
        return floor
    d2 = Y[2:] - 2 * Y[1:-1] + Y[:-2]
    if saturated is not None:
        touched = saturated[2:] | saturated[1:-1] | saturated[:-2]
        # a column saturated throughout has nothing to measure its noise by
        d2 = np.where(np.all(touched, axis=0), 0.0, np.where(touched, np.nan, d2))
    # the median of the differences left (nanmedian: the median where none is left out)
    mad = np.nanmedian(np.abs(d2 - np.nanmedian(d2, axis=0)), axis=0) * 1.4826
    return np.maximum(mad / np.sqrt(6.0), floor)


#: Floats per parameter of the equation-error start's batch, in units of the
#: transitions' states: the two states broadcast, the residuals and the
#: plant's temporaries (6.5 measured with tracemalloc on the four-tank with
#: its error term).
_COPIES = 8


def _batched_residuals(f, Xn, X, U, P):
    """``f`` at ``P`` copies of the transitions, as one plant per parameter gets them.

    Full copies of the states, not broadcast views: a broadcast operand
    takes another path through the matrix product, whose rounding differs.
    """
    return f(np.broadcast_to(Xn, (P,) + Xn.shape).copy(),
             np.broadcast_to(X, (P,) + X.shape).copy(), U)


def _equation_error_start(problem, sequences, theta0, max_iter=20):
    """Gauss-Newton on the one-step residual over measured transitions.

    A transition from or to a saturated reading measures no state: left out.
    """
    Xn = np.vstack([Y[1:] for _, Y in sequences])
    X = np.vstack([Y[:-1] for _, Y in sequences])
    U = np.vstack([U[:-1] for U, _ in sequences])
    if problem.sensor is not None:
        keep = ~(problem.sensor.saturated(Xn) | problem.sensor.saturated(X)).any(axis=1)
        if keep.sum() >= 2:
            Xn, X, U = Xn[keep], X[keep], U[keep]
    w = 1.0 / problem.scale
    theta = theta0.copy()

    def evaluate(th, jac):
        with np.errstate(all="ignore"):
            r = (problem.function(th)(Xn, X, U) * w).reshape(-1)
            if not jac:
                return r, None
            steps = parameter_steps(th)
            cols = []
            for rows in parameter_batches(len(th), _COPIES * Xn.size):
                R = problem.perturbed(th, steps, rows, X, U, partial(
                    _batched_residuals, Xn=Xn, X=X, U=U, P=len(rows)))
                if R is not None:
                    cols += [((R[k] * w).reshape(-1) - r) / steps[j] for k, j in enumerate(rows)]
                    continue
                for j in rows:  # the plant does not broadcast: one plant per parameter
                    t = th.copy()
                    t[j] += steps[j]
                    cols.append(((problem.function(t)(Xn, X, U) * w).reshape(-1) - r) / steps[j])
        return r, np.column_stack(cols)

    r, J = evaluate(theta, True)
    _check_dependence(problem, J)
    cost, mu = float(r @ r), 1e-3
    for _ in range(max_iter):
        H = J.T @ J
        D = np.diag(np.maximum(np.diag(H), 1e-12 * max(np.diag(H).max(), 1e-300)))
        step = np.linalg.solve(H + mu * D, -J.T @ r)
        r_new, _ = evaluate(theta + step, False)
        c_new = float(r_new @ r_new) if np.all(np.isfinite(r_new)) else np.inf
        if c_new < cost:
            small = cost - c_new <= 1e-10 * cost or np.linalg.norm(step) <= 1e-10 * (
                1 + np.linalg.norm(theta))
            theta, cost, mu = theta + step, c_new, mu / 3
            r, J = evaluate(theta, True)
            if small:
                break
        else:
            mu *= 4
            if mu > 1e8:
                break
    return theta


def _check_dependence(problem, J):
    """A parameter with an all-zero Jacobian column is not used by the residual."""
    if J.shape[1] == 0:
        return
    norms = np.linalg.norm(J[:, :problem.n_theta], axis=0)
    start = 0
    for (name, _), size in zip(problem.params, problem.sizes):
        if np.all(norms[start:start + size] == 0):
            raise ValueError(
                f"The residual does not depend on its trainable parameter {name!r}: its "
                "derivative is zero on the training data. Freeze it "
                f"(residual.get_parameter({name!r}).requires_grad_(False)) or use it in "
                "the residual's equations."
            )
        start += size


def _is_real(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _parameter_report(residual, params, theta, cov_theta, initial):
    """Physical values and standard errors (delta method) of the parameters."""
    import torch

    fitted = copy.deepcopy(residual)
    if not params:
        return fitted, {}
    start = 0
    with torch.no_grad():
        for name, _ in params:
            p = fitted.get_parameter(name)
            size = p.numel()
            p.copy_(torch.as_tensor(theta[start:start + size], dtype=p.dtype).reshape(p.shape))
            start += size
    physical = getattr(fitted, "physical_parameters", None)
    fitted_params = [fitted.get_parameter(n) for n, _ in params]
    if physical is None:
        report, start = {}, 0
        for (name, p), init in zip(params, initial):
            size = p.numel()
            value = theta[start:start + size]
            se = np.sqrt(np.maximum(np.diag(cov_theta)[start:start + size], 0.0))
            shape = tuple(p.shape)
            report[name] = ParameterEstimate(
                float(value[0]) if shape == () else value.reshape(shape),
                float(se[0]) if shape == () else se.reshape(shape), init)
            start += size
        return fitted, report
    values = physical()
    init_values = getattr(residual, "physical_parameters")()
    # the plant's own values as the user wrote them: the constrained
    # parameterisation's round trip gives 3.0000000000000004 for 3.0
    plant = getattr(residual, "plant", None)
    given = plant.get_params(deep=False) if hasattr(plant, "get_params") else {}
    report = {}
    for name, v in values.items():
        grads = torch.autograd.grad(v.sum(), fitted_params, allow_unused=True)
        g = np.concatenate([np.zeros(p.numel()) if gr is None else gr.reshape(-1).cpu().numpy()
                            for gr, p in zip(grads, fitted_params)])
        var = float(g @ cov_theta @ g)
        val = v.detach().cpu().numpy()
        init = init_values[name].detach().cpu().numpy()
        if init.ndim == 0:
            init = float(given[name]) if _is_real(given.get(name)) else float(init)
        report[name] = ParameterEstimate(
            float(val) if val.ndim == 0 else val,
            float(np.sqrt(var)) if np.isfinite(var) and var >= 0 else np.nan, init)
    return fitted, report


def estimate_physics(residual, sequences, observed, n_states, scale, *, estimate=True,
                     window=None, start=None, max_iter=30, dtype=None, device=None,
                     sensor=None):
    """Estimate a residual's trainable parameters and the full state trajectory.

    Parameters
    ----------
    residual : callable or torch.nn.Module
        The physics, ``F(x_next, x, u)`` in physical units over the full state.
    sequences : list of (U, Y)
        Physical inputs (n_steps, n_inputs) and measured outputs
        (n_steps, n_observed) of each training sequence.
    observed : array-like of int
        The state index of each column of ``Y``.
    n_states : int
    scale : ndarray of shape (n_states,)
        Typical span of each state (normalisation; hidden spans may be rough).
    estimate : bool, default=True
        Estimate the module's trainable parameters; False keeps them.
    window : int, optional
        Window length in steps; default ``clip(n_steps / 16, 10, 50)``.
        Halved, down to :data:`MIN_WINDOW`, where the physics at the
        starting point diverges within it (:func:`_finite_start`).
    start : PhysicsEstimate, optional
        A previous estimate to start from (its parameters, and its states
        where the sequences agree).
    max_iter : int, default=30
        Levenberg-Marquardt iterations.
    sensor : SensorRange, optional
        Where the sensors saturate: a saturated reading says only that the
        state is beyond the bound, so it is matched one-sided
        (:meth:`~sklearn_piesn._sensor.SensorRange.one_sided`) and gives no
        noise estimate.

    Returns
    -------
    PhysicsEstimate
    """
    import torch

    dtype = torch.float64 if dtype is None else dtype
    device = torch.device("cpu") if device is None else device
    observed = np.asarray(observed, dtype=int)
    params = trainable_parameters(residual) if estimate else []
    if not estimate and trainable_parameters(residual):
        residual = _frozen_copy(residual)
    lengths = [len(U) for U, _ in sequences]
    if window is None:
        window = int(np.clip(sum(lengths) // 16, 10, 50))
    window = max(1, min(window, max(lengths) - 1))
    Y_all = np.vstack([Y for _, Y in sequences])
    span_obs = np.asarray(scale, float)[observed]
    noise = noise_level(Y_all, span_obs, None if sensor is None else sensor.saturated(Y_all))
    theta0 = (np.concatenate([p.detach().cpu().numpy().reshape(-1) for _, p in params])
              if params else np.zeros(0))
    initial = [p.detach().cpu().numpy().copy() if p.ndim else float(p.detach())
               for _, p in params]
    if not np.all(np.isfinite(theta0)):
        bad = [n for n, p in params if not torch.all(torch.isfinite(p))]
        raise ValueError(f"The residual's trainable parameter {bad[0]!r} is NaN or infinite; "
                         "give it a finite initial value.")
    theta = theta0 if start is None or not start.parameters else _theta_of(start, params)
    record = ShootingRecord(residual=residual, sequences=sequences, observed=observed,
                            n_states=n_states, scale=scale, params=params, noise=noise,
                            dtype=dtype, device=device, sensor=sensor)
    problem, z, e, J = _finite_start(record, window, theta, start)
    z, n_iter, cost, J = _levenberg_marquardt(problem, z, e, J, max_iter)
    theta, S = problem.split(z)
    # a saturated reading the state agrees with is a row of zeros: no datum
    rows = J.shape[0] if sensor is None else int(np.count_nonzero(np.any(J != 0, axis=1)))
    dof = max(rows - J.shape[1], 1)
    info = _parameter_information(J, problem.n_theta)
    try:
        cov = (cost / dof) * np.linalg.inv(info) if info.size else info
    except np.linalg.LinAlgError:
        cov = np.full(info.shape, np.inf)
    unidentified = _unidentified(problem, info, cov)
    fitted, report = _parameter_report(residual, params, theta, cov, initial)
    states = _stitch(problem, sequences, theta, S)
    return PhysicsEstimate(fitted, report, states, noise, n_iter, unidentified)


def _frozen_copy(residual):
    frozen = copy.deepcopy(residual)
    for p in frozen.parameters():
        p.requires_grad_(False)
    return frozen


def _theta_of(start, params):
    import torch

    out = []
    for name, p in params:
        q = start.residual.get_parameter(name)
        out.append(q.detach().cpu().numpy().reshape(-1) if isinstance(q, torch.Tensor) else
                   np.asarray(q).reshape(-1))
    return np.concatenate(out)


_NON_FINITE_START = (
    "The physics gives non-finite values on the training data at the starting parameters; "
    "check the residual's domain guards and initial parameter values.")
_DIVERGES = (
    "The physics at the starting parameters leaves the finite numbers on the data even over "
    "shooting windows of {window} steps{why}: check the initial parameter values and units, "
    "the residual's domain guards, and the scheme (explicit steps on stiff equations "
    "diverge: a shorter dt, or scheme='trapezoidal').")
_RUNS_AWAY = (
    "The physics at the starting parameters runs away from the data even over shooting "
    "windows of {window} steps{why} (a window's run ends more than {spans:g} spans of a "
    "measured state off it), so the estimate may be poor: check the initial parameter values "
    "and units, and the scheme (a shorter dt, or scheme='trapezoidal').")
#: Shortest shooting window the estimate halves its windows down to where the
#: physics diverges within them at the starting point.
MIN_WINDOW = 5
#: Most Jacobian entries (rows x columns) a halving may reach: 1 GB of floats.
MAX_JACOBIAN = 2 ** 27
#: A window whose run at the start ends farther than this many spans of a
#: measured state from its data has run away, finite as its numbers may be
#: (on a stirred-tank reactor that the equations let ignite, a halving that
#: stopped at the first finite start kept runs that reached 1e47, and the
#: estimate stayed at the guess).
RUNAWAY_SPANS = 100.0


def _finite_start(record, window, theta, start):
    """The multiple-shooting problem and its starting point, with windows the physics survives.

    Multiple shooting bounds how far a wrong model can run from the data by
    a window's length.  Where the physics at the starting parameters still
    leaves every finite number within a window (a reactor that the user's
    equations let ignite, whose explicit scheme then grows without bound), no
    cost can be evaluated, and shorter windows give the wrong model less time
    to run away: the window is halved until the start's residuals and their
    Jacobian are finite and no window's run ends more than
    :data:`RUNAWAY_SPANS` spans off its data, down to :data:`MIN_WINDOW`
    steps and while the Jacobian stays below :data:`MAX_JACOBIAN` entries.
    The shortest window raises where its start is still not finite, and
    warns where it runs away (the estimate goes on from there, as it did
    before windows were halved).

    Parameters
    ----------
    record : ShootingRecord
        The residual, the measured sequences and what normalises them.
    window : int
        The first window length tried, in steps.
    theta : ndarray
        The user's (or the previous estimate's) unconstrained parameters.
    start : PhysicsEstimate or None
        A previous estimate to start from (see :func:`estimate_physics`).

    Returns
    -------
    problem : _Problem
    z : ndarray
        The starting point (:func:`_best_start` of the equation-error
        parameters, where every state is measured, and ``theta``).
    e, J : ndarray
        The residual vector and its Jacobian there.
    """
    observed, n_states, sequences = record.observed, record.n_states, record.sequences
    full = len(observed) == n_states and np.array_equal(np.sort(observed), np.arange(n_states))
    first_guess = None  # the equation-error parameters do not depend on the window
    while True:
        problem = _Problem(record, window)
        candidates = [theta]
        if record.params and full and start is None:
            if first_guess is None:
                first_guess = _equation_error_start(problem, sequences, theta)
            candidates.insert(0, first_guess)
        shorter = max(MIN_WINDOW, window // 2)
        n_cols = problem.n_theta + problem.n * problem.K * window / shorter
        n_rows = len(problem.t_idx) * len(problem.observed) + n_cols
        capped = shorter < window and n_rows * n_cols > MAX_JACOBIAN
        last = shorter >= window or capped
        try:
            z = _best_start(problem, sequences, candidates, start)
            with np.errstate(all="ignore"):
                e, J = problem.jacobian(z)
                finite = bool(np.isfinite(e).all() and np.isfinite(J).all()
                              and np.isfinite(e @ e))
        except FloatingPointError:
            finite = False
        away = finite and _runs_away(problem, e)
        if finite and (last or not away):
            if away:
                warnings.warn(_RUNS_AWAY.format(window=window, why=_why(capped),
                                                spans=RUNAWAY_SPANS),
                              RuntimeWarning, stacklevel=user_stacklevel())
            return problem, z, e, J
        if last:
            raise FloatingPointError(_DIVERGES.format(window=window, why=_why(capped)))
        window = shorter


def _why(capped):
    return " (shorter windows would make the Jacobian too large)" if capped else ""


def _runs_away(problem, e):
    """Whether a window's run ends :data:`RUNAWAY_SPANS` spans off its data (``e``: the residuals)."""
    n_obs = len(problem.observed)
    meas = np.abs(e[:len(problem.t_idx) * n_obs]).reshape(-1, n_obs) * problem.sig_y
    return bool(np.max(meas / problem.scale[problem.observed], initial=0.0) > RUNAWAY_SPANS)


def _best_start(problem, sequences, candidates, start):
    """The starting point (parameters and window states) of lowest finite cost.

    The equation-error parameters are biased when the measurements are noisy
    (errors in the variables) and may put the simulation where it diverges;
    the user's values are then the better start.
    """
    first = np.zeros((1, problem.n))
    first[0, problem.observed] = sequences[0][1][0]
    best, best_cost = None, np.inf
    for theta in candidates:
        try:
            with np.errstate(all="ignore"):
                problem.prepare(theta, first)
                S0 = _initial_states(problem, sequences, theta, start)
                z = np.concatenate([theta, (S0 / problem.scale).reshape(-1)])
                e = problem.residual_vector(z)
        except (ValueError, FloatingPointError):  # no chord matrix there
            continue
        with np.errstate(over="ignore"):
            # a run that diverges while staying finite overflows the sum instead
            cost = float(e @ e) if np.all(np.isfinite(e)) else np.inf
        if cost < best_cost:
            best, best_cost, best_theta = z, cost, theta
    if best is None:
        raise FloatingPointError(_NON_FINITE_START)
    problem.prepare(best_theta, first)
    return best


def _initial_states(problem, sequences, theta, start):
    """Window start states: measured components from the data, the others from
    the physics run with the measured states fed in (or a previous estimate)."""
    S = np.zeros((problem.K, problem.n))
    hidden = np.setdiff1d(np.arange(problem.n), problem.observed)
    guesses = []
    for i, (U, Y) in enumerate(sequences):
        if start is not None and i < len(start.states) and len(start.states[i]) == len(U):
            guesses.append(start.states[i])
            continue
        guesses.append(_clamped_physics(problem, U, Y, theta, hidden))
    for k, w in enumerate(problem.windows):
        S[k] = guesses[w.sequence][w.start]
        S[k, problem.observed] = sequences[w.sequence][1][w.start]
    return S


def _clamped_physics(problem, U, Y, theta, hidden):
    """The physics run over a sequence with the measured states reset to the data.

    A rough first guess of the unmeasured states, which start at zero; where
    the guess diverges (an unstable hidden mode) it is reset to zero.
    """
    x = np.zeros((len(U), problem.n))
    x[:, problem.observed] = Y
    if len(hidden) == 0:
        return x
    f = problem.function(theta)
    A_t = problem.A_inv.T
    limit = 10.0 * problem.scale
    cur = x[:1].copy()
    with np.errstate(all="ignore"):
        for n in range(len(U) - 1):
            nxt = cur
            for _ in range(problem.updates):
                nxt = nxt - f(nxt, cur, U[n:n + 1]) @ A_t
            bad = ~np.isfinite(nxt) | (np.abs(nxt) > limit)
            nxt = np.where(bad, 0.0, nxt)
            nxt[0, problem.observed] = Y[n + 1]
            x[n + 1] = nxt[0]
            cur = nxt
    return x


def _levenberg_marquardt(problem, z, e, J, max_iter):
    """Levenberg-Marquardt from ``z``, where the residual vector is ``e`` and its Jacobian ``J``."""
    if problem.n_theta:
        _check_dependence(problem, J)
    cost = float(e @ e)
    mu, n_iter = 1e-3, 0
    for n_iter in range(1, max_iter + 1):
        H = J.T @ J
        g = J.T @ e
        d = np.maximum(np.diag(H), 1e-12 * max(np.diag(H).max(), 1e-300))
        try:
            step = np.linalg.solve(H + mu * np.diag(d), -g)
        except np.linalg.LinAlgError:
            mu *= 10
            continue
        e_new = problem.residual_vector(z + step)
        c_new = float(e_new @ e_new) if np.all(np.isfinite(e_new)) else np.inf
        if c_new < cost:
            # converged: no relative progress, a negligible step, or a fit far
            # below the noise (each row is one noise standard deviation)
            small = (cost - c_new <= 1e-8 * cost
                     or np.linalg.norm(step) <= 1e-9 * (1 + np.linalg.norm(z))
                     or c_new <= 1e-10 * len(e_new))
            z, cost, mu = z + step, c_new, max(mu / 3, 1e-12)
            if small:
                _, J = problem.jacobian(z)
                break
            e, J = problem.jacobian(z)
        else:
            mu *= 4
            if mu > 1e10:
                break
    return z, n_iter, cost, J


def _parameter_information(J, p):
    """The parameters' information with the window states profiled out.

    ``S = H_tt - H_ts H_ss^+ H_st`` (Schur complement of the states' block of
    ``H = J^T J``): what the data say about the parameters once the states
    are free to adjust.
    """
    H = J.T @ J
    if p == 0:
        return np.zeros((0, 0))
    H_ss = H[p:, p:]
    if H_ss.size:
        return H[:p, :p] - H[:p, p:] @ np.linalg.pinv(H_ss, rcond=1e-12, hermitian=True) @ H[p:, :p]
    return H[:p, :p]


def _unidentified(problem, info, cov):
    """Parameters the data cannot determine (a flat direction); warns about them.

    In the unconstrained coordinate (log of a positive constant) a standard
    error of 1 is an uncertainty by a factor e, so such a parameter is not
    determined; a zero eigenvalue of the profiled information is a flat
    direction outright.
    """
    p = problem.n_theta
    if p == 0:
        return ()
    scale = max(float(np.max(np.abs(np.diag(info)))), 1e-300)
    w, V = np.linalg.eigh(info)
    flat = np.zeros(p, dtype=bool)
    for k in np.nonzero(w <= 1e-12 * scale)[0]:
        flat |= np.abs(V[:, k]) > 0.1
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    names, start = [], 0
    for (name, _), size in zip(problem.params, problem.sizes):
        sl = slice(start, start + size)
        if np.any(flat[sl]) or np.any(~np.isfinite(se[sl])) or np.any(se[sl] > 1.0):
            names.append(name)
        start += size
    if names:
        warnings.warn(
            "The measured data cannot determine the physical parameter(s) "
            f"{', '.join(repr(n) for n in names)}: their standard errors exceed their "
            "scale or they lie along a flat direction of the Gauss-Newton Jacobian. "
            "Freeze them at a known value (requires_grad_(False), or leave them out of "
            "estimate=), measure more states, or excite the plant more.",
            IdentifiabilityWarning, stacklevel=user_stacklevel(),
        )
    return tuple(names)


def _stitch(problem, sequences, theta, S):
    """The window trajectories joined into one state sequence per training sequence."""
    X = problem.simulate(problem.function(theta), S)  # (L+1, K, n)
    out = [np.zeros((len(U), problem.n)) for U, _ in sequences]
    for k, w in enumerate(problem.windows):
        out[w.sequence][w.start:w.start + w.n_valid] = X[:w.n_valid, k]
    return out
