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
output; in a free run it is the network's own prediction.  Before the first row
the state and the fed-back output are zero (in the scaled space).

All quantities here are in the estimator's scaled space; scaling happens in the
estimators.
"""

import numpy as np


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
    each step costs one matrix-vector product, one add and one ``tanh``.

    Parameters
    ----------
    drive : ndarray of shape (n_steps, N_x)
    W_rec : ndarray of shape (N_x, N_x)
    leak_rate : float
    x0 : ndarray of shape (N_x,)
        The state before the first step.

    Returns
    -------
    X : ndarray of shape (n_steps, N_x)
    """
    n_steps, N = drive.shape
    X = np.empty((n_steps, N))
    if n_steps == 0:
        return X
    W_rec = np.ascontiguousarray(W_rec)
    buf = np.empty(N)
    x = np.array(x0, dtype=float)
    dot, tanh = np.dot, np.tanh
    if leak_rate == 1.0:
        for n in range(n_steps):
            dot(W_rec, x, out=buf)
            buf += drive[n]
            x = X[n]
            tanh(buf, out=x)
    else:
        keep = 1.0 - leak_rate
        for n in range(n_steps):
            dot(W_rec, x, out=buf)
            buf += drive[n]
            tanh(buf, out=buf)
            buf *= leak_rate
            xn = X[n]
            np.multiply(x, keep, out=xn)
            xn += buf
            x = xn
    return X


def teacher_forced_states(U, Y, weights, leak_rate, x0, y_prev):
    """States driven by the measured outputs (eq. 26).

    ``x[n]`` sees ``U[n]`` and ``Y[n-1]``; ``y_prev`` plays ``Y[-1]``.
    """
    W, W_in, W_fb, W_b = weights
    fed_back = np.vstack([y_prev[None, :], Y[:-1]])
    drive = U @ W_in.T + fed_back @ W_fb.T + W_b
    return run_states(drive, W, leak_rate, x0)


def free_run_states(U, weights, leak_rate, readout, x0, y_prev):
    """States of a free run (eq. 20-21): the network feeds back its own output.

    The readout is affine in the state, ``y[n] = W_x x[n] + W_u U[n] + c``, so
    the feedback ``W_fb y[n-1]`` splits into ``W_fb W_x x[n-1]``, folded into
    one recurrent matrix ``W + W_fb W_x``, and a state-independent part folded
    into the precomputed drive.  The first step feeds back ``y_prev``, the last
    measured output when the run continues a history.

    Parameters
    ----------
    readout : tuple (W_x, W_u, c)
        ``W_u`` is None when the readout does not see the input; ``c`` is None
        without intercept.
    """
    W, W_in, W_fb, W_b = weights
    W_x, W_u, c = readout
    n_steps = U.shape[0]
    if n_steps == 0:
        return np.empty((0, W.shape[0]))
    drive = U @ W_in.T + W_b
    drive[0] += W_fb @ y_prev
    const = np.zeros(W_x.shape[0])
    if c is not None:
        const = const + c
    if n_steps > 1:
        tail = np.broadcast_to(const, (n_steps - 1, W_x.shape[0]))
        if W_u is not None:
            tail = tail + U[:-1] @ W_u.T
        drive[1:] += tail @ W_fb.T
    first = run_states(drive[:1], W, leak_rate, x0)
    rest = run_states(drive[1:], W + W_fb @ W_x, leak_rate, first[-1])
    return np.vstack([first, rest])
