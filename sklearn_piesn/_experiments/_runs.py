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
from dataclasses import dataclass, field

import numpy as np

from .._esn import ESNRegressor
from .._hybrid import HybridESNRegressor
from .._physics_loss_esn import PhysicsLossESNRegressor
from .._piesn import PhysicsInformedESNRegressor
from ..datasets import make_esp, make_four_tank, make_van_der_pol
from ._core import PHYSICS_ALONE
from ._search import FULL_GRID, QUICK_GRID, grid_search_esn
from ._settings import RECORDED_WARNINGS

#: Output scaling of the reported MSE per plant: None for physical units,
#: "minmax" for the min-max scaled outputs (the ESP; see notes).
MSE_SCALING = {"vdp-unforced": None, "vdp-forced": None, "four-tank": None, "esp": "minmax"}
#: The estimator of each kind of model setting (key "estimator"; default: the package's).
_ESTIMATORS = {"default": PhysicsInformedESNRegressor, "algorithm-1": PhysicsLossESNRegressor,
               "hybrid": HybridESNRegressor}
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
        ``algorithm_1``: whether the fit ran Algorithm 1 (its ``history_``
        has rows); ``refinement_steps``: the outer iterations of its final
        run (``n_iter_ - 1``, one proposed step each, as many as the held-out
        check admitted); ``refinement_kept``: how many of them were accepted
        (``history_["accepted"]`` after row 0, the start); ``ridge_readout``:
        whether the final readout is the ridge readout ``W_out_ridge_``
        exactly, whose free run is then the ESN's.
    """
    accepted = np.asarray(est.history_.get("accepted", []), dtype=bool)
    return dict(algorithm_1=bool(len(accepted)), refinement_steps=int(est.n_iter_) - 1,
                refinement_kept=int(accepted[1:].sum()),
                ridge_readout=bool(np.array_equal(est.W_out_, est.W_out_ridge_)))


def _free_run(est, U, U_past, Y_past):
    return est.predict(U, U_past=U_past, Y_past=Y_past)


@dataclass(frozen=True)
class _Scorer:
    """The test MSE of a free run over the regions of a condition."""

    Y_rest: np.ndarray
    scale: object
    n_colloc: int

    def __call__(self, Y_hat, cond):
        nf = cond.get("n_colloc", self.n_colloc)
        regions = {"colloc": slice(0, nf), "test": slice(self.n_colloc, None)}
        if cond.get("total"):
            regions["total"] = slice(0, None)
        return {f"mse_{k}": mse(Y_hat[r], self.Y_rest[r], self.scale)
                for k, r in regions.items()}


@dataclass
class _ESNRun:
    """The plain ESN of a run: fitted once, evaluated for every condition."""

    estimator: object = None
    prediction: object = None
    error: object = None
    fit_time: float = 0.0
    flags: dict = field(default_factory=dict)

    @classmethod
    def fit(cls, params, U, Y, nt):
        t0 = time.perf_counter()
        run = cls()
        try:
            run.estimator = ESNRegressor(**params).fit(U[:nt], Y[:nt])
            run.fit_time = time.perf_counter() - t0
            run.prediction, run.flags = recording(
                lambda: _free_run(run.estimator, U[nt:], U[:nt], Y[:nt]))
            if not np.all(np.isfinite(run.prediction)):
                raise FloatingPointError("non-finite prediction")
        except Exception as exc:  # recorded as an excluded run
            run.error, run.fit_time = f"{type(exc).__name__}: {exc}", time.perf_counter() - t0
        return run


def _physics_record(rec, plant, data, nt, cond, score, kept):
    """The physics alone of a condition, stepped from the end of the training record."""
    U, Y = data.U, data.Y
    t0 = time.perf_counter()
    try:
        pred = physics_alone(plant, U[nt:], U_past=U[:nt], Y_past=Y[:nt], dt=data.dt)
        rec.update(ok=True, error="", fit_time_s=time.perf_counter() - t0, n_iter=0)
        rec.update(score(pred, cond))
        if kept and not cond.get("residual_params"):
            kept["pred"][PHYSICS_ALONE] = pred
    except Exception as exc:  # an Euler run that diverges: recorded, never dropped
        rec.update(ok=False, error=f"{type(exc).__name__}: {exc}",
                   fit_time_s=time.perf_counter() - t0, n_iter=0)
    return rec


def _model_record(rec, name, pi, params, plant, data, nt, cond, score, kept, debug):
    """A physics-informed model (PI-ESN-a or hybrid) of a condition: fit, free run, score."""
    U, Y = data.U, data.Y
    U_tr, Y_tr = U[:nt], Y[:nt]
    t0 = time.perf_counter()
    try:
        nf = cond.get("n_colloc", score.n_colloc)
        residual = plant.residual(data.dt, scheme="euler")
        kind = pi.get("estimator", "default")
        hybrid = kind == "hybrid"
        settings = {k: v for k, v in pi.items() if k != "estimator"}
        est = _ESTIMATORS[kind](**params, residual=residual, **settings)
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
        rec.update(score(pred, cond))
        if kept:
            kept["pred"][name] = pred
            kept["history"][name] = {k: np.asarray(v).tolist()
                                     for k, v in getattr(est, "history_", {}).items()}
            kept["estimators"][name] = est
    except Exception as exc:  # recorded as an excluded run
        rec.update(ok=False, error=f"{type(exc).__name__}: {exc}",
                   fit_time_s=time.perf_counter() - t0, n_iter=0)
        if debug:
            traceback.print_exc()
    return rec


def _kept_data(data, nt, n_colloc, scale, esn):
    """What a kept run holds for the figures: its data and the ESN's prediction."""
    return dict(
        data=dict(t=data.t, U=data.U, Y=data.Y, n_train=nt, n_colloc=n_colloc, dt=data.dt,
                  state_names=data.plant.state_names, state_units=data.plant.state_units,
                  scale=scale, plant=data.plant, input_range=data.input_range),
        pred={"ESN": esn.prediction},
        estimators={"ESN": esn.estimator} if esn.error is None else {},
        history={})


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
    U_tr, Y_tr = data.U[:nt], data.Y[:nt]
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
    score = _Scorer(data.Y[nt:], scale, task["n_colloc"])
    esn = _ESNRun.fit(params, data.U, data.Y, nt)
    kept = _kept_data(data, nt, task["n_colloc"], scale, esn) if task.get("keep") else {}
    records = []
    for cond in task["conditions"]:
        plant = physics_plant(data, cond.get("residual_params"))
        row = dict(base, table=cond["table"], condition=cond["condition"])
        records.append(_physics_record(dict(row, model=PHYSICS_ALONE), plant, data, nt, cond,
                                       score, kept))
        for name, pi in cond["models"]:
            rec = dict(row, model=name)
            if pi is None:
                rec.update(ok=esn.error is None, error=esn.error or "", fit_time_s=esn.fit_time,
                           n_iter=1, **esn.flags)
                if esn.error is None:
                    rec.update(score(esn.prediction, cond))
                records.append(rec)
                continue
            records.append(_model_record(rec, name, pi, params, plant, data, nt, cond, score,
                                         kept, task.get("debug")))
    return dict(records=records, kept=kept, search=search_info)
