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

#: Exit status of an interrupted command: 128 + SIGINT, what a shell reports
#: for Ctrl-C, so that scripts see the same number either way.
EXIT_INTERRUPTED = 130

_AFTER_LIST = """
Each writes summary.csv, runs.csv, results.json and PNG figures to the output
folder, replacing a previous run there in one piece, and prints its tables,
the notes on them and a verdict.  The dissertation's experiments print the
measured figures beside the published ones, with the physics alone and
Algorithm 1 as published beside the package's default training.
"""


def _summary(func):
    """The first line of an experiment function's docstring: what the help says of it."""
    doc = (func.__doc__ or "").strip()
    return doc.splitlines()[0].rstrip(".") if doc else ""


def _epilog():
    """The help's list of experiments, read from the registry so that none is left out.

    The registry's order is the order ``all`` runs them in, so the list keeps it.
    """
    import textwrap

    from ._experiments import EXPERIMENTS, STUDY_NAMES

    names = list(EXPERIMENTS)
    width = max(len(n) for n in names + ["all"]) + 2

    def item(name, text):
        return textwrap.fill(text, 79, initial_indent="  " + name.ljust(width),
                             subsequent_indent=" " * (2 + width), break_on_hyphens=False)

    lines = ["experiments:"] + [item(n, _summary(f)) for n, f in EXPERIMENTS.items()]
    lines.append(item("all", f"all {len(names)} experiments above, one after the other in "
                             "this order, each in its own subfolder"))
    studies = [n for n in names if n in STUDY_NAMES]
    if studies:
        lines += ["", textwrap.fill(
            f"{', '.join(studies)}: studies beyond the dissertation, with no published "
            "numbers; they check targets of their own.", 79)]
    return "\n".join(lines) + "\n" + _AFTER_LIST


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
        "reproduce", help="run an experiment of the dissertation, or a study beyond it",
        description="Run an experiment of the dissertation (Mochiutti 2023, chapter 5), or a\n"
                    "study beyond it, and print what it measured beside the published\n"
                    "numbers or the study's own targets.",
        epilog=_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rep.add_argument("experiment", metavar="EXPERIMENT",
                     help="one of: " + ", ".join(_experiment_names()) + ", all")
    rep.add_argument("--output", "-o", metavar="DIR", default=None,
                     help="output folder (default ./piesn-results/<experiment>; with 'all', "
                          "one subfolder per experiment)")
    rep.add_argument("--quick", action="store_true",
                     help="reduced version (fewer runs, smaller sizes): about 10 s to 2 min for each "
                          "of the dissertation's experiments, 2 to 5 min for the studies "
                          "(mpc, mismatch, hidden-states)")
    rep.add_argument("--n-jobs", type=int, default=1, metavar="N",
                     help="independent reservoirs in parallel (joblib; a positive number, or "
                          "-1 for all cores)")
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


def _error(err, message):
    err.write(f"sklearn-piesn: error: {message}\n")
    return 2


def _targets(args, names):
    """The checked output folders: ``{experiment: Target}`` and the root of ``all``."""
    from ._experiments._output import check_output

    if args.experiment == "all":
        root = check_output(args.output or os.path.join(os.getcwd(), "piesn-results"), names)
        return {n: check_output(os.path.join(root.path, n)) for n in names}, root
    path = args.output or os.path.join(os.getcwd(), "piesn-results", args.experiment)
    return {args.experiment: check_output(path)}, None


def _reproduce(args, out, err):
    from ._experiments import EXPERIMENT_NAMES
    from ._experiments._output import OutputError

    name = args.experiment
    if name not in EXPERIMENT_NAMES and name != "all":
        return _error(err, f"unknown experiment {name!r}; choose one of "
                           f"{', '.join(EXPERIMENT_NAMES)}, all")
    if args.n_jobs == 0 or args.n_jobs < -1:
        return _error(err, f"--n-jobs must be a positive number or -1, got {args.n_jobs}")
    names = list(EXPERIMENT_NAMES) if name == "all" else [name]
    try:  # before computing anything: a bad folder costs seconds, not the whole run
        targets, root = _targets(args, names)
    except OutputError as exc:
        return _error(err, str(exc))
    for n, target in targets.items():
        if target.previous:
            out.write(f"note: {target.path} holds a previous run ({target.previous}); it is "
                      "replaced once this run has finished.\n")
    out.flush()  # in a log the notes belong before the long computation, not after it
    try:
        return _run_and_save(args, names, targets, root, out, err)
    except KeyboardInterrupt:
        return _interrupted(err, "folders not yet written were left as they were (no "
                                 "partial results)")


def _interrupted(err, what):
    """Say that the command was interrupted and give its exit status.

    Parameters
    ----------
    err : file-like
    what : str
        What the interrupt left behind, for the one-line message.

    Returns
    -------
    int
        :data:`EXIT_INTERRUPTED`.
    """
    err.write(f"sklearn-piesn: interrupted; {what}.\n")
    err.flush()
    # CPython marks an interrupt that ended a string exec() or eval() as
    # unhandled even when a caller caught it (library code runs such evals,
    # e.g. dataclasses while a module is imported mid-run), and ``python -m``
    # then ends the process by SIGINT instead of with this status: a parent
    # process saw -2.  Every string eval clears the mark when it starts, so one
    # that completes leaves it cleared.
    eval("None")  # noqa: S307
    return EXIT_INTERRUPTED


def _run_and_save(args, names, targets, root, out, err):
    from ._experiments import Context, run_experiment
    from ._experiments._core import SUMMARY_COLUMNS, write_csv
    from ._experiments._output import replace_file, replace_folder

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    profile = args.profile or ("quick" if args.quick else "full")
    ctx = Context(profile=profile, seed=args.seed, n_jobs=args.n_jobs, search=args.search,
                  progress=not args.no_progress, debug=args.debug)
    t0 = time.perf_counter()
    all_rows, n_excluded = [], 0
    for n in names:
        result = run_experiment(n, ctx)
        target = targets[n].path
        try:
            replaced = replace_folder(target, result.save)
        finally:
            for fig in result.figures.values():
                plt.close(fig)
        out.write(result.report() + "\n")
        out.write(f"wrote {len(result.files)} files to {target}"
                  + (f" (replacing the previous run: {replaced})" if replaced else "") + "\n\n")
        out.flush()
        all_rows += [dict(experiment=n, **r) for r in result.rows]
        n_excluded += result.n_excluded
    total = time.perf_counter() - t0
    if root is not None:
        summary = os.path.join(root.path, "summary.csv")
        if replace_file(summary, lambda p: write_csv(p, all_rows, ("experiment",)
                                                     + SUMMARY_COLUMNS)):
            out.write(f"replaced {summary}\n")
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
        Exit status: 0 on success, 2 for a usage error (an unknown
        experiment, a bad ``--n-jobs``, an ``--output`` that is a file, cannot
        be written or holds foreign files: all checked before computing), 3
        with ``--strict`` when runs had to be excluded, 130 when interrupted.

    Examples
    --------
    >>> from sklearn_piesn.__main__ import main
    >>> main(["list"])
    vdp-unforced
    vdp-forced
    reservoir-size
    data-size
    mu-robustness
    four-tank
    esp
    mismatch
    hidden-states
    mpc
    all
    0
    """
    try:
        return _main(argv)
    except KeyboardInterrupt:  # before any folder was touched
        return _interrupted(sys.stderr, "nothing was written")


def _main(argv):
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
