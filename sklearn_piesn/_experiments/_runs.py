"""One run of an experiment: one data set, one random reservoir, several models.

A run fits the plain ESN (:class:`ESNRegressor`) and its physics-informed
counterparts (:class:`PhysicsInformedESNRegressor` with the same reservoir
parameters and seed, so the same reservoir and the same ridge readout to start
from) through their public API, free-runs each from the end of the training
data over the rest of the inputs, and measures the MSE over the collocation
and test regions.  :func:`run_one` takes a plain dict so that joblib can ship
it to a worker process.
"""

import time
import traceback
import warnings

import numpy as np

from ..exceptions import (ModelChoiceWarning, OutputRangeWarning, PhysicsMismatchWarning,
                          PhysicsNotUsedWarning)
from .._esn import ESNRegressor
from .._hybrid import HybridESNRegressor
from .._piesn import PhysicsInformedESNRegressor
from ..datasets import make_esp, make_four_tank, make_van_der_pol
from ._core import PHYSICS_ALONE
from ._search import FULL_GRID, QUICK_GRID, grid_search_esn

#: Output scaling of the reported MSE per plant: None for physical units,
#: "minmax" for the min-max scaled outputs (the ESP; see notes).
MSE_SCALING = {"vdp-unforced": None, "vdp-forced": None, "four-tank": None, "esp": "minmax"}
#: Fraction of the training data the search validates on (300 of 800; 2000 of 6000).
SEARCH_VAL_FRACTION = {"vdp-unforced": 0.375, "vdp-forced": 0.375, "four-tank": 0.375,
                       "esp": 1 / 3}


def make_data(plant, data_seed, n_train, n_colloc, n_test, washout, plant_params=None):
    """The data set of a plant, with train, collocation and test in time order.

    The validation split of the dissertation is part of ``n_train`` here (the
    final ESN is retrained on train + validation).
    """
    kw = dict(n_train=n_train, n_val=0, n_colloc=n_colloc, n_test=n_test, washout=washout)
    if plant_params:
        kw.update(plant_params)
    if plant == "vdp-forced":
        return make_van_der_pol(forced=True, random_state=data_seed, **kw)
    if plant == "vdp-unforced":
        return make_van_der_pol(forced=False, **kw)
    if plant == "four-tank":
        return make_four_tank(random_state=data_seed, **kw)
    if plant == "esp":
        return make_esp(random_state=data_seed, **kw)
    raise ValueError(f"unknown plant {plant!r}")


def mse_unit(plant, scaled=False):
    """The unit of an MSE over all outputs of ``plant``.

    ``"cm^2"`` when every output is in cm, ``"dimensionless"`` for
    dimensionless outputs, ``"min-max scaled"`` when each output was divided
    by its range (``scaled``), and ``"mixed units"`` otherwise.

    Examples
    --------
    >>> from sklearn_piesn.systems import FourTank, VanDerPol
    >>> from sklearn_piesn._experiments._runs import mse_unit
    >>> mse_unit(FourTank()), mse_unit(VanDerPol())
    ('cm^2', 'dimensionless')
    """
    if scaled:
        return "min-max scaled"
    units = set(plant.state_units)
    if units <= {"", "-"}:
        return "dimensionless"
    if len(units) == 1:
        return f"{units.pop()}^2"
    return "mixed units"


def mse(Y_hat, Y, scale=None):
    """Mean squared error over all steps and outputs (optionally scaled outputs)."""
    d = np.asarray(Y_hat, float) - np.asarray(Y, float)
    if scale is not None:
        d = d / scale
    return float(np.mean(d ** 2))


def physics_plant(data, params=None):
    """The plant model the physics-informed models are given: the data's, with ``params`` changed.

    ``params`` perturbs the physics only (fig. 31's wrong mu); the data keep
    the true plant.
    """
    plant = data.plant
    if params:
        plant = type(plant)(**{**plant.get_params(), **params})
    return plant


def physics_alone(plant, U, *, U_past, Y_past, dt):
    r"""Free run of the plant's own model over ``U``, from the last measured state.

    The baseline that needs no network: explicit Euler at the data's time
    step, the scheme of the physics residual (eq. 29),

    .. math::

        \hat y[n+1] = \hat y[n] + \Delta t\, f(\hat y[n], u[n]), \qquad
        \hat y[n_0] = y[n_0],

    started from the last measured row ``y[n_0] = Y_past[-1]`` with its
    input ``U_past[-1]``, so that row ``i`` of the result predicts the step
    after the history, as :meth:`~sklearn_piesn.ESNRegressor.predict` does.
    With exact physics its error is zero wherever the data were made by the
    same Euler steps (the four-tank), and the integration error of one Euler
    step per sample otherwise: the error floor of the physics the
    physics-informed models are given.

    Parameters
    ----------
    plant : Plant
    U : ndarray of shape (n_steps, n_inputs)
        Future inputs.
    U_past, Y_past : ndarray of shape (n_past, n_inputs), (n_past, n_states)
        Measured history; only its last row is used.  ``Y_past`` must hold
        the full state.
    dt : float

    Returns
    -------
    Y : ndarray of shape (n_steps, n_states)

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn._experiments._runs import physics_alone
    >>> plant = FourTank()
    >>> U = np.full((101, 2), 2.5)
    >>> Y = plant.simulate(U, np.full(4, 2.0), 1.0, method="euler")
    >>> Y_hat = physics_alone(plant, U[60:], U_past=U[:60], Y_past=Y[:60], dt=1.0)
    >>> float(np.abs(Y_hat - Y[60:]).max())
    0.0
    """
    Y_past = np.asarray(Y_past, dtype=float)
    if Y_past.ndim != 2 or Y_past.shape[1] != plant.n_states:
        raise ValueError(
            f"physics_alone needs the full measured state: Y_past has shape {Y_past.shape}, "
            f"the plant has {plant.n_states} states."
        )
    U_all = np.vstack([np.asarray(U_past, dtype=float)[-1:], np.asarray(U, dtype=float)])
    return plant.simulate(U_all, Y_past[-1], dt, method="euler")[1:]


#: The estimators' warnings recorded with each run instead of printed once per run
#: among the tables: ``runs.csv`` column -> warning class.
RECORDED_WARNINGS = {
    "left_output_range": OutputRangeWarning,
    "physics_not_used": PhysicsNotUsedWarning,
    "physics_mismatch": PhysicsMismatchWarning,
    "hybrid_not_chosen": ModelChoiceWarning,
}


def recording(call):
    """``call()``, and which of :data:`RECORDED_WARNINGS` it raised.

    Other warnings are passed on unchanged.

    Returns
    -------
    result : object
        What ``call()`` returned.
    flags : dict of str to bool
        One entry per column of :data:`RECORDED_WARNINGS`.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = call()
    recorded = tuple(RECORDED_WARNINGS.values())
    for w in caught:
        if not issubclass(w.category, recorded):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result, {col: any(issubclass(w.category, cls) for w in caught)
                    for col, cls in RECORDED_WARNINGS.items()}


def refinement_record(est):
    """What Algorithm 1's refinement kept in a fitted physics-informed estimator.

    Parameters
    ----------
    est : PhysicsInformedESNRegressor
        Fitted.

    Returns
    -------
    dict
        ``refinement_steps``: the outer iterations run (``n_iter_ - 1``, one
        proposed step each); ``refinement_kept``: how many of them were
        accepted (``history_["accepted"]`` after row 0, the start);
        ``ridge_readout``: whether the final readout is the ridge readout
        ``W_out_ridge_`` exactly, whose free run is then the ESN's.
    """
    accepted = np.asarray(est.history_.get("accepted", []), dtype=bool)
    return dict(refinement_steps=int(est.n_iter_) - 1,
                refinement_kept=int(accepted[1:].sum()),
                ridge_readout=bool(np.array_equal(est.W_out_, est.W_out_ridge_)))


def _free_run(est, U, U_past, Y_past):
    return est.predict(U, U_past=U_past, Y_past=Y_past)


def run_one(task):
    """Fit and evaluate the models of one run.

    Parameters
    ----------
    task : dict
        ``plant, data_seed, seed (reservoir), n_train, n_colloc, n_test,
        washout, esn_params, conditions, keep, search, quick``; each condition
        is a dict ``table, condition, n_colloc (used by the physics), models``
        (list of ``(name, pi_params or None)``) and optionally
        ``residual_params`` (plant parameters of the physics loss only) and
        ``regions`` (extra regions).

    Returns
    -------
    dict
        ``records`` (one per condition and model) and ``kept`` (predictions
        and histories, when ``keep``).
    """
    data = make_data(task["plant"], task["data_seed"], task["n_train"], task["n_colloc"],
                     task["n_test"], task["washout"])
    nt = task["n_train"]
    U, Y = data.U, data.Y
    U_tr, Y_tr = U[:nt], Y[:nt]
    scale = None
    if MSE_SCALING[task["plant"]] == "minmax":
        lo, hi = Y_tr.min(axis=0), Y_tr.max(axis=0)
        scale = np.where(hi > lo, hi - lo, 1.0)
    # Known ranges, not the training record's min and max (see COMMON_NOTES).
    params = dict(input_range=data.input_range, output_range=data.output_range,
                  **task["esn_params"], washout=task["washout"], random_state=task["seed"])
    search_info = None
    if task.get("search"):
        n_val = max(params["washout"] + 10, int(round(SEARCH_VAL_FRACTION[task["plant"]] * nt)))
        params, search_info = grid_search_esn(
            params, U_tr, Y_tr, n_val, QUICK_GRID if task.get("quick") else FULL_GRID
        )
    base = dict(plant=task["plant"], run=task["seed"], data_seed=task["data_seed"],
                n_train=nt, unit=mse_unit(data.plant, scaled=scale is not None))
    if search_info:
        base.update(input_scaling=params["input_scaling"],
                    feedback_scaling=params["feedback_scaling"], ridge=params["ridge"],
                    leak_rate=params["leak_rate"])
    Y_rest = Y[nt:]
    n_colloc_region = task["n_colloc"]

    def regions_for(cond):
        nf = cond.get("n_colloc", n_colloc_region)
        reg = {"colloc": slice(0, nf), "test": slice(n_colloc_region, None)}
        if cond.get("total"):
            reg["total"] = slice(0, None)
        return reg

    def evaluate(Y_hat, cond):
        return {f"mse_{k}": mse(Y_hat[s], Y_rest[s], scale) for k, s in regions_for(cond).items()}

    records, kept = [], {}
    # the plain ESN: fitted once, evaluated for every condition
    t0 = time.perf_counter()
    esn_pred, esn_err, esn_flags = None, None, {}
    try:
        esn = ESNRegressor(**params).fit(U_tr, Y_tr)
        esn_fit = time.perf_counter() - t0
        esn_pred, esn_flags = recording(lambda: _free_run(esn, U[nt:], U_tr, Y_tr))
        if not np.all(np.isfinite(esn_pred)):
            raise FloatingPointError("non-finite prediction")
    except Exception as exc:  # recorded as an excluded run
        esn_err, esn_fit = f"{type(exc).__name__}: {exc}", time.perf_counter() - t0
    if task.get("keep"):
        kept["data"] = dict(t=data.t, U=U, Y=Y, n_train=nt, n_colloc=n_colloc_region,
                            dt=data.dt, state_names=data.plant.state_names,
                            state_units=data.plant.state_units, scale=scale,
                            plant=data.plant, input_range=data.input_range)
        kept["pred"] = {"ESN": esn_pred}
        kept["estimators"] = {"ESN": esn} if esn_err is None else {}
        kept["history"] = {}
    for cond in task["conditions"]:
        plant = physics_plant(data, cond.get("residual_params"))
        rec = dict(base, table=cond["table"], condition=cond["condition"], model=PHYSICS_ALONE)
        t0 = time.perf_counter()
        try:
            pred = physics_alone(plant, U[nt:], U_past=U_tr, Y_past=Y_tr, dt=data.dt)
            rec.update(ok=True, error="", fit_time_s=time.perf_counter() - t0, n_iter=0)
            rec.update(evaluate(pred, cond))
            if task.get("keep") and not cond.get("residual_params"):
                kept["pred"][PHYSICS_ALONE] = pred
        except Exception as exc:  # an Euler run that diverges: recorded, never dropped
            rec.update(ok=False, error=f"{type(exc).__name__}: {exc}",
                       fit_time_s=time.perf_counter() - t0, n_iter=0)
        records.append(rec)
        for name, pi in cond["models"]:
            rec = dict(base, table=cond["table"], condition=cond["condition"], model=name)
            if pi is None:
                rec.update(ok=esn_err is None, error=esn_err or "", fit_time_s=esn_fit, n_iter=1,
                           **esn_flags)
                if esn_err is None:
                    rec.update(evaluate(esn_pred, cond))
                records.append(rec)
                continue
            t0 = time.perf_counter()
            try:
                nf = cond.get("n_colloc", n_colloc_region)
                residual = plant.residual(data.dt, scheme="euler")
                hybrid = pi.get("estimator") == "hybrid"
                est = (HybridESNRegressor(**params, residual=residual) if hybrid else
                       PhysicsInformedESNRegressor(**params, residual=residual, **pi))
                _, fit_flags = recording(lambda: est.fit(U_tr, Y_tr, u_colloc=[U[nt:nt + nf]]))
                fit_time = time.perf_counter() - t0
                pred, flags = recording(lambda: _free_run(est, U[nt:], U_tr, Y_tr))
                if not np.all(np.isfinite(pred)):
                    raise FloatingPointError("non-finite prediction")
                extra = (dict(winner=est.model_choice_.winner.label) if hybrid else
                         refinement_record(est))
                rec.update(ok=True, error="", fit_time_s=fit_time,
                           n_iter=1 if hybrid else int(est.n_iter_), **extra,
                           **{k: v or fit_flags[k] for k, v in flags.items()})
                rec.update(evaluate(pred, cond))
                if task.get("keep"):
                    kept["pred"][name] = pred
                    kept["history"][name] = {k: np.asarray(v).tolist()
                                             for k, v in getattr(est, "history_", {}).items()}
                    kept["estimators"][name] = est
            except Exception as exc:  # recorded as an excluded run
                rec.update(ok=False, error=f"{type(exc).__name__}: {exc}",
                           fit_time_s=time.perf_counter() - t0, n_iter=0)
                if task.get("debug"):
                    traceback.print_exc()
            records.append(rec)
    return dict(records=records, kept=kept, search=search_info)
