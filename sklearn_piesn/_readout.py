"""The trained linear readout: its features and the ridge solution (eq. 22-25)."""

import warnings

import numpy as np
from scipy import linalg

from ._reservoir import Readout
from ._teacher_forcing import normal_equations
from ._warn import user_stacklevel


def readout_features(X, U, use_input, use_intercept):
    """Features the readout sees: the state, optionally the input and a constant.

    Returns an array of shape (..., N_x [+ N_u] [+ 1]) for states of shape
    (..., N_x): one sequence or a batch of scenarios.
    """
    parts = [X]
    if use_input:
        parts.append(U)
    if use_intercept:
        parts.append(np.ones(X.shape[:-1] + (1,)))
    return np.concatenate(parts, axis=-1) if len(parts) > 1 else X


def split_readout(W_out, n_reservoir, n_inputs, use_input, use_intercept):
    """Split ``W_out`` into a :class:`Readout` ``(W_x, W_u, c)`` for the free run."""
    W_x = W_out[:, :n_reservoir]
    W_u = W_out[:, n_reservoir:n_reservoir + n_inputs] if use_input else None
    c = W_out[:, -1] if use_intercept else None
    return Readout(W_x, W_u, c)


def ridge_penalty(n_features, ridge, use_intercept):
    """Diagonal of the Tikhonov penalty; the intercept is not penalised."""
    d = np.full(n_features, float(ridge))
    if use_intercept:
        d[-1] = 0.0
    return d


def solve_ridge(gram, cross, penalty):
    """Solve ``(Phi^T Phi + gamma I) W_out^T = Phi^T Y`` (eq. 23, row form).

    ``gram`` and ``cross`` are accumulated over every training sequence, so a
    multi-sequence fit is one symmetric solve.  Falls back to a least-squares
    solve, with a ``RuntimeWarning`` that names ``ridge``, when the system is
    singular, and never returns non-finite weights.

    Examples
    --------
    A singular system (a feature that is always zero, no ridge) warns and is
    solved by least squares:

    >>> import warnings
    >>> import numpy as np
    >>> from sklearn_piesn._readout import solve_ridge
    >>> gram = np.array([[2.0, 0.0], [0.0, 0.0]])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     W = solve_ridge(gram, np.array([[2.0], [0.0]]), np.zeros(2))
    >>> W, "ridge" in str(caught[0].message)
    (array([[1., 0.]]), True)
    """
    A = gram + np.diag(penalty)
    try:
        W_t = linalg.cho_solve(linalg.cho_factor(A, check_finite=False), cross,
                               check_finite=False)
    except (linalg.LinAlgError, ValueError):
        warnings.warn(
            "The ridge system for W_out is singular (some readout features are "
            "constant or linearly dependent on the training rows), so it was solved "
            "by least squares; increase ridge (gamma) for a unique readout.",
            RuntimeWarning, stacklevel=user_stacklevel())
        W_t = linalg.lstsq(A, cross, check_finite=False)[0]
    if not np.all(np.isfinite(W_t)):
        raise FloatingPointError(
            "The ridge solution for W_out is not finite; increase ridge (gamma) or "
            "check the training data for extreme values."
        )
    return W_t.T


def ridge_readout(rows, ridge, fit_intercept):
    """The ridge readout of teacher-forced rows (eq. 23).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._readout import ridge_readout
    >>> from sklearn_piesn._teacher_forcing import TeacherForcedSequence
    >>> Phi = np.eye(3)
    >>> rows = [TeacherForcedSequence(Phi, 2 * Phi[:, :1], None, None, None)]
    >>> ridge_readout(rows, 0.0, False).round(6).tolist()
    [[2.0, 0.0, 0.0]]
    """
    gram, cross = normal_equations(rows)
    return solve_ridge(gram, cross, ridge_penalty(len(gram), ridge, fit_intercept))
