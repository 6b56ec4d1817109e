"""The hybrid model against its two baselines, and its speed (issue 19's targets).

Two tables:

1. **Never worse** (four-tank, forced Van der Pol, ESP, each at its
   dissertation N_x; scenario (a) exact physics and (c) a term missing, the
   mismatch study's plants; reservoirs and input sequences k =
   0..``--runs``-1): test MSE of the ESN, the physics alone (the user's and
   the estimated, the better taken), the PI-ESN-a and the default
   ``HybridESNRegressor``, and how many hybrid runs end more than 1.1 x the
   better of their ESN and the physics alone (or, where the physics alone is
   exact, a normalised MSE of at most 1e-6, above that:
   :func:`~sklearn_piesn._experiments._hybrid_targets.worse_than_baselines`).
2. **Speed**, side by side in one process on one BLAS thread: the fit of the
   PI-ESN-a and of the hybrid on the four-tank (N_x 400, 800 training steps,
   2000 collocation steps, a1 and a2 estimated, the term missing), and the
   free run per step of the ESN and of the hybrid's winner at each plant's
   N_x, for one scenario and a batch of 100.

Run: ``python benchmarks/bench_hybrid.py`` (``--runs 40 --n-jobs 2`` for the
issue's count), ``--quick`` for a look (2 runs, four-tank and Van der Pol).
"""

import argparse
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor, HybridESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._greybox import MISMATCH_PLANTS, SCENARIOS, _scale_of, _sizes
from sklearn_piesn._experiments._hybrid_targets import worse_than_baselines


def _mse(P, T, scale):
    d = P - T if scale is None else (P - T) / scale
    return float(np.mean(d ** 2))


def never_worse_run(task):
    """One reservoir: ESN, physics alone, PI-ESN-a and hybrid on one scenario."""
    cfg = MISMATCH_PLANTS[task["plant"]]
    wrong, missing, noise = SCENARIOS[task["scenario"]]
    sizes = _sizes(cfg, task["profile"])
    seed = task["seed"]
    true_plant = cfg["missing"]() if missing else cfg["plant"]()
    data = cfg["make"](plant=true_plant, random_state=seed, noise=noise, **sizes)
    nt, nf = sizes["n_train"], sizes["n_colloc"]
    U, Y = data.U, data.Y
    truth = data.Y_true[nt + nf:]
    scale = _scale_of(data.Y_true[:nt], cfg["scaled"])
    kw = dict(cfg["esn"], input_range=data.input_range, output_range=data.output_range,
              random_state=seed, n_reservoir=task["n_reservoir"])
    estimate = cfg["missing_estimate"] if missing else ()
    residual = cfg["plant"]().residual(data.dt, estimate=estimate) if estimate else \
        cfg["plant"]().residual(data.dt)
    out = dict(plant=task["plant"], scenario=task["scenario"], seed=seed,
               n_reservoir=task["n_reservoir"])
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        esn = ESNRegressor(**kw).fit(U[:nt], Y[:nt])
        out["ESN"] = _mse(esn.predict(U[nt:], **hist)[nf:], truth, scale)
        pi = PhysicsInformedESNRegressor(**kw, residual=residual)
        pi.fit(U[:nt], Y[:nt], u_colloc=[data.u_colloc])
        out["PI-ESN-a"] = _mse(pi.predict(U[nt:], **hist)[nf:], truth, scale)
        hyb = HybridESNRegressor(**kw, residual=residual).fit(U[:nt], Y[:nt],
                                                             u_colloc=[data.u_colloc])
        P = hyb.predict(U[nt:], **hist)[nf:]
        out["hybrid"] = _mse(P, truth, scale)
        out["hybrid_nmse"] = float(np.mean((P - truth) ** 2 / truth.var(axis=0)))
        out["winner"] = hyb.model_choice_.winner.label
        phys = [hyb.predict_physics(U[nt:], **hist, estimated=e)[nf:] for e in (False, True)]
        best = min(phys, key=lambda p: _mse(p, truth, scale))
        out["physics"] = _mse(best, truth, scale)
        out["physics_nmse"] = float(np.mean((best - truth) ** 2 / truth.var(axis=0)))
        out["physics_user"], out["physics_estimated"] = (_mse(p, truth, scale) for p in phys)
        # what the rule saw: the held-out errors of the winner and of each physics alone
        choice = hyb.model_choice_
        out["held_out"] = {"winner": choice.winner.held_out_error}
        for which in ("user", "estimated"):
            c = choice.best("physics", which)
            out["held_out"][which] = c.held_out_error if c is not None else np.nan
    return out


def _worse_run_line(r):
    """One worse run: the test errors of every model and the held-out errors that chose."""
    h = r["held_out"]
    return (f"    {r['plant']} {r['scenario']} N_x {r['n_reservoir']} seed {r['seed']}: "
            f"hybrid {r['hybrid']:.3g} ({r['winner']}), ESN {r['ESN']:.3g}, physics user's "
            f"{r['physics_user']:.3g}, estimated {r['physics_estimated']:.3g}; held-out "
            f"normalised MSE: winner {h['winner']:.2g}, physics user's {h['user']:.2g}, "
            f"estimated {h['estimated']:.2g}")


def never_worse(args):
    plants = ("four-tank", "vdp-forced") if args.quick else tuple(MISMATCH_PLANTS)
    sizes = (200,) if args.quick else (200, 400)
    tasks = [dict(plant=p, scenario=s, seed=k, n_reservoir=n, profile="full")
             for p in plants for s in ("(a) exact", "(c) term missing") for n in sizes
             for k in range(args.runs)]
    rows = run_tasks(never_worse_run, tasks, args.n_jobs, "never worse", True)
    print("\n1. Never worse: mean test MSE over the runs, and hybrid runs worse than "
          "1.1 x the better baseline")
    head = (f"{'plant':<11} {'scenario':<17} {'N_x':>4} {'runs':>4} {'ESN':>10} "
            f"{'physics':>10} {'PI-ESN-a':>10} {'hybrid':>10} {'worse':>6}  winners")
    print(head)
    print("-" * len(head))
    for p in plants:
        for s in ("(a) exact", "(c) term missing"):
            for n in sizes:
                rs = [r for r in rows if r["plant"] == p and r["scenario"] == s
                      and r["n_reservoir"] == n]
                worse = [r["seed"] for r in rs
                         if worse_than_baselines(r["hybrid"], r["ESN"], r["physics"],
                                                 r["hybrid_nmse"], r["physics_nmse"])]
                kinds = {}
                for r in rs:
                    key = r["winner"].split(" (")[0]
                    kinds[key] = kinds.get(key, 0) + 1
                mean = {k: np.mean([r[k] for r in rs]) for k in ("ESN", "physics",
                                                                  "PI-ESN-a", "hybrid")}
                print(f"{p:<11} {s:<17} {n:>4} {len(rs):>4} {mean['ESN']:>10.3g} "
                      f"{mean['physics']:>10.3g} {mean['PI-ESN-a']:>10.3g} "
                      f"{mean['hybrid']:>10.3g} {len(worse):>6}  "
                      + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))
                      + (f"  (worse: seeds {worse})" if worse else ""))
                for r in rs:
                    if r["seed"] in worse:
                        print(_worse_run_line(r))


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def speed(args):
    cfg = MISMATCH_PLANTS["four-tank"]
    data = cfg["make"](plant=cfg["missing"](), random_state=0, **cfg["sizes"])
    nt = cfg["sizes"]["n_train"]
    kw = dict(cfg["esn"], input_range=data.input_range, output_range=data.output_range,
              random_state=0)
    residual = cfg["plant"]().residual(data.dt, estimate=("a1", "a2"))
    repeats = 1 if args.quick else 5
    pairs = 1 if args.quick else 7
    print(f"\n2. Speed (one BLAS thread, {pairs} fits of each, taken in turn): fit, "
          "four-tank N_x 400, 800 steps, 2000 collocation, a1 and a2 estimated, the leak "
          "missing")
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        # in turn, so that a slower spell of the machine falls on both
        times = {"PI-ESN-a": [], "hybrid": []}
        for _ in range(pairs):
            for name, cls in (("PI-ESN-a", PhysicsInformedESNRegressor),
                              ("hybrid", HybridESNRegressor)):
                times[name].append(_median_time(lambda cls=cls: cls(
                    **kw, residual=residual).fit(data.U[:nt], data.Y[:nt],
                                                 u_colloc=[data.u_colloc]), 1))
        for name, t in times.items():
            print(f"  {name:<9} fit median {np.median(t):.2f} s (fastest {min(t):.2f} s)")
        ratios = np.array(times["hybrid"]) / np.array(times["PI-ESN-a"])
        print(f"  hybrid / PI-ESN-a: median of the pairs' ratios {np.median(ratios):.2f}, "
              f"of the medians {np.median(times['hybrid']) / np.median(times['PI-ESN-a']):.2f}"
              " (target <= 1)")
        print("\n   free run per step (us), the hybrid's own winner; batch of 100 "
              "scenarios of 500 steps")
        print(f"  {'plant':<11} {'N_x':>4} {'ESN':>9} {'hybrid':>9} {'ratio':>6} "
              f"{'ESN x100':>9} {'hyb x100':>9} {'ratio':>6}  winner")
        plants = ("four-tank", "vdp-forced") if args.quick else tuple(MISMATCH_PLANTS)
        for p in plants:
            c = MISMATCH_PLANTS[p]
            d = c["make"](plant=c["missing"](), random_state=0, **c["sizes"])
            n = c["sizes"]["n_train"]
            k = dict(c["esn"], input_range=d.input_range, output_range=d.output_range,
                     random_state=0)
            esn = ESNRegressor(**k).fit(d.U[:n], d.Y[:n])
            hyb = HybridESNRegressor(**k, residual=c["plant"]().residual(d.dt)).fit(
                d.U[:n], d.Y[:n])
            U = d.U[n:n + 2000]
            B = np.stack([d.U[n + 10 * i:n + 10 * i + 500] for i in range(100)])
            hist = dict(U_past=d.U[:n], Y_past=d.Y[:n])
            row = []
            for Uin, steps in ((U, len(U)), (B, B.shape[0] * B.shape[1])):
                for m in (esn, hyb):
                    t = _median_time(lambda m=m, Uin=Uin: m.predict(Uin, **hist), repeats)
                    row.append(1e6 * t / steps)
            print(f"  {p:<11} {k['n_reservoir']:>4} {row[0]:>9.1f} {row[1]:>9.1f} "
                  f"{row[1] / row[0]:>6.2f} {row[2]:>9.2f} {row[3]:>9.2f} "
                  f"{row[3] / row[2]:>6.2f}  {hyb.model_choice_.winner.label}")
        print("  (target: ratio <= 2; the hybrid's warm-up over the history, with its "
              "hidden-state estimate, is included)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-runs", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.runs = min(args.runs, 2)
    if not args.skip_runs:
        never_worse(args)
    if not args.skip_speed:
        speed(args)


if __name__ == "__main__":
    main()
