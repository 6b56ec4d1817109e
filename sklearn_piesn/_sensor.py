"""The sensors' range: readings that saturate at a bound say only that the state is beyond it."""

from dataclasses import dataclass

import numpy as np

__all__ = ["SensorRange"]


@dataclass(frozen=True, eq=False)  # arrays inside: equality would be ambiguous
class SensorRange:
    r"""The range each measured output's sensor reads, and what a saturated reading means.

    A sensor that saturates reads :math:`y = \min(\max(C s, y_{lo}), y_{hi})`:
    within its range the reading is the state, at a bound it says only that
    the state is at or beyond that bound.  A reading at or beyond a bound is
    *saturated*.  The hybrid's physics keeps stepping the state itself (a
    tank's level goes on rising above a level sensor's top), and every
    reported output is the sensor's reading of it.

    Attributes
    ----------
    lo, hi : ndarray of shape (n_outputs,)
        The bounds in the outputs' units; ``-inf`` or ``inf`` where a sensor
        does not saturate on that side.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._sensor import SensorRange
    >>> sensor = SensorRange.check((0.0, 12.0), 1)
    >>> Y = np.array([[3.0], [12.0], [12.0]])
    >>> sensor.saturated(Y).ravel().tolist()
    [False, True, True]
    >>> sensor.read(np.array([[13.5]])).tolist()
    [[12.0]]
    >>> sensor.put_back(np.array([[2.9], [11.0], [13.0]]), Y).ravel().tolist()
    [3.0, 12.0, 13.0]
    """

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def check(cls, value, n_outputs, name="sensor_range"):
        """Validate a user's ``(lo, hi)``: each a scalar or one value per output.

        ``None`` (for a side, or an output's entry) or an infinity: no bound
        there.  Returns None for ``value=None`` or where nothing is bounded.
        """
        if value is None:
            return None
        try:
            lo, hi = value
            lo, hi = (np.broadcast_to(_bound(v, inf), (n_outputs,)).copy()
                      for v, inf in ((lo, -np.inf), (hi, np.inf)))
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be a pair (lo, hi) of scalars or of arrays with one value per "
                f"measured output ({n_outputs}), None or +-inf for a side that does not "
                f"saturate; got {value!r}.") from None
        if np.any(np.isnan(lo) | np.isnan(hi)) or not np.all(hi > lo):
            raise ValueError(
                f"{name} needs hi > lo for every output (NaN is not a bound); got "
                f"lo={lo.tolist()}, hi={hi.tolist()}.")
        if np.all(np.isinf(lo)) and np.all(np.isinf(hi)):
            return None
        return cls(lo, hi)

    def above(self, Y):
        """Where a reading is at or above its top (bool, ``Y``'s shape)."""
        return np.asarray(Y) >= self.hi

    def below(self, Y):
        """Where a reading is at or below its bottom (bool, ``Y``'s shape)."""
        return np.asarray(Y) <= self.lo

    def saturated(self, Y):
        """Where a reading is saturated (bool, ``Y``'s shape)."""
        return self.above(Y) | self.below(Y)

    def read(self, Y):
        r"""What the sensors read of outputs ``Y``: :math:`\min(\max(Y, lo), hi)`."""
        return np.clip(Y, self.lo, self.hi)

    def put_back(self, S_obs, Y):
        r"""Estimated measured states ``S_obs`` made consistent with the readings ``Y``.

        Unsaturated: the reading.  Saturated at the top: the estimate, raised
        to the reading where it is below it (:math:`\max(\hat s, y)`); at the
        bottom, :math:`\min(\hat s, y)`.
        """
        S_obs, Y = np.asarray(S_obs, dtype=float), np.asarray(Y, dtype=float)
        out = np.where(self.above(Y), np.maximum(S_obs, Y), Y)
        return np.where(self.below(Y), np.minimum(S_obs, Y), out)

    def one_sided(self, error, Y):
        """Errors ``model - reading`` with a saturated reading's consistent side zeroed.

        A state at or beyond the bound its sensor saturates at agrees with
        the reading: above the top, ``min(error, 0)``; below the bottom,
        ``max(error, 0)``.  Returns the errors and where they depend on the
        model (the derivative's mask).
        """
        above, below = self.above(Y), self.below(Y)
        active = ~((above & (error >= 0)) | (below & (error <= 0)))
        return np.where(active, error, 0.0), active


def _bound(value, unbounded):
    """One side of a range as floats, ``None`` (whole or per entry) as ``unbounded``."""
    if value is None:
        return np.asarray(unbounded, dtype=float)
    entries = np.asarray(value, dtype=object)
    if any(isinstance(v, (str, bytes)) for v in entries.ravel()):
        raise TypeError("a bound is a number, not a string")
    return np.where(entries == None, unbounded, entries).astype(float)  # noqa: E711
