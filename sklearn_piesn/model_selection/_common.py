"""Checks shared by the search helpers."""

import difflib
import warnings

import numpy as np

from sklearn.utils.validation import _num_samples

from .._warn import user_stacklevel
from ..exceptions import UnstableRefitWarning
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


#: Candidates tried, best first, when the refit of the best one is unstable.
REFIT_TRIES = 5


def probed_refit(estimator, U, y, cv, ranked, fit_params, first=None):
    """Refit the best-ranked candidate whose free run on all the data stays stable.

    The search scored each candidate on its CV folds, but the model it
    returns is a refit on all of ``U, y``: another readout, whose feedback
    loop may diverge where the folds' did not.  Each refit, in rank order, is
    probed as the scorers probe a fold (a free run over the last validation
    block, continued by the stability probe of
    :mod:`sklearn_piesn._free_run`); the first that stays in its output
    envelope is returned.

    Parameters
    ----------
    estimator : estimator
        The unfitted template.
    U, y : array-like
        All the search's data.
    cv : splitter
        The search's (time-ordered) splitter; its last validation block is
        probed.
    ranked : list of (key, dict)
        Candidates (an index or trial, and its parameters), best first.
    fit_params : dict
    first : estimator, optional
        The search's own refit of ``ranked[0]``, to reuse.

    Returns
    -------
    est, key, params, rejected
        The stable refit (the best one when none of the first
        :data:`REFIT_TRIES` is stable), its key and parameters, and the
        parameters of the unstable refits passed over.

    Warns
    -----
    UnstableRefitWarning
        When the refit kept is not the best-scored candidate's, and when no
        refit tried is stable.
    """
    from sklearn.base import clone

    if not hasattr(estimator, "_evaluate_free_run") or not ranked:
        return first, ranked[0][0] if ranked else None, ranked[0][1] if ranked else None, []
    U_arr, y_arr = np.asarray(U), np.asarray(y)
    block = list(cv.split(U_arr))[-1][1]
    rejected, fallback = [], None
    for k, (key, params) in enumerate(ranked[:REFIT_TRIES]):
        if k == 0 and first is not None:
            est = first
        else:
            est = clone(estimator).set_params(**params).fit(U, y, **(fit_params or {}))
        if fallback is None:
            fallback = (est, key, params)
        try:
            unstable = est._evaluate_free_run(U_arr[block], y_arr[block]).unstable
        except (ValueError, FloatingPointError):
            unstable = True
        if not unstable:
            if rejected:
                warnings.warn(
                    f"The refit on all the data of the best-scored candidate {rejected[0]} "
                    "left its output envelope in a free run over the last validation block; "
                    f"the search keeps the next stable one, {params} (best_estimator_ and "
                    f"best_* name it; rejected_refits_ lists the {len(rejected)} passed over).",
                    UnstableRefitWarning, stacklevel=user_stacklevel())
            return est, key, params, rejected
        rejected.append(params)
    warnings.warn(
        f"None of the refits of the {len(rejected)} best-scored candidates stayed in its "
        "output envelope in a free run over the last validation block; the search returns "
        f"the best-scored one, {fallback[2]}, whose free run is unstable there. Widen the "
        "search towards stronger ridge or smaller feedback_scaling, or add data.",
        UnstableRefitWarning, stacklevel=user_stacklevel())
    return (*fallback, rejected)
