"""Accuracy and speed of PI-ESN and PI-ESN-a against their ESN (issue 4).

For forced Van der Pol, the four-tank and the ESP, over ``--runs`` random
reservoirs (run k: reservoir seed k, input seed k), this fits the plain ESN,
the package's default physics-informed training (``PhysicsInformedESNRegressor``,
the row "PI-ESN-a": its loss weighting has nothing to act on, so PI-ESN and
PI-ESN-a are one model there) and the dissertation's Algorithm 1
(``PhysicsLossESNRegressor`` from the ridge readout with L-BFGS, fixed
weights lambda_data = lambda_phy = 1 for PI-ESN and self-adaptive ones for
PI-ESN-a) with the dissertation's network settings, and prints

- the physics alone (the plant model, explicit Euler from the last measured
  state over the same inputs: the baseline each PI figure is read against,
  beside the ESN);
- mean MSE over the collocation and test regions (physical units; the ESP on
  min-max scaled outputs, as the dissertation), with the relative reduction of
  the PI models against the ESN of the same runs;
- how many runs were excluded (a failed fit or a non-finite free run) and in
  how many a PI model ended worse than its own ESN on the test region;
- the median fit time (pretraining and physics training).

A second table times the PI-ESN-a fit on the four-tank at n_reservoir 400 with
2,000 collocation steps (the speed target: under 1 s median on 2 cores).

Run: ``python benchmarks/bench_piesn.py`` (about 10 minutes on 2 cores), or
``--runs 3`` for a quick look.  ``--n-jobs 2`` runs reservoirs in parallel
(fit times are then not comparable).
"""

import argparse
import time

import numpy as np

from sklearn_piesn import PhysicsInformedESNRegressor
from sklearn_piesn._experiments._definitions import (
    ALGORITHM_1, ESP_ESN, FOUR_TANK_ESN, PI_ESN, PI_ESN_A, VDP_FORCED_ESN, algorithm_1,
)
from sklearn_piesn._experiments._core import PHYSICS_ALONE, base_model, run_tasks
from sklearn_piesn._experiments._published import PUBLISHED
from sklearn_piesn._experiments._runs import run_one
from sklearn_piesn.datasets import make_four_tank

#: (plant, ESN parameters, sizes, published row (table, condition))
PLANTS = {
    "vdp-forced": (dict(VDP_FORCED_ESN, n_reservoir=100),
                   dict(n_train=800, n_colloc=2000, n_test=3000, washout=50),
                   ("table 3", "Nx=100")),
    "four-tank": (FOUR_TANK_ESN, dict(n_train=800, n_colloc=2000, n_test=2000, washout=50),
                  ("table 6", "Nx=400")),
    "esp": (ESP_ESN, dict(n_train=6000, n_colloc=2000, n_test=4000, washout=50),
            ("fig. 41", "Nx=300")),
}
MODELS = [("ESN", None), ("PI-ESN-a", {}),
          (algorithm_1("PI-ESN"), dict(PI_ESN, **ALGORITHM_1["L-BFGS"])),
          (algorithm_1("PI-ESN-a"), dict(PI_ESN_A, **ALGORITHM_1["L-BFGS"]))]


def accuracy(plants, runs, n_jobs):
    tasks = []
    for plant in plants:
        esn, sizes, _ = PLANTS[plant]
        cond = dict(table="bench", condition=plant, models=MODELS)
        tasks += [dict(plant=plant, esn_params=esn, conditions=[cond], seed=k, data_seed=k,
                       keep=False, search=False, quick=False, **sizes) for k in range(runs)]
    results = run_tasks(run_one, tasks, n_jobs, "bench_piesn")
    records = [r for res in results for r in res["records"]]
    print(f"\nPI-ESN accuracy over {runs} random reservoirs and input sequences per plant")
    head = (f"{'plant':<11} {'model':<25} {'colloc MSE':>11} {'test MSE':>10} {'red. colloc':>11} "
            f"{'red. test':>9} {'excluded':>8} {'worse':>5} {'fit s (med)':>11} | "
            f"{'published test (red.)':>22}")
    print(head)
    print("-" * len(head))
    for plant in plants:
        recs = [r for r in records if r["plant"] == plant]
        esn = {r["run"]: r for r in recs if r["model"] == "ESN" and r["ok"]}
        esn_c = np.mean([r["mse_colloc"] for r in esn.values()]) if esn else np.nan
        esn_t = np.mean([r["mse_test"] for r in esn.values()]) if esn else np.nan
        table, cond = PLANTS[plant][2]
        # the physics alone (Euler from the last measured state) first: the
        # baseline every PI figure is read against, beside the ESN
        for name in [PHYSICS_ALONE] + [m for m, _ in MODELS]:
            mine = [r for r in recs if r["model"] == name]
            ok = [r for r in mine if r["ok"]]
            c = np.mean([r["mse_colloc"] for r in ok]) if ok else np.nan
            t = np.mean([r["mse_test"] for r in ok]) if ok else np.nan
            worse = sum(r["mse_test"] > esn[r["run"]]["mse_test"] for r in ok
                        if r["run"] in esn) if name not in ("ESN", PHYSICS_ALONE) else 0
            pub = PUBLISHED.get((table, cond, base_model(name), "test"))
            pub_esn = PUBLISHED.get((table, cond, "ESN", "test"))
            red_c = 100 * (1 - c / esn_c) if name != "ESN" else np.nan
            red_t = 100 * (1 - t / esn_t) if name != "ESN" else np.nan
            pub_s = "" if pub is None else f"{pub:.4g}"
            if pub is not None and pub_esn and name != "ESN":
                pub_s += f" ({100 * (1 - pub / pub_esn):.0f}%)"
            fit = np.median([r["fit_time_s"] for r in mine])
            print(f"{plant:<11} {name:<25} {c:>11.4g} {t:>10.4g} "
                  f"{'' if name == 'ESN' else f'{red_c:.1f}%':>11} "
                  f"{'' if name == 'ESN' else f'{red_t:.1f}%':>9} "
                  f"{len(mine) - len(ok):>8} {worse:>5} {fit:>11.2f} | {pub_s:>22}")
    return records


def speed(repeats):
    d = make_four_tank(n_train=800, n_val=0, n_colloc=2000, n_test=1, random_state=0)
    U, Y, Uf = d.U_train, d.Y_train, d.u_colloc
    est = PhysicsInformedESNRegressor(**FOUR_TANK_ESN, residual=d.plant.residual(d.dt),
                                      input_range=d.input_range, output_range=d.output_range,
                                      random_state=0)
    times = []
    for k in range(repeats):
        est.set_params(random_state=k)
        t0 = time.perf_counter()
        est.fit(U, Y, u_colloc=[Uf])
        times.append(time.perf_counter() - t0)
    print(f"\nPI-ESN-a fit, four-tank, n_reservoir 400, 800 training + 2000 collocation steps, "
          f"{repeats} reservoirs")
    print(f"median {np.median(times):.3f} s   min {np.min(times):.3f} s   "
          f"max {np.max(times):.3f} s   (target: median < 1 s on 2 cores; "
          f"dissertation's ESP fit: 3.9 s on 6 cores)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--plants", nargs="+", default=list(PLANTS), choices=list(PLANTS))
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--speed-repeats", type=int, default=7)
    parser.add_argument("--skip-accuracy", action="store_true")
    args = parser.parse_args(argv)
    if not args.skip_accuracy:
        accuracy(args.plants, args.runs, args.n_jobs)
    if args.speed_repeats:
        speed(args.speed_repeats)


if __name__ == "__main__":
    main()
