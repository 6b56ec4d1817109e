"""What a physics-informed estimator checks of the residual and the collocation inputs.

:class:`PhysicsInputsMixin` is shared by
:class:`~sklearn_piesn.PhysicsInformedESNRegressor` and
:class:`~sklearn_piesn.HybridESNRegressor`: the residual against the
measured data (which states it covers, which are measured, whether it has
trainable parameters, whether it evaluates to finite, differentiable values
on every measured row), and the collocation inputs ``u_colloc``.
"""

import inspect
import warnings
from dataclasses import dataclass
from numbers import Integral

import numpy as np
import scipy.sparse as sp
from sklearn.utils.validation import validate_data

from .. import _sequences
from .._warn import user_stacklevel

__all__ = ["PHYSICS_PARAMETERS", "PhysicsInputsMixin"]

#: The physics parameters (and defaults) that every physics-informed estimator
#: adds to the ESN's, in order; each documents them in its own terms.
PHYSICS_PARAMETERS = dict(residual=None, observed_states=None, state_range=None,
                          estimate_parameters="auto", validation_fraction=0.2)


@dataclass(frozen=True)
class _ResidualSpec:
    """What the residual covers: its states, which are measured, what is trained."""

    n_states: int
    observed: np.ndarray
    hidden: np.ndarray
    estimate: bool

    @property
    def fully_observed(self):
        return len(self.hidden) == 0


def _check_input_columns(residual, n_columns):
    """Refuse ``U`` whose columns are not the plant's inputs, naming both.

    The residual would refuse it too, at its first call, but with the shape of
    a probe of a few rows that the user never passed.  Only a residual that
    says how many inputs it takes (``n_inputs``, as plant residuals do) is
    checked.

    Examples
    --------
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.physics._inputs import _check_input_columns
    >>> _check_input_columns(FourTank().residual(dt=1.0), 2)     # both pumps: fine
    >>> _check_input_columns(FourTank().residual(dt=1.0), 3)
    Traceback (most recent call last):
    ...
    ValueError: U has 3 columns but the residual's plant FourTank takes 2 inputs (V1, V2), ...
    """
    n_inputs = getattr(residual, "n_inputs", None)
    if not isinstance(n_inputs, Integral) or n_inputs == n_columns:
        return
    plant = getattr(residual, "plant", None)
    names = tuple(getattr(plant, "input_names", ()) or ())
    what = f"the residual's plant {type(plant).__name__}" if plant is not None else "the residual"
    listed = f" ({', '.join(names)})" if len(names) == n_inputs else ""
    raise ValueError(
        f"U has {n_columns} columns but {what} takes {n_inputs} input"
        f"{'s' if n_inputs != 1 else ''}{listed}, one column each, in this order: pass U "
        "with exactly the plant's inputs, or a residual for a plant whose inputs are U's "
        "columns.")


class PhysicsInputsMixin:
    """Checks of a residual and of collocation inputs, for estimators with physics.

    Reads the estimator's ``residual``, ``observed_states`` and
    ``estimate_parameters`` (and ``dtype`` where it has one) and its fitted
    ``n_features_in_``; returns data and raises errors naming the argument.

    Examples
    --------
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.physics._inputs import PhysicsInputsMixin
    >>> issubclass(HybridESNRegressor, PhysicsInputsMixin)
    True
    """

    def _residual_spec(self, Y_cat):
        """Check the residual against the data: states, measured columns, output."""
        n_obs = Y_cat.shape[1]
        res = self.residual
        if self.observed_states is None:
            n_states = n_obs
            observed = np.arange(n_obs)
            covered = getattr(res, "n_states", None)
            if isinstance(covered, Integral) and covered != n_obs:
                raise ValueError(
                    f"Y has {n_obs} columns but the residual covers {covered} states: with "
                    "observed_states=None Y must hold every state, in order. Pass "
                    "observed_states=[...], the state each column of Y measures (e.g. "
                    f"observed_states={list(range(min(n_obs, covered)))})."
                )
        else:
            n_states = getattr(res, "n_states", None)
            if not isinstance(n_states, Integral):
                raise ValueError(
                    "observed_states needs the number of states the residual covers: "
                    "give the residual an integer attribute n_states (plant residuals "
                    "have one), or set observed_states=None when Y holds every state."
                )
            observed = np.asarray(self.observed_states)
            if observed.ndim != 1 or observed.size == 0 or not np.issubdtype(observed.dtype, np.integer):
                raise ValueError(
                    f"observed_states must be a non-empty sequence of state indices; got "
                    f"{self.observed_states!r}."
                )
            if np.any(observed < 0) or np.any(observed >= n_states):
                raise ValueError(
                    f"observed_states={list(self.observed_states)} has indices outside "
                    f"0..{n_states - 1}: the residual covers {n_states} states."
                )
            if len(set(observed.tolist())) != len(observed):
                raise ValueError(
                    f"observed_states={list(self.observed_states)} repeats a state; each "
                    "column of Y measures a different state."
                )
            if len(observed) != n_obs:
                raise ValueError(
                    f"Y has {n_obs} columns but observed_states lists {len(observed)} "
                    "states; give one state index per column of Y, in column order."
                )
        trainable = _trainable(res)
        if self.estimate_parameters is True and not trainable:
            raise ValueError(
                "estimate_parameters=True but the residual has no trainable parameters; "
                "pass a torch.nn.Module with nn.Parameters that require gradients (e.g. "
                "plant.residual(dt, estimate=('a1',))), or set estimate_parameters='auto'."
            )
        estimate = bool(trainable) and self.estimate_parameters is not False
        hidden = np.setdiff1d(np.arange(n_states), observed)
        return _ResidualSpec(int(n_states), observed, hidden, estimate)

    def _check_residual_output(self, spec, U_cat, Y_cat):
        """One evaluation on measured rows: shape, finiteness, differentiability."""
        import torch

        from .._physics import residual_rows

        _check_input_columns(self.residual, U_cat.shape[1])
        n = min(len(Y_cat), 8)
        x = np.zeros((n, spec.n_states))
        x[:, spec.observed] = Y_cat[:n]
        dtype = getattr(torch, getattr(self, "dtype", "float64"))
        xn_t = torch.as_tensor(x, dtype=dtype).requires_grad_(True)
        x_t = torch.as_tensor(x, dtype=dtype).requires_grad_(True)
        u_t = torch.tensor(U_cat[:n], dtype=dtype)  # a copy: U may be a read-only memmap
        try:
            out = self.residual(xn_t, x_t, u_t)
        except (RuntimeError, TypeError) as err:
            if isinstance(err, TypeError) and not _takes_three(self.residual):
                # a right-hand side f(x, u) passed where the residual is expected
                raise TypeError(
                    f"residual must be called as residual(x_next, x, u), the plant's "
                    f"one-step residual; calling it with those three arguments failed "
                    f"({err}). A plant's right-hand side rhs(x, u) is not a residual: "
                    "pass plant.residual(dt) (or ODEPlant(rhs, ...).residual(dt) for a "
                    "right-hand side of your own).") from err
            if "numpy" not in str(err):
                raise
            # torch's own message names neither the residual nor the cure
            raise TypeError(
                "residual must work on torch tensors: it is called with tensors that "
                "require gradients (the physics loss and the parameter estimation "
                f"differentiate it), and it turned one into a numpy array ({err}). Write "
                "it with torch operations, or with sklearn_piesn.systems.namespace's "
                "functions (xp.sqrt, xp.stack, ...), which work on numpy arrays, torch "
                "tensors and CasADi symbols alike; ODEPlant(rhs).residual(dt) builds the "
                "residual from such a right-hand side.") from err
        r = residual_rows(out, n)
        if self.observed_states is not None and r.shape[1] != spec.n_states:
            raise ValueError(
                f"residual returned {r.shape[1]} components per row but covers "
                f"n_states={spec.n_states} states; with observed_states the residual "
                "needs one component per state."
            )
        # every row, not only the first few: the forward solves start from each
        # of them, and a noisy level below 0 can be anywhere in the record
        from .._rollout import DOMAIN_ADVICE, explain_non_finite
        from ..exceptions import PhysicsSolveError

        def evaluate(x_next, x, u):
            with torch.no_grad():
                out = self.residual(*(torch.tensor(a, dtype=dtype) for a in (x_next, x, u)))
            return out.reshape(len(x), -1).cpu().numpy()

        x_all = np.zeros((len(Y_cat), spec.n_states))
        x_all[:, spec.observed] = Y_cat
        found = explain_non_finite(evaluate, x_all, U_cat)
        if found is not None:
            row, n_bad, kind, text = found
            hidden = " (unmeasured states set to 0)" if len(spec.hidden) else ""
            raise PhysicsSolveError(
                f"the residual returned {kind} on the measured training data at row {row} "
                f"of Y ({n_bad} of its {len(Y_cat)} rows){hidden}: {text}. {DOMAIN_ADVICE} "
                "Check also the units of its arguments (physical units, not scaled)."
            )
        grads = (torch.autograd.grad(r.sum(), (xn_t, x_t), allow_unused=True)
                 if r.requires_grad else (None, None))
        if all(g is None or not torch.any(g != 0) for g in grads):
            raise ValueError(
                "residual does not depend differentiably on its state arguments: its "
                "output carries no gradient with respect to x_next or x (constants, "
                ".detach(), .numpy() or float() inside break the graph). Write it with "
                "torch operations on its tensor arguments."
            )
        return int(r.shape[1])

    def __setstate__(self, state):
        super().__setstate__(state)
        if "residual_" in self.__dict__ and "nominal_residual_" not in self.__dict__:
            # fitted before the residual as passed was kept (an earlier 0.1.0 pickle)
            self.nominal_residual_ = self.residual
        if "hybrid_network_" in self.__dict__ and "error_term_residual_" not in self.__dict__:
            # a hybrid fitted before the linear error term: it had none
            self.__dict__.setdefault("error_term", None)
            self.error_term_residual_, self.error_term_params_ = None, {}

    def _fit_without_physics(self, U, Y, u_colloc):
        """``residual=None``: the plain ESN's fit, ``u_colloc`` checked all the same.

        A bad ``u_colloc`` is refused with or without physics;
        :meth:`_warn_without_physics` then says what had no effect.
        """
        if self.observed_states is not None:
            raise ValueError("observed_states needs a residual: without physics the "
                             "network has no equations for the unmeasured states.")
        super()._fit(U, Y)
        seqs = U if _sequences.is_sequence_collection(U, "U") else [U]
        self._validate_colloc(u_colloc, [len(np.asarray(u)) for u in seqs], per_sequence=False)

    @staticmethod
    def _warn_without_physics(u_colloc, unused=()):
        """Warn that ``u_colloc`` and the settings in ``unused`` do nothing without physics."""
        unused = list(unused) + (["u_colloc"] if u_colloc is not None else [])
        if unused:
            warnings.warn(
                f"residual=None: the model is the plain ESN, so {', '.join(unused)} "
                "have no effect; pass residual=... (the plant's one-step residual, e.g. "
                "plant.residual(dt)) to use the physics.", UserWarning,
                stacklevel=user_stacklevel())

    def _validate_colloc(self, u_colloc, lengths, per_sequence=True):
        """The collocation sequences as float arrays, each checked like ``U``.

        ``per_sequence=True``: each follows its own training sequence, so
        their numbers must match (or training is on one sequence).
        """
        if u_colloc is None:
            return []
        if sp.issparse(u_colloc):
            raise ValueError("u_colloc is a sparse matrix; pass dense arrays (a list of them).")
        if isinstance(u_colloc, (list, tuple)) and self.n_features_in_ == 1 and all(
                not sp.issparse(s) and _sequences.ndim(s, f"u_colloc[{i}]") == 1
                for i, s in enumerate(u_colloc)) and u_colloc:
            # one-input collocation sequences may come as 1-D arrays
            u_colloc = [np.asarray(s)[:, None] for s in u_colloc]
        if isinstance(u_colloc, (list, tuple)):
            for i, s in enumerate(u_colloc):
                if sp.issparse(s):
                    raise ValueError(f"u_colloc[{i}] is a sparse matrix; pass a dense array.")
                if (not isinstance(s, (list, tuple)) and np.ndim(s) == 1
                        and len(s) != self.n_features_in_):
                    # an array, not a row given as a list: a 1-D sequence of a multi-input model
                    raise ValueError(
                        f"u_colloc[{i}] is a 1-D array of {len(s)} values, but the model has "
                        f"{self.n_features_in_} inputs: pass each collocation sequence as a "
                        f"2-D array of shape (n_steps, {self.n_features_in_}), like U."
                    )
        seqs, many = _sequences.as_sequence_list(u_colloc, "u_colloc")
        if not many and len(lengths) == 1 and np.shape(seqs[0])[:1] == (lengths[0],):
            raise ValueError(
                f"u_colloc has as many rows ({lengths[0]}) as the training "
                "inputs U. That is what scikit-learn's cross-validation produces when "
                "it slices a fit parameter of the same length as U by the CV indices, "
                "so it is refused: pass the collocation inputs as a list of arrays, "
                "u_colloc=[U_f], which search utilities pass through untouched."
            )
        out = []
        for i, s in enumerate(seqs):
            where = f"u_colloc[{i}]" if many else "u_colloc"
            if hasattr(s, "columns"):
                self._check_input_names(s, where)  # names u_colloc[i], unlike validate_data
                # non-finite values are refused below, naming u_colloc
                s = validate_data(self, s, dtype=np.float64, reset=False,
                                  ensure_all_finite=False)
            s = _sequences.as_array(s, where, np.float64)
            if s.ndim == 1 and self.n_features_in_ == 1:
                s = s[:, None]
            if s.ndim != 2 or s.shape[1] != self.n_features_in_:
                raise ValueError(
                    f"{where} has shape {s.shape}; it needs {self.n_features_in_} input "
                    "columns like U."
                )
            if len(s) == 0:
                raise ValueError(f"{where} is an empty sequence.")
            if not np.all(np.isfinite(s)):
                raise ValueError(f"Input {where} contains NaN or infinity.")
            out.append(s)
        if per_sequence and len(out) != len(lengths) and len(lengths) != 1:
            raise ValueError(
                f"Got {len(out)} collocation sequences for {len(lengths)} training "
                "sequences: pass one per training sequence (each follows its own "
                "training sequence) or train on a single sequence."
            )
        return out


def _takes_three(residual):
    """Whether ``residual`` can be called with three positional arguments.

    True where its signature cannot be read: only a signature that refuses
    ``(x_next, x, u)`` (a right-hand side ``rhs(x, u)``) says it cannot.
    """
    try:
        inspect.signature(residual).bind(None, None, None)
    except TypeError:
        return False
    except ValueError:  # no signature to read (a builtin)
        pass
    return True


def _trainable(residual):
    named = getattr(residual, "named_parameters", None)
    return [] if named is None else [n for n, p in named() if p.requires_grad]
