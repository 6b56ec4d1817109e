"""Grey-box studies beyond the dissertation: imperfect physics and hidden states.

Two experiments of ``python -m sklearn_piesn reproduce``, also run by
``benchmarks/bench_greybox.py``:

- ``mismatch``: for every built-in plant, scenarios (a) exact physics, (b)
  parameters 10-30% off, (c) a term missing from the user's physics and (d)
  measurement noise of 1% and 5% of each output's range (on top of (b)).  Side
  by side on the same test data: the ESN, the user's physics alone, the
  physics with estimated parameters alone (both solved forward from the last
  measured state), the PI-ESN-a with the user's parameters frozen, and the
  PI-ESN-a estimating them.
- ``hidden-states``: the four-tank with h3 and h4 unmeasured, the ESP with
  its flow q unmeasured and forced Van der Pol with only the position
  measured, at noise 0 and 2%: an ESN trained on the measured columns against
  the PI-ESN-a with ``observed_states``; errors on the measured outputs
  against the noise-free truth, and the reconstruction of every hidden state
  over the test region (RMS error as a fraction of the state's range).

The plants and scenarios are in :mod:`._mismatch_setup`.
"""

import time
import warnings
from dataclasses import dataclass

import numpy as np

from .._esn import ESNRegressor
from .._hybrid import HybridESNRegressor
from ._hybrid_targets import _mean, _pct, hybrid_targets
from .._piesn import PhysicsInformedESNRegressor
from ..exceptions import (IdentifiabilityWarning, OutputRangeWarning, PhysicsMismatchWarning,
                          PhysicsNotUsedWarning)
from ._core import _fmt_pct
from ._greybox_figures import NOISE_SWEEP, hidden_figure, mismatch_figure, noise_figure, sweep
from ._mismatch_setup import (MISMATCH_PLANTS, SCENARIOS, _UNITS, ESPWithChokeOffset,
                              FourTankWithLeaks, VanDerPolWithFriction, _scale_of)

__all__ = ["FourTankWithLeaks", "VanDerPolWithFriction", "ESPWithChokeOffset",
           "MISMATCH_PLANTS", "MismatchCase", "mismatch_run", "hidden_run", "SCENARIOS"]


def _mse(P, T, scale):
    d = (np.asarray(P, float) - np.asarray(T, float))
    if scale is not None:
        d = d / scale
    return float(np.mean(d ** 2))


def _quiet_fit(est, *args, **kwargs):
    """Fit, recording which of the estimators' warnings it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit(*args, **kwargs)
    kinds = {w.category for w in caught}
    return dict(physics_not_used=PhysicsNotUsedWarning in kinds,
                physics_mismatch=PhysicsMismatchWarning in kinds,
                unidentified=IdentifiabilityWarning in kinds)


def _timed_fit(est, U, Y, u_colloc):
    """Seconds of ``est.fit(U, Y, u_colloc=[u_colloc])``, its warnings silenced.

    The hybrid's warnings (which model the rule chose) are recorded in the
    runs instead: its winner is a column of ``runs.csv``.
    """
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(U, Y, u_colloc=[u_colloc])
    return time.perf_counter() - t0


def _predict(est, U, U_past, Y_past):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", OutputRangeWarning)
        P = est.predict(U, U_past=U_past, Y_past=Y_past)
    return P, any(w.category is OutputRangeWarning for w in caught)


@dataclass(frozen=True)
class MismatchCase:
    """One reservoir of one scenario of one plant: its data, physics and settings.

    Attributes
    ----------
    cfg : dict
        The plant's entry of ``MISMATCH_PLANTS``.
    data : Bunch
        Training, collocation and test steps in one record.
    seed, n_train, n_colloc : int
    truth : ndarray
        The noise-free outputs over the test steps.
    scale : ndarray or None
        What the test MSE divides the errors by (None: physical units).
    user : Plant
        The user's physics: the plant without the missing term, its
        parameters off in scenario (b).
    estimate : tuple of str
        The parameters the user marks uncertain.
    esn_kw : dict
        The reservoir's settings, shared by every model of the run.
    """

    cfg: dict
    data: object
    seed: int
    n_train: int
    n_colloc: int
    truth: np.ndarray
    scale: object
    user: object
    estimate: tuple
    esn_kw: dict

    @classmethod
    def of(cls, task):
        """The case of ``task`` (``plant, scenario, seed, profile``)."""
        cfg = MISMATCH_PLANTS[task["plant"]]
        wrong, missing, noise = SCENARIOS[task["scenario"]]
        sizes = _sizes(cfg, task["profile"])
        seed = int(task["seed"])
        true_plant = cfg["missing"]() if missing else cfg["plant"]()
        data = cfg["make"](plant=true_plant, random_state=seed, noise=noise, **sizes)
        nt, nf = sizes["n_train"], sizes["n_colloc"]
        user = cfg["plant"]()  # the user's physics: the plant without the missing term
        if wrong:
            base = cfg["plant"]().get_params()
            user = cfg["plant"](**{k: base[k] * f for k, f in cfg["wrong"].items()})
        esn_kw = dict(cfg["esn"], input_range=data.input_range,
                      output_range=data.output_range, random_state=seed)
        if task["profile"] == "tiny":
            esn_kw["n_reservoir"] = min(esn_kw["n_reservoir"], 60)
        return cls(cfg, data, seed, nt, nf, data.Y_true[nt + nf:],
                   _scale_of(data.Y_true[:nt], cfg["scaled"]), user,
                   tuple(cfg["wrong"]) if not missing else tuple(cfg["missing_estimate"]),
                   esn_kw)

    def test_mse(self, P):
        """Test MSE of a prediction over the collocation and test steps (the test's part)."""
        return _mse(P[self.n_colloc:], self.truth, self.scale)


def mismatch_run(task):
    """One reservoir of one scenario of one plant (a picklable joblib task).

    ``task``: ``plant, scenario, seed, profile`` (``"full"``, ``"quick"`` or
    ``"tiny"``).  Returns ``dict(records=[...])``, one record per model.
    """
    case = MismatchCase.of(task)
    cfg, data, user, estimate, esn_kw = case.cfg, case.data, case.user, case.estimate, case.esn_kw
    seed, nt, nf, truth = case.seed, case.n_train, case.n_colloc, case.truth
    U, Y = data.U, data.Y
    U_tr, Y_tr = U[:nt], Y[:nt]
    base = dict(table=task["plant"], condition=task["scenario"], run=seed,
                unit=_UNITS[task["plant"]])
    records = []

    def record(model, P=None, fit_time=np.nan, flags=None, extra=None):
        rec = dict(base, model=model, ok=P is not None, fit_time_s=fit_time)
        if P is not None:
            rec["mse_test"] = case.test_mse(P)
            rec["nmse_test"] = float(np.mean((P[nf:] - truth) ** 2 / truth.var(axis=0)))
        rec.update(flags or {})
        rec.update(extra or {})
        records.append(rec)

    t0 = time.perf_counter()
    esn = ESNRegressor(**esn_kw).fit(U_tr, Y_tr)
    P, far = _predict(esn, U[nt:], U_tr, Y_tr)
    record("ESN", P, time.perf_counter() - t0, dict(left_output_range=far))
    # the user's physics alone, from the last measured state
    pi_frozen = PhysicsInformedESNRegressor(**esn_kw, residual=user.residual(data.dt))
    t0 = time.perf_counter()
    flags = _quiet_fit(pi_frozen, U_tr, Y_tr, u_colloc=[data.u_colloc])
    t_frozen = time.perf_counter() - t0
    record("physics (user's)", pi_frozen.predict_physics(U[nt:], U_past=U_tr, Y_past=Y_tr))
    P, far = _predict(pi_frozen, U[nt:], U_tr, Y_tr)
    record("PI-ESN-a (frozen)", P, t_frozen, dict(flags, left_output_range=far,
                                                   physics_weight=pi_frozen.physics_weight_))
    pi_est = PhysicsInformedESNRegressor(
        **esn_kw, residual=user.residual(data.dt, estimate=estimate))
    t0 = time.perf_counter()
    flags = _quiet_fit(pi_est, U_tr, Y_tr, u_colloc=[data.u_colloc])
    t_est = time.perf_counter() - t0
    true_params = cfg["plant"]().get_params()  # a missing term keeps the defaults
    errors = {f"error_{k}": abs(v.value / true_params[k] - 1.0)
              for k, v in pi_est.physics_params_.items()}
    record("physics (estimated)", pi_est.predict_physics(U[nt:], U_past=U_tr, Y_past=Y_tr),
           extra=errors)
    P, far = _predict(pi_est, U[nt:], U_tr, Y_tr)
    record("PI-ESN-a (estimated)", P, t_est,
           dict(flags, left_output_range=far, physics_weight=pi_est.physics_weight_,
                max_param_error=max(errors.values()) if errors else np.nan, **errors))
    hybrid = HybridESNRegressor(**esn_kw, residual=user.residual(data.dt, estimate=estimate))
    t_hyb = _timed_fit(hybrid, U_tr, Y_tr, data.u_colloc)
    P, far = _predict(hybrid, U[nt:], U_tr, Y_tr)
    winner = hybrid.model_choice_.winner
    record("hybrid", P, t_hyb, dict(left_output_range=far, winner=winner.label,
                                    winner_kind=winner.kind))
    return dict(records=records)


def _sizes(cfg, profile):
    sizes = dict(cfg["sizes"])
    if profile == "quick":
        sizes.update(n_colloc=min(sizes["n_colloc"], 1000), n_test=min(sizes["n_test"], 1000))
    elif profile == "tiny":
        sizes.update(n_train=min(sizes["n_train"], 400), n_colloc=200, n_test=200)
    return sizes


def hidden_run(task):
    """One reservoir of the hidden-state study (``plant, noise, seed, profile``).

    Records the ESN on the measured columns, the PI-ESN-a and the hybrid
    with ``observed_states`` (test MSE of the measured outputs against the
    noise-free truth; per hidden state the test-region RMS error of
    ``predict_states`` over its range; fit time), and the fully measured
    PI-ESN-a's fit time for the ratio.
    """
    cfg = MISMATCH_PLANTS[task["plant"]]
    sizes = _sizes(cfg, task["profile"])
    seed, noise = int(task["seed"]), float(task["noise"])
    data = cfg["make"](observed=cfg["observed"], noise=noise, random_state=seed, **sizes)
    nt, nf = sizes["n_train"], sizes["n_colloc"]
    U, Y = data.U, data.Y
    U_tr, Y_tr = U[:nt], Y[:nt]
    scale = _scale_of(data.Y_true[:nt], cfg["scaled"])
    kw = dict(cfg["esn"], input_range=data.input_range, random_state=seed)
    if task["profile"] == "tiny":
        kw["n_reservoir"] = min(kw["n_reservoir"], 60)
    base = dict(table=task["plant"], condition=f"noise {noise:.0%}", run=seed,
                unit=_UNITS[task["plant"]])
    records = []
    t0 = time.perf_counter()
    esn = ESNRegressor(**kw, output_range=data.output_range).fit(U_tr, Y_tr)
    P, far = _predict(esn, U[nt:], U_tr, Y_tr)
    records.append(dict(base, model="ESN", ok=True, fit_time_s=time.perf_counter() - t0,
                        mse_test=_mse(P[nf:], data.Y_true[nt + nf:], scale),
                        left_output_range=far))
    pi = PhysicsInformedESNRegressor(**kw, output_range=data.output_range,
                                     residual=data.plant.residual(data.dt),
                                     observed_states=list(data.observed_states))
    t0 = time.perf_counter()
    flags = _quiet_fit(pi, U_tr, Y_tr, u_colloc=[data.u_colloc])
    fit_time = time.perf_counter() - t0
    P, far = _predict(pi, U[nt:], U_tr, Y_tr)
    S = pi.predict_states(U[nt:], U_past=U_tr, Y_past=Y_tr)
    hidden = [i for i in range(data.states.shape[1]) if i not in data.observed_states]
    span = np.ptp(data.states, axis=0)
    rec = dict(base, model="PI-ESN-a", ok=True, fit_time_s=fit_time,
               mse_test=_mse(P[nf:], data.Y_true[nt + nf:], scale), left_output_range=far,
               physics_weight=pi.physics_weight_, **flags)
    for i in hidden:
        err = S[nf:, i] - data.states[nt + nf:, i]
        rec[f"hidden_rmse_{data.state_names[i]}"] = float(np.sqrt(np.mean(err ** 2)) / span[i])
    records.append(rec)
    hybrid = HybridESNRegressor(**kw, output_range=data.output_range,
                                residual=data.plant.residual(data.dt),
                                observed_states=list(data.observed_states))
    fit_time = _timed_fit(hybrid, U_tr, Y_tr, data.u_colloc)
    P_h, far = _predict(hybrid, U[nt:], U_tr, Y_tr)
    S_h = hybrid.predict_states(U[nt:], U_past=U_tr, Y_past=Y_tr)
    rec = dict(base, model="hybrid", ok=True, fit_time_s=fit_time,
               mse_test=_mse(P_h[nf:], data.Y_true[nt + nf:], scale), left_output_range=far,
               winner=hybrid.model_choice_.winner.label)
    for i in hidden:
        err = S_h[nf:, i] - data.states[nt + nf:, i]
        rec[f"hidden_rmse_{data.state_names[i]}"] = float(np.sqrt(np.mean(err ** 2)) / span[i])
    records.append(rec)
    full = cfg["make"](noise=noise, random_state=seed, **sizes)
    t0 = time.perf_counter()
    _quiet_fit(PhysicsInformedESNRegressor(**kw, output_range=full.output_range,
                                           residual=full.plant.residual(full.dt)),
               full.U[:nt], full.Y[:nt], u_colloc=[full.u_colloc])
    records.append(dict(base, model="PI-ESN-a (all measured)", ok=True,
                        fit_time_s=time.perf_counter() - t0))
    return dict(records=records, kept=dict(data=data, pred=P, states=S, esn=esn, hybrid_pred=P_h,
                                           hybrid_states=S_h)
                if task.get("keep") else {})


# ---------------------------------------------------------------- experiments
def mismatch_targets(records):
    """The issue's targets on a list of mismatch records: lines of text, one per check."""
    lines = []
    plants = sorted({r["table"] for r in records})
    for plant in plants:
        for sc in SCENARIOS:
            e = _mean(records, plant, sc, "ESN")
            if not np.isfinite(e):
                continue
            best = np.nanmin([e, _mean(records, plant, sc, "physics (user's)")])
            est = _mean(records, plant, sc, "PI-ESN-a (estimated)")
            ok = est <= best * (1 + 1e-9)
            line = (f"{plant} {sc}: PI-ESN-a (estimated) mean test MSE {est:.4g} against the "
                    f"better of ESN and user's physics {best:.4g}: {'met' if ok else 'MISSED'}")
            if sc.startswith("(b)") or sc.startswith("(c)"):
                red = _pct(est, e)
                line += (f"; {_fmt_pct(red)} below the ESN (target >= 50%: "
                         f"{'met' if red >= 50 else 'MISSED'})")
            lines.append(line)
            frozen = [(r["run"], r["mse_test"]) for r in records
                      if r["table"] == plant and r["condition"] == sc
                      and r["model"] == "PI-ESN-a (frozen)" and r.get("ok")]
            esn = {r["run"]: r["mse_test"] for r in records if r["table"] == plant
                   and r["condition"] == sc and r["model"] == "ESN" and r.get("ok")}
            worse = [run for run, v in frozen if v > 1.1 * esn.get(run, np.inf)]
            lines.append(f"{plant} {sc}: frozen runs more than 10% worse than their ESN: "
                         f"{len(worse)} of {len(frozen)} "
                         f"({'met' if not worse else 'MISSED: runs ' + str(worse)})")
            if sc in ("(b) parameters off", "(d) params off, noise 1%"):
                errs = [r["max_param_error"] for r in records if r["table"] == plant
                        and r["condition"] == sc and r["model"] == "PI-ESN-a (estimated)"
                        and np.isfinite(r.get("max_param_error", np.nan))]
                if errs:
                    w = max(errs)
                    lines.append(f"{plant} {sc}: worst parameter error {w:.2%} (target <= 2%: "
                                 f"{'met' if w <= 0.02 else 'MISSED'})")
    return lines


def mismatch(ctx):
    """Imperfect physics: scenarios (a)-(d) on every built-in plant, the hybrid beside."""
    from ._core import ExperimentResult, run_tasks, summarize

    n_runs = ctx.pick(10, 3, 1)
    plants = ctx.pick(tuple(MISMATCH_PLANTS), tuple(MISMATCH_PLANTS), ("four-tank",))
    scenarios = ctx.pick(tuple(SCENARIOS), tuple(SCENARIOS), ("(a) exact", "(b) parameters off"))
    tasks = [dict(plant=p, scenario=s, seed=ctx.seed + k, profile=ctx.profile)
             for p in plants for s in scenarios for k in range(n_runs)]
    results = run_tasks(mismatch_run, tasks, ctx.n_jobs, "mismatch", ctx.progress)
    records = [r for out in results for r in out["records"]]
    rows = summarize(records, {})
    fits = [r["fit_time_s"] for r in records if r["model"] == "PI-ESN-a (estimated)"
            and r["table"] == "four-tank" and np.isfinite(r.get("fit_time_s", np.nan))]
    notes = [
        "test MSE over the test region (after the collocation inputs) of a free run from the "
        "end of the training data, against the noise-free truth; four-tank in cm^2, Van der Pol "
        "dimensionless, ESP on min-max scaled outputs. Mean over reservoirs (and data seeds).",
        "models: ESN = plain ESNRegressor; physics (user's) = the user's residual solved forward "
        "from the last measured state; physics (estimated) = the same with the parameters the "
        "PI-ESN-a estimated; PI-ESN-a (frozen) = the user's parameters kept; PI-ESN-a "
        "(estimated) = residual=plant.residual(dt, estimate=...).",
        "scenarios: (b) four-tank a1 x1.15, a2 x1.2, k1 x0.9, k2 x0.85; Van der Pol mu 1.3 "
        "(its only parameter); ESP PI x1.25, M x0.75. (c) the true plant has a term the "
        "user's physics lacks: four-tank a linear leak 0.003 h from tanks 1 and 2; Van der Pol "
        "an extra friction 0.3 h2; ESP a choke opening offset +0.08; the PI-ESN-a estimates "
        "(a1, a2), mu, and (C_c, PI) there. (d) = (b) with Gaussian measurement noise, and "
        "(c) with noise = (c) with it.",
        "hybrid = HybridESNRegressor with the PI-ESN-a's reservoir and residual and its "
        "default rule: the ESN, the physics alone (estimated and nominal), the physics with "
        "its linear error term and the output, full and parallel hybrids at every ridge "
        "scored on held-out blocks of the record, the simplest within one standard error of "
        "the best refitted (the row is the model the rule chose, often the physics alone: "
        "runs.csv's winner names it); the PI-ESN-a is the package's default "
        "PhysicsInformedESNRegressor (physics teacher forcing, trust gate).",
    ]
    if fits:
        n_colloc = _sizes(MISMATCH_PLANTS["four-tank"], ctx.profile)["n_colloc"]
        notes.append(f"four-tank PI-ESN-a fit with estimated parameters (Nx 400, {n_colloc} "
                     f"collocation steps): median {np.median(fits):.2f} s over {len(fits)} fits "
                     "(target: at most 2 s).")
    figures = {"mismatch.png": mismatch_figure(records, plants, scenarios)}
    return ExperimentResult("mismatch", rows, records, dict(profile=ctx.profile, seed=ctx.seed,
                                                            n_runs=n_runs), notes, figures,
                            targets=mismatch_targets(records) + hybrid_targets(records))


def hidden_states(ctx):
    """Hidden states and noise: four-tank, ESP and Van der Pol, the hybrid beside."""
    from ._core import ExperimentResult, run_tasks, summarize

    n_runs = ctx.pick(10, 3, 1)
    plants = ctx.pick(tuple(MISMATCH_PLANTS), tuple(MISMATCH_PLANTS), ("four-tank",))
    noises = (0.0, 0.02)
    # the four-tank also at more noise levels, for the figure of error against noise
    sweep = ctx.pick(NOISE_SWEEP, NOISE_SWEEP, (0.0, 0.02))
    tasks = [dict(plant=p, noise=z, seed=ctx.seed + k, profile=ctx.profile,
                  keep=p == "four-tank" and z == 0.0 and k == 0)
             for p in plants for z in (sweep if p == "four-tank" else noises)
             for k in range(n_runs)]
    results = run_tasks(hidden_run, tasks, ctx.n_jobs, "hidden states", ctx.progress)
    records = [r for out in results for r in out["records"]]
    main = [r for r in records if r["table"] != "four-tank"
            or r["condition"] in (f"noise {z:.0%}" for z in noises)]
    rows = summarize([r for r in main if "mse_test" in r], {})
    notes = [
        "measured: four-tank h1, h2 (h3, h4 hidden); ESP p_bh, p_wh (q hidden); Van der Pol "
        "h1 (h2 hidden). ESN = ESNRegressor on the measured columns; PI-ESN-a = "
        "observed_states with the plant's exact residual. test MSE of the measured outputs "
        "against the noise-free truth (units as in 'mismatch').",
    ]
    figures = {"noise_four_tank.png": noise_figure(records)}
    kept = [out["kept"] for out in results if out.get("kept")]
    if kept:
        figures["hidden_four_tank.png"] = hidden_figure(kept[0])
    targets = hidden_targets(main) + noise_targets(records)
    return ExperimentResult("hidden-states", rows, records,
                            dict(profile=ctx.profile, seed=ctx.seed, n_runs=n_runs),
                            notes, figures, targets=targets)


def noise_targets(records):
    """Whether the PI-ESN-a's error grows more slowly with noise than the ESN's."""
    esn, pi = sweep(records, "ESN"), sweep(records, "PI-ESN-a")
    if len(esn) < 2:
        return []
    growth = lambda s: np.median(s[-1][1]) / max(np.median(s[0][1]), 1e-300)  # noqa: E731
    ge, gp = growth(esn), growth(pi)
    return [f"four-tank, noise {esn[0][0]:.0%} to {esn[-1][0]:.0%}: median test MSE grows "
            f"x{ge:.3g} for the ESN and x{gp:.3g} for the PI-ESN-a (the physics as a "
            f"denoiser: {'met' if gp < ge else 'MISSED'})"]


def hidden_targets(records):
    lines = []
    for plant in sorted({r["table"] for r in records}):
        for cond in sorted({r["condition"] for r in records if r["table"] == plant}):
            e = _mean(records, plant, cond, "ESN")
            p = _mean(records, plant, cond, "PI-ESN-a")
            red = _pct(p, e)
            lines.append(f"{plant} {cond}: PI-ESN-a test MSE {p:.4g} against the ESN's {e:.4g}, "
                         f"{red:.0f}% below (target >= 50%: {'met' if red >= 50 else 'MISSED'})")
            keys = sorted({k for r in records for k in r if k.startswith("hidden_rmse_")
                           and r["table"] == plant})
            limit = 0.05 if cond == "noise 0%" else 0.10
            for model in ("PI-ESN-a", "hybrid"):
                for k in keys:
                    v = _mean(records, plant, cond, model, k)
                    if np.isfinite(v):
                        lines.append(f"{plant} {cond}: {model} hidden {k[12:]} RMS error "
                                     f"{v:.1%} of its range (target <= {limit:.0%}: "
                                     f"{'met' if v <= limit else 'MISSED'})")
            h = _mean(records, plant, cond, "hybrid")
            if np.isfinite(h):
                best = np.nanmin([e, p])
                lines.append(f"{plant} {cond}: hybrid test MSE {h:.4g} against the better of "
                             f"the ESN and the PI-ESN-a {best:.4g} (target <= 1.1 x: "
                             f"{'met' if h <= 1.1 * best else 'MISSED'})")
            t_h = _mean(records, plant, cond, "PI-ESN-a", "fit_time_s")
            t_f = _mean(records, plant, cond, "PI-ESN-a (all measured)", "fit_time_s")
            if np.isfinite(t_h) and np.isfinite(t_f) and t_f > 0:
                lines.append(f"{plant} {cond}: fit {t_h:.2f} s against {t_f:.2f} s fully "
                             f"measured, x{t_h / t_f:.1f} (target <= x3: "
                             f"{'met' if t_h <= 3 * t_f else 'MISSED'})")
    return lines
