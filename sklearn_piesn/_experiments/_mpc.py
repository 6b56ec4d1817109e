"""Closed-loop MPC of the four-tank with each internal model (``reproduce mpc``).

The surrogate in the loop: an ESN and a PI-ESN-a trained on the
dissertation's 800 samples, and a PI-ESN-a whose physics had wrong outlet
areas that it estimated, each serve as the internal model of the same
set-point tracking MPC (:class:`~sklearn_piesn.control.TrackingMPC`), beside
the true physics (the ideal) and the user's wrong physics.  The built-in
simulator plays the plant.

A second scenario, *leak missing*, has a plant whose equations the user
gets wrong in structure: the true four-tank leaks from its two lower tanks,
and the user's physics has no leak.  There the internal models are the true
physics, the physics with the outlet areas a1, a2 estimated from the record,
the ESN, the PI-ESN-a and the hybrid (:class:`~sklearn_piesn.HybridESNRegressor`,
the network learning what the physics misses), all in the same controller.

Reported per model: the IAE of h1 and h2, constraint violations and the CPU
time per MPC step.
"""

import math
import warnings

import numpy as np

from .._esn import ESNRegressor
from .._hybrid import HybridESNRegressor
from .._piesn import PhysicsInformedESNRegressor
from .._rollout import for_solving
from ..datasets import make_four_tank
from ..systems import FourTank
from ._mismatch_setup import FourTankWithLeaks
from ._settings import FOUR_TANK_ESN

#: The plant starts in the steady state of these pump voltages (V) ...
START_INPUT = (2.5, 1.0)
#: ... and h1, h2 then track the steady states of these, in order: reachable by
#: construction (each is held by a constant input inside 0-5 V).
STAIRCASE_INPUTS = ((3.0, 2.0), (3.5, 3.0), (2.0, 3.5), (1.5, 1.5))
#: The user's physics: outlet areas a1 15% too large, a2 15% too small.
WRONG_OUTLETS = dict(a1=0.071 * 1.15, a2=0.071 * 0.85)
#: Steps of the plant at START_INPUT's steady state that warm up every model.
N_HISTORY = 100
#: The internal models, in the order of the tables.
MODELS = ("true physics", "ESN", "PI-ESN-a", "wrong physics (a1 +15%, a2 -15%)",
          "PI-ESN-a (a1, a2 estimated)")
#: The controllers: the models' own predictions, and with the disturbance estimate.
VARIANTS = {"model predictions": False, "offset-free": True}
CONTROLLED = (0, 1)
UNIT_IAE = "cm s"
#: The scenarios, each a table: the dissertation's plant, and one with a leak.
NOMINAL, LEAK = "four-tank MPC", "four-tank MPC, leak missing"
#: The leak of the second scenario's true plant (1/s, from tanks 1 and 2; the
#: mismatch study's scenario (c)).
LEAK_RATE = 0.003
#: The internal models of the leak scenario, in the order of its table.
LEAK_MODELS = ("true physics", "estimated physics (a1, a2)", "ESN", "PI-ESN-a", "hybrid")


def _settings(ctx):

    # hold each set point for 4 (quick: 2) slowest time constants, rounded up to 50 s
    from ..control import slowest_time_constant

    plant = FourTank()
    tau = max(slowest_time_constant(plant, u) for u in (START_INPUT,) + STAIRCASE_INPUTS)
    hold = ctx.pick(50 * math.ceil(4 * tau / 50), 50 * math.ceil(2 * tau / 50), 8)
    return dict(
        esn=dict(FOUR_TANK_ESN, n_reservoir=ctx.pick(400, 400, 30)),
        n_colloc=ctx.pick(2000, 2000, 300),
        horizon=ctx.pick(20, 20, 4),
        hold=hold, tau=tau,
        staircase=ctx.pick(STAIRCASE_INPUTS, STAIRCASE_INPUTS, STAIRCASE_INPUTS[:2]),
        variants=ctx.pick(tuple(VARIANTS), ("model predictions",), ("model predictions",)),
        models=ctx.pick(MODELS, MODELS[:3], MODELS),
        leak_models=LEAK_MODELS,
        output_weight=1.0, move_weight=1.0,
    )


def _fit_models(ctx, s, data):
    """The three networks, fitted through the public API; their fit times and warnings."""

    common = dict(s["esn"], input_range=data.input_range, output_range=data.output_range,
                  random_state=ctx.seed)
    U, Y = data.U[:800], data.Y[:800]
    colloc = [data.u_colloc]
    specs = {
        "ESN": (ESNRegressor(**common), {}),
        "PI-ESN-a": (PhysicsInformedESNRegressor(
            residual=data.plant.residual(data.dt), **common), dict(u_colloc=colloc)),
        "PI-ESN-a (a1, a2 estimated)": (PhysicsInformedESNRegressor(
            residual=FourTank(**WRONG_OUTLETS).residual(data.dt, estimate=("a1", "a2")),
            **common), dict(u_colloc=colloc)),
    }
    return _fit_each({n: v for n, v in specs.items() if n in s["models"]}, U, Y)


def _fit_each(specs, U, Y):
    """Fit every ``(estimator, fit kwargs)`` of ``specs``: the fits, times and warnings."""
    import time

    fitted, info = {}, {}
    for name, (est, kw) in specs.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est.fit(U, Y, **kw)
        fitted[name] = est
        info[name] = dict(fit_time_s=time.perf_counter() - t0,
                          fit_warnings="; ".join(sorted({w.category.__name__ for w in caught})))
        if getattr(est, "physics_params_", None):
            info[name].update({f"estimated_{k}": v.value for k, v in est.physics_params_.items()})
    return fitted, info


def _fit_leak_models(ctx, s, data):
    """The networks of the leak scenario: the user's physics has no leak."""

    common = dict(s["esn"], input_range=data.input_range, output_range=data.output_range,
                  random_state=ctx.seed)
    U, Y = data.U[:800], data.Y[:800]
    colloc = [data.u_colloc]

    def physics():
        return FourTank().residual(data.dt, estimate=("a1", "a2"))

    specs = {
        "ESN": (ESNRegressor(**common), {}),
        "PI-ESN-a": (PhysicsInformedESNRegressor(residual=physics(), **common),
                     dict(u_colloc=colloc)),
        "hybrid": (HybridESNRegressor(residual=physics(), **common), {}),
    }
    fitted, info = _fit_each(specs, U, Y)
    hybrid = fitted["hybrid"]
    info["hybrid"]["winner"] = hybrid.model_choice_.winner.label
    # the physics alone with the hybrid's estimates (its own estimate on the record)
    fitted["estimated physics (a1, a2)"] = for_solving(hybrid.residual_).plant
    return fitted, info


def _predictor(model, dt, disturbance):
    from ..control import HybridPredictor, NetworkPredictor, PhysicsPredictor

    if not hasattr(model, "to_torch"):
        return PhysicsPredictor(model, dt, disturbance=disturbance)
    module = model.to_torch()
    if hasattr(module, "physics_step"):
        return HybridPredictor(module, disturbance=disturbance)
    return NetworkPredictor(module, disturbance=disturbance)


def loop_task(task):
    """One closed loop (a joblib task): the controller of one model and variant."""
    from ..control import TrackingMPC, closed_loop

    plant, model = task["plant"], task["model"]
    predictor = _predictor(model, task["dt"], task["disturbance"])
    mpc = TrackingMPC(predictor, plant.input_bounds, horizon=task["horizon"],
                      controlled=CONTROLLED, output_weight=task["output_weight"],
                      move_weight=task["move_weight"])
    # one thread: a joblib task owns its process, and a solve's small products
    # do not pay for threads (benchmarks/bench_mpc.py)
    res = closed_loop(plant, mpc, task["set_points"], task["U_past"], task["Y_past"],
                      dt=task["dt"], n_threads=1)
    return dict(result=res, mean_iterations=float(np.mean(mpc.iterations_)))


def _row(table, variant, model, quantity, unit, value):
    return dict(table=table, condition=variant, model=model, region="closed loop",
                quantity=quantity, unit=unit, mean=float(value), std=math.nan, n_runs=1,
                n_excluded=0, published=math.nan, reduction_pct=math.nan,
                published_reduction_pct=math.nan)


def _rows(records):
    rows = []
    specs = [("mean IAE of h1, h2", UNIT_IAE, "iae_mean"), ("IAE of h1", UNIT_IAE, "iae_h1"),
             ("IAE of h2", UNIT_IAE, "iae_h2"),
             ("CPU time per MPC step, median", "s", "cpu_median_s"),
             ("CPU time per MPC step, worst", "s", "cpu_worst_s"),
             ("constraint violations (inputs, levels)", "samples", "violations")]
    for table, variant in dict.fromkeys((r["table"], r["condition"]) for r in records):
        for quantity, unit, key in specs:
            rows += [_row(table, variant, r["model"], quantity, unit, r[key]) for r in records
                     if (r["table"], r["condition"]) == (table, variant)]
    return rows


def targets(records):
    """The issue's targets, measured: one line each, ending in met or MISSED (by how much)."""

    def verdict(ok, short):
        return "met" if ok else f"MISSED by {short}"

    lines = []
    nominal = [r for r in records if r["table"] == NOMINAL]
    for variant in dict.fromkeys(r["condition"] for r in nominal):
        by = {r["model"]: r for r in nominal if r["condition"] == variant}
        if not {"true physics", "ESN", "PI-ESN-a"} <= set(by):
            continue
        pi, ideal, esn = (by[m]["iae_mean"] for m in ("PI-ESN-a", "true physics", "ESN"))
        above = 100 * (pi / ideal - 1)
        below = 100 * (1 - pi / esn)
        lines.append(f"{variant}: PI-ESN-a mean IAE {pi:.1f} {UNIT_IAE}, {above:+.1f}% against "
                     f"the true physics' {ideal:.1f} (target: within 20%): "
                     + verdict(abs(above) <= 20, f"{abs(above) - 20:.1f} points"))
        lines.append(f"{variant}: PI-ESN-a mean IAE {below:.1f}% below the ESN's {esn:.1f} "
                     f"(target: at least 40%): " + verdict(below >= 40, f"{40 - below:.1f} points"))
    viol = sum(r["violations"] for r in records)
    lines.append(f"constraint violations over all runs: {viol} (target: 0): "
                 + verdict(viol == 0, f"{viol} samples"))
    lines += _leak_targets([r for r in records if r["table"] == LEAK], verdict)
    nets = [r for r in nominal if r["model"] in ("ESN", "PI-ESN-a",
                                                  "PI-ESN-a (a1, a2 estimated)")]
    if nets:
        worst = max(r["cpu_median_s"] for r in nets)
        lines.append(f"median CPU time per MPC step of the network controllers (this run: Nx "
                     f"{nets[0]['n_reservoir']}, horizon {nets[0]['horizon']}) at most "
                     f"{worst:.3f} s (target: under 1 s at Nx 400, horizon 20): "
                     + verdict(worst < 1, f"{worst - 1:.3f} s"))
    return lines


def _leak_targets(records, verdict):
    """The hybrid-in-the-loop targets of the leak scenario."""
    lines = []
    for variant in dict.fromkeys(r["condition"] for r in records):
        by = {r["model"]: r for r in records if r["condition"] == variant}
        if not {"true physics", "ESN", "hybrid"} <= set(by):
            continue
        hyb, ideal = by["hybrid"]["iae_mean"], by["true physics"]["iae_mean"]
        above = 100 * (hyb / ideal - 1)
        lines.append(f"leak missing, {variant}: hybrid mean IAE {hyb:.1f} {UNIT_IAE}, "
                     f"{above:+.1f}% against the true physics' {ideal:.1f} (target: within "
                     "10%): " + verdict(abs(above) <= 10, f"{abs(above) - 10:.1f} points"))
        ratio = by["hybrid"]["cpu_median_s"] / by["ESN"]["cpu_median_s"]
        lines.append(f"leak missing, {variant}: median CPU time per MPC step, hybrid "
                     f"{1e3 * by['hybrid']['cpu_median_s']:.1f} ms = {ratio:.2f} x the ESN "
                     f"controller's {1e3 * by['ESN']['cpu_median_s']:.1f} ms (target: at most "
                     "1.5 x): " + verdict(ratio <= 1.5, f"{ratio - 1.5:.2f} x"))
        ms = 1e3 * by["hybrid"]["cpu_median_s"]
        lines.append(f"leak missing, {variant}: hybrid {ms:.1f} ms per step at horizon "
                     f"{by['hybrid']['horizon']} (aim: 5 ms): "
                     + verdict(ms <= 5, f"{ms - 5:.1f} ms"))
    return lines


def _record(table, task, out, s, fit_info):
    res = out["result"]
    iae = res.iae()
    return dict(
        table=table, condition=task["variant"], model=task["name"], run=0,
        ok=True, iae_h1=iae[0], iae_h2=iae[1], iae_mean=float(iae.mean()),
        input_violations=res.input_violations(), output_violations=res.output_violations(),
        violations=res.input_violations() + res.output_violations(),
        cpu_median_s=float(np.median(res.cpu_time)), cpu_worst_s=float(res.cpu_time.max()),
        wall_median_s=float(np.median(res.wall_time)),
        wall_worst_s=float(res.wall_time.max()), mean_iterations=out["mean_iterations"],
        n_steps=len(res.U), n_reservoir=s["esn"]["n_reservoir"], horizon=s["horizon"],
        **fit_info.get(task["name"], {}))


def _tasks(s, table, plant, internal, models, dt):
    """The closed loops of one scenario: every model in every controller variant."""
    from ..control import steady_staircase

    common = dict(dt=dt, horizon=s["horizon"], output_weight=s["output_weight"],
                  move_weight=s["move_weight"], plant=plant, table=table,
                  set_points=steady_staircase(plant, s["staircase"], s["hold"], CONTROLLED),
                  U_past=np.tile(START_INPUT, (N_HISTORY, 1)),
                  Y_past=np.tile(plant.steady_state(*START_INPUT), (N_HISTORY, 1)))
    return [dict(common, model=internal[m], disturbance=VARIANTS[v], name=m, variant=v)
            for v in s["variants"] for m in models]


def _figures(runs, plant, s):
    from ..control import plot_closed_loop

    figures = {}
    for (table, variant), results in runs.items():
        stem = "mpc_tracking" if table == NOMINAL else "mpc_leak_tracking"
        file = f"{stem}.png" if variant == "model predictions" else \
            f"{stem}_{variant.replace(' ', '_').replace('-', '_')}.png"
        what = "" if table == NOMINAL else (f", the true plant's tanks 1-2 leaking "
                                            f"{LEAK_RATE:g} 1/s times their level")
        shown = "offset-free" if VARIANTS[variant] else "no offset-free correction"
        figures[file] = plot_closed_loop(
            results, plant.state_names, plant.state_units, plant.input_names, plant.input_units,
            title=f"four-tank MPC ({shown}{what}): h1, h2 tracking, horizon {s['horizon']} s")
    return figures


def _notes(s, data, fit_info, leak_info):
    train = data.Y[:800]
    notes = [
        f"closed loop: FourTank() simulated by its own explicit Euler at dt = {data.dt:g} s "
        f"plays the plant, every level measured. Set points of h1, h2: the steady states of "
        f"the pump voltages {', '.join(str(u) for u in s['staircase'])} V (reachable by "
        f"construction), each held {s['hold']} s ({s['hold'] / s['tau']:.1f} x the slowest "
        f"linearised time constant, tau = {s['tau']:.0f} s; full: 4 tau, quick: 2 tau, "
        f"rounded up to 50 s); start: the "
        f"steady state of {START_INPUT} V, whose last {N_HISTORY} s warm up every model. The "
        f"training data visit h1 {train[:, 0].min():.1f}-{train[:, 0].max():.1f} cm and h2 "
        f"{train[:, 1].min():.1f}-{train[:, 1].max():.1f} cm only.",
        f"controller: TrackingMPC, horizon {s['horizon']} steps, cost sum |h - r|^2 "
        f"(weight {s['output_weight']:g} per cm^2) + sum |du|^2 (weight {s['move_weight']:g} "
        "per V^2), both pumps bounded to 0-5 V; single shooting, gradient by torch's reverse "
        "mode through est.to_torch() (physics: the plant's own rhs in torch; the hybrid: "
        "its horizon in numpy with the adjoint of the same equations, HybridPredictor), "
        "solved by "
        "scipy's L-BFGS-B warm-started from the shifted plan, 1 thread. Chosen over do-mpc on "
        "est.to_casadi(): do-mpc's multiple shooting makes the 404 network states of every "
        "stage decision variables; benchmarks/bench_mpc.py times both.",
        "model predictions = the model's own predictions, its reservoir teacher-forced by "
        "every measurement; offset-free = plus a constant disturbance estimate d (the model's "
        "error on the newest measurement, added to its one-step map), the standard device "
        "against steady-state offsets of a wrong model.",
        "IAE = dt * sum over the loop of |h - r| per level, in cm s; violations = applied "
        "inputs outside 0-5 V plus measured levels outside the plant's state_bounds; CPU time "
        "= this process's time of one control step (solve and model update, not the plant).",
        "the journal version's IAE of 423 (ESN) against 123 (PI-ESN) comes from another "
        "setting (its set points, weights and horizon): not comparable number for number.",
    ]
    if "PI-ESN-a (a1, a2 estimated)" in fit_info:
        est = fit_info["PI-ESN-a (a1, a2 estimated)"]
        notes.append(f"the PI-ESN-a estimated a1 = {est.get('estimated_a1', math.nan):.4g}, "
                     f"a2 = {est.get('estimated_a2', math.nan):.4g} cm^2 (true 0.071, given "
                     f"{WRONG_OUTLETS['a1']:.4g} and {WRONG_OUTLETS['a2']:.4g}).")
    hyb = leak_info["hybrid"]
    notes.append(
        f"leak missing: the true plant is the four-tank with a linear leak {LEAK_RATE:g} h (1/s) "
        "from tanks 1 and 2, which the user's physics (FourTank) lacks; every network is "
        "trained on 800 samples of that plant, the PI-ESN-a and the hybrid with the user's "
        "physics and a1, a2 estimated. The hybrid's rule chose "
        f"{hyb['winner']}; its estimates a1 = {hyb.get('estimated_a1', math.nan):.4g}, "
        f"a2 = {hyb.get('estimated_a2', math.nan):.4g} cm^2 (true 0.071: the outlets absorb "
        "part of the leak) make the estimated-physics model. Same controller, horizon, "
        "weights, solver and set points (the leaky plant's own steady states) for every model.")
    return notes


def mpc(ctx):
    """Closed-loop set-point tracking of the four-tank with each internal model."""
    from ._core import ExperimentResult, run_tasks

    s = _settings(ctx)
    data = make_four_tank(n_colloc=s["n_colloc"], n_test=ctx.pick(2000, 2000, 10),
                          random_state=ctx.seed)
    plant = data.plant
    fitted, fit_info = _fit_models(ctx, s, data)
    internal = {"true physics": plant, "wrong physics (a1 +15%, a2 -15%)":
                FourTank(**WRONG_OUTLETS), **fitted}
    tasks = _tasks(s, NOMINAL, plant, internal, s["models"], data.dt)
    # the leak scenario: its own record, plant, history and models
    leaky = FourTankWithLeaks(LEAK_RATE)
    leak_data = make_four_tank(plant=leaky, n_colloc=s["n_colloc"],
                               n_test=ctx.pick(2000, 2000, 10), random_state=ctx.seed)
    leak_fitted, leak_info = _fit_leak_models(ctx, s, leak_data)
    tasks += _tasks(s, LEAK, leaky, {"true physics": leaky, **leak_fitted}, s["leak_models"],
                    data.dt)
    outs = run_tasks(loop_task, tasks, ctx.n_jobs, "mpc", ctx.progress)
    records, runs = [], {}
    for task, out in zip(tasks, outs):
        runs.setdefault((task["table"], task["variant"]), {})[task["name"]] = out["result"]
        info = fit_info if task["table"] == NOMINAL else leak_info
        records.append(_record(task["table"], task, out, s, info))
    notes = _notes(s, data, fit_info, leak_info)
    settings = dict(profile=ctx.profile, seed=ctx.seed, n_jobs=ctx.n_jobs, esn_params=s["esn"],
                    horizon=s["horizon"], hold_s=s["hold"], staircase=s["staircase"],
                    start=START_INPUT, output_weight=s["output_weight"],
                    move_weight=s["move_weight"], models=s["models"], variants=s["variants"])
    extra = {"closed_loops": {f"{t}: {v}": {m: dict(t=r.t, Y=r.Y, U=r.U,
                                                    set_points=r.set_points)
                                            for m, r in res.items()}
                              for (t, v), res in runs.items()}}
    return ExperimentResult("mpc", _rows(records), records, settings, notes,
                            _figures(runs, plant, s), extra,
                            targets=targets(records))
