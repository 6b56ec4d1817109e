"""The physics solved forward: the trajectory on which a residual vanishes.

A PI-ESN's physics is a one-step residual ``r = F(x[n+1], x[n], u[n])`` in
physical units (eq. 29 for explicit Euler).  Solving ``F(x[n+1], x[n], u[n]) =
0`` for ``x[n+1]`` step after step gives the trajectory of the physics alone:
the baseline "the user's physics, simulated from the last measured state", the
teacher of the physics pretraining, and the model that parameter estimation
fits to the data.  This module is the one implementation of that solve.

Each step takes chord-Newton updates ``x <- x - A^{-1} F(x, x[n], u[n])``
from the guess ``x = x[n]``, with ``A = dF/dx_next`` taken once at the start.
An explicit scheme (Euler, RK4) has ``F = x_next - G(x[n], u[n])``, so ``A =
I`` and one update is exact; an implicit one (trapezoidal) needs a few.  The
number of updates is found on the first steps and the whole trajectory is
checked in one batched evaluation at the end, the steps from the first one
off by more than the tolerance being redone with full Newton iterations.

Everything runs on a batch of trajectories at once (rows of ``x`` are
independent), in numpy when the residual accepts numpy arrays (the built-in
plants' :class:`~sklearn_piesn.systems.StepResidual` does) and in torch
otherwise; :func:`rollout_torch` keeps the torch graph, so forward-mode
derivatives of the trajectory with respect to the initial states and the
residual's parameters come out of it.
"""

from functools import partial

import numpy as np

# defined with the public warnings; kept importable from here for the callers
from .exceptions import PhysicsSolveError

__all__ = ["solve_forward", "rollout_torch", "chord_matrix", "numpy_view", "stepping_plant",
           "projecting_plant", "PhysicsSolveError", "explain_non_finite"]

#: Relative tolerance of a solved step, ``|F| <= tol (|x| + scale)``.
TOLERANCE = 1e-9
#: Most chord updates per step before full Newton takes over.
MAX_CHORD = 8
#: Schemes whose residual is ``x_next - G(x, u)``: one chord update is exact.
EXPLICIT_SCHEMES = ("euler", "rk4")


def _torch():
    import torch

    return torch


def numpy_view(residual):
    """The numpy residual of a plant residual at its current parameter values.

    A :class:`~sklearn_piesn.systems.PlantResidual` is the plant's own
    residual with some parameters as tensors; at fixed values it is the
    plain :class:`~sklearn_piesn.systems.StepResidual` of the plant with those
    values, which evaluates in numpy several times faster.  Other residuals
    have no such view (None), nor has a subclass that overrides ``forward``:
    its equations are no longer only the plant's.
    """
    to_plant = getattr(residual, "to_plant", None)
    if to_plant is None or not hasattr(residual, "scheme") or not hasattr(residual, "dt"):
        return None
    from .systems._trainable import PlantResidual  # torch is loaded: residual is a module

    if getattr(type(residual), "forward", None) is not PlantResidual.forward:
        return None
    from .systems import StepResidual

    return StepResidual(to_plant(), residual.dt, residual.scheme)


def for_solving(residual):
    """The fastest equivalent of ``residual`` at fixed parameters, to solve forward."""
    view = numpy_view(residual)
    return residual if view is None else view


def plant_step(residual):
    """The plant's own step of an explicit plant residual, projected; else None.

    For a :class:`~sklearn_piesn.systems.StepResidual` (or a plant residual
    with trainable parameters, at their current values) of an explicit
    scheme, solving ``F(x_next, x, u) = 0`` is the plant's
    :meth:`~sklearn_piesn.systems.Plant.step`; the forward solve takes
    :meth:`~sklearn_piesn.systems.Plant.advance` instead, the step followed by
    the plant's projection into its domain, as the simulator does.  A solve
    of the residual could not project: where a tank runs empty the projected
    state does not zero the unprojected residual.  Other residuals have no
    such step (None) and are solved.
    """
    view = for_solving(residual)
    plant = stepping_plant(view)
    if plant is None:
        return None
    # a partial, not a lambda: a fitted model that has stepped keeps it, and
    # must still pickle
    return partial(plant.advance, dt=view.dt, scheme=view.scheme)


def projecting_plant(residual):
    """The plant whose implicit-scheme residual ``residual`` is, for its projection; or None.

    An implicit scheme (``"trapezoidal"``) has no plant step to take instead
    of the solve, so a forward solve of it steps to the root of the residual
    and then projects it as :meth:`~sklearn_piesn.systems.Plant.advance`
    projects an explicit step (a tank that runs empty stops at 0 cm).  Only a
    :class:`~sklearn_piesn.systems.StepResidual` as the package writes it
    (its ``__call__`` not overridden), of a plant that overrides
    :meth:`~sklearn_piesn.systems.Plant.project`, has one.
    """
    from .systems import Plant

    view = for_solving(residual)
    if not _packaged_step_residual(view) or view.scheme in EXPLICIT_SCHEMES:
        return None
    plant = view.plant
    return None if type(plant).project is Plant.project else plant


def _packaged_step_residual(residual):
    """Whether ``residual`` is a StepResidual as the package writes it (``__call__`` its own)."""
    from .systems import StepResidual

    return isinstance(residual, StepResidual) and type(residual).__call__ is StepResidual.__call__


def stepping_plant(residual):
    """The plant whose own explicit step ``residual`` is, or None.

    Only a :class:`~sklearn_piesn.systems.StepResidual` of an explicit scheme
    as the package writes it is its plant's step.  A subclass that overrides
    ``__call__`` has other equations, and a plant residual that overrides
    ``forward`` has no numpy view (:func:`numpy_view`) and reaches here
    itself: its ``plant`` is the one it was built from, without the override
    and at the initial parameter values.
    """
    if not _packaged_step_residual(residual):
        return None
    plant = residual.plant
    if residual.scheme not in EXPLICIT_SCHEMES or not hasattr(plant, "advance"):
        return None
    return plant


def call_residual(residual, x_next, x, u, backend):
    """Evaluate a residual on arrays of ``backend`` ("numpy" or "torch")."""
    if backend == "numpy":
        return residual(x_next, x, u)
    torch = _torch()
    with torch.no_grad():
        t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
        return residual(t(x_next), t(x), t(u)).cpu().numpy()


def numpy_backend(residual, x, u):
    """"numpy" if the residual evaluates numpy arrays to a numpy array, else "torch"."""
    try:
        r = residual(x, x, u)
        if isinstance(r, np.ndarray) and r.shape[0] == x.shape[0]:
            return "numpy"
    except Exception:  # noqa: BLE001 - a torch-only residual may fail on numpy input
        pass
    return "torch"


#: How every message about a non-finite residual ends: the usual cause and its fix.
DOMAIN_ADVICE = (
    "A state outside the residual's domain gives NaN, typically a level that "
    "measurement noise (or a coarse time step) put below 0 under a square root: "
    "guard the residual, e.g. torch.sqrt(torch.clamp(h, min=0)) instead of "
    "torch.sqrt(h). state_range does not clamp the states the physics is "
    "evaluated on."
)


def _fmt(a):
    return "[" + ", ".join(f"{v:.4g}" for v in np.ravel(np.asarray(a, dtype=float))) + "]"


def explain_non_finite(evaluate, x, u, fallback=None):
    """Find the first row where the residual is not finite at ``x_next = x``, and why.

    The state a step starts from is where a domain error shows (the solve's
    first guess of ``x_next`` is ``x``).  Each state of the bad row is tried
    at an in-domain value: the states whose replacement makes the residual
    finite are the ones outside its domain.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(x_next, x, u)`` on numpy arrays of shapes (n, n_states),
        (n, n_states), (n, n_inputs), returning an array of shape (n, k).
    x : ndarray of shape (n, n_states)
        The states to check, one per row.
    u : ndarray of shape (n, n_inputs)
        The input of each row.
    fallback : ndarray of shape (n_states,), optional
        In-domain values to try when no row is finite (default: the median
        state of the finite rows, and nothing to try without any).

    Returns
    -------
    explanation : tuple (row, n_bad, kind, text) or None
        None when the residual is finite on every row; otherwise the first
        bad row, the number of bad rows, ``"NaN"`` or ``"infinity"``, and a
        sentence giving the residual's components, the state, the input and
        the states outside the domain.
    """
    with np.errstate(all="ignore"):
        r = np.asarray(evaluate(x, x, u), dtype=float).reshape(len(x), -1)
    bad = ~np.all(np.isfinite(r), axis=1)
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    comps = np.flatnonzero(~np.isfinite(r[k]))
    kind = "NaN" if np.isnan(r[k]).any() else "infinity"
    reference = np.median(x[~bad], axis=0) if (~bad).any() else fallback
    culprits = []
    if reference is not None:
        for i in range(x.shape[1]):
            trial = x[k:k + 1].copy()
            trial[0, i] = reference[i]
            with np.errstate(all="ignore"):
                r_i = np.asarray(evaluate(trial, trial, u[k:k + 1]), dtype=float)
            if np.all(np.isfinite(r_i)):
                culprits.append(i)
    text = (f"residual(x_next, x, u) component {comps.tolist()} is {_fmt(r[k, comps])} at "
            f"x = x_next = {_fmt(x[k])}, u = {_fmt(u[k])}")
    if culprits:
        states = ", ".join(f"state {i} = {x[k, i]:.4g}" for i in culprits)
        typical = ", ".join(f"{reference[i]:.4g}" for i in culprits)
        text += (f"; {states} is outside the residual's domain (at a typical value, "
                 f"{typical}, the residual is finite)")
    elif bad.all() and len(x) > 1:
        text += ("; it is not finite on any row, so check also its parameters (one may be "
                 "NaN) and its equations")
    return k, int(bad.sum()), kind, text


def _numpy_evaluate(residual, backend):
    return lambda a, b, c: call_residual(residual, a, b, c, backend)


def _where(step, row, n_rows):
    if n_rows == 1:
        return f"step {step} of the forward solve"
    return f"step {step} of the forward solve, trajectory {row} of the {n_rows} solved together"


def _non_finite_error(residual, prev, u, scale, backend, step):
    """The :class:`PhysicsSolveError` of a step whose solve left the finite numbers."""
    found = explain_non_finite(_numpy_evaluate(residual, backend), prev, u, fallback=scale)
    if found is not None:
        row, n_bad, kind, text = found
        count = f" ({n_bad} of the {len(prev)} trajectories)" if len(prev) > 1 else ""
        return PhysicsSolveError(
            f"the residual returned {kind} at {_where(step, row, len(prev))}{count}: "
            f"{text}. {DOMAIN_ADVICE}")
    return PhysicsSolveError(
        f"the residual's forward solve left the finite numbers at step {step}: the "
        "residual is finite where the step starts, but the updates of x_next from there "
        "diverged (a residual too stiff for its time step, or dF/dx_next singular near "
        f"the state); the step started from x = {_fmt(prev[0])}, u = {_fmt(u[0])}.")


def chord_matrix(residual, x, u, scale, backend):
    """Inverse of ``A = dF/dx_next`` at ``(x, x, u)`` for one row.

    Central differences with a step of ``1e-4`` of each state's scale: exact
    up to rounding for the explicit schemes, whose residual is linear in
    ``x_next`` (``A = I``), and second-order accurate otherwise.  A residual
    that is not finite at ``x`` raises :class:`PhysicsSolveError`.
    """
    r = call_residual(residual, x, x, u, backend)
    n = x.shape[1]
    if r.shape != (1, n):
        raise ValueError(
            f"the residual returned shape {r.shape} for one row of {n} states; "
            f"solving the physics forward needs one component per state ({n})."
        )
    if not np.all(np.isfinite(r)):
        found = explain_non_finite(_numpy_evaluate(residual, backend), x, u, fallback=scale)
        raise PhysicsSolveError(
            f"the residual returned {found[2]} where the forward solve takes dF/dx_next "
            f"(the state a step starts from): {found[3]}. {DOMAIN_ADVICE}")
    h = 1e-4 * scale
    cols = []
    for i in range(n):
        up, down = x.copy(), x.copy()
        up[0, i] += h[i]
        down[0, i] -= h[i]
        cols.append((call_residual(residual, up, x, u, backend)
                     - call_residual(residual, down, x, u, backend))[0] / (2 * h[i]))
    A = np.column_stack(cols)
    try:
        A_inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise ValueError(
            "the residual does not determine the next state: dF/dx_next is "
            "singular, so F(x_next, x, u) = 0 cannot be solved for x_next. Check "
            "that the residual depends on its first argument (x_next)."
        ) from None
    if not np.all(np.isfinite(A_inv)):
        raise ValueError("dF/dx_next of the residual is not finite at the starting state.")
    return A_inv


def _converged(r, x, scale):
    return np.all(np.abs(r) <= TOLERANCE * (np.abs(x) + scale), axis=-1)


def solve_forward(residual, x0, U_drive, scale):
    """Solve the residual forward from ``x0`` under the inputs ``U_drive``.

    Parameters
    ----------
    residual : callable
        ``F(x_next, x, u)`` in physical units, one component per state,
        row-wise on arrays of shape (n, n_states), (n, n_states), (n, n_inputs).
    x0 : ndarray of shape (n_states,) or (n_scenarios, n_states)
        The state before the first step.
    U_drive : ndarray of shape (n_steps, n_inputs) or (n_steps, n_scenarios, n_inputs)
        ``U_drive[n]`` drives the transition to the state at step ``n``
        (time first for a batch).
    scale : ndarray of shape (n_states,)
        Typical magnitude of each state (tolerances, difference steps).

    Returns
    -------
    X : ndarray of shape (n_steps, n_states) or (n_steps, n_scenarios, n_states)
        The states after each input row.

    Raises
    ------
    PhysicsSolveError
        When a step does not converge or leaves the finite numbers; the
        message names the step (and trajectory), the state and input it
        started from and, when the residual itself is NaN there, the states
        outside its domain (see :func:`explain_non_finite`).
    ValueError
        When the residual does not have one component per state or does not
        determine the next state.

    Examples
    --------
    Explicit Euler of ``dx/dt = -x + u`` at ``dt = 0.1``:

    >>> import numpy as np
    >>> from sklearn_piesn._rollout import solve_forward
    >>> def residual(x_next, x, u):
    ...     return x_next - x - 0.1 * (-x + u)
    >>> X = solve_forward(residual, np.array([0.0]), np.ones((3, 1)), np.ones(1))
    >>> X.ravel().round(4)
    array([0.1  , 0.19 , 0.271])
    """
    single = np.ndim(x0) == 1
    x = np.atleast_2d(np.asarray(x0, dtype=float))
    U = np.asarray(U_drive, dtype=float)
    if single:
        U = U[:, None, :]
    n_steps = U.shape[0]
    X = np.empty((n_steps,) + x.shape)
    if n_steps == 0:
        return X[:, 0] if single else X
    scale = np.asarray(scale, dtype=float)
    backend = numpy_backend(residual, x[:1], U[0, :1])
    step = plant_step(residual)
    if step is not None:
        # the plant's own step needs no chord matrix
        return _advance(step, residual, x, U, X, scale, backend, single)
    A_inv = chord_matrix(residual, x[:1].copy(), U[0, :1], scale, backend)
    updates = 1
    with np.errstate(all="ignore"):
        for n in range(n_steps):
            prev = x
            if n == 0:
                for k in range(MAX_CHORD + 1):
                    r = call_residual(residual, x, prev, U[n], backend)
                    if k > 0 and np.all(_converged(r, x, scale)):
                        break
                    x = x - r @ A_inv.T
                updates = max(k, 1)  # the updates the first step needed
            elif updates == 1:  # explicit: one update is exact
                x = x - call_residual(residual, x, prev, U[n], backend) @ A_inv.T
            else:  # implicit: update until converged
                for k in range(MAX_CHORD):
                    r = call_residual(residual, x, prev, U[n], backend)
                    if np.all(_converged(r, x, scale)):
                        break
                    if k == 3:  # slow contraction: the chord matrix is stale here
                        try:
                            A_inv = chord_matrix(residual, x[:1].copy(), U[n, :1], scale,
                                                 backend)
                        except (PhysicsSolveError, ValueError):
                            # a row already outside the residual's domain: the check
                            # below redoes the steps from the first bad one and says so
                            pass
                    x = x - r @ A_inv.T
            X[n] = x
        X = _verify(residual, X, x0_rows=np.atleast_2d(np.asarray(x0, float)), U=U,
                    A_inv=A_inv, scale=scale, backend=backend)
    return X[:, 0] if single else X


def _advance(step, residual, x, U, X, scale, backend, single):
    """The forward solve of an explicit plant residual: its projected step, row-wise."""
    with np.errstate(all="ignore"):
        for n in range(U.shape[0]):
            prev = x
            x = step(prev, U[n])
            if not np.all(np.isfinite(x)):
                raise _non_finite_error(residual, prev, U[n], scale, backend, n)
            X[n] = x
    return X[:, 0] if single else X


def _verify(residual, X, x0_rows, U, A_inv, scale, backend):
    """Check every step at once; redo the steps from the first bad one until solved."""
    n_steps = X.shape[0]
    for _ in range(3):
        prev = np.concatenate([x0_rows[None], X[:-1]], axis=0)
        flat = lambda a: a.reshape(-1, a.shape[-1])  # noqa: E731
        r = call_residual(residual, flat(X), flat(prev), flat(U), backend).reshape(X.shape)
        bad = ~_converged(r, X, scale)
        if not bad.any():
            return X
        start = int(np.argmax(bad.any(axis=1)))
        x = prev[start].copy()
        for n in range(start, n_steps):
            x, A_inv = _solve_step(residual, x, U[n], A_inv, scale, backend, n)
            X[n] = x
    if not np.all(np.isfinite(X)):
        n = int(np.argmax(~np.all(np.isfinite(X), axis=(1, 2))))
        prev = x0_rows if n == 0 else X[n - 1]
        raise _non_finite_error(residual, prev, U[n], scale, backend, n)
    return X


def _solve_step(residual, prev, u, A_inv, scale, backend, step):
    """One step solved to the tolerance: chord updates, then a fresh chord matrix.

    Rows solved together share one chord matrix (the scenarios of a batch,
    or every step of a record solved one step ahead at once), linearised at
    the first row.  A row it cannot solve, where the residual's slope is far
    from the first row's (a tank's outflow ``sqrt(h)`` near an empty tank
    against a full one), is then solved alone on its own linearisation, and
    a failure names that row.
    """
    x = prev.copy()
    for attempt in range(3):
        x, finite = _chord_updates(residual, x, prev, u, A_inv, scale, backend)
        if not finite:
            if explain_non_finite(_numpy_evaluate(residual, backend), prev, u,
                                  fallback=scale) is not None:
                # the residual is not finite where a row starts: no update can help
                raise _non_finite_error(residual, prev, u, scale, backend, step)
            done = np.zeros(len(x), dtype=bool)  # updates that diverged: each row alone
            break
        r = call_residual(residual, x, prev, u, backend)
        done = _converged(r, x, scale)
        if np.all(done):
            return x, A_inv
        if attempt < 2:
            A_inv = chord_matrix(residual, x[:1].copy(), u[:1], scale, backend)
    for i in np.flatnonzero(~done):
        x[i] = _solve_row(residual, prev[i:i + 1], u[i:i + 1], scale, backend, step,
                          f" (row {i} of the {len(prev)} solved together)"
                          if len(prev) > 1 else "")
    return x, A_inv


def _chord_updates(residual, x, prev, u, A_inv, scale, backend):
    """Up to :data:`MAX_CHORD` chord updates of every row; False where a row left the finite numbers."""
    for _ in range(MAX_CHORD):
        r = call_residual(residual, x, prev, u, backend)
        if np.all(_converged(r, x, scale)):
            return x, True
        x = x - r @ A_inv.T
        if not np.all(np.isfinite(x)):
            return x, False
    return x, True


#: Newton updates (a fresh linearisation each) of a row that the shared chord
#: matrix could not solve, and the halvings of each update's length it may try.
ROW_NEWTON, ROW_HALVINGS = 40, 30


def _solve_row(residual, prev, u, scale, backend, step, where):
    """One row of a step by damped Newton; raises where it does not converge.

    Each update is linearised afresh, with differences on the row's own
    magnitude (a step of the record's scale straddles the kink of a tank near
    empty), and halved until it lowers the residual's norm: near a square
    root's infinite slope plain Newton steps cycle across the kink.
    """
    x = prev.copy()
    r = call_residual(residual, x, prev, u, backend)
    for _ in range(ROW_NEWTON):
        if np.all(_converged(r, x, scale)):
            return x[0]
        local = np.maximum(np.abs(x[0]), 1e-6 * scale)
        d = -(r @ chord_matrix(residual, x.copy(), u, local, backend).T)
        norm = np.linalg.norm(r)
        for _ in range(ROW_HALVINGS):
            x_new = x + d
            r_new = call_residual(residual, x_new, prev, u, backend)
            if np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) < norm:
                break
            d = 0.5 * d
        else:
            break  # no shorter update lowers the residual: stuck
        x, r = x_new, r_new
    if not np.all(np.isfinite(x)):
        raise _non_finite_error(residual, prev, u, scale, backend, step)
    raise PhysicsSolveError(
        f"the residual's forward solve did not converge at step {step}{where}: starting "
        f"from x = {_fmt(prev[0])}, u = {_fmt(u[0])}, the updates of x_next did not reach "
        "the tolerance (a residual too stiff for its time step, or without a solution "
        "x_next near this state).")


def rollout_torch(residual, x0, U_drive, A_inv, updates=1):
    """Differentiable batched rollout in torch (for parameter estimation).

    Parameters
    ----------
    residual : callable
        Torch residual (possibly ``torch.func.functional_call`` of a module).
    x0 : torch.Tensor of shape (n_scenarios, n_states)
    U_drive : torch.Tensor of shape (n_steps, n_scenarios, n_inputs)
    A_inv : torch.Tensor of shape (n_states, n_states)
        The chord matrix (constant: not differentiated).
    updates : int, default=1
        Chord updates per step (1 is exact for explicit schemes).

    Returns
    -------
    X : torch.Tensor of shape (n_steps + 1, n_scenarios, n_states)
        ``x0`` followed by the state after each input row.
    """
    torch = _torch()
    states = [x0]
    x = x0
    for n in range(U_drive.shape[0]):
        prev = x
        for _ in range(updates):
            x = x - residual(x, prev, U_drive[n]) @ A_inv.T
        states.append(x)
    return torch.stack(states)
