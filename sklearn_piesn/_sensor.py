"""The sensors' range: readings that saturate at a bound say only that the state is beyond it."""

import warnings
from dataclasses import dataclass

import numpy as np

from ._warn import user_stacklevel

__all__ = ["SensorRange", "looks_clipped", "clip_suggestion", "checked_sensor_range",
           "warn_if_unreadable"]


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
        r"""What the sensors read of outputs ``Y``: :math:`\min(\max(Y, lo), hi)`.

        What is not finite stays so: a run that diverged is no reading at
        the bound.
        """
        Y = np.asarray(Y, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.where(np.isfinite(Y), np.clip(Y, self.lo, self.hi), Y)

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


#: Fewest rows at exactly a column's extreme that look like a sensor's clip
#: (and at least this share of the record): a noisy reading repeats a float
#: exactly only where something holds it there.
CLIP_ROWS, CLIP_SHARE = 5, 0.01
#: How many times the rows of each of the next three levels inward the
#: extreme must hold: a quantised signal (an ADC's steps) dwells near its
#: peak too, in the top levels alike, where a clip piles the record up on one.
CLIP_RATIO = 4.0
#: Least step into a clipped extreme, as a share of the output's span (the
#: median over the times the record reaches it).
CLIP_KINK = 1e-4


def looks_clipped(Y, lengths=None):
    """Per output, the extremes that a record sits at exactly, as a saturating sensor would.

    An extreme looks clipped when the record reads exactly that value in at
    least :data:`CLIP_ROWS` rows and :data:`CLIP_SHARE` of them, in
    :data:`CLIP_RATIO` times as many rows as each of the next three distinct
    values inward (a smooth, or quantised, signal dwells at its peak and just
    below it alike), and reaches it at a rate: the step into it is at least
    :data:`CLIP_KINK` of the span in the median, where a noise-free state
    settling in a steady state creeps to its last bit.  A sensor (or a
    physical bound, a tank running empty) holds a record there.

    Parameters
    ----------
    Y : ndarray of shape (n_steps, n_outputs)
    lengths : list of int, optional
        The lengths of the sequences ``Y`` concatenates: a step into the
        extreme across a sequence's start is none.

    Returns
    -------
    list of (int, str, float)
        ``(output, "hi" or "lo", value)`` for each such extreme.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._sensor import looks_clipped
    >>> y = np.minimum(np.random.default_rng(0).normal(8.0, 2.0, (500, 1)), 10.0)
    >>> looks_clipped(y)
    [(0, 'hi', 10.0)]
    """
    Y = np.asarray(Y, dtype=float)
    need = max(CLIP_ROWS, int(np.ceil(CLIP_SHARE * len(Y))))
    starts = np.cumsum([0] + list(lengths or [len(Y)]))[:-1]
    found = []
    for j in range(Y.shape[1]):
        col = Y[:, j]
        values, counts = np.unique(col, return_counts=True)
        if len(values) < 3:
            continue
        for side, k, inward in (("lo", 0, counts[1:4]), ("hi", -1, counts[-4:-1])):
            if counts[k] < max(need, CLIP_RATIO * inward.max()):
                continue
            at = col == values[k]
            entries = np.flatnonzero(at[1:] & ~at[:-1])   # the step before each
            entries = entries[~np.isin(entries + 1, starts)]
            if len(entries) and np.median(np.abs(col[entries] - values[k])) >= (
                    CLIP_KINK * np.ptp(col)):
                found.append((j, side, float(values[k])))
    return found


def _output_name(names, j):
    return names[j] if names is not None and j < len(names) else f"output {j}"


def _said_clipped(Y, clipped, names=None):
    """``"output 0 reads exactly 10, its maximum, in 85 rows; ..."`` for :func:`looks_clipped`'s list."""
    return "; ".join(
        f"{_output_name(names, j)} reads exactly {value:g}, its "
        f"{'maximum' if side == 'hi' else 'minimum'}, in {np.count_nonzero(Y[:, j] == value)} "
        "rows" for j, side, value in clipped)


def clip_suggestion(Y, lengths=None):
    """What to tell a user whose record :func:`looks_clipped`, or None.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._sensor import clip_suggestion
    >>> y = np.minimum(np.random.default_rng(0).normal(8.0, 2.0, (500, 1)), 10.0)
    >>> print(clip_suggestion(y))  # doctest: +ELLIPSIS
    Y looks clipped: output 0 reads exactly 10, its maximum, in 85 rows, ... pass sensor_range=(None, 10.0) (or ...), ...
    """
    clipped = looks_clipped(Y, lengths)
    if not clipped:
        return None
    m = Y.shape[1]
    bounds = {"lo": [None] * m, "hi": [None] * m}
    for j, side, value in clipped:
        bounds[side][j] = value
    said = _said_clipped(Y, clipped)
    lo, hi = ((b[0] if m == 1 else b) for b in (bounds["lo"], bounds["hi"]))
    return (f"Y looks clipped: {said}, as a sensor that saturates reads. If it does, pass "
            f"sensor_range=({lo!r}, {hi!r}) (or sensor_range='auto', which takes the extremes "
            "found so), so that the physics steps the state beyond the sensor's range and the "
            "outputs are read through it; if the plant itself holds there (a tank running "
            "empty), ignore this.")


#: Relative peak-to-peak below which an output counts as constant.
FLAT_RTOL = 1e-9


def warn_if_unreadable(Y, lengths, model, names=None):
    """Warn where a model without a sensor range trains on readings a sensor could not give.

    Two cases a model that takes ``Y`` as the plant's outputs would learn
    without a word: a record that :func:`looks_clipped` (a saturating
    sensor, whose readings say only that the state is beyond the bound), and
    an output constant over the whole record (a dead sensor, or a column
    that holds no signal to learn).

    Parameters
    ----------
    Y : ndarray of shape (n_steps, n_outputs)
    lengths : list of int or None
        The lengths of the sequences ``Y`` concatenates.
    model : str
        The estimator's class name, for the message.
    names : sequence of str, optional
        The outputs' names (``output_names_in_``).

    Examples
    --------
    >>> import warnings
    >>> import numpy as np
    >>> from sklearn_piesn._sensor import warn_if_unreadable
    >>> y = np.minimum(np.random.default_rng(0).normal(8.0, 2.0, (500, 1)), 10.0)
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     warn_if_unreadable(y, None, "ESNRegressor")
    >>> "reads exactly 10, its maximum" in str(caught[0].message)
    True
    """
    if len(Y) < 2:
        return
    # constant to rounding: a noise-free record held at a steady state drifts
    # in its last bits, which is no clipping either
    flat = np.ptp(Y, axis=0) <= FLAT_RTOL * np.maximum(1.0, np.abs(Y).max(axis=0))
    for j in np.flatnonzero(flat):
        warnings.warn(
            f"Y's {_output_name(names, j)} is constant ({Y[0, j]:g}) over the whole record: a dead "
            f"sensor, a plant held at one steady state, or a column without signal, "
            f"which {model} can only learn as a constant. Check the sensor and the "
            "excitation, or drop the column.", UserWarning, stacklevel=user_stacklevel())
    clipped = [c for c in looks_clipped(Y, lengths) if not flat[c[0]]]
    if clipped:
        warnings.warn(
            f"Y looks clipped: {_said_clipped(Y, clipped, names)}, as a sensor that saturates reads. {model} learns "
            "the readings as the plant's outputs, and its free run is not held to the "
            "sensor's range; HybridESNRegressor(residual=..., sensor_range=...) models "
            "the saturation (the state goes on beyond the bound, the sensor reads the "
            "bound). If the plant itself holds there (a tank running empty), ignore "
            "this.", UserWarning, stacklevel=user_stacklevel())


def checked_sensor_range(value, Y, lengths=None):
    """An estimator's ``sensor_range`` validated against its record ``Y``.

    Returns the :class:`SensorRange` (None without one); ``value="auto"``
    the extremes that :func:`looks_clipped` (None where none does).  Every reading of an
    output beyond its range is an error (a range in other units); some
    readings more than 1% of the data's span beyond it, or a record that
    :func:`looks_clipped` at another value than the bound given, get a
    warning (a saturating sensor reads its bound); without a range, a record
    that looks clipped gets the :func:`clip_suggestion`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._sensor import checked_sensor_range
    >>> checked_sensor_range((0.0, 10.0), np.array([[1.0], [10.0]])).hi.tolist()
    [10.0]
    """
    if isinstance(value, str) and value == "auto":
        return _found_range(Y, lengths)
    sensor = SensorRange.check(value, Y.shape[1])
    if sensor is None:
        suggestion = clip_suggestion(Y, lengths)
        if suggestion:
            warnings.warn(suggestion, UserWarning, stacklevel=user_stacklevel())
        return None
    span = np.ptp(Y, axis=0)
    beyond = (Y < sensor.lo - 0.01 * span) | (Y > sensor.hi + 0.01 * span)
    if beyond.all(axis=0).any():
        j = int(np.flatnonzero(beyond.all(axis=0))[0])
        raise ValueError(
            f"Every reading of output {j} of Y ({Y[:, j].min():g} to {Y[:, j].max():g}) lies "
            f"beyond sensor_range={value!r} (lo={sensor.lo.tolist()}, hi={sensor.hi.tolist()}"
            "): give the range in Y's units, as (lo, hi) with one value per output in each.")
    notes = []
    if beyond.any():
        notes.append(f"{beyond.any(axis=1).mean():.1%} of the rows of Y read more than 1% of "
                     "the data's span beyond it, where a saturated sensor reads its bound")
    for j, side, v in looks_clipped(Y, lengths):
        bound = (sensor.hi if side == "hi" else sensor.lo)[j]
        # a side left unbounded is no claim; float32 data round the bound
        if np.isfinite(bound) and abs(bound - v) > 1e-6 * max(span[j], abs(v)):
            notes.append(f"output {j} reads exactly {v:g}, its "
                         f"{'maximum' if side == 'hi' else 'minimum'}, in "
                         f"{np.count_nonzero(Y[:, j] == v)} rows, as a sensor saturated "
                         f"there would, where the range's {side} for it is {bound:g}")
    if notes:
        message = (f"sensor_range={value!r} may be wrong: " + "; ".join(notes) + ". Give the "
                   "values the sensors read when saturated, in Y's units, as (lo, hi) with "
                   "one value per output in each (not one pair per output). Readings at or "
                   "beyond a bound count as saturated.")
        warnings.warn(message, UserWarning, stacklevel=user_stacklevel())
    return sensor


def _found_range(Y, lengths):
    """The range ``sensor_range="auto"`` takes: the extremes that :func:`looks_clipped`."""
    lo, hi = np.full(Y.shape[1], -np.inf), np.full(Y.shape[1], np.inf)
    found = looks_clipped(Y, lengths)
    for j, side, v in found:
        (hi if side == "hi" else lo)[j] = v
    return SensorRange(lo, hi) if found else None


def _bound(value, unbounded):
    """One side of a range as floats, ``None`` (whole or per entry) as ``unbounded``."""
    if value is None:
        return np.asarray(unbounded, dtype=float)
    entries = np.asarray(value, dtype=object)
    if any(isinstance(v, (str, bytes)) for v in entries.ravel()):
        raise TypeError("a bound is a number, not a string")
    return np.where(entries == None, unbounded, entries).astype(float)  # noqa: E711
