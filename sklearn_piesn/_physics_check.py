"""How well the (estimated) physics explains the measured training record.

Two figures per measured output, as a fraction of the output's span
(normalised RMS errors):

- **one step ahead**: the physics solved for one step from the reconstructed
  state at every step, against the next measurement;
- **solved forward**: the physics alone over the whole training record from
  its first (reconstructed) state, against the measurements.

On exact physics and noise-free data both are near zero; measurement noise
sets a floor (about the noise level, relative to the span).  Beyond the noise,
a solved-forward error above :data:`TRUSTED` (1% of the range), and above
the error of the plain ESN's own free run over the same record, means the
physics is not accurate enough to teach the network where there are no data,
and the fit keeps the plain ESN readout; above :data:`MISMATCH` (20%) the
physics contradicts the data and the PI-ESN warns
(:class:`~sklearn_piesn.exceptions.PhysicsMismatchWarning`).
"""

import warnings
from dataclasses import dataclass

import numpy as np

from ._rollout import solve_forward
from .exceptions import PhysicsMismatchWarning
from ._warn import user_stacklevel

__all__ = ["PhysicsCheck", "PhysicsMismatchWarning", "check_physics", "MISMATCH"]

#: Normalised RMS error of the solved-forward physics above which it is
#: considered to contradict the data.
MISMATCH = 0.2
#: Largest solved-forward error beyond the measurement noise (fraction of the
#: range) of a physics trusted to teach the network where no data are: in the
#: mismatch study, parameters 10-30% off give 1.5-24% (Van der Pol's mu 30% off:
#: 1.5-2% on one data set, whose ESN then beat the physics-taught network
#: 47-fold), exact or estimated physics below 1% (the four-tank's missing leak
#: term, its outlets estimated: 0.3-0.6%).
TRUSTED = 0.01


@dataclass(frozen=True)
class PhysicsCheck:
    r"""The physics against the measured training record.

    Each error is a normalised RMS error over the ``N`` steps of the record,
    for measured output ``j`` of span ``d_j``:

    .. math::

        e_j = \frac{1}{d_j} \sqrt{\frac{1}{N} \sum_n \big(\hat y_j[n+1] - y_j[n+1]\big)^2},
        \qquad e^{excess}_j = \sqrt{\max(e_j^2 - \sigma_j^2,\; 0)}

    with :math:`\hat y[n+1]` the physics solved one step from the
    reconstructed state at step ``n`` (``one_step_error``) or solved forward
    from the first state (``simulation_error``), and :math:`\sigma_j` the
    relative noise level (:attr:`excess_error`).

    Attributes
    ----------
    one_step_error : ndarray of shape (n_outputs,)
        Normalised RMS error of one-step physics predictions.
    simulation_error : ndarray of shape (n_outputs,)
        Normalised RMS error of the physics solved forward over the record.
    noise_level : ndarray of shape (n_outputs,)
        Estimated measurement noise, relative to each output's span.

    Examples
    --------
    A physics 5% off, 4% of it beyond 3% noise: not contradicting the data,
    but not trusted either:

    >>> import numpy as np
    >>> from sklearn_piesn._physics_check import PhysicsCheck
    >>> check = PhysicsCheck(one_step_error=np.array([0.004]),
    ...                      simulation_error=np.array([0.05]), noise_level=np.array([0.03]))
    >>> check.excess_error, check.contradicts_data, check.consistent
    (array([0.04]), False, False)
    """

    one_step_error: np.ndarray
    simulation_error: np.ndarray
    noise_level: np.ndarray

    @property
    def contradicts_data(self):
        """Whether the solved-forward physics misses some output by more than 20%."""
        return bool(np.any(self.simulation_error > MISMATCH))

    @property
    def excess_error(self):
        """The solved-forward error beyond the measurement noise, per output."""
        return np.sqrt(np.maximum(self.simulation_error ** 2 - self.noise_level ** 2, 0.0))

    @property
    def consistent(self):
        """Whether the physics explains the record within :data:`TRUSTED` beyond the noise."""
        return bool(np.all(self.excess_error <= TRUSTED))


def check_physics(residual, sequences, states, observed, span, scale, noise):
    """Compute the :class:`PhysicsCheck` of ``residual`` on the training record.

    Parameters
    ----------
    residual : callable
        The (estimated) residual.
    sequences : list of (U, Y)
        Physical inputs and measured outputs.
    states : list of ndarray
        The reconstructed full states (the measurements when all are measured).
    observed : ndarray of int
    span : ndarray of shape (n_outputs,)
        Span of each measured output.
    scale : ndarray of shape (n_states,)
        Typical magnitude of each state (solver tolerances).
    noise : ndarray of shape (n_outputs,)
        Estimated noise standard deviation.
    """
    one, sim, weight = [], [], []
    for (U, Y), X in zip(sequences, states):
        if len(U) < 2:
            continue
        with np.errstate(all="ignore"):
            nxt = solve_forward(residual, X[:-1], U[:-1][None], scale)[0]
            one.append(np.mean((nxt[:, observed] - Y[1:]) ** 2, axis=0))
            try:
                run = solve_forward(residual, X[0], U[:-1], scale)
                sim.append(np.mean((run[:, observed] - Y[1:]) ** 2, axis=0))
            except FloatingPointError:
                sim.append(np.full(len(observed), np.inf))
        weight.append(len(U) - 1)
    w = np.asarray(weight, float) / max(sum(weight), 1)
    rms = lambda parts: np.sqrt(np.sum(w[:, None] * np.asarray(parts), axis=0)) / span  # noqa: E731
    out = PhysicsCheck(rms(one), rms(sim), noise / span)
    return out


def warn_if_mismatch(check, names):
    """Warn with :class:`PhysicsMismatchWarning` when the physics contradicts the data."""
    if not check.contradicts_data:
        return
    j = int(np.argmax(check.simulation_error))
    name = names[j] if names is not None and j < len(names) else f"output {j}"
    warnings.warn(
        "The physics explains the measured training record poorly: solved forward "
        f"over the training inputs it misses {name} by {check.simulation_error[j]:.0%} "
        f"of its range (RMS; one step ahead {check.one_step_error[j]:.1%}, measurement "
        f"noise about {check.noise_level[j]:.1%}). Check the residual's units and "
        "equations, let the fit estimate its uncertain parameters (e.g. "
        "plant.residual(dt, estimate=(...)) ), or expect the fit to keep the plain "
        "ESN readout where held-out data show the physics does not help.",
        PhysicsMismatchWarning, stacklevel=user_stacklevel(),
    )
