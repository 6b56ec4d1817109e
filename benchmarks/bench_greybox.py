"""The grey-box studies: imperfect physics and hidden states (issues 10 and 11).

``mismatch`` (also ``reproduce mismatch``): for the four-tank, forced Van der
Pol and the ESP, scenarios (a) exact physics, (b) parameters 10-30% off, (c) a
term missing from the user's physics and (d) measurement noise of 1% and 5% on
top of (b).  Prints the mean test MSE of the ESN, the user's physics alone,
the estimated physics alone, the PI-ESN-a with the user's parameters frozen
and with them estimated, and the issue's targets, met or missed.

``hidden-states`` (also ``reproduce hidden-states``): the four-tank with h3
and h4 unmeasured, the ESP with q unmeasured and forced Van der Pol with only
the position measured, at noise 0 and 2%: the ESN on the measured columns
against the PI-ESN-a with ``observed_states`` (test MSE against the noise-free
truth), the reconstruction of every hidden state over the test region and the
fit time against the fully measured case, with the targets.

Run: ``python benchmarks/bench_greybox.py mismatch`` (10 reservoirs per case;
about an hour on two quiet cores, most of it the ESP), ``--quick`` (3
reservoirs, shorter test regions), ``--output DIR`` for the CSV/JSON files and
the figures.  BLAS runs on one thread (``threadpoolctl``).
"""

import argparse
import sys

from threadpoolctl import threadpool_limits

from sklearn_piesn._experiments import STUDY_NAMES, Context, run_experiment


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", choices=STUDY_NAMES)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--output", default=None)
    args = parser.parse_args(argv)
    ctx = Context(profile="quick" if args.quick else "full", seed=args.seed,
                  n_jobs=args.n_jobs, progress=sys.stderr.isatty())
    with threadpool_limits(1):
        result = run_experiment(args.study, ctx)
    print(result.report())
    if args.output:
        result.save(args.output)


if __name__ == "__main__":
    main()
