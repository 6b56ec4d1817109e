"""One canonical form for every accepted sequence input.

Estimators accept a single sequence (a 2-D array of shape ``(n_steps, n_features)``),
a list or tuple of such sequences (several experiments), or a 3-D array of shape
``(n_sequences, n_steps, n_features)``.  :func:`as_sequence_list` turns all of them
into a list of 2-D arrays, so that no other code has to look at ``ndim``.

numpy's own errors for nested lists that are not rectangular ("setting an array
element with a sequence", "all the input array dimensions except for the
concatenation axis must match exactly") name neither the argument nor the
sequence; :func:`as_array`, :func:`ndim` and :func:`concatenate` say which
argument, which sequence or row, and what shapes were found.
"""

import numpy as np


def _ragged(X, name):
    """Where the nested lists ``X`` stop being rectangular, or None.

    Arrays and frames are rectangular by construction; lists and tuples are
    walked depth first, so the first difference found is the outermost one of
    the first ragged element.
    """
    if hasattr(X, "shape") or not isinstance(X, (list, tuple)):
        return None
    shapes = []
    for i, item in enumerate(X):
        inner = _ragged(item, f"{name}[{i}]")
        if inner is not None:
            return inner
        shapes.append(np.shape(item))
    if len(set(shapes)) > 1:
        j = next(i for i, s in enumerate(shapes) if s != shapes[0])
        rule = ("Every row of a sequence needs one value per column." if len(shapes[0]) < 2
                else "Every sequence of a batch needs the same shape (steps and columns).")
        return (f"{name}[0] has shape {shapes[0]} but {name}[{j}] has shape {shapes[j]}. "
                f"{rule}")
    return None


def as_array(X, name, dtype=None):
    """``np.asarray(X, dtype)``, refusing a ragged ``X`` with a message naming it.

    Parameters
    ----------
    X : array-like
        The argument as passed.
    name : str
        Its name in error messages (``U``, ``Y_past``, ``U[2]``).
    dtype : data-type, optional
        Passed to :func:`numpy.asarray`.

    Returns
    -------
    A : ndarray

    Raises
    ------
    ValueError
        When the rows (or sequences) of ``X`` have different shapes, naming the
        first two that differ and their shapes.

    Examples
    --------
    >>> from sklearn_piesn._sequences import as_array
    >>> as_array([[0.1, 0.2], [0.3]], "U")
    Traceback (most recent call last):
    ...
    ValueError: U is ragged: U[0] has shape (2,) but U[1] has shape (1,). Every row of a sequence needs one value per column.
    """
    try:
        return np.asarray(X, dtype=dtype)
    except (ValueError, TypeError) as err:
        detail = _ragged(X, name) if isinstance(err, ValueError) else None
        if detail is None:  # not a shape problem: text that is no number, an object
            raise type(err)(f"{name} must hold numbers, one row per step: {err}") from None
    raise ValueError(f"{name} is ragged: {detail}")


def ndim(X, name):
    """``np.ndim(X)``, refusing a ragged ``X`` with a message naming it."""
    if hasattr(X, "ndim"):
        return X.ndim
    return as_array(X, name).ndim


def is_sequence_collection(X, name="U"):
    """Return True when ``X`` holds several sequences rather than one.

    A list or tuple whose first element is two-dimensional, or a 3-D array, is a
    collection of sequences; a 2-D array or a list of rows is a single sequence.
    """
    if isinstance(X, (list, tuple)):
        return len(X) > 0 and ndim(X[0], f"{name}[0]") == 2
    return getattr(X, "ndim", None) == 3


def as_sequence_list(X, name="U"):
    """Return ``(sequences, was_collection)`` for any accepted sequence input.

    Parameters
    ----------
    X : array-like or list of array-like
        One sequence of shape (n_steps, n_features) or several.
    name : str
        Argument name used in error messages.

    Returns
    -------
    sequences : list
        The sequences, unconverted (validation happens in the estimator).
    was_collection : bool
        Whether ``X`` held several sequences.
    """
    if is_sequence_collection(X, name):
        seqs = list(X)
        for i, s in enumerate(seqs):
            n_dim = ndim(s, f"{name}[{i}]")
            if n_dim not in (1, 2):
                raise ValueError(
                    f"{name}[{i}] must be a 2-D array of shape (n_steps, n_features); "
                    f"got an array with {n_dim} dimensions."
                )
        return seqs, True
    if isinstance(X, (list, tuple)) and len(X) == 0:
        raise ValueError(f"{name} is empty: pass at least one sequence with one step.")
    return [X], False


def _columns(a):
    return a.shape[1] if a.ndim == 2 else 1


def concatenate(seqs, name="U"):
    """Stack sequences along time and return the stacked array and the lengths.

    Every sequence needs the same number of columns (a 1-D sequence is one
    column); a mix of 1-D and one-column 2-D sequences is stacked as 2-D.
    ``name`` names the argument in error messages.
    """
    arrays = [as_array(s, f"{name}[{i}]") for i, s in enumerate(seqs)]
    lengths = [a.shape[0] if a.ndim else 0 for a in arrays]
    for i, n in enumerate(lengths):
        if n == 0:
            raise ValueError(
                f"{name}[{i}] is an empty sequence (0 steps): every sequence needs at "
                "least one step."
            )
    columns = [_columns(a) for a in arrays]
    for j, c in enumerate(columns):
        if c != columns[0]:
            raise ValueError(
                f"The sequences of {name} have different numbers of columns: {name}[0] "
                f"has shape {arrays[0].shape} but {name}[{j}] has shape "
                f"{arrays[j].shape}; every sequence needs the same columns, in the same "
                "order."
            )
    if len({a.ndim for a in arrays}) > 1:
        arrays = [a.reshape(len(a), -1) for a in arrays]
    return np.concatenate(arrays, axis=0), lengths


def split(stacked, lengths):
    """Inverse of :func:`concatenate`."""
    return np.split(stacked, np.cumsum(lengths)[:-1], axis=0)
