"""Teacher-forced regression rows and their normal equations (eq. 22-23).

A teacher-forced sequence yields the readout's features and targets after
its washout; the ridge readout and the physics-augmented readouts all solve
normal equations summed over such sequences, so a fit over several sequences
(or over measured and physics-solved rows) is one symmetric solve.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["TeacherForcedSequence", "normal_equations"]


@dataclass(frozen=True)
class TeacherForcedSequence:
    """Regression rows of one teacher-forced sequence (scaled space).

    Attributes
    ----------
    features : ndarray of shape (n_rows, n_features)
        Readout features of the states after the washout.
    targets : ndarray of shape (n_rows, n_outputs)
        The outputs those states predict.
    end_state : ndarray of shape (N_x,)
        Reservoir state after the last step.
    last_output : ndarray of shape (n_outputs,)
        The last output, fed back at the step after the sequence.
    states : ndarray of shape (n_steps, N_x)
        Every state, washout included.
    weight : float, default=1.0
        Weight of the rows in the normal equations (each row's squared error
        counts ``weight**2`` times).
    """

    features: np.ndarray
    targets: np.ndarray
    end_state: np.ndarray
    last_output: np.ndarray
    states: np.ndarray
    weight: float = 1.0


def normal_equations(sequences, n_outputs=None):
    """``sum_s w_s^2 Phi_s^T Phi_s`` and ``sum_s w_s^2 Phi_s^T Y_s`` (eq. 23).

    Parameters
    ----------
    sequences : list of TeacherForcedSequence
        At least one.

    Returns
    -------
    gram : ndarray of shape (n_features, n_features)
    cross : ndarray of shape (n_features, n_outputs)
    """
    first = sequences[0]
    n_feat = first.features.shape[1]
    n_out = first.targets.shape[1] if n_outputs is None else n_outputs
    gram = np.zeros((n_feat, n_feat))
    cross = np.zeros((n_feat, n_out))
    for s in sequences:
        w2 = s.weight * s.weight
        gram += w2 * (s.features.T @ s.features)
        cross += w2 * (s.features.T @ s.targets)
    return gram, cross
