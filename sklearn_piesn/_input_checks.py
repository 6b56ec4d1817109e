"""Checks of the arrays a user passes, each error naming the argument to change.

scikit-learn's own checks name every input ``X`` or ``y``; the estimators of
this package take ``U``, ``Y``, ``U_past``, ``Y_past`` and lists of them, so
these checks name those, and the fix.
"""

import warnings
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from sklearn.utils.validation import (
    _check_feature_names,
    _get_feature_names,
    check_array,
    validate_data,
)

from . import _sequences
from ._envelope import FAR_OUTSIDE
from ._scaling import warn_if_far_outside
from ._warn import user_stacklevel
from .exceptions import ShortHistoryWarning

__all__ = ["check_dense_finite", "check_steps", "names_of_sequences", "PredictionInputsMixin",
           "DATA_RANGE_FAR", "RangeOfFit"]

#: Spans outside the training data's own range (no declared range) beyond
#: which data given to a fitted model are taken for a mistake of units or
#: order: a plant driven some way past a short record is no mistake (the
#: four-tank's test inputs reach 3.2 spans past its 500 training steps').
DATA_RANGE_FAR = 10.0


class RangeOfFit(NamedTuple):
    """The range a fit scaled one kind of data by: ``lo, hi`` per column.

    ``declared``: the user's ``input_range`` / ``output_range``, else the
    training data's minimum and maximum.
    """

    lo: np.ndarray
    hi: np.ndarray
    declared: bool


def check_dense_finite(A, name):
    """Refuse a sparse or non-finite ``A`` with a message naming the argument.

    scikit-learn's own checks name every input ``X`` or ``y``; here the caller
    passed ``U``, ``Y`` or ``U_past``.  Returns ``np.asarray(A).shape``.
    """
    if sp.issparse(A):
        raise TypeError(f"{name} is a sparse matrix; pass a dense array ({name}.toarray()).")
    a = _sequences.as_array(A, name)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(f"Input {name} contains NaN or infinity.")
    return a.shape


def check_steps(shape, name):
    """Refuse inputs that are not steps by columns, or have no step, naming the argument.

    ``shape`` is the array's shape (:func:`check_dense_finite`'s result).
    scikit-learn's messages for these speak of ``X`` and "samples"; an input
    sequence is ``(n_steps, n_inputs)`` here, a single input signal too.
    """
    if len(shape) == 1:
        raise ValueError(
            f"{name} must be 2-D, (n_steps, n_inputs); got shape {shape}. Reshape your "
            f"data: a single input signal is one column, {name}.reshape(-1, 1).")
    if len(shape) == 2 and shape[0] == 0:
        raise ValueError(
            f"{name} has no steps (shape {shape}); pass at least one step"
            + (" of measured history." if name == "U_past" else "."))


def names_of_sequences(seqs, name):
    """The column names shared by every sequence of a list (None without names).

    A list of DataFrames is stacked as arrays, which drops the names, so they
    are compared here: every sequence needs the same columns in the same order.
    """
    names = [_get_feature_names(s) for s in seqs]
    if all(n is None for n in names):
        return None
    first = names[0]
    for i, n in enumerate(names):
        if n is None or first is None or list(n) != list(first):
            got = "no column names" if n is None else f"columns {list(n)}"
            ref = "no column names" if first is None else f"columns {list(first)}"
            raise ValueError(
                f"{name}[{i}] has {got} but {name}[0] has {ref}: every sequence of "
                f"{name} needs the same columns, in the same order."
            )
    return first


class PredictionInputsMixin:
    """The checks of ``U``, ``U_past`` and ``Y_past`` at prediction, for a fitted estimator.

    Needs ``n_features_in_``, ``n_outputs_``, ``_fitted_washout``,
    ``_ranges_of_fit`` (:class:`RangeOfFit` by range name) and, where fit saw
    frames, ``feature_names_in_`` and ``output_names_in_``.
    """

    def _check_n_inputs(self, n_columns, name="U"):
        if n_columns != self.n_features_in_:
            raise ValueError(
                f"{name} has {n_columns} input columns but the estimator was fitted with "
                f"{self.n_features_in_} (X has {n_columns} features, but "
                f"{type(self).__name__} is expecting {self.n_features_in_} features "
                "as input); pass the inputs in the columns and order used in fit."
            )

    def _check_input_names(self, U, name):
        """Refuse a frame whose columns are not those of fit, naming the argument.

        Only frames with names against an estimator fitted with names: the
        other cases are scikit-learn's warnings, left to ``validate_data``.
        Returns whether ``U`` had names that were checked.
        """
        names = _get_feature_names(U)
        if names is None or getattr(self, "feature_names_in_", None) is None:
            return False
        try:
            _check_feature_names(self, U, reset=False)
        except ValueError as exc:
            raise ValueError(
                f"The columns of {name} are not the input columns of fit in their order: "
                f"expected {list(self.feature_names_in_)} (feature_names_in_), got "
                f"{list(names)}. {str(exc).strip()}"
            ) from None
        return True

    def _check_output_names(self, Y, name):
        """Refuse measured outputs whose column names are not those of fit, in order.

        A frame of outputs in another column order would otherwise be read
        in the order of fit without a word; arrays carry no names to check.
        """
        names = _get_feature_names(Y)
        expected = getattr(self, "output_names_in_", None)
        if names is None or expected is None or list(names) == list(expected):
            return
        unseen = [n for n in names if n not in set(expected)]
        missing = [n for n in expected if n not in set(names)]
        fix = (f"reorder them, e.g. {name}[list(est.output_names_in_)]"
               if not unseen and not missing and len(names) == len(expected) else
               f"unseen at fit: {unseen}, missing: {missing}")
        raise ValueError(
            f"The columns of {name} are not the output columns of fit in their order: "
            f"expected {list(expected)} (output_names_in_), got {list(names)}; {fix}."
        )

    def _warn_if_far_from_fit(self, V, range_name, name):
        """Warn where data given to a fitted model lie far outside the range of fit.

        The range is the declared ``input_range`` / ``output_range`` or, where
        none was declared, the training data's own (:class:`RangeOfFit`).
        More than half a span outside a declared range, or
        :data:`DATA_RANGE_FAR` spans outside the data's, is more likely data
        in other units (millivolts for volts) or swapped arguments than a
        plant that strayed.
        """
        fitted = (getattr(self, "_ranges_of_fit", None) or {}).get(range_name)
        if fitted is None or V.size == 0:
            return
        label = range_name if fitted.declared else "the training data's range"
        warn_if_far_outside(
            V.reshape(-1, V.shape[-1]), (fitted.lo, fitted.hi), label, name,
            far=FAR_OUTSIDE if fitted.declared else DATA_RANGE_FAR,
            why="so the free run extrapolates far beyond what fit saw",
            advice=f"Check that {name} is in the units and column order of fit"
                   + (" and that U_past and Y_past are not swapped" if name.endswith("_past")
                      else "")
                   + ("." if fitted.declared else
                      f"; if the plant is driven there on purpose, pass {range_name} to fit "
                      "(its physical range), which scales the data by it."))

    def _warn_if_short_history(self, n_past):
        """Warn (:class:`ShortHistoryWarning`) when a history is shorter than washout."""
        washout = self._fitted_washout
        if n_past >= washout:
            return
        if n_past == 0:
            warnings.warn(
                "predict was given no measured history (U_past, Y_past), so the free run "
                "starts from the reservoir's zero state: its first steps are a transient "
                "of the network, not of the plant (fit discarded the first "
                f"washout={washout} states of every sequence for that reason). Where U "
                "continues a record, pass the record as U_past and Y_past (a scorer named "
                "by string, scoring='r2', passes none: est.score and sklearn_piesn."
                "model_selection.make_free_run_scorer take a block's first washout rows as "
                "its history); to start from zero on purpose, silence this "
                "ShortHistoryWarning.",
                ShortHistoryWarning, stacklevel=user_stacklevel())
            return
        warnings.warn(
            f"U_past has {n_past} steps, fewer than washout={washout}: the reservoir "
            "still remembers its zero initial state at the end of it, so the prediction "
            f"depends on where the history was cut. Pass at least {washout} steps of "
            "measured history (fit discarded the first washout states of every sequence "
            "for the same reason), or fit with a smaller washout.",
            ShortHistoryWarning, stacklevel=user_stacklevel(),
        )

    def _validate_inputs(self, U, name="U"):
        """Validate prediction inputs; returns physical (2-D or 3-D) arrays.

        ``name`` is the argument's name in error messages (``U``, ``U_past``);
        inputs far outside the range of fit warn (:meth:`_warn_if_far_from_fit`).
        """
        U = self._validated_inputs(U, name)
        self._warn_if_far_from_fit(U, "input_range", name)
        return U

    def _validated_inputs(self, U, name):
        if _sequences.is_sequence_collection(U, name):
            named = []
            for i, u in enumerate(U):
                shape = check_dense_finite(u, f"{name}[{i}]")
                if len(shape) == 2:  # before stacking, whose error names no sequence
                    self._check_n_inputs(shape[1], f"{name}[{i}]")
                named.append(self._check_input_names(u, f"{name}[{i}]"))
            seqs = [np.asarray(u, dtype=np.float64) for u in U]
            lengths = {len(u) for u in seqs}
            if len(lengths) > 1:
                raise ValueError(
                    f"The scenarios in {name} have different numbers of steps "
                    f"({sorted(lengths)}); a batched prediction needs scenarios of "
                    "equal length: predict them in separate calls or pad them."
                )
            batch = np.stack(seqs) if seqs else np.empty((0, 0, self.n_features_in_))
            self._check_n_inputs(batch.shape[-1], name)
            flat = batch.reshape(-1, batch.shape[-1])
            if named and all(named):
                # every frame's names were checked; validate_data would see the
                # stacked array without names and warn that they are missing
                flat = check_array(flat, dtype=np.float64, input_name=name)
            else:
                flat = validate_data(self, flat, dtype=np.float64, reset=False)
            return flat.reshape(batch.shape)
        check_steps(check_dense_finite(U, name), name)
        self._check_input_names(U, name)
        U = np.asarray(U) if not hasattr(U, "columns") else U
        n_cols = U.shape[1] if getattr(U, "ndim", 0) == 2 else None
        if n_cols is not None:
            self._check_n_inputs(n_cols, name)
        return validate_data(self, U, dtype=np.float64, reset=False)

    def _validated_history(self, U_past, Y_past, warn_short=True):
        """A user's measured history, checked: ``U_past``, then ``Y_past`` against its steps.

        ``warn_short``: a history shorter than ``washout`` warns
        (:meth:`_warn_if_short_history`); the physics alone, which has no
        reservoir to remember where the history was cut, does not.
        """
        U_past = self._validate_inputs(U_past, "U_past")
        if warn_short:
            self._warn_if_short_history(U_past.shape[-2])
        return U_past, self._validate_outputs(Y_past, U_past.shape[:-1])

    def _validate_outputs(self, Y, n_steps, name="Y_past", u_name="U_past"):
        """Validate measured outputs (physical, 2-D or 3-D) against ``n_steps``."""
        if isinstance(Y, (list, tuple)):  # a batch of histories, maybe frames
            for i, y in enumerate(Y):
                self._check_output_names(y, f"{name}[{i}]")
        else:
            self._check_output_names(Y, name)
        Y = _sequences.as_array(Y, name, np.float64)
        n_out = self.n_outputs_
        if Y.ndim == len(n_steps) and n_out == 1:
            Y = Y[..., None]
        if Y.shape[:-1] != n_steps or Y.shape[-1] != n_out:
            if Y.shape[-1:] == (n_out,) and Y.ndim == len(n_steps) + 1:
                raise ValueError(
                    f"{u_name} has {n_steps[-1]} steps but {name} has "
                    f"{Y.shape[-2]}; pass the measured outputs of the same steps as "
                    f"{u_name}." if Y.shape[:-2] == n_steps[:-1] else
                    f"{name} holds {Y.shape[0]} scenarios but {u_name} holds "
                    f"{n_steps[0]}; give one history per scenario."
                )
            raise ValueError(
                f"{name} must have shape {n_steps + (n_out,)}; got {Y.shape}."
            )
        if not np.all(np.isfinite(Y)):
            raise ValueError(f"Input {name} contains NaN or infinity.")
        self._warn_if_far_from_fit(Y, "output_range", name)
        return Y
