"""Affine scaling of inputs and outputs inside the estimators (dissertation eq. 28)."""

import warnings

import numpy as np

from ._envelope import FAR_OUTSIDE
from ._warn import user_stacklevel


class AffineScaler:
    """A fitted affine map ``z = (v - offset) / scale`` applied column-wise.

    ``method="minmax"`` is the dissertation's eq. 28,
    ``z = (v - v_min) / (v_max - v_min)``, fitted on the training data;
    ``"standard"`` centres on the mean and divides by the standard deviation;
    ``None`` is the identity.  Constant columns get ``scale = 1`` so that they
    map to zero instead of dividing by zero.

    The map is kept as two plain arrays so that the physics loss can apply it to
    torch tensors without importing this class.  ``lo_`` and ``hi_`` keep the
    box the data span (the ``bounds`` given, else each column's minimum and
    maximum) whatever the method: the stability probes hold its corners.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._scaling import AffineScaler
    >>> sc = AffineScaler("standard").fit(np.array([[0.0], [1.0], [5.0]]))
    >>> sc.transform(np.array([[2.0]])).round(3).tolist(), sc.lo_.tolist(), sc.hi_.tolist()
    ([[0.0]], [0.0], [5.0])
    """

    def __init__(self, method="minmax"):
        self.method = method

    def fit(self, V, bounds=None):
        """Fit the map on the rows of ``V``.

        ``bounds``, an already validated ``(lo, hi)`` pair of arrays, replaces
        the data's minimum and maximum of the min-max method: the known
        physical range of each column (actuator limits, tank heights).
        """
        V = np.asarray(V, dtype=float)
        n = V.shape[1]
        self.lo_, self.hi_ = ((np.asarray(bounds[0], float), np.asarray(bounds[1], float))
                              if bounds is not None else (V.min(axis=0), V.max(axis=0)))
        if bounds is not None:
            offset, scale = bounds[0], bounds[1] - bounds[0]
        elif self.method == "minmax":
            lo, hi = V.min(axis=0), V.max(axis=0)
            offset, scale = lo, hi - lo
        elif self.method == "standard":
            offset, scale = V.mean(axis=0), V.std(axis=0)
        elif self.method is None:
            offset, scale = np.zeros(n), np.ones(n)
        else:  # pragma: no cover - guarded by parameter validation
            raise ValueError(f"Unknown scaling {self.method!r}.")
        scale = np.where(scale > np.finfo(float).eps * (1 + np.abs(offset)), scale, 1.0)
        self.offset_ = offset
        self.scale_ = scale
        return self

    @classmethod
    def from_parts(cls, method, offset, scale):
        """A fitted scaler with the given per-column ``offset`` and ``scale``."""
        scaler = cls(method)
        scaler.offset_ = np.asarray(offset, dtype=float)
        scaler.scale_ = np.asarray(scale, dtype=float)
        return scaler

    def transform(self, V):
        return (V - self.offset_) / self.scale_

    def inverse_transform(self, Z):
        return Z * self.scale_ + self.offset_


def check_range(value, n_columns, name, method, per="column"):
    """Validate a user's ``(lo, hi)`` range of ``n_columns`` columns.

    Returns the pair as two float arrays of shape (n_columns,), or None when
    ``value`` is None.  ``per`` names what each value bounds in messages
    (``"state"`` for a range over every state, measured or not).
    """
    if value is None:
        return None
    if method != "minmax":
        raise ValueError(
            f"{name} fixes the min-max scaling and needs scaling='minmax'; got "
            f"scaling={method!r}. Set scaling='minmax' or {name}=None."
        )
    try:
        lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (n_columns,)).copy()
                  for v in value)
    except (TypeError, ValueError):
        try:
            shape = np.shape(value) if not isinstance(value, str) else ()
        except ValueError:  # a ragged pair has no shape
            shape = ()
        hint = (f" It has shape {shape}: transposed? Pass it as (lo, hi), shape (2, {n_columns})."
                if shape == (n_columns, 2) else "")
        raise ValueError(
            f"{name} must be a pair (lo, hi) of scalars or of arrays with one value "
            f"per {per} ({n_columns}), as an array of shape (2, {n_columns}); got "
            f"{value!r}.{hint}"
        ) from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        hint = (f" A (lo, hi) pair is an array of shape (2, {n_columns}), row 0 the lows; "
                "a range given as one (lo, hi) row per column is transposed."
                if n_columns == 2 and np.asarray(value, dtype=object).shape == (2, 2) else "")
        raise ValueError(
            f"{name} needs finite bounds with hi > lo in every {per}; got "
            f"lo={lo.tolist()}, hi={hi.tolist()}.{hint}"
        )
    return lo, hi


_FIXES_THE_SCALING = "which fixes the scaling: the reservoir sees it far outside [0, 1]"


def warn_if_far_outside(V, bounds, name, data_name, far=FAR_OUTSIDE, why=_FIXES_THE_SCALING,
                        advice=None):
    """Warn when the data lie far outside a declared ``(lo, hi)`` range.

    A declared range fixes the scaling, so data far outside it reach the
    reservoir far outside [0, 1]; more than ``far`` spans outside (outside
    the range doubled about its centre, as for :class:`OutputRangeWarning`'s
    predictions) is more likely a range in other units than a plant that
    strayed.

    Parameters
    ----------
    V : ndarray of shape (n_rows, n_columns)
    bounds : pair of ndarray of shape (n_columns,) or None
        The validated range (:func:`check_range`); None: nothing to check.
    name, data_name : str
        The range's parameter and the data's argument, for the message.
    far : float, default=FAR_OUTSIDE
        0.5, as for predictions.
    why : str, optional
        What the range does, for the message (by default: it fixes the
        scaling of the data).
    advice : str, optional
        What to do, for the message (by default: check the range's units or
        scale by the data).

    Examples
    --------
    >>> import warnings
    >>> import numpy as np
    >>> from sklearn_piesn._scaling import warn_if_far_outside
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     warn_if_far_outside(np.array([[0.5], [37.0]]), (np.zeros(1), np.ones(1)),
    ...                         "output_range", "Y")
    >>> "36.0 spans outside output_range" in str(caught[0].message)
    True
    """
    if bounds is None or len(V) == 0:
        return
    lo, hi = bounds
    span = hi - lo
    # a column constant over the training data (an unforced input) has no
    # span to measure in: it is not judged
    ok = span > 0
    span = np.where(ok, span, 1.0)
    below, above = (lo - V.min(axis=0)) / span, (V.max(axis=0) - hi) / span
    out = np.where(ok, np.maximum(below, above), 0.0)
    j = int(np.argmax(out))
    if out[j] > far:
        value = V[:, j].min() if below[j] >= above[j] else V[:, j].max()
        if advice is None:
            advice = f"Check the range's units, or set {name}=None to scale by the data."
        warnings.warn(
            f"{data_name} reaches {value:g} in column {j}, {out[j]:.1f} spans outside "
            f"{name} ({lo[j]:g}, {hi[j]:g}), {why}. {advice}", UserWarning,
            stacklevel=user_stacklevel())


def check_state_range(value, n_states, method, Y, observed, role):
    """:func:`check_range` of ``state_range``, the measured columns checked against ``Y``.

    Parameters
    ----------
    value : pair (lo, hi) or None
    n_states : int
    method : str
        The estimator's ``scaling``.
    Y : ndarray of shape (n_rows, n_observed)
        The measured states.
    observed : ndarray of int
        The state each column of ``Y`` measures.
    role : str
        What the range does in the estimator, for the warning.

    Returns
    -------
    pair of ndarray of shape (n_states,), or None

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._scaling import check_state_range
    >>> lo, hi = check_state_range((0.0, 2.0), 3, "minmax", np.ones((4, 1)), np.array([1]),
    ...                            "and it scales the unmeasured states")
    >>> hi.tolist()
    [2.0, 2.0, 2.0]
    """
    bounds = check_range(value, n_states, "state_range", method, per="state")
    if bounds is not None:
        # measured states are scaled as Y is: this checks the range's units
        warn_if_far_outside(Y, (bounds[0][observed], bounds[1][observed]), "state_range", "Y",
                            why=f"so it is likely in other units than the measurements, {role}")
    return bounds
