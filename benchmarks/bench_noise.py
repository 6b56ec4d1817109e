"""Free runs of a searched ESN on noisy four-tank data, with and without feedback noise (issue 15).

The set-up a user with a noisy rig would have: the four-tank with only the two
lower levels h1, h2 measured, with Gaussian measurement noise of 0 %, 2 % and
5 % of each level's range (``make_four_tank(observed=("h1", "h2"),
noise=...)``).  For each run k (0..``--reservoirs``-1) the data set, the
reservoir and the search's sampler all use seed k: run k has its own input
sequence and noise realisation, and the same inputs at every noise level (the
noise is drawn after the inputs), so the noise levels are compared on paired
runs.

Per run, ``optuna_search`` (TPE, ``--trials`` trials, seed k) chooses the
hyperparameters of ``ESNRegressor(n_reservoir=400, washout=50,
input_range=data.input_range, output_range=data.output_range,
random_state=k)`` on the 800 *measured* train + validation rows with
``ContiguousSplit(500, 300, history=50)``, scored by the package's free-run
R^2 with its stability probe, over

- ``without``: ``recommended_space()`` without ``feedback_noise`` (fixed 0);
- ``with``: ``recommended_space()``, which chooses ``feedback_noise`` too.

The search's ``best_estimator_`` (refit on the 800 rows) then runs free over
the remaining 4,000 steps (the collocation and test regions, which the ESN
does not otherwise use), continuing from the measured history, as
``predict(U[800:], U_past=U[:800], Y_past=Y[:800])``.

Units.  Errors are taken against the noise-free levels ``Y_true`` and
normalised per level by its range (max - min of the noise-free level over the
whole record, the range the noise is defined by): with ``e = (y_hat - y_true)
/ range``, the test MSE is the mean of ``e^2`` over the 4,000 steps and both
levels (the 2 % noise itself has an MSE of 4e-4 in these units).  The
excursion is :meth:`ESNRegressor.output_excursion`'s largest ``max_excess``:
the distance outside the output envelope (``output_range``), in spans of the
envelope; a run with excursion > 0.5 left twice the envelope, where
``predict`` warns with ``OutputRangeWarning``.

Targets (issue 15): no free run leaves twice the envelope; at 2 % noise the
median test MSE is at most 2x the noise-free median.

Besides the table, the script writes a figure (``--output``, default
``results/bench_noise.png``, with the per-run rows beside it as a ``.csv``).
For every run it also records the excursion of the same hyperparameters fit
on the 500 training rows only (the fit the search validated and probed), so a
refit that diverges where the searched fit did not shows as such.

Run: ``nice python benchmarks/bench_noise.py`` (20 runs, 50 trials, the
default of ``optuna_search``: 45 minutes on a 2-core machine shared with other
jobs, load average about 6; ``--trials 30``, which the user guide's table
used, took 740 s at load average 3.7), or
``--quick`` (4 runs, 12 trials) for a look in about 2 minutes.  BLAS is
limited to one thread in every process (a free run is a loop of small
matrix-vector products), and ``--jobs`` worker processes (default 2) share the
searches.
"""

import argparse
import os
import shlex
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

#: Measurement noise levels, as fractions of each level's range.
NOISE_LEVELS = (0.0, 0.02, 0.05)
#: Search-space variants: whether ``feedback_noise`` is searched (else 0).
VARIANTS = ("without", "with")
#: The hyperparameters reported, in table order, with short column names.
PARAMS = {"ridge": "ridge", "input_scaling": "d_in", "feedback_scaling": "d_fb",
          "spectral_radius": "rho", "leak_rate": "alpha", "feedback_noise": "s_fb"}
#: An excursion above this many envelope spans is "outside twice the envelope".
FAR = 0.5
N_SEARCH, N_TRAIN, N_VAL, WASHOUT = 800, 500, 300, 50


@dataclass
class RunResult:
    """One search and free run: seed, noise level, variant and what came out."""

    seed: int
    noise: float
    variant: str
    test_mse: float
    max_excursion: float
    first_far_step: object
    warned: bool
    searched_fit_excursion: float
    searched_fit_mse: float
    best_val_score: float
    seconds: float
    params: dict = field(default_factory=dict)

    @property
    def far(self):
        return self.max_excursion > FAR


def search_space(variant):
    """``recommended_space()``, without ``feedback_noise`` for the ``without`` variant."""
    from sklearn_piesn.model_selection import recommended_space

    space = recommended_space()
    if variant == "without":
        del space["feedback_noise"]
    return space


def run_one(seed, noise, variant, n_trials, n_reservoir):
    """Search, refit and free-run one reservoir on one noisy data set."""
    import optuna
    from sklearn.base import clone
    from threadpoolctl import threadpool_limits

    from sklearn_piesn import ESNRegressor
    from sklearn_piesn.datasets import make_four_tank
    from sklearn_piesn.exceptions import OutputRangeWarning
    from sklearn_piesn.model_selection import ContiguousSplit, optuna_search

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    with threadpool_limits(1):
        data = make_four_tank(observed=("h1", "h2"), noise=noise, random_state=seed)
        U, Y = data.U[:N_SEARCH], data.Y[:N_SEARCH]
        U_free, Y_free_true = data.U[N_SEARCH:], data.Y_true[N_SEARCH:]
        est = ESNRegressor(n_reservoir=n_reservoir, washout=WASHOUT,
                           input_range=data.input_range, output_range=data.output_range,
                           random_state=seed)
        with warnings.catch_warnings():
            # A diverging trial warns in its probe; the search charges it already.
            warnings.simplefilter("ignore", OutputRangeWarning)
            search = optuna_search(est, U, Y, param_space=search_space(variant),
                                   n_trials=n_trials,
                                   cv=ContiguousSplit(N_TRAIN, N_VAL, history=WASHOUT),
                                   random_state=seed)
        best = search.best_estimator_
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", OutputRangeWarning)
            Y_hat = best.predict(U_free, U_past=U, Y_past=Y)
        warned = any(issubclass(w.category, OutputRangeWarning) for w in caught)
        scale = np.ptp(data.Y_true, axis=0)
        exc = best.output_excursion(Y_hat)
        # The fit the search actually validated and probed: the same
        # parameters on the 500 training rows, run over the same free-run steps.
        searched = clone(best).fit(U[:N_TRAIN], Y[:N_TRAIN])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutputRangeWarning)
            Y_searched = searched.predict(U_free, U_past=U, Y_past=Y)
    params = {name: float(search.best_params_.get(name, best.get_params()[name]))
              for name in PARAMS}
    return RunResult(seed, noise, variant, normalised_mse(Y_hat, Y_free_true, scale),
                     exc.worst, exc.first_far_step, warned,
                     searched.output_excursion(Y_searched).worst,
                     normalised_mse(Y_searched, Y_free_true, scale),
                     float(search.best_score_), time.perf_counter() - t0, params)


def normalised_mse(Y_hat, Y_true, scale):
    """Mean of ``((Y_hat - Y_true) / scale)^2`` over steps and outputs."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.mean(((Y_hat - Y_true) / scale) ** 2))


def run_all(tasks, n_jobs):
    """Run the tasks in ``n_jobs`` worker processes, printing one line per finished run."""
    results = []
    with ProcessPoolExecutor(max_workers=n_jobs) as pool:
        futures = [pool.submit(run_one, *task) for task in tasks]
        for k, fut in enumerate(as_completed(futures), 1):
            r = fut.result()
            results.append(r)
            print(f"[{k:>3}/{len(tasks)}] seed {r.seed:>2} noise {100 * r.noise:>3.0f} % "
                  f"{r.variant:<7} test MSE {r.test_mse:9.3g}  excursion {r.max_excursion:7.3g}"
                  f"  ({r.seconds:5.1f} s)", flush=True)
    return sorted(results, key=lambda r: (r.noise, VARIANTS.index(r.variant), r.seed))


def group(results, noise, variant):
    return [r for r in results if r.noise == noise and r.variant == variant]


LABELS = {"without": "0 (not searched)", "with": "searched"}


def print_table(results, noise_levels):
    params = " | ".join(f"{short:>8}" for short in PARAMS.values())
    head = (f"{'noise':>5} | {'feedback_noise':<16} | {'runs':>4} | {'median MSE':>10} | "
            f"{'mean MSE':>9} | {'worst exc.':>10} | {'> 2x env.':>9} | {params}")
    print("\ntest MSE against the noise-free levels, range-normalised (mean of "
          "((y_hat - y_true) / range)^2 over the 4000 free-run steps and h1, h2); worst "
          "excursion outside output_range, in envelope spans; '> 2x env.': runs with "
          "excursion > 0.5; then the medians of the chosen hyperparameters")
    print(head)
    print("-" * len(head))
    for noise in noise_levels:
        for variant in VARIANTS:
            rs = group(results, noise, variant)
            if not rs:
                continue
            mse = np.array([r.test_mse for r in rs])
            exc = max(r.max_excursion for r in rs)
            meds = " | ".join(f"{np.median([r.params[p] for r in rs]):>8.3g}" for p in PARAMS)
            far = f"{sum(r.far for r in rs)} / {len(rs)}"
            print(f"{100 * noise:>4.0f}% | {LABELS[variant]:<16} | {len(rs):>4} | "
                  f"{np.median(mse):>10.3g} | {np.mean(mse):>9.3g} | {exc:>10.3g} | "
                  f"{far:>9} | {meds}")


def check_targets(results, noise_levels):
    """Print each target of issue 15 with its numbers; return whether all are met.

    The targets are judged on the ``with`` variant (the package's recommended
    space); the ``without`` variant is reported the same way for comparison.
    """
    ok = True
    has_ratio = 0.0 in noise_levels and 0.02 in noise_levels
    print("\ntargets (issue 15):")
    for variant in VARIANTS:
        rs = [r for r in results if r.variant == variant]
        far = [r for r in rs if r.far]
        worst = max((r.max_excursion for r in rs), default=0.0)
        met = not far
        print(f"  feedback_noise {LABELS[variant]:<16}: no free run leaves 2x the envelope: "
              f"{'met' if met else 'NOT met'} ({len(far)} of {len(rs)} runs do, worst "
              f"excursion {worst:.3g} spans)")
        if has_ratio:
            m0 = np.median([r.test_mse for r in group(results, 0.0, variant)])
            m2 = np.median([r.test_mse for r in group(results, 0.02, variant)])
            met_ratio = m2 <= 2 * m0
            met = met and met_ratio
            print(f"  feedback_noise {LABELS[variant]:<16}: median test MSE at 2 % <= 2x "
                  f"noise-free: {'met' if met_ratio else 'NOT met'} ({m2:.3g} vs 2 x {m0:.3g}"
                  f" = {2 * m0:.3g}; ratio {m2 / m0:.2f})")
        if variant == "with":
            ok = met
    mismatched = [r for r in results if r.warned != r.far]
    print("  predict's OutputRangeWarning fired exactly for the runs beyond 2x the envelope: "
          + ("yes" if not mismatched else f"no, {len(mismatched)} runs differ"))
    far = [r for r in results if r.far]
    if far:
        print("\nruns beyond 2x the envelope, and the same parameters fit on the 500 rows the "
              "search validated (excursion and test MSE, refit on 800 -> fit on 500):")
        for r in far:
            print(f"  seed {r.seed:>2} noise {100 * r.noise:.0f} % feedback_noise "
                  f"{LABELS[r.variant]}: excursion {r.max_excursion:.3g} (first beyond 2x at "
                  f"free-run step {r.first_far_step}) -> {r.searched_fit_excursion:.3g}; "
                  f"MSE {r.test_mse:.3g} -> {r.searched_fit_mse:.3g}; validation score "
                  f"{r.best_val_score:.3f}; "
                  + ", ".join(f"{short}={r.params[p]:.3g}" for p, short in PARAMS.items()))
    print("\nhad the fit on the 500 validated rows been kept (no refit on 800 rows):")
    for noise in noise_levels:
        for variant in VARIANTS:
            rs = group(results, noise, variant)
            print(f"  {100 * noise:>3.0f} % feedback_noise {LABELS[variant]:<16}: median test "
                  f"MSE {np.median([r.searched_fit_mse for r in rs]):.3g}, "
                  f"{sum(r.searched_fit_excursion > FAR for r in rs)} of {len(rs)} beyond 2x "
                  "the envelope")
    return ok


def plot(results, noise_levels, path, title):
    """Test MSE and excursion against the noise level, one point per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"without": "tab:red", "with": "tab:blue"}
    names = {"without": "feedback_noise = 0 (not searched)",
             "with": "feedback_noise searched"}
    offsets = {"without": -0.15, "with": 0.15}
    x = np.arange(len(noise_levels))
    ticks = [f"{100 * noise:g} %" for noise in noise_levels]
    fig, (ax, ax_exc) = plt.subplots(1, 2, figsize=(12, 4.8))
    rng = np.random.default_rng(0)
    worst = max((r.max_excursion for r in results), default=0.0)
    for variant in VARIANTS:
        meds = []
        for xi, noise in zip(x, noise_levels):
            rs = group(results, noise, variant)
            jitter = xi + offsets[variant] + rng.uniform(-0.06, 0.06, len(rs))
            ax.scatter(jitter, [r.test_mse for r in rs], s=16, color=colors[variant],
                       alpha=0.55, lw=0)
            ax_exc.scatter(jitter, [r.max_excursion for r in rs], s=16, color=colors[variant],
                           alpha=0.55, lw=0, label=f"{names[variant]}: runs" if xi == 0 else None)
            meds.append(np.median([r.test_mse for r in rs]))
        ax.plot(x + offsets[variant], meds, "-o", color=colors[variant], ms=7,
                label=f"{names[variant]}: median (points: runs)")
        if 0.0 in noise_levels and 0.02 in noise_levels:
            target = 2 * meds[noise_levels.index(0.0)]
            x2 = noise_levels.index(0.02) + offsets[variant]
            ax.hlines(target, x2 - 0.12, x2 + 0.12, colors=colors[variant], linestyles=":",
                      lw=2.5)
    ax.plot([], [], ":", color="0.3", lw=2.5, label="target at 2 %: 2x the noise-free median")
    ax.set_yscale("log")
    ax.set_ylabel("test MSE against the noise-free levels\n"
                  "(range-normalised: ((y_hat - y_true) / range)$^2$, dimensionless)")
    ax.set_title("Free-run test error over 4000 steps")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, which="major", alpha=0.3)
    ax_exc.axhspan(FAR, max(10 * worst, 5 * FAR), color="tab:red", alpha=0.08, lw=0)
    ax_exc.axhline(FAR, color="k", lw=1)
    ax_exc.text(x[-1] + 0.4, FAR * 1.2, "beyond 2x the output envelope (0.5 spans)",
                fontsize=8, ha="right", va="bottom")
    ax_exc.set_yscale("symlog", linthresh=0.01)
    ax_exc.set_ylim(-0.003, max(10 * worst, 5 * FAR))
    ax_exc.set_ylabel("largest excursion outside output_range\n(envelope spans; 0 = inside)")
    ax_exc.set_title("How far the free runs leave the output envelope")
    ax_exc.legend(fontsize=8, loc="upper left")
    ax_exc.grid(True, which="major", alpha=0.3)
    for a in (ax, ax_exc):
        a.set_xticks(x, ticks)
        a.set_xlim(-0.5, len(x) - 0.5)
        a.set_xlabel("measurement noise (std, % of each level's range)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_csv(results, path):
    import csv

    rows = [dict({k: v for k, v in asdict(r).items() if k != "params"}, **r.params)
            for r in results]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="4 runs, 12 trials per search (about 2 minutes)")
    parser.add_argument("--reservoirs", type=int, default=None,
                        help="runs per cell: reservoir, data and sampler seeds 0..n-1 (20)")
    parser.add_argument("--trials", type=int, default=None, help="TPE trials per search (50)")
    parser.add_argument("--n-reservoir", type=int, default=None, help="reservoir units (400)")
    parser.add_argument("--noise", type=float, nargs="+", default=list(NOISE_LEVELS),
                        help="measurement noise levels, fractions of each level's range")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--output", type=Path, default=Path("results/bench_noise.png"),
                        help="figure path (a .csv of the runs is written beside it)")
    args = parser.parse_args(argv)
    quick = dict(reservoirs=4, trials=12, n_reservoir=400)
    full = dict(reservoirs=20, trials=50, n_reservoir=400)
    for name, value in (quick if args.quick else full).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    if args.reservoirs < 1 or args.trials < 1 or args.jobs < 1:
        parser.error("--reservoirs, --trials and --jobs must be >= 1")
    command = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    noise_levels = tuple(sorted(args.noise))
    print(f"command: {command}")
    print(f"four-tank, h1 and h2 measured; {args.reservoirs} runs per cell (seeds 0.."
          f"{args.reservoirs - 1}), {args.trials} TPE trials per search, n_reservoir="
          f"{args.n_reservoir}, {args.jobs} processes; {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at start", flush=True)
    t0 = time.perf_counter()
    tasks = [(seed, noise, variant, args.trials, args.n_reservoir)
             for seed in range(args.reservoirs) for noise in noise_levels for variant in VARIANTS]
    results = run_all(tasks, args.jobs)
    wall = time.perf_counter() - t0
    print_table(results, noise_levels)
    met = check_targets(results, noise_levels)
    title = (f"four-tank, h1 and h2 measured, {args.reservoirs} runs per noise level, "
             f"n_reservoir={args.n_reservoir}, {args.trials} TPE trials per run on 800 "
             "measured steps (benchmarks/bench_noise.py)")
    plot(results, noise_levels, args.output, title)
    write_csv(results, args.output.with_suffix(".csv"))
    print(f"\nfigure: {args.output}; runs: {args.output.with_suffix('.csv')}")
    print(f"all targets met with feedback_noise searched: {'yes' if met else 'no'}")
    print(f"wall time: {wall:.0f} s ({wall / 60:.1f} min), load average "
          f"{os.getloadavg()[0]:.1f} at the end; command: {command}")


if __name__ == "__main__":
    main()
