r"""The multiple-shooting least-squares problem of the parameter estimate.

:func:`sklearn_piesn._estimation.estimate_physics` (see its module for the
method and why) builds one :class:`_Problem` from the measured record: the
record cut into windows, each window started from its own full state, the
residual's trainable parameters in their unconstrained coordinates.  The
problem evaluates the weighted residual vector

.. math::

    r(z) = \Big[\frac{C x_k(t; s_k, \theta) - y(a_k + t)}{\sigma_y};\;
           \frac{x_k(L; s_k, \theta) - s_{k+1}}{\sigma_c}\Big]

and its Jacobian (batched forward differences) for Levenberg-Marquardt.
"""

import copy
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._rollout import chord_matrix, numpy_backend, numpy_view as _numpy_view

__all__ = ["ShootingRecord", "_Problem", "parameter_batches", "parameter_steps"]

#: Most floats one batch of the Jacobian's parameter rollouts holds (64 MB).
BATCH_FLOATS = 2 ** 23


@dataclass(frozen=True, eq=False)  # arrays inside: equality would be ambiguous
class ShootingRecord:
    r"""What a multiple-shooting problem is posed on, whatever its window length.

    Attributes
    ----------
    residual : callable or torch.nn.Module
        The physics ``F(x_next, x, u)``, physical units, over the full state.
    sequences : list of (U, Y)
        Each sequence's physical inputs and measured outputs.
    observed : ndarray of int
        The state index of each column of ``Y``.
    n_states : int
        Number of states of the physics, measured or not.
    scale : ndarray of shape (n_states,)
        Typical span of each state.
    params : list of (str, torch.nn.Parameter)
        The trainable parameters (empty: the states alone are estimated).
    noise : ndarray of shape (n_observed,)
        The measurement noise of each output, :math:`\sigma_y`.
    dtype, device
        Torch's, for residuals evaluated through torch.
    sensor : SensorRange or None
        Where the sensors saturate: a saturated reading is matched one-sided
        (a state beyond the bound agrees with it).
    """

    residual: object
    sequences: list
    observed: np.ndarray
    n_states: int
    scale: np.ndarray
    params: list
    noise: np.ndarray
    dtype: object
    device: object
    sensor: object = None


class _Window(NamedTuple):
    """One shooting window: its sequence, first step, measured states and whether it ends one."""

    sequence: int
    start: int
    n_valid: int
    last: bool


def _windows(lengths, window):
    """Every window of every sequence, in order."""
    out = []
    for i, T in enumerate(lengths):
        starts = list(range(0, max(T - 1, 1), window))
        for j, a in enumerate(starts):
            out.append(_Window(i, a, min(window + 1, T - a), j == len(starts) - 1))
    return out


class _Problem:
    """The multiple-shooting least-squares problem (numpy, difference Jacobians).

    Forward-mode automatic differentiation would give exact sensitivities,
    but on the CPU it costs some fifty plain evaluations per operation, so
    the Jacobian is taken by forward differences of plain batched rollouts:
    one rollout with every window's start perturbed in each state component
    at once (``(1 + n) K`` rows), and one with every parameter perturbed at
    once (a batch of plants, :meth:`perturbed`) where the plant's equations
    allow it, else one per parameter.
    """

    def __init__(self, record, window):
        residual, sequences, params = record.residual, record.sequences, record.params
        n_states, noise = record.n_states, record.noise
        self.residual = residual
        self.params = params  # [(name, parameter)] trainable
        self.shapes = [tuple(p.shape) for _, p in params]
        self.sizes = [int(np.prod(s)) for s in self.shapes]
        self.n_theta = int(sum(self.sizes))
        self.n = n_states
        self.observed = np.asarray(record.observed)
        self.scale = np.asarray(record.scale, float)
        self.L = window
        self.dtype, self.device = record.dtype, record.device
        lengths = [len(U) for U, _ in sequences]
        self.windows = _windows(lengths, window)
        K = len(self.windows)
        self.K = K
        m = sequences[0][0].shape[1]
        U_w = np.empty((window, K, m))
        Y_w = np.zeros((window + 1, K, len(self.observed)))
        mask = np.zeros((window + 1, K), dtype=bool)
        for k, (i, a, n_valid, last) in enumerate(self.windows):
            U, Y = sequences[i]
            idx = np.minimum(np.arange(a, a + window), len(U) - 1)
            U_w[:, k] = U[idx]
            Y_w[:n_valid, k] = Y[a:a + n_valid]
            mask[:n_valid, k] = True
            if not last:
                mask[window, k] = False  # the next window's start measures it
        self.mask = mask
        self.Y_w = Y_w
        self.sensor = record.sensor
        self.U_w = U_w
        self.sig_y = noise  # (n_obs,), physical
        # continuity of consecutive windows, three times tighter than the noise
        sig_c = np.full(n_states, 1.0) * np.median(noise / self.scale[self.observed])
        self.sig_c = np.maximum(sig_c / 3.0, 1e-6) * self.scale
        self.links = [k for k, w in enumerate(self.windows)
                      if not w.last and k + 1 < K and self.windows[k + 1].sequence == w.sequence]
        self.next_of_links = [k + 1 for k in self.links]
        self.A_inv, self.updates = None, 1
        self.t_idx, self.k_idx = np.nonzero(mask)
        self._fast = _numpy_view(residual) is not None
        self._coordinates = _plant_coordinates(residual, params) if self._fast else None
        self._broadcasts = None  # whether a batch of plants steps as one (tested once)
        # the module is only stepped through where the plant cannot be set directly
        self._module = (copy.deepcopy(residual) if params and self._coordinates is None
                        else None)

    # -- the residual at given parameters, as a numpy function
    def function(self, theta):
        """``F(x_next, x, u)`` on numpy arrays with the parameters ``theta``."""
        if not self.params:
            # a plant residual with trainable parameters that are all fixed
            # here (the states reconstructed at the estimate) still evaluates
            # in numpy at its current values, 10-20 x faster than through torch
            fast = _numpy_view(self.residual) if self._fast else None
            if fast is not None:
                return fast
            backend = getattr(self, "_backend", None)
            if backend is None:
                x = np.zeros((1, self.n))
                backend = self._backend = numpy_backend(self.residual, x, self.U_w[0, :1])
            return _as_numpy(self.residual, backend, self.dtype, self.device)
        if self._coordinates is not None:
            # a plant's scalar parameters: the plant at theta directly, in
            # floats (through the module's tensors, each of the Jacobian's
            # parameter passes cost half a millisecond on a 30-parameter plant)
            from ..systems import StepResidual

            names, frozen = self._coordinates
            plant = self.residual.plant_at({**frozen, **dict(zip(names, theta.tolist()))})
            return StepResidual(plant, self.residual.dt, self.residual.scheme)
        import torch

        with torch.no_grad():
            start = 0
            for (name, _), size, shape in zip(self.params, self.sizes, self.shapes):
                p = self._module.get_parameter(name)
                p.copy_(torch.as_tensor(theta[start:start + size], dtype=p.dtype).reshape(shape))
                start += size
        fast = _numpy_view(self._module) if self._fast else None
        if fast is not None:
            return fast
        return _as_numpy(copy.deepcopy(self._module), "torch", self.dtype, self.device)

    def perturbed(self, theta, steps, rows, x, u, evaluate):
        """``evaluate(F)`` with ``F`` the residual at every perturbation of ``rows`` at once, or None.

        ``F`` is a batch of plants
        (:meth:`~sklearn_piesn.systems.PlantResidual.plant_at` with arrays):
        called with states of shape ``(P, N, n)`` and inputs of shape ``(N,
        m)``, ``P = len(rows)``, its row ``r`` is the residual at ``theta +
        steps[j] e_j``, ``j = rows[r]``.  On the problem's first call the
        batch is compared, at the states ``x`` (N, n) and inputs ``u`` (N,
        m) broadcast so, with one plant per parameter.  A plant whose
        equations do not broadcast so (one that reads a parameter with
        ``float()``, branches on its value, puts it into an array, or indexes
        rows with ``y[:, 0]`` instead of ``y[..., 0]``), or whose ``evaluate``
        raises, gives None from then on, and the caller steps one plant per
        parameter.  What one point cannot show, a plant's equations must
        keep: each row of the result depends on that row of the arguments
        alone (as :meth:`~sklearn_piesn.systems.Plant.rhs` asks).
        """
        f = self._perturbed_function(theta, steps, rows, x, u)
        if f is None:
            return None
        try:
            with np.errstate(all="ignore"):
                return evaluate(f)
        except Exception:  # noqa: BLE001 - the loop steps them (and raises what is real)
            self._broadcasts = False
            return None

    def _perturbed_function(self, theta, steps, rows, x, u):
        if self._coordinates is None or self._broadcasts is False or not len(rows):
            return None
        from ..systems import StepResidual

        names, frozen = self._coordinates
        values = dict(zip(names, theta.tolist()))
        batch = {name: np.full(len(rows), values[name]) for name in names}
        for r, j in enumerate(rows):
            batch[names[j]][r] += steps[j]
        residual = self.residual
        f = StepResidual(residual.plant_at({**frozen, **batch}), residual.dt, residual.scheme)
        if self._broadcasts is None:
            self._broadcasts = self._batch_agrees(f, theta, steps, rows, x, u)
            if not self._broadcasts:
                return None
        return f

    def _batch_agrees(self, f, theta, steps, rows, x, u):
        """Whether ``f`` gives each perturbation's ``F`` at ``(x, u)`` as one plant per parameter does.

        At the shapes the callers use: the states with a leading batch axis,
        the inputs without.
        """
        x_b = np.broadcast_to(x, (len(rows),) + x.shape)
        try:
            with np.errstate(all="ignore"):
                batch = np.asarray(f(x_b, x_b, u))
        except Exception:  # noqa: BLE001 - any failure means: step them one by one
            return False
        if batch.shape != x_b.shape:
            return False
        for r, j in enumerate(rows):
            th = theta.copy()
            th[j] += steps[j]
            with np.errstate(all="ignore"):
                one = self.function(th)(x, x, u)
            # a point where the plant is not finite tests nothing
            if not np.isfinite(one).any() or not np.allclose(
                    batch[r], one, rtol=1e-10, atol=1e-12 * float(np.max(self.scale)),
                    equal_nan=True):
                return False
        return True

    def prepare(self, theta, S):
        """Chord matrix and updates per step at the current point."""
        f = self.function(theta)
        x = S[:1].copy()
        u = self.U_w[0, :1]
        self.A_inv = chord_matrix(f, x, u, self.scale, "numpy")
        # an explicit scheme is solved exactly by one update
        x1 = x - f(x, x, u) @ self.A_inv.T
        r1 = f(x1, x, u)
        self.updates = 1 if np.all(np.abs(r1) <= 1e-10 * (np.abs(x1) + self.scale)) else 4

    def simulate(self, f, S, U_w=None):
        """Rollouts of every window from the rows of ``S``: (L + 1, rows, n)."""
        U_w = self.U_w if U_w is None else U_w
        X = np.empty((self.L + 1,) + S.shape)
        X[0] = x = S
        A_t = self.A_inv.T
        with np.errstate(all="ignore"):
            for t in range(self.L):
                prev = x
                for _ in range(self.updates):
                    x = x - f(x, prev, U_w[t]) @ A_t
                X[t + 1] = x
        return X

    def split(self, z):
        theta = z[:self.n_theta]
        S = z[self.n_theta:].reshape(self.K, self.n) * self.scale
        return theta, S

    def errors(self, X, S):
        """Weighted residual vector from window rollouts ``X`` (L + 1, K, n)."""
        return self._errors(X, S)[0]

    def _errors(self, X, S):
        """The residual vector, and where its measurement errors depend on ``X``.

        A saturated reading is matched one-sided
        (:meth:`~sklearn_piesn._sensor.SensorRange.one_sided`): its error and
        derivative are zero while the state is beyond the bound.
        """
        meas = X[:, :, self.observed] - self.Y_w
        active = None
        if self.sensor is not None:
            meas, active = self.sensor.one_sided(meas, self.Y_w)
        parts = [(meas / self.sig_y)[self.t_idx, self.k_idx].reshape(-1)]
        if self.links:
            parts.append(((X[self.L, self.links] - S[self.next_of_links]) / self.sig_c).reshape(-1))
        return np.concatenate(parts), active

    def residual_vector(self, z):
        theta, S = self.split(z)
        return self.errors(self.simulate(self.function(theta), S), S)

    def jacobian(self, z):
        """Residual vector and its Jacobian with respect to ``z`` (differences)."""
        theta, S = self.split(z)
        n, K = self.n, self.K
        f = self.function(theta)
        h = 1e-6  # in the normalised state coordinates
        S_rep = np.concatenate([S] + [S + h * self.scale[i] * np.eye(n)[i] for i in range(n)])
        U_rep = np.concatenate([self.U_w] * (n + 1), axis=1)
        X_all = self.simulate(f, S_rep, U_rep)
        X = X_all[:, :K]
        e, active = self._errors(X, S)
        dX = (X_all[:, K:].reshape(self.L + 1, n, K, n) - X[:, None]) / h  # (t, i, k, state)
        steps = parameter_steps(theta)
        cols = []
        per = (self.L + 1) * self.K * self.n
        for rows in parameter_batches(self.n_theta, per):
            X_b = self.perturbed(theta, steps, rows, S, self.U_w[0], lambda batch, P=len(rows):
                                 self.simulate(batch, np.broadcast_to(S, (P,) + S.shape)))
            if X_b is not None:
                cols += [self._error_derivative((X_b[:, r] - X) / steps[j], active)
                         for r, j in enumerate(rows)]
                continue
            for j in rows:  # the plant does not broadcast: a rollout per parameter
                th = theta.copy()
                th[j] += steps[j]
                Xj = self.simulate(self.function(th), S)
                cols.append(self._error_derivative((Xj - X) / steps[j], active))
        state_cols = self._state_jacobian(dX, active)
        J = np.column_stack(cols + [state_cols]) if cols else state_cols
        return e, J

    def _error_derivative(self, dX, active=None):
        """Derivative of the residual vector for parameter rollout derivatives ``dX``."""
        meas = dX[:, :, self.observed] / self.sig_y
        if active is not None:
            meas = meas * active
        parts = [meas[self.t_idx, self.k_idx].reshape(-1)]
        if self.links:
            parts.append((dX[self.L, self.links] / self.sig_c).reshape(-1))
        return np.concatenate(parts)

    def _state_jacobian(self, dX, active=None):
        """Columns of the window states: dense (rows, K * n)."""
        n = self.n
        obs = self.observed
        t_idx, k_idx = self.t_idx, self.k_idx
        m_rows = len(t_idx) * len(obs) + len(self.links) * n
        J = np.zeros((m_rows, self.K * n))
        block = dX[t_idx, :, k_idx][:, :, obs] / self.sig_y  # (rows_tk, i, j)
        if active is not None:
            block = block * active[t_idx, k_idx][:, None, :]
        rows = np.arange(len(t_idx))[:, None] * len(obs) + np.arange(len(obs))[None, :]
        for i in range(n):
            J[rows, (k_idx * n + i)[:, None]] = block[:, i, :]
        base = len(t_idx) * len(obs)
        diag = np.diag(self.scale / self.sig_c)
        for r, k in enumerate(self.links):
            rows_r = slice(base + r * n, base + (r + 1) * n)
            J[rows_r, k * n:(k + 1) * n] = dX[self.L, :, k].T / self.sig_c[:, None]
            J[rows_r, (k + 1) * n:(k + 2) * n] -= diag
        return J


def parameter_batches(n_theta, per_parameter):
    """The parameters' indices in groups that hold at most :data:`BATCH_FLOATS` floats.

    ``per_parameter`` floats for each perturbation (its rollout, or its
    residuals and their temporaries).
    """
    size = max(1, min(n_theta, BATCH_FLOATS // max(int(per_parameter), 1)))
    return [range(a, min(a + size, n_theta)) for a in range(0, n_theta, size)]


def parameter_steps(theta):
    """The forward-difference step of each unconstrained parameter: ``1e-6 max(1, |theta|)``."""
    return 1e-6 * np.maximum(1.0, np.abs(theta))


def _plant_coordinates(residual, params):
    """The plant parameter behind each trainable coordinate, and the frozen ones' values.

    None unless every trainable parameter is a scalar coordinate of a
    :class:`~sklearn_piesn.systems.PlantResidual` (``unconstrained.<name>``).
    A coordinate the user froze keeps its current value, which need not be
    the plant's.
    """
    bounds = getattr(residual, "bounds", None)
    names = []
    for name, p in params:
        prefix, _, key = name.partition(".")
        if prefix != "unconstrained" or bounds is None or key not in bounds or p.ndim != 0:
            return None
        names.append(key)
    frozen = {n: float(z.detach()) for n, z in residual.unconstrained.items() if n not in names}
    return names, frozen


def _as_numpy(residual, backend, dtype, device):
    """A residual as a function of numpy arrays (through torch if it needs it)."""
    if backend == "numpy":
        return residual
    import torch

    def f(xn, x, u):
        with torch.no_grad():
            t = lambda a: torch.as_tensor(a, dtype=dtype, device=device)  # noqa: E731
            return residual(t(xn), t(x), t(u)).cpu().numpy().astype(float)
    return f
