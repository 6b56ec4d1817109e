"""Grid search against Optuna on the four-tank, and the recommended spaces.

The dissertation's set-up (sec. 5.2.2): ``make_four_tank()`` gives 500
training and 300 validation steps (then collocation and test regions);
ESNRegressor(n_reservoir=400, washout=50, spectral_radius=0.8, leak_rate=1,
bias_scaling=0).  Every search uses ``ContiguousSplit(500, 300, history=50)``:
a candidate is fit on the 500 training steps and scored (free-run R^2) over
the 300 validation steps, continuing from the measured training data.  The best
candidate is refit on all 800 steps and run freely over the test region,
continuing from the measured history before it; the table gives its test MSE
(cm^2, mean over the four levels).

Methods, the first four with the same number of fits:

- grid: a sub-grid of the dissertation's grid (``input_scaling`` and
  ``feedback_scaling`` every ``--step`` from 0.05, ``ridge`` 1e-2..1e-7 per
  decade), with ``GridSearchCV``;
- optuna-3d: TPE over the same three parameters, continuous (log ``ridge``);
- optuna-5d: TPE over ``dissertation_space()`` (adds ``spectral_radius`` and
  ``leak_rate``);
- optuna-rec: TPE over ``recommended_space()`` (adds ``feedback_noise``);
- rec-grid: ``recommended_grid()``, all of its 576 candidates.

Run: ``python benchmarks/bench_search.py`` (about 8 minutes on 2 cores);
``--step 0.05`` is the full 2,166-candidate grid of the dissertation.  The
process's BLAS is limited to one thread (``--blas-threads``): a free run is a
loop of small matrix-vector products, which multi-threaded BLAS slows down
(3.5x for n_reservoir=400 on 2 cores), and joblib's workers are limited the
same way, so n_jobs=1 and n_jobs=2 compare one core with two.
"""

import argparse
import os
import time

import numpy as np
import optuna
from optuna.distributions import FloatDistribution
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.model_selection import (
    ContiguousSplit,
    dissertation_grid,
    dissertation_space,
    grid_search,
    optuna_search,
    recommended_grid,
    recommended_space,
)


def sub_grid(step):
    full = dissertation_grid()
    k = int(round(step / 0.05))
    return {
        "input_scaling": full["input_scaling"][::k],
        "feedback_scaling": full["feedback_scaling"][::k],
        "ridge": full["ridge"],
    }


def test_mse(est, data):
    start = data.slices["test"].start
    Y_hat = est.predict(data.U_test, U_past=data.U[:start], Y_past=data.Y[:start])
    return float(np.mean((Y_hat - data.Y_test) ** 2))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.2,
                        help="scaling step of the sub-grid (0.05: the full grid)")
    parser.add_argument("--n-jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads of this process (joblib workers get "
                             "cpu_count // n_jobs); 1 makes n_jobs=1 use one core")
    args = parser.parse_args(argv)
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # not a line per trial
    with threadpool_limits(args.blas_threads):
        run(args)


def run(args):

    data = make_four_tank()
    n_search = data.slices["validation"].stop
    U, Y = data.U[:n_search], data.Y[:n_search]
    cv = ContiguousSplit(n_train=500, n_val=300, history=50)
    est = ESNRegressor(n_reservoir=400, washout=50, spectral_radius=0.8, leak_rate=1.0,
                       bias_scaling=0.0, random_state=args.seed)
    grid = sub_grid(args.step)
    budget = int(np.prod([len(v) for v in grid.values()]))
    space3 = {
        "input_scaling": FloatDistribution(0.05, 0.95),
        "feedback_scaling": FloatDistribution(0.05, 0.95),
        "ridge": FloatDistribution(1e-7, 1e-2, log=True),
    }
    ref = est.set_params(input_scaling=0.1, feedback_scaling=0.2, ridge=1e-5)
    ref_val = ref.fit(U[:500], Y[:500]).score(U[450:n_search], Y[450:n_search])
    ref_test = test_mse(ref.fit(U, Y), data)

    print(f"four-tank: {len(U)} search steps (500 train + 300 validation), "
          f"test {len(data.U_test)} steps; n_reservoir=400, washout=50; "
          f"budget {budget} fits per search but rec-grid; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f} at start")
    print(f"reference (dissertation's d_in=0.1, d_fb=0.2, ridge=1e-5): "
          f"val R^2 {ref_val:.4f}, test MSE {ref_test:.4f}")
    header = (f"{'method':<10} | {'n_jobs':>6} | {'fits':>5} | {'best val R^2':>12} | "
              f"{'test MSE':>9} | {'wall (s)':>8} | best parameters")
    print(header)
    print("-" * len(header))
    for n_jobs in args.n_jobs:
        runs = [
            ("grid", lambda: grid_search(est, U, Y, param_grid=grid, cv=cv, n_jobs=n_jobs)),
            ("optuna-3d", lambda: optuna_search(est, U, Y, param_space=space3, n_trials=budget,
                                                cv=cv, n_jobs=n_jobs, random_state=args.seed)),
            ("optuna-5d", lambda: optuna_search(est, U, Y, param_space=dissertation_space(),
                                                n_trials=budget, cv=cv, n_jobs=n_jobs,
                                                random_state=args.seed)),
            ("optuna-rec", lambda: optuna_search(est, U, Y, param_space=recommended_space(),
                                                 n_trials=budget, cv=cv, n_jobs=n_jobs,
                                                 random_state=args.seed)),
            ("rec-grid", lambda: grid_search(est, U, Y, param_grid=recommended_grid(), cv=cv,
                                             n_jobs=n_jobs)),
        ]
        for name, run in runs:
            t0 = time.perf_counter()
            res = run()
            wall = time.perf_counter() - t0
            best, score, params = res.best_estimator_, res.best_score_, res.best_params_
            fits = len(res.trials_) if hasattr(res, "trials_") else len(res.cv_results_["params"])
            shown = ", ".join(f"{k}={v:.3g}" for k, v in sorted(params.items()))
            print(f"{name:<10} | {n_jobs:>6} | {fits:>5} | {score:>12.4f} | "
                  f"{test_mse(best, data):>9.4f} | {wall:>8.1f} | {shown}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end (timings are only comparable "
          "on an otherwise idle machine)")


if __name__ == "__main__":
    main()
