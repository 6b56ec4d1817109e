"""The command line: ``python -m sklearn_piesn reproduce EXPERIMENT`` (or ``sklearn-piesn``).

Examples::

    python -m sklearn_piesn reproduce vdp-forced --quick
    python -m sklearn_piesn reproduce all --output results --n-jobs 4 --seed 1
    python -m sklearn_piesn list
"""

import argparse
import os
import sys
import time

_EPILOG = """experiments:
  vdp-unforced    unforced Van der Pol, ESN vs PI-ESN (sec. 5.1.1, fig. 23)
  vdp-forced      forced Van der Pol, fig. 29 and table 3 (ESN, PI-ESN, PI-ESN-a)
  reservoir-size  error against N_x: Van der Pol (table 4), four-tank (table 6)
  data-size       error against training size and collocation points (figs. 30, 36)
  mu-robustness   wrong mu in the physics loss only (fig. 31)
  four-tank       four-tank from 800 samples (fig. 35)
  esp             ESP-lifted well, a DAE (fig. 41), and runtime against DAE solvers
  all             all of the above, in this order

Each prints its measured figures beside the published ones and writes
summary.csv, runs.csv, results.json and PNG figures to the output folder.
"""


def _experiment_names():
    from ._experiments import EXPERIMENT_NAMES

    return EXPERIMENT_NAMES


def build_parser():
    """The argument parser of the command line.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(
        prog="sklearn-piesn",
        description="Physics-informed echo state networks: reproduce the dissertation's results.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    rep = sub.add_parser(
        "reproduce", help="run an experiment of the dissertation and compare with its numbers",
        description="Run an experiment of the dissertation (Mochiutti 2023, chapter 5) and "
                    "print the measured figures beside the published ones.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rep.add_argument("experiment", metavar="EXPERIMENT",
                     help="one of: " + ", ".join(_experiment_names()) + ", all")
    rep.add_argument("--output", "-o", metavar="DIR", default=None,
                     help="output folder (default ./piesn-results/<experiment>; with 'all', "
                          "one subfolder per experiment)")
    rep.add_argument("--quick", action="store_true",
                     help="reduced version (fewer runs, smaller sizes; about 10-60 s each)")
    rep.add_argument("--n-jobs", type=int, default=1, metavar="N",
                     help="independent reservoirs in parallel (joblib; -1 = all cores)")
    rep.add_argument("--seed", type=int, default=0, metavar="S",
                     help="base seed of reservoirs and input signals (default 0)")
    rep.add_argument("--search", action="store_true",
                     help="rerun a hyperparameter grid search per run instead of using the "
                          "dissertation's hyperparameters")
    rep.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    rep.add_argument("--strict", action="store_true",
                     help="exit with status 3 if any run had to be excluded")
    # internal: a smaller-than-quick profile for the test suite
    rep.add_argument("--profile", choices=("full", "quick", "tiny"), default=None,
                     help=argparse.SUPPRESS)
    rep.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    sub.add_parser("list", help="list the experiments")
    return parser


def _reproduce(args, out, err):
    from ._experiments import EXPERIMENT_NAMES, Context, run_experiment
    from ._experiments._core import write_csv

    name = args.experiment
    if name not in EXPERIMENT_NAMES and name != "all":
        err.write(
            f"sklearn-piesn: error: unknown experiment {name!r}; choose one of "
            f"{', '.join(EXPERIMENT_NAMES)}, all\n"
        )
        return 2
    if args.n_jobs == 0:
        err.write("sklearn-piesn: error: --n-jobs must be a positive number or -1\n")
        return 2
    profile = args.profile or ("quick" if args.quick else "full")
    names = list(EXPERIMENT_NAMES) if name == "all" else [name]
    if name == "all":
        root = args.output or os.path.join(os.getcwd(), "piesn-results")
        outputs = {n: os.path.join(root, n) for n in names}
    else:
        root = args.output or os.path.join(os.getcwd(), "piesn-results", name)
        outputs = {name: root}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctx = Context(profile=profile, seed=args.seed, n_jobs=args.n_jobs, search=args.search,
                  progress=not args.no_progress, debug=args.debug)
    t0 = time.perf_counter()
    all_rows, n_excluded = [], 0
    for n in names:
        result = run_experiment(n, ctx)
        files = result.save(outputs[n])
        for fig in result.figures.values():
            plt.close(fig)
        out.write(result.report() + "\n")
        out.write(f"wrote {len(files)} files to {outputs[n]}\n\n")
        out.flush()
        all_rows += [dict(experiment=n, **r) for r in result.rows]
        n_excluded += result.n_excluded
    total = time.perf_counter() - t0
    if name == "all":
        os.makedirs(root, exist_ok=True)
        write_csv(os.path.join(root, "summary.csv"), all_rows)
    out.write(f"total time {total:.1f} s ({profile} profile, seed {args.seed}, "
              f"n_jobs {args.n_jobs}); excluded runs: {n_excluded}\n")
    if n_excluded:
        err.write(f"warning: {n_excluded} run(s) were excluded (failed or non-finite); see "
                  "runs.csv\n")
        if args.strict:
            return 3
    return 0


def main(argv=None):
    """Entry point of ``python -m sklearn_piesn`` and the ``sklearn-piesn`` script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit status: 0 on success, 2 for a usage error (such as an unknown
        experiment), 3 with ``--strict`` when runs had to be excluded.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's own usage errors and --help
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "list":
        sys.stdout.write("\n".join(_experiment_names()) + "\nall\n")
        return 0
    return _reproduce(args, sys.stdout, sys.stderr)
