"""Trust and speed of the PI-ESN-a and the hybrid against their baselines.

Issue 10's targets for the PI-ESN-a, with issue 19's hybrid
(``HybridESNRegressor``, default settings, the same reservoir and residual)
beside it in every table, and the physics alone (simulated from the last
measured state over the same inputs) as the second baseline.  A hybrid run
counts as worse when it ends more than 1.1 x the better of its ESN and the
physics alone, or, where the physics alone is exact (a normalised MSE of at
most 1e-6), above a normalised MSE of 1e-6.  Three tables:

1. **Exact physics, many reservoirs** (four-tank, the README setting: 800
   training steps, 2000 collocation steps, 2000 test steps, Nx 200 and 400,
   reservoirs and input sequences k = 0..``--runs``-1): test MSE of the ESN
   and the PI-ESN-a, how many runs end more than 10% worse than their ESN
   (target: none), the mean reduction (target: at least 80%), how often the
   physics was kept (``physics_weight_ > 0``) and how many Algorithm-1
   refinement steps were accepted (a ``PhysicsLossESNRegressor`` that starts
   Algorithm 1 from the physics teacher forcing, ``pretraining="physics"``,
   ``max_iter=10``; the default ``PhysicsInformedESNRegressor`` runs no
   refinement after it); the hybrid's mean, the physics alone's, and the
   hybrid's worse runs.
2. **Speed**: the PI-ESN-a and the hybrid fit on the four-tank at Nx 400 with 2000
   collocation steps, the physics' four parameters (a1, a2, k1, k2, from 10-20%
   off) estimated (target: median at most 2 s), beside the same fit with the
   physics exact and frozen.
3. **Forced Van der Pol with hyperparameters a user would pick**: the ESN's
   input and feedback scaling (0.05-0.4) and ridge (1e-7..1e-3) chosen by
   ``grid_search`` on the measured 500/300 split, then the PI-ESN-a with the
   same hyperparameters and exact physics (target: test MSE at least 50% below
   the ESN's); beside it, the PI-ESN-a with its own hyperparameters (the same
   grid, feedback scaling up to 1) chosen by ``grid_search`` with
   ``make_physics_scorer`` on the same split: scored by how its free run
   follows the physics from the validation block's measured history; and the
   hybrid with the ESN's searched hyperparameters.

Run: ``python benchmarks/bench_trust.py`` (``--runs 40`` for the issue's
count; about 25 minutes on 2 quiet cores before the hybrid joined it),
``--quick`` for a look.  BLAS runs on one thread (``threadpoolctl``), which
is faster for these sizes on 2 cores; ``--n-jobs 2`` runs reservoirs in two
processes (fit times then include the contention).
"""

import argparse
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_piesn import (
    ESNRegressor,
    HybridESNRegressor,
    PhysicsInformedESNRegressor,
    PhysicsLossESNRegressor,
)
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._hybrid_targets import worse_than_baselines
from sklearn_piesn.datasets import make_four_tank, make_van_der_pol
from sklearn_piesn.model_selection import ContiguousSplit, grid_search, make_physics_scorer
from sklearn_piesn.systems import FourTank

FOUR_TANK = dict(spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1, feedback_scaling=0.2,
                 bias_scaling=0.0, ridge=1e-5, washout=50)
VDP_GRID = {"input_scaling": [0.05, 0.1, 0.2, 0.4], "feedback_scaling": [0.05, 0.1, 0.2, 0.4],
            "ridge": [1e-7, 1e-5, 1e-3]}
VDP_PI_GRID = dict(VDP_GRID, feedback_scaling=[0.05, 0.1, 0.2, 0.4, 1.0])


def _hybrid_scores(hyb, U_test, truth, test, hist):
    """Test MSE and normalised MSE of a fitted hybrid, and of its physics alone."""
    P = hyb.predict(U_test, **hist)[test]
    phys = hyb.predict_physics(U_test, **hist)[test]
    var = truth.var(axis=0)
    return dict(hyb=float(np.mean((P - truth) ** 2)),
                hyb_nmse=float(np.mean((P - truth) ** 2 / var)),
                phys=float(np.mean((phys - truth) ** 2)),
                phys_nmse=float(np.mean((phys - truth) ** 2 / var)),
                winner=hyb.model_choice_.winner.label)


def hybrid_worse(r):
    """Whether a run's hybrid ends worse than 1.1 x its better baseline (see above)."""
    return worse_than_baselines(r["hyb"], r["esn"], r["phys"], r["hyb_nmse"], r["phys_nmse"])


def exact_run(task):
    """One reservoir of table 1 (module level: joblib ships it to workers)."""
    seed, nx = task["seed"], task["nx"]
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = make_four_tank(n_train=800, n_val=0, n_colloc=2000, n_test=2000, random_state=seed)
        U, Y = d.U[:800], d.Y[:800]
        kw = dict(FOUR_TANK, n_reservoir=nx, input_range=d.input_range,
                  output_range=d.output_range, random_state=seed)
        esn = ESNRegressor(**kw).fit(U, Y)
        t0 = time.perf_counter()
        # Algorithm 1 after the physics pretraining (the default runs none), to
        # count the steps it accepts; its start is the default estimator's readout
        pi = PhysicsLossESNRegressor(**kw, residual=d.plant.residual(d.dt),
                                     pretraining="physics", max_iter=10)
        pi.fit(U, Y, u_colloc=[d.u_colloc])
        fit = time.perf_counter() - t0
        test = slice(2000, None)
        e = np.mean((esn.predict(d.U[800:], U_past=U, Y_past=Y)[test] - d.Y[2800:]) ** 2)
        P = pi.predict(d.U[800:], U_past=U, Y_past=Y)
        p = np.mean((P[test] - d.Y[2800:]) ** 2)
        acc = int(np.sum(pi.history_["accepted"][1:])) if pi.history_ else 0
        hyb = HybridESNRegressor(**kw, residual=d.plant.residual(d.dt))
        hyb.fit(U, Y, u_colloc=[d.u_colloc])
        scores = _hybrid_scores(hyb, d.U[800:], d.Y[2800:], test, dict(U_past=U, Y_past=Y))
    return dict(seed=seed, nx=nx, esn=float(e), pi=float(p), weight=pi.physics_weight_,
                accepted=acc, fit=fit, min_level=float(P.min()), **scores)


def table_exact(runs, n_jobs):
    tasks = [dict(seed=k, nx=nx) for nx in (200, 400) for k in range(runs)]
    out = run_tasks(exact_run, tasks, n_jobs, "exact four-tank")
    print(f"\n1. Four-tank, exact physics, {runs} reservoirs per size (test MSE, cm^2)")
    head = (f"{'Nx':>4} {'ESN mean':>9} {'PI mean':>9} {'reduction':>9} {'PI median ratio':>15} "
            f"{'runs >10% worse':>15} {'physics kept':>12} {'refinement steps':>16} "
            f"{'fit s (med)':>11} {'physics':>9} {'hybrid':>9} {'hybrid worse':>12}")
    print(head)
    print("-" * len(head))
    for nx in (200, 400):
        rs = [r for r in out if r["nx"] == nx]
        e, p = np.mean([r["esn"] for r in rs]), np.mean([r["pi"] for r in rs])
        worse = [r["seed"] for r in rs if r["pi"] > 1.1 * r["esn"]]
        ratio = np.median([r["pi"] / r["esn"] for r in rs])
        print(f"{nx:>4} {e:>9.4g} {p:>9.4g} {100 * (1 - p / e):>8.1f}% {ratio:>15.3g} "
              f"{len(worse):>7} of {len(rs):<5} {sum(r['weight'] > 0 for r in rs):>7} of "
              f"{len(rs):<3} {sum(r['accepted'] for r in rs):>16} "
              f"{np.median([r['fit'] for r in rs]):>11.2f} "
              f"{np.mean([r['phys'] for r in rs]):>9.3g} {np.mean([r['hyb'] for r in rs]):>9.3g} "
              f"{sum(map(hybrid_worse, rs)):>5} of {len(rs):<3}")
        if worse:
            print(f"     PI-ESN-a worse runs: {worse}")
        hw = [(r["seed"], r["winner"]) for r in rs if hybrid_worse(r)]
        if hw:
            print(f"     hybrid worse runs: {hw}")
    print("targets: no PI-ESN-a run more than 10% worse than its ESN; mean reduction >= 80%; "
          "no hybrid run worse than its better baseline.")
    return out


def table_speed(repeats):
    d = make_four_tank(n_train=800, n_val=0, n_colloc=2000, n_test=1, random_state=0)
    U, Y = d.U[:800], d.Y[:800]
    kw = dict(FOUR_TANK, n_reservoir=400, input_range=d.input_range,
              output_range=d.output_range)
    wrong = FourTank(a1=0.071 * 1.15, a2=0.071 * 1.2, k1=3.33 * 0.9, k2=3.35 * 0.85)
    cases = {
        "exact physics, frozen": lambda: d.plant.residual(d.dt),
        "a1, a2, k1, k2 estimated": lambda: wrong.residual(d.dt,
                                                           estimate=("a1", "a2", "k1", "k2")),
    }
    print(f"\n2. Fit time, four-tank, Nx 400, 800 training + 2000 collocation steps, "
          f"{repeats} reservoirs (s); the two models fit in turn on each reservoir")
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, make in cases.items():
            times = {"PI-ESN-a": [], "hybrid": []}
            for k in range(repeats):
                for model, cls in (("PI-ESN-a", PhysicsInformedESNRegressor),
                                   ("hybrid", HybridESNRegressor)):
                    est = cls(**kw, residual=make(), random_state=k)
                    t0 = time.perf_counter()
                    est.fit(U, Y, u_colloc=[d.u_colloc])
                    times[model].append(time.perf_counter() - t0)
            for model, ts in times.items():
                print(f"  {name:<26} {model:<9} median {np.median(ts):.2f}  "
                      f"min {np.min(ts):.2f}  max {np.max(ts):.2f}")
            print(f"  {name:<26} hybrid / PI-ESN-a (medians): "
                  f"{np.median(times['hybrid']) / np.median(times['PI-ESN-a']):.2f}")
    print("targets: PI-ESN-a median at most 2 s with the parameters estimated; "
          "the hybrid no slower than the PI-ESN-a.")


def vdp_run(task):
    seed = task["seed"]
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = make_van_der_pol(random_state=seed)
        U, Y = d.U[:800], d.Y[:800]
        base = ESNRegressor(200, washout=50, input_range=d.input_range,
                            output_range=d.output_range, random_state=seed)
        search = grid_search(base, U, Y, param_grid=VDP_GRID,
                             cv=ContiguousSplit(500, 300, history=50))
        esn = search.best_estimator_
        pi = PhysicsInformedESNRegressor(200, washout=50, input_range=d.input_range,
                                         output_range=d.output_range, random_state=seed,
                                         residual=d.plant.residual(d.dt), **search.best_params_)
        pi.fit(U, Y, u_colloc=[d.u_colloc])
        own = grid_search(PhysicsInformedESNRegressor(
            200, washout=50, input_range=d.input_range, output_range=d.output_range,
            random_state=seed, residual=d.plant.residual(d.dt)), U, Y, param_grid=VDP_PI_GRID,
            cv=ContiguousSplit(500, 300, history=50), scoring=make_physics_scorer(),
            fit_params={"u_colloc": [d.u_colloc]})
        test = slice(2000, None)
        hyb = HybridESNRegressor(200, washout=50, input_range=d.input_range,
                                 output_range=d.output_range, random_state=seed,
                                 residual=d.plant.residual(d.dt), **search.best_params_)
        hyb.fit(U, Y, u_colloc=[d.u_colloc])
        scores = _hybrid_scores(hyb, d.U[800:], d.Y[2800:], test, dict(U_past=U, Y_past=Y))

        def mse(est):
            P = est.predict(d.U[800:], U_past=U, Y_past=Y)
            return float(np.mean((P[test] - d.Y[2800:]) ** 2))
    return dict(seed=seed, esn=mse(esn), pi=mse(pi), weight=pi.physics_weight_,
                params=search.best_params_, own=mse(own.best_estimator_),
                own_params=own.best_params_, **scores)


def table_vdp(runs, n_jobs):
    out = run_tasks(vdp_run, [dict(seed=k) for k in range(runs)], n_jobs, "Van der Pol")
    print(f"\n3. Forced Van der Pol, hyperparameters chosen by grid_search on measured "
          f"validation data, {runs} runs (test MSE, dimensionless)")
    for r in out:
        p, q = r["params"], r["own_params"]
        print(f"  seed {r['seed']}: ESN {r['esn']:.4g}  PI-ESN-a {r['pi']:.4g} "
              f"({100 * (1 - r['pi'] / r['esn']):+.0f}%, physics weight {r['weight']:g})  "
              f"[input {p['input_scaling']}, feedback {p['feedback_scaling']}, "
              f"ridge {p['ridge']:g}]  | own search: {r['own']:.4g} "
              f"({100 * (1 - r['own'] / r['esn']):+.0f}%) [input {q['input_scaling']}, "
              f"feedback {q['feedback_scaling']}, ridge {q['ridge']:g}]  | hybrid "
              f"{r['hyb']:.3g} ({r['winner']}), physics alone {r['phys']:.3g}")
    e = np.mean([r["esn"] for r in out])
    p, o = np.mean([r["pi"] for r in out]), np.mean([r["own"] for r in out])
    worse = sum(r["pi"] > 1.1 * r["esn"] for r in out)
    print(f"  mean: ESN {e:.4g}; PI-ESN-a with the ESN's hyperparameters {p:.4g} "
          f"(reduction {100 * (1 - p / e):.1f}%, target >= 50%; {worse} of {len(out)} runs "
          f"more than 10% worse); with its own, searched by make_physics_scorer, {o:.4g} "
          f"(reduction {100 * (1 - o / e):.1f}%)")
    h, ph = np.mean([r["hyb"] for r in out]), np.mean([r["phys"] for r in out])
    print(f"  hybrid with the ESN's hyperparameters {h:.3g}, physics alone {ph:.3g}; "
          f"{sum(map(hybrid_worse, out))} of {len(out)} hybrid runs worse than the better "
          "baseline")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--vdp-runs", type=int, default=10)
    parser.add_argument("--speed-repeats", type=int, default=7)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="3 runs, 3 repeats")
    parser.add_argument("--skip", nargs="*", default=[], choices=["exact", "speed", "vdp"])
    args = parser.parse_args(argv)
    if args.quick:
        args.runs, args.vdp_runs, args.speed_repeats = 3, 2, 3
    t0 = time.perf_counter()
    if "exact" not in args.skip:
        table_exact(args.runs, args.n_jobs)
    if "speed" not in args.skip:
        table_speed(args.speed_repeats)
    if "vdp" not in args.skip:
        table_vdp(args.vdp_runs, args.n_jobs)
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
