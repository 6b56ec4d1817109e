"""One step of the physics from a batch of states.

The hybrid models advance the physics once per network step, from a state the
network itself produced, so the forward solve of :mod:`sklearn_piesn._rollout`
is needed one step at a time and for many rows at once (scenarios, candidate
readouts, probe segments).  :class:`PhysicsStep` keeps what that solve
computes once (the evaluation backend and the chord matrix ``A^{-1}``, ``A =
dF/dx_next``) and applies

.. math::

    x_{n+1} \\leftarrow x_{n+1} - A^{-1} F(x_{n+1}, x_n, u_n),
    \\qquad x_{n+1}^{(0)} = x_n,

once for an explicit scheme (Euler, RK4: ``F = x_next - G(x_n, u_n)``, so
``A = I`` and one update is exact) and until converged for an implicit one.
A plant's residual steps as its simulator does, projected into the plant's
domain (:meth:`~sklearn_piesn.systems.Plant.advance`): an explicit scheme
takes the plant's own step, an implicit one projects the solved step.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._rollout import (
    EXPLICIT_SCHEMES,
    MAX_CHORD,
    PhysicsSolveError,
    call_residual,
    chord_matrix,
    for_solving,
    numpy_backend,
    plant_step,
    projecting_plant,
    solve_forward,
)

from ._compiled import compiled_step

__all__ = ["PhysicsStep"]

#: Relative tolerance of an implicit step (that of the forward solve).
_TOL = 1e-9
#: The Newton fallback of a step the chord iteration does not solve
#: (:meth:`PhysicsStep._newton_rows`): its iterations, the halvings of its line
#: search, and its difference step as a share of each state's scale.
_NEWTON_ITER, _NEWTON_HALVINGS, _NEWTON_STEP = 30, 20, 1e-7
#: Calls of :meth:`PhysicsStep.rows` in numpy before an explicit step is
#: compiled (:mod:`~sklearn_piesn.physics._compiled`): its tracing and check
#: cost about as many numpy steps.
COMPILE_AFTER = 100


def _unit_slope_in_x_next(residual, x, u, scale, backend):
    """Whether ``F(x_next, x, u) - x_next`` does not depend on ``x_next`` (explicit).

    Checked at two guesses a state span apart, to rounding: a residual of the
    form ``x_next - G(x, u)`` passes, any other dependence on ``x_next`` fails.
    """
    far = x + scale
    with np.errstate(all="ignore"):
        g0 = x - call_residual(residual, x, x, u, backend)
        g1 = far - call_residual(residual, far, x, u, backend)
    return bool(np.all(np.isfinite(g0)) and np.allclose(g0, g1, rtol=1e-12,
                                                        atol=1e-12 * float(np.max(scale))))


@dataclass(frozen=True)
class PhysicsStep:
    """``x[n+1] = Phi(x[n], u[n])``: the residual solved for one step, row-wise.

    Build it with :meth:`of`.

    Attributes
    ----------
    residual : callable
        The residual ``F(x_next, x, u)`` actually evaluated (a plant
        residual's numpy view where it has one).
    backend : {"numpy", "torch"}
        What the residual is evaluated on.
    A_inv : ndarray of shape (n_states, n_states)
        Inverse of ``dF/dx_next`` (the identity for explicit schemes).
    explicit : bool
        Whether one chord update solves a step exactly.
    scale : ndarray of shape (n_states,)
        Typical magnitude of each state (tolerances).
    x_row, u_row : ndarray of shape (n_states,) and (n_inputs,), optional
        The row it was linearised at, around which an explicit step is
        checked before it is compiled (:mod:`~sklearn_piesn.physics._compiled`).

    Examples
    --------
    Explicit Euler of ``dx/dt = -x + u`` at ``dt = 0.1``, two rows at once:

    >>> import numpy as np
    >>> from sklearn_piesn.physics._step import PhysicsStep
    >>> def residual(x_next, x, u):
    ...     return x_next - x - 0.1 * (-x + u)
    >>> step = PhysicsStep.of(residual, np.zeros((1, 1)), np.zeros((1, 1)), np.ones(1))
    >>> step(np.array([[0.0], [1.0]]), np.array([[1.0], [1.0]])).ravel()
    array([0.1, 1. ])
    """

    residual: object
    backend: str
    A_inv: np.ndarray
    explicit: bool
    scale: np.ndarray
    x_row: np.ndarray = None
    u_row: np.ndarray = None

    @classmethod
    def of(cls, residual, x, u, scale):
        """The step of ``residual`` linearised at one row ``(x, u)`` (physical units).

        Parameters
        ----------
        residual : callable
            ``F(x_next, x, u)`` with one component per state.
        x : array-like of shape (n_states,) or (1, n_states)
        u : array-like of shape (n_inputs,) or (1, n_inputs)
        scale : array-like of shape (n_states,)

        Returns
        -------
        PhysicsStep
        """
        solver = for_solving(residual)
        x = np.atleast_2d(np.asarray(x, dtype=float))[:1].copy()
        u = np.atleast_2d(np.asarray(u, dtype=float))[:1]
        scale = np.asarray(scale, dtype=float)
        backend = numpy_backend(solver, x, u)
        A_inv = chord_matrix(solver, x.copy(), u, scale, backend)
        explicit = (getattr(solver, "scheme", None) in EXPLICIT_SCHEMES
                    or _unit_slope_in_x_next(solver, x, u, scale, backend))
        return cls(solver, backend, np.eye(len(A_inv)) if explicit else A_inv, explicit,
                   scale, x[0].copy(), u[0].copy())

    def __call__(self, x, u):
        """The states one step after ``x`` under ``u``.

        Parameters
        ----------
        x : ndarray of shape (..., n_states)
        u : ndarray of shape (..., n_inputs)
            Leading axes as those of ``x``.

        Returns
        -------
        x_next : ndarray of the shape of ``x``
            Non-finite where the residual is (a state outside its domain).
        """
        shape = x.shape
        x2 = x.reshape(-1, shape[-1])
        u2 = (u if u.shape[:-1] == shape[:-1] else np.broadcast_to(
            u, shape[:-1] + u.shape[-1:])).reshape(-1, u.shape[-1])
        with np.errstate(all="ignore"):
            return self.rows(x2, u2).reshape(shape)

    def rows(self, x, u):
        """:meth:`__call__` on rows, for a caller that steps them many times.

        It leaves out what a free run does once for all its steps: the
        reshaping to rows, and the floating-point error state, which the
        caller holds at ``np.errstate(all="ignore")`` (a state outside the
        residual's domain steps to non-finite values, which the caller
        scores).

        Parameters
        ----------
        x : ndarray of shape (n_rows, n_states)
        u : ndarray of shape (n_rows, n_inputs)

        Returns
        -------
        x_next : ndarray of shape (n_rows, n_states)
        """
        if self.explicit:
            compiled = self._compiled_after_warm_up()
            return compiled(x, u) if compiled is not None else self._numpy_rows(x, u)
        nxt = self._solved_rows(x, u)
        plant = self._projecting_plant
        return nxt if plant is None else plant.project(nxt)

    def _solved_rows(self, x, u):
        """The implicit step's root, row by row (unprojected; NaN where none was found)."""
        nxt = x.copy()
        rows = np.arange(len(x))
        left = []   # rows whose iterate left the residual's domain
        for _ in range(MAX_CHORD):
            r = call_residual(self.residual, nxt[rows], x[rows], u[rows], self.backend)
            # a row stops once it has converged (or left the domain), so that its
            # step does not depend on the rows solved with it
            finite = np.all(np.isfinite(r), axis=1)
            left.append(rows[~finite])
            going = finite & ~np.all(np.abs(r) <= _TOL * (np.abs(nxt[rows]) + self.scale),
                                     axis=1)
            rows = rows[going]
            if not len(rows):
                break
            nxt[rows] = nxt[rows] - r[going] @ self.A_inv.T
        # slow contraction, or an iterate outside the domain: the full solve,
        # which gives NaN where it finds no root (never a clipped stray iterate)
        rows = np.concatenate([rows] + left)
        if len(rows):
            nxt[rows] = self._solve_rows(x[rows], u[rows])
        return nxt

    def run(self, s0, U_drive):
        """Free run from ``s0``: ``s[n+1] = Phi(s[n], u[n])`` for every row at once.

        Parameters
        ----------
        s0 : ndarray of shape (n_rows, n_states) or (n_states,)
            The state before the first step (broadcast over the rows).
        U_drive : ndarray of shape (n_steps, n_rows, n_inputs)
            The input of each step, the one that moves ``s[n]`` to ``s[n+1]``.

        Returns
        -------
        S : ndarray of shape (n_steps, n_rows, n_states)
            The states after each step; non-finite once a row leaves the
            residual's domain.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.physics._step import PhysicsStep
        >>> def residual(x_next, x, u):
        ...     return x_next - 0.5 * x - u
        >>> step = PhysicsStep.of(residual, np.zeros(1), np.zeros(1), np.ones(1))
        >>> step.run(np.array([[4.0]]), np.zeros((2, 1, 1))).ravel().tolist()
        [2.0, 1.0]
        """
        S = np.empty(U_drive.shape[:2] + np.shape(s0)[-1:])
        s = np.broadcast_to(s0, S.shape[1:])
        with np.errstate(all="ignore"):
            for n in range(len(U_drive)):
                s = self.rows(s, U_drive[n])
                S[n] = s
        return S

    def _numpy_rows(self, x, u):
        """The explicit step in numpy (what the compiled one reproduces)."""
        plant_step = self._plant_step
        if plant_step is not None:
            # a plant's explicit scheme is its own step, projected into its
            # domain as the simulator does (Plant.advance)
            return plant_step(x, u)
        return x - call_residual(self.residual, x, x, u, self.backend)

    def _compiled_after_warm_up(self):
        # tracing and checking take 5-25 ms, a few hundred numpy steps: a
        # short run (a prediction of the physics alone builds its own step)
        # stays in numpy, a long one compiles once it has taken that many
        calls = self.__dict__.get("_calls", 0)
        if calls < COMPILE_AFTER:
            self.__dict__["_calls"] = calls + 1
            return None
        return self._compiled

    @cached_property
    def _compiled(self):
        # the same equations as _numpy_rows, compiled by CasADi where they
        # trace and agree; a step pickled without its row is not compiled
        if not self.explicit or self.x_row is None or self.backend != "numpy":
            return None
        return compiled_step(self.residual, self._numpy_rows, self.x_row, self.u_row,
                             self.scale)

    def __getstate__(self):
        # the compiled step is rebuilt, and checked again, where the model is
        # loaded: casadi may be missing there, or another version
        state = self.__dict__.copy()
        state.pop("_compiled", None)
        state.pop("_calls", None)
        return state

    @cached_property
    def _projecting_plant(self):
        # an implicit plant residual's plant, whose projection follows the solve
        return projecting_plant(self.residual)

    @cached_property
    def _plant_step(self):
        # looked up once, not at every step (cached_property writes the
        # instance's __dict__, which a frozen dataclass allows)
        return plant_step(self.residual)

    def _solve_rows(self, x, u):
        """Rows the chord iteration leaves unsolved: Newton first, the forward solve after."""
        out = self._newton_rows(x, u)
        for i in np.flatnonzero(~np.all(np.isfinite(out), axis=1)):
            try:
                out[i] = solve_forward(self.residual, x[i], u[i][None], self.scale)[0]
            except PhysicsSolveError:
                out[i] = np.nan
        return out

    def _newton_rows(self, x, u):
        """Rows' steps by Newton's method with the Jacobian at every iterate, all at once.

        The chord iteration keeps one Jacobian, and fails where the residual's
        slope changes fast near the root: a tank that runs empty, whose drain
        ``a sqrt(2 g h)`` is steep at ``h = 0``, under the trapezoidal scheme.
        Newton's method with forward-difference Jacobians (one batched
        residual call for every row's perturbations) and a halving line search
        on each row's residual norm converges there in a few iterations.  NaN
        for the rows where it does not.
        """
        k, n = x.shape
        h = _NEWTON_STEP * self.scale
        z = x.copy()
        out = np.full_like(x, np.nan)
        rows = np.arange(k)
        with np.errstate(all="ignore"):
            r = call_residual(self.residual, z, x, u, self.backend)
            for it in range(_NEWTON_ITER + 1):
                done = np.all(np.abs(r) <= _TOL * (np.abs(z) + self.scale), axis=1)
                out[rows[done]] = z[done]
                keep = ~done & np.all(np.isfinite(r), axis=1)
                rows, z, r = rows[keep], z[keep], r[keep]
                if not len(rows) or it == _NEWTON_ITER:
                    break
                xs, us = x[rows], u[rows]
                Z = (np.repeat(z, n, axis=0) + np.tile(np.diag(h), (len(rows), 1)))
                R = call_residual(self.residual, Z, np.repeat(xs, n, axis=0),
                                  np.repeat(us, n, axis=0), self.backend)
                # J[i, a, b] = dF_a / dz_b of row i
                J = ((R.reshape(len(rows), n, n) - r[:, None, :]) / h[None, :, None])
                J = J.transpose(0, 2, 1)
                good = np.all(np.isfinite(J), axis=(1, 2)) & (np.abs(np.linalg.det(J)) > 0)
                rows, z, r, xs, us, J = (a[good] for a in (rows, z, r, xs, us, J))
                if not len(rows):
                    break
                dz = np.linalg.solve(J, r[..., None])[..., 0]
                norm, t = np.linalg.norm(r, axis=1), np.ones(len(rows))

                def descends(r_new):
                    return np.all(np.isfinite(r_new), axis=1) & (
                        np.linalg.norm(r_new, axis=1) < norm)

                z_new, r_new = z - dz, call_residual(self.residual, z - dz, xs, us,
                                                     self.backend)
                for _ in range(_NEWTON_HALVINGS):
                    worse = ~descends(r_new)
                    if not worse.any():
                        break
                    t[worse] *= 0.5
                    z_new[worse] = z[worse] - t[worse, None] * dz[worse]
                    r_new[worse] = call_residual(self.residual, z_new[worse], xs[worse],
                                                 us[worse], self.backend)
                # rows whose search found no descent stop here, unsolved
                ok = descends(r_new)
                rows, z, r = rows[ok], z_new[ok], r_new[ok]
        return out
