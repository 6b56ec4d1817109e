r"""The stage of a hybrid fit that estimates the physics with a linear error term.

Where the user's equations miss a term, the rule's candidates include the
physics with a term linear in the scaled state and input added to every
measured state's equation (:func:`sklearn_piesn.systems.with_linear_error`), its
coefficients estimated together with the residual's uncertain parameters by
the same output-error multiple shooting
(:func:`~sklearn_piesn.training._hybrid_fit.reconstruct`):

.. math::

    \dot s = f(s, u; \theta) + D\, E\, [z(s);\, z(u);\, 1]

with ``D`` the spans of the states over the head of the record and ``z`` the
states and inputs scaled to ``[-1, 1]`` over it.  The rows of ``E`` are
those of the measured states, as the hybrids correct only them: an
unmeasured state's equation stays the user's, since a term there would be
told only through the outputs, and fitted to them it bends the hidden state
(on a four-tank with h3 and h4 unmeasured, their error over a test rose from
within 10% of their range to 20%).  Any smooth missing term is
linear to first order about where the record operates, and an output-error
fit keeps the measurement noise out of the regressors (a one-step fit of the
same term on a noisy record is biased, and its feedback loop amplifies the
bias).  Measured in ``benchmarks/bench_linear_error.py``.

As for the physics with its estimated parameters, the rule's first fold
scores the estimate on the heads and the later folds the whole record's.  The
candidate is a correction of the user's equations, so its stability probe is
charged against the plant's envelope as a hybrid's is, not widened to where
it goes itself (:func:`~sklearn_piesn.training._hybrid_fit.score_candidates`).

Only a residual that knows its plant (``plant.residual(dt, ...)``, a
:class:`~sklearn_piesn.systems.StepResidual` or
:class:`~sklearn_piesn.systems.PlantResidual`) can be extended so; for any
other residual the candidate is not offered.
"""

import warnings
from typing import NamedTuple

import numpy as np

from ..systems import linear_error_names, with_linear_error
from ._hybrid_fit import reconstruct
from ._rule import LINEAR_ERROR

__all__ = ["LINEAR_ERROR", "ErrorTermFits", "error_term_fits", "extensible"]


class ErrorTermFits(NamedTuple):
    """The physics with its linear error term, estimated on the heads and on the record.

    Attributes
    ----------
    head, full : PhysicsFit
        As :func:`~sklearn_piesn.training._hybrid_fit.reconstruct` returns
        them; ``full.residual`` is what predicts when the rule chooses it.
    names : tuple of str
        The error term's coefficients that were estimated: the rows of the
        measured states, the columns of the states and inputs, that vary
        over the head.
    """

    head: object
    full: object
    names: tuple

    @property
    def coefficients(self):
        """The coefficients' estimates on the record, by name (``error_term_params_``)."""
        return {k: v for k, v in self.full.parameters.items() if k in self.names}


def extensible(residual):
    """Whether the residual is a plant's (``plant.residual(...)``), so that it can be extended."""
    return all(hasattr(residual, a) for a in ("plant", "dt", "scheme")) and hasattr(
        residual.plant, "get_params") and not hasattr(type(residual.plant), "_error_base")


def _plant_of(residual):
    """The residual's plant with its current (estimated) parameter values, and their names.

    The names are those the estimate trains: a parameter the user froze
    (``unconstrained[name].requires_grad_(False)``) stays as it is.
    """
    if hasattr(residual, "to_plant"):
        names = tuple(n for n in residual.estimate
                      if residual.unconstrained[n].requires_grad)
        return residual.to_plant(), names, {n: residual.bounds[n] for n in names}
    return residual.plant, (), {}


def _extended(residual, state_range, input_range, estimate, observed):
    """The residual of the plant with the error term, every coefficient 0.

    Trainable: the rows of the measured states, the columns of the states and
    inputs that vary.
    """
    plant, names, bounds = _plant_of(residual)
    if not estimate:
        names, bounds = (), {}
    extended = with_linear_error(plant, state_range, input_range)
    coefficients = linear_error_names(extended)
    n_s, n_u = len(state_range[0]), len(input_range[0])
    width = n_s + n_u + 1
    varies = np.concatenate([_varies(*state_range), _varies(*input_range), [True]])
    measured = np.isin(np.arange(n_s), observed)
    # a state or input that is constant over the head has no column to fit,
    # and a state constant there no row (its term is scaled by its span);
    # an unmeasured state's equation stays the user's (a term there is told
    # only through the outputs, and fitted to them it bends the hidden state)
    active = tuple(c for i, c in enumerate(coefficients)
                   if varies[i % width] and measured[i // width] and varies[i // width])
    bounds.update({c: (-np.inf, np.inf) for c in active})  # an error has either sign
    return (extended.residual(residual.dt, residual.scheme, estimate=names + active,
                              bounds=bounds), active)


def _varies(lo, hi):
    """Whether each column spans more than rounding over the head."""
    return (hi - lo) > 1e-9 * np.maximum(np.maximum(abs(lo), abs(hi)), 1e-300)


def error_term_fits(head, U_seq, Y_seq, split, observed, n_states, scale, *, estimate,
                    sensor=None):
    """Estimate the physics with the error term on the heads, then on the whole record.

    Parameters
    ----------
    head : PhysicsFit
        The physics estimated on the heads: its parameters are the start,
        and its states give the scalings' ranges.
    U_seq, Y_seq : list of ndarray
        The training sequences.
    split : Split
        Their heads; without held-out data there is no choice for the
        candidate to enter, and nothing is fitted.
    observed, n_states, scale, sensor
        As for :func:`~sklearn_piesn.training._hybrid_fit.reconstruct`.
    estimate : bool
        Whether the residual's own uncertain parameters are estimated with
        the coefficients (``estimate_parameters``); False keeps them.

    Returns
    -------
    ErrorTermFits or None
        None without held-out data, where the residual is not a plant's, or
        where the estimate fails (a start the physics diverges from): the
        candidate is then not offered.
    """
    if not split.validated:
        return None
    heads = (split.of(U_seq), split.of(Y_seq))
    if not extensible(head.residual):
        return None
    S = np.vstack(head.states)
    U = np.vstack(heads[0])
    state_range = np.array([S.min(axis=0), S.max(axis=0)])
    input_range = np.array([U.min(axis=0), U.max(axis=0)])
    try:
        # a plant whose parameter names clash with the term's is not extended
        residual, names = _extended(head.residual, state_range, input_range, estimate,
                                    observed)
        if not names:
            return None  # no measured state varies: nothing to correct
        with warnings.catch_warnings():
            # the coefficients were not the user's to choose: what the data
            # cannot determine of them is for the rule to judge, not a warning
            warnings.simplefilter("ignore")
            fit_head = reconstruct(residual, *heads, observed, n_states, scale, estimate=True,
                                   sensor=sensor)
            fit_full = reconstruct(fit_head.residual, U_seq, Y_seq, observed, n_states,
                                   scale, estimate=True, start=fit_head, sensor=sensor)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None
    return ErrorTermFits(fit_head, fit_full, names)
