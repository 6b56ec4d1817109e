"""The range a plant's outputs can take, and how far a free run leaves it.

A free run feeds the network's own outputs back.  When the closed loop is
unstable it can leave the physical range of the plant by orders of magnitude
(a tank level of 4,000 cm on a plant whose levels stay below 25 cm) while a
short validation split still looks fine.  This module holds the one
definition of the range (:class:`OutputEnvelope`) and of the excursion from
it (:class:`RangeExcursion`), used by the estimators' warnings, by
:meth:`ESNRegressor.output_excursion <sklearn_piesn.ESNRegressor.output_excursion>`,
by the free-run scorers' stability probe and by the PI-ESN's candidate checks.

The excursion of an output value ``y`` from an envelope ``[lo, hi]`` is
measured in units of the envelope's span:

.. math::

    e(y) = \\frac{\\max(lo - y,\\; y - hi,\\; 0)}{hi - lo}

so ``e = 0`` inside, and ``e = 0.5`` on the boundary of the envelope doubled
about its centre ("twice the envelope").
"""

import warnings
from dataclasses import dataclass

import numpy as np

from .exceptions import OutputRangeWarning
from ._warn import user_stacklevel

__all__ = ["OutputEnvelope", "RangeExcursion", "OutputRangeWarning", "FAR_OUTSIDE",
           "TRAINING_MARGIN"]

#: Excursion (in spans) beyond which a prediction is "far outside" the
#: physical range: outside the envelope doubled about its centre.
FAR_OUTSIDE = 0.5
#: Margin added on each side of the training range when no ``output_range``
#: is known, as a fraction of the training span.
TRAINING_MARGIN = 0.25


@dataclass(frozen=True)
class RangeExcursion:
    """How far a sequence of outputs leaves an :class:`OutputEnvelope`.

    Attributes
    ----------
    max_excess : ndarray of shape (n_outputs,)
        Largest excursion of each output, in units of the envelope's span
        (0: never outside; 0.5: reaches twice the envelope).
    fraction_outside : ndarray of shape (n_outputs,)
        Fraction of the steps at which each output lies outside the envelope.
    first_far_step : int or None
        First step at which some output is more than
        :data:`FAR_OUTSIDE` spans outside, None if never.
    lo, hi : ndarray of shape (n_outputs,)
        The envelope, in the outputs' units.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._envelope import OutputEnvelope
    >>> env = OutputEnvelope(np.array([0.0]), np.array([10.0]), "output_range")
    >>> exc = env.excursion(np.array([[5.0], [12.0], [30.0]]))
    >>> exc.max_excess, exc.first_far_step, exc.far
    (array([2.]), 2, True)
    """

    max_excess: np.ndarray
    fraction_outside: np.ndarray
    first_far_step: object
    lo: np.ndarray
    hi: np.ndarray

    @property
    def far(self):
        """Whether some output left the envelope by more than :data:`FAR_OUTSIDE`."""
        return self.first_far_step is not None

    @property
    def worst(self):
        """The largest excursion over all outputs, in spans."""
        return float(np.max(self.max_excess)) if self.max_excess.size else 0.0


@dataclass(frozen=True)
class OutputEnvelope:
    """The range ``[lo, hi]`` of each output, with where it came from.

    Parameters
    ----------
    lo, hi : ndarray of shape (n_outputs,)
        Bounds in the outputs' units, ``hi > lo``.
    source : str
        ``"output_range"`` (known to the user) or ``"training range"`` (the
        training data's minimum and maximum widened by
        :data:`TRAINING_MARGIN` of the span on each side).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._envelope import OutputEnvelope
    >>> env = OutputEnvelope.from_training(np.array([[0.0], [4.0]]))
    >>> env.lo, env.hi
    (array([-1.]), array([5.]))
    """

    lo: np.ndarray
    hi: np.ndarray
    source: str

    @classmethod
    def from_training(cls, Y):
        """The training range widened by :data:`TRAINING_MARGIN` of its span."""
        lo, hi = Y.min(axis=0), Y.max(axis=0)
        span = np.where(hi > lo, hi - lo, np.maximum(np.abs(hi), 1.0))
        return cls(lo - TRAINING_MARGIN * span, hi + TRAINING_MARGIN * span, "training range")

    @property
    def span(self):
        return self.hi - self.lo

    def excess(self, Y):
        """Per-step, per-output excursion ``e(y)`` in spans (see the module)."""
        Y = np.asarray(Y, dtype=float).reshape(-1, len(self.lo))
        with np.errstate(invalid="ignore", over="ignore"):
            e = np.maximum(np.maximum(self.lo - Y, Y - self.hi), 0.0) / self.span
        return np.where(np.isfinite(e), e, np.inf)

    def excess_amount(self, Y):
        """Per-step, per-output distance outside the envelope, in output units."""
        Y = np.asarray(Y, dtype=float).reshape(-1, len(self.lo))
        with np.errstate(invalid="ignore", over="ignore"):
            d = np.maximum(np.maximum(self.lo - Y, Y - self.hi), 0.0)
        return np.where(np.isfinite(d), d, np.inf)

    def excursion(self, Y):
        """A :class:`RangeExcursion` of the outputs ``Y`` (rows are steps)."""
        e = self.excess(Y)
        n = len(self.lo)
        if e.shape[0] == 0:
            return RangeExcursion(np.zeros(n), np.zeros(n), None, self.lo, self.hi)
        far = np.any(e > FAR_OUTSIDE, axis=1)
        first = int(np.argmax(far)) if far.any() else None
        return RangeExcursion(e.max(axis=0), np.mean(e > 0, axis=0), first, self.lo, self.hi)


def warn_if_far(excursion, what, names, range_given=False):
    """Warn with :class:`OutputRangeWarning` when ``excursion.far``.

    The message names the run (``what``), the worst output and the
    estimator parameters that usually tame an unstable feedback loop; it
    suggests passing ``output_range`` only where none was given
    (``range_given``: the envelope is then the data's range, widened).
    """
    if not excursion.far:
        return
    j = int(np.argmax(excursion.max_excess))
    name = names[j] if names is not None and j < len(names) else f"output {j}"
    warnings.warn(
        f"{what} leaves the known output range by far: {name} reaches "
        f"{excursion.max_excess[j]:.3g} times the range's span outside "
        f"[{excursion.lo[j]:.4g}, {excursion.hi[j]:.4g}] (first at step "
        f"{excursion.first_far_step}). The free run's feedback loop is probably "
        "unstable; try a larger ridge, a smaller feedback_scaling, or "
        "feedback_noise > 0 (noise on the fed-back outputs while training)"
        + (", and check that output_range is in Y's units." if range_given else
           ", and pass output_range if the physical range is known."),
        OutputRangeWarning, stacklevel=user_stacklevel(),
    )
