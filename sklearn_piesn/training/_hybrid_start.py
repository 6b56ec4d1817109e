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

The fit's rule chooses one of four starts (``model_choice_.start``), on
held-out data, since each is right somewhere:

- ``"measured"``: the last measured state, as above;
- ``"smoothed"``: the measured components are the physics' reconstruction
  too, ``s[-1] = \\hat s[-1]``: a noisy last measurement puts an oscillator
  on the wrong phase for good, while the multiple-shooting trajectory through
  the last :data:`SMOOTHING_STEPS` measurements averages the noise out (and,
  with a wrong model, is biased);
- ``"simulated"``: the physics simulated over the last ``k`` steps of the
  history (``k`` the estimator's ``washout``) from the measured state there,
  ``s[n+1] = Phi(s[n], u[n])`` from ``s[-k]``: a stable plant forgets the
  noise of that state, and the parallel hybrid starts so by construction (its
  reservoir is driven by the physics simulated over its warm-up of ``k``
  steps, never by a measurement);
- ``"smoothed-simulated"``: the same from the smoothed state ``k`` steps
  back.  The end of a smoothed trajectory has only the data before it; ``k``
  steps back the smoother has seen ``k`` more measurements after it, so this
  is a fixed-lag smoother, run forward by the physics.
"""

from dataclasses import dataclass

import numpy as np

from .._estimation import estimate_physics
from ..physics._step import PhysicsStep
from ._hybrid_network import RunState

__all__ = ["HistoryStart", "history_states", "measured_columns", "simulated_tail",
           "require_history", "SMOOTHING_STEPS", "STARTS"]

#: The starts the rule chooses from, the first preferred on a tie.
STARTS = ("measured", "smoothed", "simulated", "smoothed-simulated")

#: Steps at the end of a fully measured history that the smoothed start is
#: reconstructed from: enough windows of multiple shooting to average the
#: noise over many samples, few enough that a wrong model's drift over them
#: stays small (and that the estimate costs milliseconds per history).
SMOOTHING_STEPS = 200


def require_history(U_past, Y_past):
    """Refuse a missing history: the physics steps from the last measured state."""
    if U_past is None or Y_past is None:
        raise ValueError("The hybrid steps the physics from the last measured state: pass "
                         "the measured history (U_past and Y_past).")


def measured_columns(S, Y, observed, sensor=None):
    """The states ``S`` with the measured ones put back: ``C^T y + (I - C^T C) s``.

    A reading saturated at a bound of ``sensor`` is put back only where the
    estimate contradicts it (:meth:`~sklearn_piesn._sensor.SensorRange.put_back`).

    Parameters
    ----------
    S : ndarray of shape (n_steps, n_states)
    Y : ndarray of shape (n_steps, n_observed)
    observed : ndarray of int
    sensor : SensorRange, optional

    Returns
    -------
    ndarray of shape (n_steps, n_states)
        A copy.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.training._hybrid_start import measured_columns
    >>> measured_columns(np.zeros((1, 3)), np.array([[1.0, 2.0]]), np.array([2, 0])).tolist()
    [[2.0, 0.0, 1.0]]
    """
    out = np.array(S, dtype=float)
    out[:, observed] = Y if sensor is None else sensor.put_back(out[:, observed], Y)
    return out


def simulated_tail(step, U_past, S_past, k):
    """The history with its last ``k`` states simulated by the physics from the first of them.

    ``s[n+1] = Phi(s[n], u[n])`` from ``s[-k]`` (as given: measured, or
    smoothed), so the last state is where the physics alone is after
    ``k - 1`` steps: the ``"simulated"`` and ``"smoothed-simulated"`` starts.

    Parameters
    ----------
    step : PhysicsStep
    U_past : ndarray of shape (n_past, n_inputs)
    S_past : ndarray of shape (n_past, n_states)
    k : int
        Steps of the tail, the estimator's ``washout`` (clipped to the
        history's length).

    Returns
    -------
    ndarray of shape (n_past, n_states)
        A copy; the rows before the last ``k`` as given.

    Examples
    --------
    A noisy first-order plant: the simulated last state is nearer the
    truth than the last measurement.

    >>> import numpy as np
    >>> from sklearn_piesn.physics._step import PhysicsStep
    >>> from sklearn_piesn.training._hybrid_start import simulated_tail
    >>> def residual(y_next, y, u):
    ...     return y_next - 0.9 * y - 0.1 * u
    >>> step = PhysicsStep.of(residual, np.zeros(1), np.zeros(1), np.ones(1))
    >>> U, x = np.ones((100, 1)), np.ones((100, 1))  # at rest at y = u = 1
    >>> Y = x + np.random.default_rng(0).normal(0, 0.1, x.shape)
    >>> S = simulated_tail(step, U, Y, 50)
    >>> bool(abs(S[-1, 0] - 1) < 0.1 * abs(Y[-1, 0] - 1))
    True
    """
    S = np.array(S_past, dtype=float)
    k = min(max(int(k), 1), len(S))
    if k > 1:
        S[-k + 1:] = step.run(S[-k][None], U_past[-k:-1][:, None, :])[:, 0]
    return S


def history_states(residual, U_past, Y_past, observed, n_states, scale, smoothed=False,
                   sensor=None):
    """Every state over a measured history, as a free run's start sees it.

    With every state measured, no saturated reading and ``smoothed=False``
    the states are the measurements.  Otherwise the physics reconstructs
    them by multiple shooting at fixed parameters
    (:func:`~sklearn_piesn._estimation.estimate_physics`): over the whole
    history where states are unmeasured, over its last
    :data:`SMOOTHING_STEPS` steps otherwise.  Unsmoothed, the measured
    columns are then put back: exactly, or where a reading is saturated at a
    bound of ``sensor``, the reconstruction at or beyond it
    (:meth:`~sklearn_piesn._sensor.SensorRange.put_back`).

    Parameters
    ----------
    residual : callable
    U_past : ndarray of shape (n_past, n_inputs)
    Y_past : ndarray of shape (n_past, n_observed)
    observed : ndarray of int
    n_states : int
    scale : ndarray of shape (n_states,)
    smoothed : bool, default=False
    sensor : SensorRange, optional

    Returns
    -------
    S_past : ndarray of shape (n_past, n_states)

    Examples
    --------
    A first-order plant measured with noise: the smoothed last state is
    nearer the truth than the last measurement.

    >>> import numpy as np
    >>> from sklearn_piesn.training._hybrid_start import history_states
    >>> def residual(y_next, y, u):
    ...     return y_next - 0.9 * y - 0.1 * u
    >>> rng = np.random.default_rng(0)
    >>> U = np.ones((300, 1)); x = np.zeros((300, 1))
    >>> for n in range(299):
    ...     x[n + 1] = 0.9 * x[n] + 0.1 * U[n]
    >>> Y = x + rng.normal(0, 0.05, x.shape)
    >>> S = history_states(residual, U, Y, np.array([0]), 1, np.ones(1), smoothed=True)
    >>> bool(abs(S[-1, 0] - x[-1, 0]) < abs(Y[-1, 0] - x[-1, 0]))
    True
    """
    S = np.zeros(Y_past.shape[:-1] + (n_states,))
    S[:, observed] = Y_past
    hidden = n_states > len(observed)
    saturated = sensor is not None and bool(sensor.saturated(Y_past).any())
    if not hidden and not smoothed and not saturated:
        return S
    lo = 0 if hidden else max(len(Y_past) - SMOOTHING_STEPS, 0)
    fit = estimate_physics(residual, [(U_past[lo:], Y_past[lo:])], observed, n_states, scale,
                           estimate=False, sensor=sensor if saturated else None)
    S[lo:] = np.asarray(fit.states[0][:len(Y_past) - lo], dtype=float)
    if smoothed:
        return S
    return measured_columns(S, Y_past, observed, sensor if saturated else None)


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
    start : {"measured", "smoothed", "simulated", "smoothed-simulated"}, default="measured"
        Where the run starts (see the module): the last measurement, the
        physics' reconstruction of the last state (:func:`history_states`),
        or the physics simulated over the last ``warm_up_steps`` steps
        (:func:`simulated_tail`) from the measured or the smoothed state.
    warm_up_steps : int, default=50
        The tail of a simulated start, the estimator's ``washout`` (the
        parallel hybrid's warm-up, which its network holds too).
    sensor : SensorRange or None, default=None
        Where the sensors saturate: a saturated reading in the history is
        reconstructed by the physics (:func:`history_states`).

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
    start: str = "measured"
    warm_up_steps: int = 50
    sensor: object = None

    def __post_init__(self):
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {self.start!r}.")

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
            The measured columns are ``Y_past`` exactly (a saturated reading
            put back only where the reconstruction contradicts it), unless
            the start is smoothed; the last steps are simulated for the
            simulated start.
        """
        S = history_states(self.residual, U_past, Y_past, self.observed, self.n_states,
                           self.scale, self.start.startswith("smoothed"), self.sensor)
        if not self.start.endswith("simulated"):
            return S
        k = min(max(int(self.warm_up_steps), 1), len(S))
        step = (self.network.physics if self.network is not None
                else PhysicsStep.of(self.residual, S[-k], U_past[-k], self.scale))
        return simulated_tail(step, U_past, S, k)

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
