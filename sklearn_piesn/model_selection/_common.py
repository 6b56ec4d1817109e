"""Checks shared by the search helpers."""

import difflib
import warnings

import numpy as np

from sklearn.base import clone
from sklearn.utils import _safe_indexing
from sklearn.utils.validation import _num_samples

from .._warn import user_stacklevel
from ..exceptions import UnstableRefitWarning
from ._split import ContiguousSplit, check_time_cv, washout_of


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


def _several_sequences(U):
    if isinstance(U, (list, tuple)) and len(U) and np.ndim(U[0]) == 2:
        return True
    return getattr(U, "ndim", None) == 3


def searched_washouts(space):
    """The washouts a grid or an Optuna space tries: ``(name, value)`` pairs, sorted.

    ``space`` is a ``param_grid`` (a dict or a list of dicts of value lists)
    or a ``param_space`` (a dict of Optuna distributions): an integer
    distribution gives its two ends, the values between lying within them.
    The parameter is ``washout``, or ``step__washout`` for an estimator
    inside a pipeline.

    Examples
    --------
    >>> from sklearn_piesn.model_selection._common import searched_washouts
    >>> searched_washouts([{"washout": [30, 5]}, {"esn__washout": [10]}])
    [('esn__washout', 10), ('washout', 5), ('washout', 30)]
    """
    grids = space if isinstance(space, (list, tuple)) else [space or {}]
    values = set()
    for grid in grids:
        for name, v in grid.items():
            if name != "washout" and not name.endswith("__washout"):
                continue
            if hasattr(v, "choices"):
                found = v.choices
            elif hasattr(v, "low") and hasattr(v, "high"):
                found = [v.low, v.high]
            else:
                found = np.atleast_1d(v).tolist()
            values.update((name, int(w)) for w in found)
    return sorted(values)


def prepare_cv(cv, estimator, U, washouts=()):
    """Default to the dissertation's contiguous split and check time order.

    ``washouts``: the ``(name, value)`` washouts a search tries
    (:func:`searched_washouts`); the folds are
    checked against each (a candidate's ``score`` takes its own washout rows
    of a fold as history), not only against the template's.
    """
    if _several_sequences(U):
        raise ValueError(
            "The search helpers split one sequence in time; U holds several sequences "
            "(a list of them or a 3-D array), and score takes one. Search on one "
            "sequence (the sequences concatenated only if they are consecutive in "
            "time), or fit the estimator on all of them with the parameters found."
        )
    n_samples = _num_samples(U)
    if cv is None:
        # a Pipeline's is its last step's (esn__washout)
        cv = ContiguousSplit(history=washout_of(estimator) or 0)
    cv = check_time_cv(cv, n_samples, estimator=estimator)
    params = estimator.get_params(deep=True)
    for name, w in washouts:
        if w == params.get(name):
            continue
        try:
            cv = check_time_cv(cv, n_samples,
                               estimator=clone(estimator).set_params(**{name: w}))
        except ValueError as exc:
            raise ValueError(
                f"The search tries {name}={w}, for which the folds do not hold: {exc} "
                "One split cannot serve several washouts (each scores its own washout "
                "rows of a fold as history): search once per washout, with history "
                "equal to it."
            ) from None
    return cv


def _free_run_step(estimator):
    """The estimator whose free run the refit's probe runs, or None.

    An ESN of this package itself, or the last step of a Pipeline ending in
    one (probed on the inputs the steps before it transform); None for other
    estimators, which have no free run to probe.
    """
    if hasattr(estimator, "_evaluate_free_run"):
        return estimator
    steps = getattr(estimator, "steps", None)
    if steps and hasattr(steps[-1][1], "_evaluate_free_run"):
        return steps[-1][1]
    return None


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
    if _free_run_step(estimator) is None or not ranked:
        return first, ranked[0][0] if ranked else None, ranked[0][1] if ranked else None, []
    # sliced as given: a frame stays a frame, as the estimator was fitted on
    block = list(cv.split(np.asarray(U)))[-1][1]
    rejected, fallback = [], None
    for k, (key, params) in enumerate(ranked[:REFIT_TRIES]):
        if k == 0 and first is not None:
            est = first
        else:
            est = clone(estimator).set_params(**params).fit(U, y, **(fit_params or {}))
        if fallback is None:
            fallback = (est, key, params)
        try:
            step, U_block = _free_run_step(est), _safe_indexing(U, block)
            if step is not est:  # a Pipeline: its last step sees the transformed inputs
                U_block = est[:-1].transform(U_block)
            unstable = step._evaluate_free_run(U_block, _safe_indexing(y, block)).unstable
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
