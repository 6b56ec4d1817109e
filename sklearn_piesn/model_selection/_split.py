"""Cross-validation splitters that keep one sequence in time order.

A reservoir is driven through its training rows in order, and a validation
fold is scored as a free run that continues from the measured rows just
before it.  Both need contiguous stretches of the sequence: the splitters here
yield them, and :func:`check_time_cv` refuses the splitters that do not (for
example scikit-learn's ``KFold``, whose training sets join the stretches on
both sides of the validation fold as if they were consecutive).

The test indices of a fold begin ``history`` rows *before* its validation
block.  ``ESNRegressor.score`` uses its first ``washout`` rows as measured
history (teacher forcing) and scores the free run over the rest, so with
``history == washout`` it scores exactly the validation block, continuing
from the measured history that precedes it.
"""

import math
import numbers
import warnings

import numpy as np
from sklearn.model_selection import BaseCrossValidator, check_cv
from sklearn.utils.validation import _num_samples

from .._warn import user_stacklevel

__all__ = ["ContiguousSplit", "ForwardChainingSplit", "check_time_cv"]

# The dissertation's split of 800 rows: 500 train, 300 validation (sec. 4.4, 5.1.2).
_DEFAULT_VAL_FRACTION = 300 / 800


def _check_history(history):
    if isinstance(history, bool) or not isinstance(history, numbers.Integral) or history < 0:
        raise ValueError(
            f"history must be an integer >= 0 (the estimator's washout), got {history!r}."
        )
    return int(history)


def _rows(value, name, n_samples, rounding):
    """Turn an int count or a float fraction in (0, 1) into a row count."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an int or a float in (0, 1), got {value!r}.")
    if isinstance(value, numbers.Integral):
        if value < 1:
            raise ValueError(f"{name} must be >= 1 row, got {value}.")
        return int(value)
    if isinstance(value, numbers.Real):
        if not 0 < value < 1:
            raise ValueError(
                f"{name}={value!r}: a float is a fraction of the rows and must lie in "
                "(0, 1); pass an int for a number of rows."
            )
        return int(rounding(value * n_samples))
    raise ValueError(f"{name} must be an int or a float in (0, 1), got {value!r}.")


class _TimeSplitter(BaseCrossValidator):
    """Shared part: validation of X and assembly of the folds."""

    def _folds(self, n_samples):  # pragma: no cover - abstract
        raise NotImplementedError

    def split(self, X, y=None, groups=None):
        """Generate indices of the training rows and the scored rows.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            The input sequence ``U`` (only its length is used).
        y : array-like, default=None
            Ignored, present for API compatibility.
        groups : array-like, default=None
            Ignored, present for API compatibility.

        Yields
        ------
        train : ndarray of int
            Contiguous training rows, all before the validation block.
        test : ndarray of int
            ``history`` measured rows immediately before the validation block,
            followed by the validation block itself.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.model_selection import ForwardChainingSplit
        >>> cv = ForwardChainingSplit(n_splits=2, val_size=100, history=10)
        >>> [(int(tr[-1]), int(te[0]), int(te[-1])) for tr, te in cv.split(np.zeros((300, 1)))]
        [(99, 90, 199), (199, 190, 299)]
        """
        n_samples = _num_samples(X)
        history = _check_history(self.history)
        for (a, b), (v0, v1) in self._folds(n_samples):
            if v0 - history < 0:
                raise ValueError(
                    f"history={history} rows are needed before the validation block "
                    f"starting at row {v0}; reduce history or give more training rows."
                )
            yield np.arange(a, b), np.arange(v0 - history, v1)

    def get_n_splits(self, X=None, y=None, groups=None):
        """Number of folds.

        Parameters
        ----------
        X, y, groups : object
            Ignored, present for API compatibility.

        Returns
        -------
        n_splits : int
            How many (train, test) pairs :meth:`split` yields.

        Examples
        --------
        >>> from sklearn_piesn.model_selection import ContiguousSplit, ForwardChainingSplit
        >>> ContiguousSplit().get_n_splits(), ForwardChainingSplit(n_splits=4).get_n_splits()
        (1, 4)
        """
        return self._n_splits()


class ContiguousSplit(_TimeSplitter):
    """One contiguous train/validation split of a single sequence.

    The dissertation's split for hyperparameter search (sec. 4.4): rows
    ``[0, n_train)`` train the network and the next ``n_val`` rows validate it.
    Rows after the validation block (if any) are left out.  The test indices
    start ``history`` rows before the validation block, so that an estimator
    with ``washout == history`` scores the free run over the validation block
    continuing from the measured training rows that precede it.

    Parameters
    ----------
    n_train : int, float or None, default=None
        Training rows: a count, or a fraction in (0, 1) of the rows (rounded
        down).  None: every row before the validation block.
    n_val : int, float or None, default=None
        Validation rows: a count, or a fraction in (0, 1) (rounded up).  None:
        every row after the training block, or, when ``n_train`` is also None,
        the last 3/8 of the rows (the dissertation's 300 of 800).
    history : int, default=50
        Measured rows before the validation block that are included at the
        start of the test indices; set it to the estimator's ``washout`` (50 in
        the dissertation and by default in :class:`~sklearn_piesn.ESNRegressor`).

    See Also
    --------
    ForwardChainingSplit : Several folds with expanding training windows.
    check_time_cv : Checks that any ``cv`` keeps time order.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.model_selection import ContiguousSplit
    >>> cv = ContiguousSplit(n_train=500, n_val=300, history=50)
    >>> train, test = next(cv.split(np.zeros((800, 1))))
    >>> train[[0, -1]], test[[0, -1]]
    (array([  0, 499]), array([450, 799]))
    """

    def __init__(self, n_train=None, n_val=None, *, history=50):
        self.n_train = n_train
        self.n_val = n_val
        self.history = history

    def _n_splits(self):
        return 1

    def _folds(self, n_samples):
        if self.n_train is None and self.n_val is None:
            n_val = math.ceil(_DEFAULT_VAL_FRACTION * n_samples)
            n_train = n_samples - n_val
        elif self.n_val is None:
            n_train = _rows(self.n_train, "n_train", n_samples, math.floor)
            n_val = n_samples - n_train
        elif self.n_train is None:
            n_val = _rows(self.n_val, "n_val", n_samples, math.ceil)
            n_train = n_samples - n_val
        else:
            n_train = _rows(self.n_train, "n_train", n_samples, math.floor)
            n_val = _rows(self.n_val, "n_val", n_samples, math.ceil)
        if n_train < 1 or n_val < 1 or n_train + n_val > n_samples:
            raise ValueError(
                f"ContiguousSplit(n_train={self.n_train!r}, n_val={self.n_val!r}) "
                f"needs at least one training and one validation row within the "
                f"{n_samples} rows given; got {n_train} training and {n_val} "
                "validation rows."
            )
        return [((0, n_train), (n_train, n_train + n_val))]


class ForwardChainingSplit(_TimeSplitter):
    """Forward-chaining (expanding window) splits of a single sequence.

    The last ``n_splits * val_size`` rows are cut into ``n_splits``
    consecutive validation blocks; fold ``k`` trains on every row before its
    block (or on the last ``max_train_size`` of them) and validates on the
    block.  As in :class:`ContiguousSplit`, the test indices start ``history``
    rows before the block, so the block is scored as a free run continuing
    from the measured rows that precede it.  Training sets grow with ``k``;
    every fold respects time order.

    Parameters
    ----------
    n_splits : int, default=3
        Number of folds, >= 1.
    val_size : int or None, default=None
        Rows per validation block; None: ``n_samples // (n_splits + 1)``.
    max_train_size : int or None, default=None
        Keep only the last ``max_train_size`` rows before each block for
        training (a sliding window); None keeps all (an expanding window).
    history : int, default=50
        Measured rows before each validation block included at the start of
        its test indices; set it to the estimator's ``washout``.

    See Also
    --------
    ContiguousSplit : The dissertation's single split.
    sklearn.model_selection.TimeSeriesSplit : The same folds without history.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.model_selection import ForwardChainingSplit
    >>> cv = ForwardChainingSplit(n_splits=3, val_size=100, history=20)
    >>> for train, test in cv.split(np.zeros((500, 1))):
    ...     print(train[[0, -1]], test[[0, -1]])
    [  0 199] [180 299]
    [  0 299] [280 399]
    [  0 399] [380 499]
    """

    def __init__(self, n_splits=3, *, val_size=None, max_train_size=None, history=50):
        self.n_splits = n_splits
        self.val_size = val_size
        self.max_train_size = max_train_size
        self.history = history

    def _n_splits(self):
        if (
            isinstance(self.n_splits, bool)
            or not isinstance(self.n_splits, numbers.Integral)
            or self.n_splits < 1
        ):
            raise ValueError(f"n_splits must be an integer >= 1, got {self.n_splits!r}.")
        return int(self.n_splits)

    def _folds(self, n_samples):
        k = self._n_splits()
        if self.val_size is None:
            val = n_samples // (k + 1)
        else:
            val = _rows(self.val_size, "val_size", n_samples, math.ceil)
            if not isinstance(self.val_size, numbers.Integral):
                raise ValueError(f"val_size must be an int, got {self.val_size!r}.")
        first = n_samples - k * val
        if val < 1 or first < 1:
            raise ValueError(
                f"ForwardChainingSplit(n_splits={k}, val_size={self.val_size!r}) "
                f"does not fit {n_samples} rows: {k} validation blocks of {val} rows "
                f"leave {first} rows for the first training set; lower n_splits or "
                "val_size."
            )
        if self.max_train_size is not None:
            m = self.max_train_size
            if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 1:
                raise ValueError(f"max_train_size must be an int >= 1 or None, got {m!r}.")
        folds = []
        for i in range(k):
            v0 = first + i * val
            a = 0 if self.max_train_size is None else max(0, v0 - self.max_train_size)
            folds.append(((a, v0), (v0, v0 + val)))
        return folds


def _stretches(idx):
    """Contiguous [start, stop) stretches of a sorted index array."""
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks] + 1, [idx[-1] + 1]])
    return list(zip(starts.tolist(), stops.tolist()))


def washout_of(estimator):
    """The estimator's ``washout``, a Pipeline's last step's included; None if it has none."""
    if estimator is None:
        return None
    params = estimator.get_params(deep=True)
    if "washout" in params:
        return params["washout"]
    nested = [v for k, v in params.items() if k.endswith("__washout")]
    return nested[0] if len(nested) == 1 else None


def _fix_hint():
    return (
        "Use sklearn_piesn.model_selection.ContiguousSplit (one train/validation "
        "split) or ForwardChainingSplit (expanding windows) as cv."
    )


def _check_fold(i, train, test, n_samples, washout):
    """Raise the ValueError of fold ``i`` if it does not keep the sequence in time order."""
    train, test = np.asarray(train), np.asarray(test)
    if train.dtype == bool:
        train = np.flatnonzero(train)
    if test.dtype == bool:
        test = np.flatnonzero(test)
    if len(train) == 0 or len(test) == 0:
        raise ValueError(f"cv fold {i} has an empty training or validation set.")
    for name, idx in (("training", train), ("validation", test)):
        if idx.min() < 0 or idx.max() >= n_samples:
            raise ValueError(
                f"cv fold {i}: {name} indices fall outside the {n_samples} rows."
            )
    if np.any(np.diff(train) != 1):
        parts = _stretches(np.unique(train))
        if np.any(np.diff(train) <= 0) and len(parts) == 1:
            problem = "are not in increasing order"
        else:
            shown = ", ".join(f"{a}..{b - 1}" for a, b in parts[:3])
            problem = (
                f"join non-adjacent stretches ({shown}{', ...' if len(parts) > 3 else ''}) "
                "into one sequence, so the reservoir would run across the jump as "
                "if the rows were consecutive (what KFold and a mid-sequence "
                "PredefinedSplit do)"
            )
        raise ValueError(f"cv fold {i}: the training rows {problem}. " + _fix_hint())
    if np.any(np.diff(test) != 1):
        raise ValueError(
            f"cv fold {i}: the validation rows are not one increasing contiguous "
            "stretch, so they cannot be scored as one free run. " + _fix_hint()
        )
    a, b = int(train[0]), int(train[-1]) + 1
    t0, t1 = int(test[0]), int(test[-1]) + 1
    if a > t0:
        raise ValueError(
            f"cv fold {i}: the training rows {a}..{b - 1} lie after validation "
            f"rows {t0}..{t1 - 1}; the model would be trained on the future of "
            "what it is scored on. " + _fix_hint()
        )
    overlap = max(0, min(b, t1) - t0)
    if b >= t1:
        raise ValueError(
            f"cv fold {i}: the training rows {a}..{b - 1} cover the whole "
            f"validation fold {t0}..{t1 - 1}; nothing is left to score honestly."
        )
    if washout is not None and overlap > washout:
        raise ValueError(
            f"cv fold {i}: the first {overlap} rows of the validation fold are "
            f"training rows, but the estimator's washout={washout} uses only "
            f"{washout} rows as history, so score would include "
            f"{overlap - washout} rows it was trained on. Set the splitter's "
            f"history={washout} (the estimator's washout)."
        )


def check_time_cv(cv, n_samples, *, estimator=None, groups=None):
    """Check that a cross-validation strategy keeps one sequence in time order.

    Every fold must train on one contiguous stretch of rows and validate on a
    later contiguous stretch.  Training rows may overlap only the first rows of
    the validation fold (the measured history a free run continues from), and
    when ``estimator`` is given, at most its ``washout`` of them, since
    ``score`` treats exactly that many rows as history and scores the rest.

    Parameters
    ----------
    cv : cross-validation splitter or iterable of (train, test) pairs
        What would be passed as ``cv`` to ``GridSearchCV``,
        ``cross_validate`` or ``OptunaSearchCV``.  An int or None is refused
        (scikit-learn turns it into ``KFold``).
    n_samples : int
        Number of rows of the sequence that will be split.
    estimator : estimator, default=None
        When given, its ``washout`` bounds the overlap allowed between the
        training rows and the start of a validation fold.
    groups : array-like of shape (n_samples,), default=None
        Passed to ``cv.split`` for group-based splitters.

    Returns
    -------
    cv : cross-validation splitter
        ``cv`` itself, or a reusable wrapper when an iterable was given.

    Raises
    ------
    ValueError
        Naming the fold and the problem: shuffled rows, a training set that
        joins non-adjacent stretches (``KFold``, a mid-sequence
        ``PredefinedSplit``), a validation fold that is not contiguous,
        training rows after validation rows, or validation rows that were also
        trained on beyond the washout.

    Warns
    -----
    UserWarning
        When a splitter of this package has ``history`` smaller than the
        estimator's ``washout`` (then the first validation rows are used as
        history and not scored).

    Examples
    --------
    >>> from sklearn.model_selection import KFold
    >>> from sklearn_piesn.model_selection import ContiguousSplit, check_time_cv
    >>> cv = check_time_cv(ContiguousSplit(500, 300), 800)
    >>> try:
    ...     check_time_cv(KFold(5), 800)
    ... except ValueError as exc:
    ...     print(str(exc).split(";")[0])
    cv fold 0: the training rows 160..799 lie after validation rows 0..159
    """
    if cv is None or (isinstance(cv, numbers.Integral) and not isinstance(cv, bool)):
        raise ValueError(
            f"cv={cv!r} makes scikit-learn use KFold, whose training sets join the "
            "stretches before and after each validation fold as if they were one "
            "sequence, and whose early folds train on the future. " + _fix_hint()
        )
    if getattr(cv, "shuffle", False):
        raise ValueError(
            f"cv={cv!r} shuffles the rows of the sequence; a reservoir needs "
            "consecutive rows. " + _fix_hint()
        )
    cv = check_cv(cv)
    washout = washout_of(estimator)
    X = np.zeros((n_samples, 1))
    n_folds = 0
    for i, (train, test) in enumerate(cv.split(X, None, groups)):
        n_folds += 1
        _check_fold(i, train, test, n_samples, washout)
    if n_folds == 0:
        raise ValueError(f"cv={cv!r} yields no folds.")
    history = getattr(cv, "history", None)
    if (
        isinstance(cv, _TimeSplitter)
        and washout is not None
        and isinstance(history, numbers.Integral)
        and history < washout
    ):
        warnings.warn(
            f"{type(cv).__name__}(history={history}) is smaller than the estimator's "
            f"washout={washout}: score uses the first {washout - history} validation "
            f"rows of every fold as history and does not score them. Set "
            f"history={washout}.",
            UserWarning,
            stacklevel=user_stacklevel(),
        )
    return cv
