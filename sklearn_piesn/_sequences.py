"""One canonical form for every accepted sequence input.

Estimators accept a single sequence (a 2-D array of shape ``(n_steps, n_features)``),
a list or tuple of such sequences (several experiments), or a 3-D array of shape
``(n_sequences, n_steps, n_features)``.  :func:`as_sequence_list` turns all of them
into a list of 2-D arrays, so that no other code has to look at ``ndim``.
"""

import numpy as np


def is_sequence_collection(X):
    """Return True when ``X`` holds several sequences rather than one.

    A list or tuple whose first element is two-dimensional, or a 3-D array, is a
    collection of sequences; a 2-D array or a list of rows is a single sequence.
    """
    if isinstance(X, (list, tuple)):
        return len(X) > 0 and np.ndim(X[0]) == 2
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
    if is_sequence_collection(X):
        seqs = list(X)
        for i, s in enumerate(seqs):
            if np.ndim(s) not in (1, 2):
                raise ValueError(
                    f"{name}[{i}] must be a 2-D array of shape (n_steps, n_features); "
                    f"got an array with {np.ndim(s)} dimensions."
                )
        return seqs, True
    if isinstance(X, (list, tuple)) and len(X) == 0:
        raise ValueError(f"{name} is empty: pass at least one sequence with one step.")
    return [X], False


def concatenate(seqs):
    """Stack sequences along time and return the stacked array and the lengths."""
    arrays = [np.asarray(s) for s in seqs]
    lengths = [a.shape[0] for a in arrays]
    if any(n == 0 for n in lengths):
        raise ValueError(
            "Found an empty sequence (0 steps): every sequence needs at least one step."
        )
    return np.concatenate(arrays, axis=0), lengths


def split(stacked, lengths):
    """Inverse of :func:`concatenate`."""
    return np.split(stacked, np.cumsum(lengths)[:-1], axis=0)
