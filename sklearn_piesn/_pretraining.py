"""Physics teacher forcing: readouts trained on measured and physics-solved rows.

The residual is solved forward from the last measured (or reconstructed)
state over the collocation inputs (:func:`sklearn_piesn._rollout.solve_forward`),
which gives the trajectory on which the physics loss vanishes.  The reservoir
is driven along it, as teacher forcing drives it along measured outputs, and
the readout is the ridge solution over both kinds of rows (eq. 23 with the
physics rows appended):

.. math::

    W_{out}^T = \\big(\\Phi_d^T \\Phi_d + w^2 \\Phi_f^T \\Phi_f
                      + f \\gamma I\\big)^{-1}
               \\big(\\Phi_d^T Y_d + w^2 \\Phi_f^T Y_f^*\\big)

with ``Phi_d, Y_d`` the measured rows, ``Phi_f, Y_f^*`` the physics-solved
rows, ``w`` the weight of a physics row against a measured one and ``f`` a
factor on the user's ridge ``gamma`` (the physics rows are many more than the
measured ones).  This module builds the candidates ``(w, f)``; which one is
trusted is decided on measured data in :mod:`sklearn_piesn._selection`.
"""

from dataclasses import dataclass

import numpy as np

from ._readout import ridge_penalty, solve_ridge
from ._teacher_forcing import TeacherForcedSequence, normal_equations

__all__ = ["Candidate", "PHYSICS_WEIGHTS", "RIDGE_FACTORS", "physics_rows",
           "candidate_readouts"]

#: Weights ``w`` of a physics-solved row against a measured row.
PHYSICS_WEIGHTS = (0.3, 1.0, 3.0)
#: Factors ``f`` on the user's ridge for the physics-augmented readouts.
RIDGE_FACTORS = (10.0, 1.0, 0.1, 0.01)


@dataclass(frozen=True)
class Candidate:
    """A starting readout of the PI-ESN.

    Attributes
    ----------
    label : str
        ``"ESN"`` or ``"physics w=..., ridge x..."``.
    weight : float
        ``w``; 0 for the plain ESN readout.
    ridge_factor : float
    W_out : ndarray of shape (n_outputs, n_features)
    """

    label: str
    weight: float
    ridge_factor: float
    W_out: np.ndarray


def physics_rows(network, segment, trajectory_s, noise=None):
    """Teacher-forced rows of one physics-solved segment (scaled).

    Parameters
    ----------
    network : Network
    segment : Segment
    trajectory_s : ndarray of shape (n_steps, n_outputs)
        The scaled physics-solved states at the segment's steps.
    noise : ndarray of the same shape, optional
        Feedback noise (the estimators' ``feedback_noise``).

    Returns
    -------
    TeacherForcedSequence
    """
    from ._reservoir import teacher_forced_states

    X = teacher_forced_states(segment.U_s, trajectory_s, network.reservoir, segment.x0,
                              segment.y0, noise)
    return TeacherForcedSequence(network.features(X, segment.U_s), trajectory_s, X[-1],
                                 trajectory_s[-1], X)


def candidate_readouts(measured, physics, ridge, fit_intercept,
                       weights=PHYSICS_WEIGHTS, factors=RIDGE_FACTORS):
    """Every physics-augmented readout of the grid ``weights x factors``.

    Parameters
    ----------
    measured, physics : list of TeacherForcedSequence
        Measured and physics-solved rows; the normal equations of each kind
        are summed once.

    Returns
    -------
    list of Candidate
        Those whose solve succeeded, in grid order.
    """
    g_m, c_m = normal_equations(measured)
    g_p, c_p = normal_equations(physics, n_outputs=c_m.shape[1])
    out = []
    for w in weights:
        gram, cross = g_m + w * w * g_p, c_m + w * w * c_p
        for f in factors:
            try:
                W = solve_ridge(gram, cross, ridge_penalty(len(gram), f * ridge, fit_intercept))
            except FloatingPointError:
                continue
            out.append(Candidate(f"physics w={w:g}, ridge x{f:g}", w, f, W))
    return out


def refit(candidate, measured, physics, ridge, fit_intercept):
    """The readout of ``candidate``'s ``(w, f)`` on other rows (the full record)."""
    g_m, c_m = normal_equations(measured)
    g_p, c_p = normal_equations(physics, n_outputs=c_m.shape[1])
    w, f = candidate.weight, candidate.ridge_factor
    W = solve_ridge(g_m + w * w * g_p, c_m + w * w * c_p,
                    ridge_penalty(len(g_m), f * ridge, fit_intercept))
    return Candidate(candidate.label, w, f, W)


def stack_targets(sequence, targets):
    """The same rows with other targets (e.g. all states instead of the measured)."""
    return TeacherForcedSequence(sequence.features, targets, sequence.end_state,
                                 sequence.last_output, sequence.states, sequence.weight)
