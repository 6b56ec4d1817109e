"""Speed of ESNRegressor: fit time and free-run cost per step.

For each reservoir size this prints the fit time on 5,000 steps, the free-run
cost per step, and the cost per step of a bare numpy loop doing the irreducible
work of one reservoir step (``x = tanh(W @ x + c[n])``), measured in the same run.

Run: ``python benchmarks/bench_esn.py`` (``--quick`` for fewer repetitions).
Targets (issue 2): free-run step within 1.5x of the bare loop; fit of 5,000
steps at n_reservoir=300 under 0.2 s.
"""

import argparse
import time
import warnings

import numpy as np

from sklearn_piesn import ESNRegressor
from sklearn_piesn.exceptions import ShortHistoryWarning


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bare_loop(W, C):
    x = np.zeros(W.shape[0])
    for n in range(C.shape[0]):
        x = np.tanh(W @ x + C[n])
    return x


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000])
    args = parser.parse_args(argv)
    repeat = 2 if args.quick else 5
    n_steps = 5000
    rng = np.random.default_rng(0)
    U = np.repeat(rng.uniform(0, 1, (n_steps // 50 + 1, 2)), 50, axis=0)[:n_steps]
    Y = np.cumsum(U - 0.5, axis=0) * 0.01
    print(f"{'n_reservoir':>11} | {'fit 5000 steps (s)':>18} | {'free run (us/step)':>18} "
          f"| {'bare loop (us/step)':>19} | {'ratio':>5}")
    print("-" * 84)
    for N in args.sizes:
        est = ESNRegressor(n_reservoir=N, random_state=0)
        t_fit = best_of(lambda: est.fit(U, Y), repeat)
        with warnings.catch_warnings():
            # timed from the zero state on purpose, as the bare loop runs
            warnings.simplefilter("ignore", ShortHistoryWarning)
            t_run = best_of(lambda: est.predict(U), repeat) / n_steps
        W = est.W_ + est.W_fb_ @ est.W_out_
        C = rng.normal(size=(n_steps, N)) * 0.1
        t_bare = best_of(lambda: bare_loop(W, C), repeat) / n_steps
        print(f"{N:>11} | {t_fit:>18.4f} | {1e6 * t_run:>18.2f} | {1e6 * t_bare:>19.2f} "
              f"| {t_run / t_bare:>5.2f}")


if __name__ == "__main__":
    main()
