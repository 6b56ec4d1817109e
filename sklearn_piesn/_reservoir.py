"""The fixed random reservoir: weight initialisation and the state update loop.

Time convention (the one place it is defined; the docs quote it)
-----------------------------------------------------------------
Row ``n`` of ``U`` is the input at step ``n`` and row ``n`` of ``Y`` the plant
output at step ``n``.  The reservoir state ``x[n]`` is computed from the previous
state, the input of the *same* row and the output of the *previous* row
(dissertation eq. 20 and 26):

.. math::

    x[n] = (1 - \\alpha)\\, x[n-1]
           + \\alpha \\tanh\\big(W^{in} u[n] + W x[n-1] + W^{fb} y[n-1] + W^{b}\\big),
    \\qquad y[n] = W^{out} x[n]    \\quad \\text{(eq. 21)}

so the state at step ``n`` has seen the outputs up to ``y[n-1]`` and the inputs up
to ``u[n]``, and predicts ``y[n]``.  In teacher forcing ``y[n-1]`` is the measured
output; in a free run it is the network's own prediction; with unmeasured
(hidden) outputs, the measured columns are teacher-forced and the others are
the network's own prediction.  Before the first row the state and the
fed-back output are zero (in the scaled space).

Every loop runs on one sequence (arrays of shape ``(n_steps, ...)``) or on a
batch of scenarios at once (``(n_steps, n_scenarios, ...)``, time first), in
which case each step is one matrix-matrix product for all scenarios.

All quantities here are in the estimator's scaled space; scaling happens in the
estimators.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["Reservoir", "Readout", "spectral_radius_of", "initialize_weights",
           "run_states", "teacher_forced_states", "free_run_states"]


@dataclass(frozen=True)
class Reservoir:
    """The fixed matrices of a reservoir and its leak rate.

    Attributes
    ----------
    W : ndarray of shape (N_x, N_x)
    W_in : ndarray of shape (N_x, N_u)
    W_fb : ndarray of shape (N_x, N_y)
    W_b : ndarray of shape (N_x,)
    leak_rate : float
    """

    W: np.ndarray
    W_in: np.ndarray
    W_fb: np.ndarray
    W_b: np.ndarray
    leak_rate: float

    @property
    def n_units(self):
        return self.W.shape[0]


@dataclass(frozen=True)
class Readout:
    """A readout ``y = W_x x + W_u u + c``, split for the free-run fold.

    Attributes
    ----------
    W_x : ndarray of shape (N_y, N_x)
    W_u : ndarray of shape (N_y, N_u) or None
        None when the readout does not see the input.
    c : ndarray of shape (N_y,) or None
        None without intercept.
    """

    W_x: np.ndarray
    W_u: object = None
    c: object = None

    def rows(self, mask):
        """The readout of the outputs selected by a boolean ``mask``."""
        return Readout(self.W_x[mask], None if self.W_u is None else self.W_u[mask],
                       None if self.c is None else self.c[mask])

    def affine_part(self, U):
        """``W_u u + c`` for every row of ``U`` (zeros when both are absent)."""
        out = np.zeros(U.shape[:-1] + (self.W_x.shape[0],))
        if self.W_u is not None:
            out += U @ self.W_u.T
        if self.c is not None:
            out += self.c
        return out


def spectral_radius_of(W):
    """Largest absolute eigenvalue of a square matrix, rho(W).

    A dense eigendecomposition: ARPACK's dominant-eigenvalue iteration is
    cheaper, but the eigenvalues of a random reservoir fill a disk and crowd
    its rim, and ARPACK then converges to one that is not the largest (rho
    1.6% low at N = 800, seed 0), so the reservoir would not have the
    spectral radius asked for.
    """
    if W.shape[0] == 0:
        return 0.0
    return float(np.abs(np.linalg.eigvals(W)).max())


def initialize_weights(
    rng,
    n_reservoir,
    n_inputs,
    n_outputs,
    *,
    spectral_radius,
    input_scaling,
    feedback_scaling,
    bias_scaling,
    input_connectivity,
    reservoir_connectivity,
):
    """Draw the fixed matrices of dissertation sec. 4.3.

    - ``W`` uniform in [-1, 1] (with a fraction ``reservoir_connectivity`` of
      nonzero entries), rescaled so that rho(W) equals ``spectral_radius``
      (eq. 27, ``W = W* rho / rho(W*)``);
    - ``W_in`` in {0, +delta_in, -delta_in} with probabilities
      {1 - c, c/2, c/2}, ``c = input_connectivity``;
    - ``W_fb`` uniform in [-delta_fb, delta_fb];
    - ``W_b`` uniform in [-delta_b, delta_b].

    Returns
    -------
    W, W_in, W_fb, W_b : ndarray
        Shapes (N_x, N_x), (N_x, N_u), (N_x, N_y), (N_x,).
    """
    N = n_reservoir
    W = rng.uniform(-1.0, 1.0, size=(N, N))
    if reservoir_connectivity < 1.0:
        W *= rng.uniform(size=(N, N)) < reservoir_connectivity
    rho = spectral_radius_of(W)
    if rho > 0:
        W *= spectral_radius / rho
    elif spectral_radius > 0:
        raise ValueError(
            "The random reservoir matrix W has spectral radius 0, so it cannot be "
            f"rescaled to spectral_radius={spectral_radius}; increase "
            "reservoir_connectivity or n_reservoir."
        )
    draw = rng.uniform(size=(N, n_inputs))
    sign = np.where(draw < input_connectivity / 2, -1.0, 1.0)
    W_in = np.where(draw < input_connectivity, sign * input_scaling, 0.0)
    W_fb = rng.uniform(-feedback_scaling, feedback_scaling, size=(N, n_outputs))
    W_b = rng.uniform(-bias_scaling, bias_scaling, size=N)
    return W, W_in, W_fb, W_b


def run_states(drive, W_rec, leak_rate, x0):
    """Iterate ``x[n] = (1 - a) x[n-1] + a tanh(drive[n] + W_rec x[n-1])``.

    Everything that does not depend on the state is precomputed in ``drive``, so
    each step costs one matrix-vector product (one matrix-matrix product for a
    batch), one add and one ``tanh``.

    Parameters
    ----------
    drive : ndarray of shape (n_steps, N_x) or (n_steps, n_scenarios, N_x)
    W_rec : ndarray of shape (N_x, N_x)
    leak_rate : float
    x0 : ndarray of shape (N_x,) or (n_scenarios, N_x)
        The state before the first step.

    Returns
    -------
    X : ndarray of the shape of ``drive``
    """
    X = np.empty(drive.shape)
    if drive.shape[0] == 0:
        return X
    batched = drive.ndim == 3
    # x @ W_rec.T for a batch: one GEMM per step on the transposed copy.
    M = np.ascontiguousarray(W_rec.T if batched else W_rec)
    buf = np.empty(drive.shape[1:])
    x = np.array(x0, dtype=float)
    tanh = np.tanh

    def product(x, out):
        return np.dot(x, M, out=out) if batched else np.dot(M, x, out=out)

    if leak_rate == 1.0:
        for n in range(drive.shape[0]):
            product(x, buf)
            buf += drive[n]
            x = X[n]
            tanh(buf, out=x)
    else:
        keep = 1.0 - leak_rate
        for n in range(drive.shape[0]):
            product(x, buf)
            buf += drive[n]
            tanh(buf, out=buf)
            buf *= leak_rate
            xn = X[n]
            np.multiply(x, keep, out=xn)
            xn += buf
            x = xn
    return X


def _fed_back(y_prev, Y):
    """The outputs fed back at each step: ``y_prev`` first, then ``Y[:-1]``."""
    return np.concatenate([y_prev[None], Y[:-1]], axis=0)


def teacher_forced_states(U, Y, reservoir, x0, y_prev, noise=None):
    """States driven by the measured outputs (eq. 26).

    ``x[n]`` sees ``U[n]`` and ``Y[n-1]``; ``y_prev`` plays ``Y[-1]``.
    ``noise``, of the shape of ``Y``, is added to the fed-back outputs (row
    ``n`` to the output fed back at step ``n``): the feedback-noise
    regulariser of training.
    """
    fed = _fed_back(y_prev, Y)
    if noise is not None:
        fed = fed + noise
    drive = U @ reservoir.W_in.T + fed @ reservoir.W_fb.T + reservoir.W_b
    return run_states(drive, reservoir.W, reservoir.leak_rate, x0)


def free_run_states(U, reservoir, readout, x0, y_prev, Y_measured=None, closed=None):
    """States of a free run (eq. 20-21): the network feeds back its own output.

    The readout is affine in the state, ``y[n] = W_x x[n] + W_u U[n] + c``, so
    the feedback ``W_fb y[n-1]`` splits into ``W_fb W_x x[n-1]``, folded into
    one recurrent matrix ``W + W_fb W_x``, and a state-independent part folded
    into the precomputed drive.  The first step feeds back ``y_prev``, the last
    measured output when the run continues a history.

    With ``closed`` (a boolean mask over the outputs) only those outputs are
    the network's own; the others are teacher-forced from ``Y_measured``
    (row ``n - 1`` at step ``n``).  This is how a history with unmeasured
    states is run: the measured outputs drive the reservoir, the network
    supplies the rest, like an observer.

    Parameters
    ----------
    U : ndarray of shape (n_steps, N_u) or (n_steps, n_scenarios, N_u)
    reservoir : Reservoir
    readout : Readout
    x0 : ndarray of shape (N_x,) or (n_scenarios, N_x)
    y_prev : ndarray of shape (N_y,) or (n_scenarios, N_y)
    Y_measured : ndarray of the shape of the outputs, optional
        Needed when ``closed`` leaves some outputs open.
    closed : ndarray of bool of shape (N_y,), optional
        Default: every output is the network's own.

    Returns
    -------
    X : ndarray of shape (n_steps, N_x) or (n_steps, n_scenarios, N_x)
    """
    n_steps = U.shape[0]
    if n_steps == 0:
        return np.empty(U.shape[:-1] + (reservoir.n_units,))
    n_out = readout.W_x.shape[0]
    closed = np.ones(n_out, dtype=bool) if closed is None else np.asarray(closed, bool)
    W_fb_c = reservoir.W_fb[:, closed]
    own = readout.rows(closed)
    drive = U @ reservoir.W_in.T + reservoir.W_b
    drive[0] += y_prev @ reservoir.W_fb.T
    if n_steps > 1:
        tail = own.affine_part(U[:-1]) @ W_fb_c.T
        if not closed.all():
            tail += Y_measured[:-1][..., ~closed] @ reservoir.W_fb[:, ~closed].T
        drive[1:] += tail
    first = run_states(drive[:1], reservoir.W, reservoir.leak_rate, x0)
    rest = run_states(drive[1:], reservoir.W + W_fb_c @ own.W_x, reservoir.leak_rate,
                      first[-1])
    return np.concatenate([first, rest], axis=0)
