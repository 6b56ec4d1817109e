"""Where a free run of a hybrid model (or of its physics alone) starts after a measured history.

Every consumer of a fitted hybrid starts its free run from the same state:
``predict`` and its relatives, the torch module and the CasADi export.  A
:class:`HistoryStart` holds what that needs (the hybrid network, the physics
and which states are measured) as plain data, so the exports carry a frozen
copy of it and do not call back into the estimator.  With every state
measured the history's states are the measurements; otherwise the unmeasured
ones are estimated from the measured history by the physics (multiple
shooting at fixed parameters, as ``predict_physics`` does), and the start is

.. math::

    s[-1] = (C^\\top y[-1] + (I - C^\\top C)\\, \\hat s[-1]), \\qquad
    x[-1] = \\text{teacher forcing of the reservoir over the history}.
"""

from dataclasses import dataclass

import numpy as np

from .._estimation import estimate_physics
from ..physics._step import PhysicsStep
from ._hybrid_network import RunState

__all__ = ["HistoryStart", "require_history"]


def require_history(U_past, Y_past):
    """Refuse a missing history: the physics steps from the last measured state."""
    if U_past is None or Y_past is None:
        raise ValueError("The hybrid steps the physics from the last measured state: pass "
                         "the measured history (U_past and Y_past).")


@dataclass(frozen=True)
class HistoryStart:
    """The state a free run continues from after a measured history.

    Attributes
    ----------
    network : HybridNetwork or None
        The hybrid network (its :meth:`~HybridNetwork.warm_up`); None for the
        physics alone, whose run state is the last state and input only.
    residual : callable
        The physics that estimates unmeasured states over the history.
    observed : ndarray of int
        The measured states (the columns of ``Y``, in order).
    n_states : int
    scale : ndarray of shape (n_states,)
        Typical magnitude of each state (the estimate's tolerances).

    Examples
    --------
    The physics alone of a first-order plant, every state measured: the run
    continues from the last measured state and input.

    >>> import numpy as np
    >>> from sklearn_piesn.training._hybrid_start import HistoryStart
    >>> def residual(y_next, y, u):
    ...     return y_next - 0.9 * y - 0.1 * u
    >>> start = HistoryStart(None, residual, np.array([0]), 1, np.ones(1))
    >>> s = start(np.array([[1.0], [2.0]]), np.array([[0.5], [0.6]]))
    >>> s.s.ravel().tolist(), s.u.ravel().tolist(), s.x.shape
    ([0.6], [2.0], (1, 0))
    """

    network: object
    residual: object
    observed: np.ndarray
    n_states: int
    scale: np.ndarray

    def embed(self, Y):
        """Measured outputs as full states, the unmeasured ones zero."""
        out = np.zeros(Y.shape[:-1] + (self.n_states,))
        out[..., self.observed] = Y
        return out

    def physics_step(self, u_row, s_row):
        """The one-step physics the run advances.

        The hybrid network's own step, or for the physics alone the residual's
        step linearised at ``(s_row, u_row)`` (the chord matrix of an implicit
        scheme; an explicit one does not depend on the row).

        Parameters
        ----------
        u_row : array-like of shape (n_inputs,)
        s_row : array-like of shape (n_observed,)
            Values of the measured states; the unmeasured ones are taken as 0.

        Returns
        -------
        PhysicsStep
        """
        if self.network is not None:
            return self.network.physics
        return PhysicsStep.of(self.residual, self.embed(np.atleast_2d(s_row)),
                              np.atleast_2d(u_row), self.scale)

    def states(self, U_past, Y_past):
        """Every state over one measured history (unmeasured ones estimated).

        Parameters
        ----------
        U_past : ndarray of shape (n_past, n_inputs)
        Y_past : ndarray of shape (n_past, n_observed)

        Returns
        -------
        S_past : ndarray of shape (n_past, n_states)
            The measured columns are ``Y_past`` exactly.
        """
        if self.n_states == len(self.observed):
            return self.embed(Y_past)
        fit = estimate_physics(self.residual, [(U_past, Y_past)], self.observed,
                               self.n_states, self.scale, estimate=False)
        S = np.array(fit.states[0][:len(Y_past)], dtype=float)
        S[:, self.observed] = Y_past
        return S

    def __call__(self, U_past, Y_past):
        """The run state (one row) after the history ``(U_past, Y_past)``.

        Parameters
        ----------
        U_past : ndarray of shape (n_past, n_inputs)
        Y_past : ndarray of shape (n_past, n_observed)

        Returns
        -------
        RunState
        """
        S_past = self.states(U_past, Y_past)
        if self.network is None:
            return RunState(np.zeros((1, 0)), S_past[-1:].copy(), U_past[-1:].copy())
        return self.network.warm_up(U_past, S_past)

    def batch(self, U_past, Y_past, n_rows):
        """The run states of ``n_rows`` scenarios: one history each (3-D) or one shared (2-D).

        Parameters
        ----------
        U_past : ndarray of shape (n_past, n_inputs) or (n_rows, n_past, n_inputs)
        Y_past : ndarray of shape (n_past, n_observed) or (n_rows, n_past, n_observed)
        n_rows : int

        Returns
        -------
        RunState
            With ``n_rows`` rows.
        """
        if U_past.ndim == 3:
            rows = [self(u, y) for u, y in zip(U_past, Y_past)]
            return RunState(*(np.concatenate(a) for a in zip(*((r.x, r.s, r.u) for r in rows))))
        return self(U_past, Y_past).repeat(n_rows)
