"""Checks shared by the search helpers."""

import difflib

from sklearn.utils.validation import _num_samples

from ._split import ContiguousSplit, check_time_cv


def check_param_names(estimator, names, what):
    """Raise naming every parameter in ``names`` that ``estimator`` lacks."""
    valid = estimator.get_params(deep=True)
    unknown = [n for n in names if n not in valid]
    if unknown:
        hints = []
        for n in unknown:
            close = difflib.get_close_matches(n, list(valid), n=1)
            hints.append(f"{n!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise ValueError(
            f"{what} names {', '.join(hints)}, which {type(estimator).__name__} does "
            f"not have. Its parameters are: {', '.join(sorted(valid))}."
        )


def prepare_cv(cv, estimator, U):
    """Default to the dissertation's contiguous split and check time order."""
    if isinstance(U, (list, tuple)) and len(U) and getattr(U[0], "ndim", 0) == 2:
        raise ValueError(
            "The search helpers split one sequence in time; U is a list of "
            "sequences. Concatenate them only if they are consecutive, or pass an "
            "explicit list of (train, test) index pairs as cv."
        )
    n_samples = _num_samples(U)
    if cv is None:
        washout = estimator.get_params().get("washout", 0)
        cv = ContiguousSplit(history=washout)
    return check_time_cv(cv, n_samples, estimator=estimator)
