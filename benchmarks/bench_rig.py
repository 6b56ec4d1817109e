"""A simulated cascaded-tanks rig: hybrid, ESN and physics where overflow and saturation are missed.

The rig (:mod:`sklearn_piesn._experiments._rig`, after the cascaded-tanks
benchmark of Schoukens, Mattson, Wigren and Noël 2016) is a pump filling an
upper tank that drains into a lower one, whose level sensor is the only
measurement.  The upper tank overflows, the lower tank too, and the sensor
saturates at 10 V.  The user's equations are the two tanks without any of
that,

.. math::

    \\dot x_1 = -k_1 \\sqrt{x_1} + k_4 u, \\qquad
    \\dot x_2 = k_2 \\sqrt{x_1} - k_3 \\sqrt{x_2},

with every coefficient guessed 0.7-1.3 x its true value (drawn per run) and
``k1, k3, k4`` estimated from the data.  The upper tank is hidden
(``observed_states=[1]``).

Each run (one reservoir and one draw of the guess and of the input signals)
trains on 1024 samples of an APRBS pump signal and predicts the next 1024
samples of a different one in free run from the training record.
The table gives the validation RMSE in V against the measured output (the
benchmark's figure) for the plain ESN on the same reservoir, the physics
alone with the user's and with the estimated coefficients, and the default
:class:`~sklearn_piesn.HybridESNRegressor`; and how many hybrid runs end more
than 1.1 x the better of the ESN and the physics alone.

Run: ``python benchmarks/bench_rig.py`` (``--runs 10 --n-jobs 2``, about two
minutes on two cores); ``--noise`` sets the sensor noise's standard deviation
in V.  ``--sensor-range`` tells the hybrid where the sensor saturates
(``sensor_range``; the ESN and the physics alone's coefficients are
estimated as that implies).

``--rig reactor`` runs the second rig instead
(:mod:`sklearn_piesn._experiments._reactor`): a cooled stirred-tank reactor
whose temperature is the only measurement (its concentration hidden), whose
equations miss the wall's heat loss and would let it ignite, whose sensor
saturates at 325 K, and whose cooling coefficient is guessed 0.8-1.2 x and
estimated.  Its RMSE (K) is against the sensor's noise-free reading over
2000 free-run samples; a physics alone that diverges scores infinite
(``--noise`` in K, default 0.1 and 0.5; about two minutes).
"""

import argparse

import numpy as np

from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._reactor import reactor_run
from sklearn_piesn._experiments._rig import rig_run

#: Each rig's run, its description, its unit and its default noise levels.
RIGS = {
    "tanks": (rig_run, "Simulated cascaded tanks: validation RMSE (V) over 1024 free-run "
              "samples", "V", [0.02, 0.1]),
    "reactor": (reactor_run, "Simulated stirred-tank reactor: RMSE (K) against the sensor's "
                "noise-free reading over 2000 free-run samples", "K", [0.1, 0.5]),
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--rig", choices=sorted(RIGS), default="tanks")
    parser.add_argument("--noise", type=float, nargs="+", default=None,
                        help="sensor noise standard deviations to run, in the rig's unit "
                             "(default: tanks 0.02 0.1 V, reactor 0.1 0.5 K)")
    parser.add_argument("--sensor-range", action="store_true",
                        help="tell the hybrid the sensor's range (tanks 0 to 10 V, reactor at "
                             "most 325 K), so that its physics is read through the saturating "
                             "sensor")
    args = parser.parse_args()
    run, title, unit, default_noise = RIGS[args.rig]
    noise = default_noise if args.noise is None else args.noise
    extra = dict(sensor_range=True) if args.sensor_range else {}
    tasks = [dict(seed=s, noise=e, **extra) for e in noise for s in range(args.runs)]
    runs = run_tasks(run, tasks, n_jobs=args.n_jobs, desc=args.rig)
    print(f"{title}, {args.runs} runs per noise level\n")
    print(f"{'noise ' + unit:>7} {'model':<20} {'median':>7} {'min':>7} {'max':>7}")
    models = (("esn", "ESN"), ("user", "physics (user's)"),
              ("estimated", "physics (estimated)"), ("hybrid", "hybrid"))
    for e in noise:
        rows = [r for r in runs if r["noise"] == e]
        for key, name in models:
            v = np.array([r[key] for r in rows])
            print(f"{e:>7g} {name:<20} {np.median(v):>7.3f} {v.min():>7.3f} {v.max():>7.3f}")
        ratio = {r["seed"]: r["hybrid"] / min(r["esn"], r["user"], r["estimated"]) for r in rows}
        worse = [r for r in rows if ratio[r["seed"]] > 1.1]
        print(f"{'':>7} hybrid worse than 1.1 x the better baseline: {len(worse)} of {len(rows)}"
              + "".join(f"; run {r['seed']} {ratio[r['seed']]:.2f} x ({r['winner']})"
                        for r in worse))
        wins = {}
        for r in rows:
            wins[r["winner"]] = wins.get(r["winner"], 0) + 1
        print(f"{'':>7} the rule chose: "
              + ", ".join(f"{k} x{n}" for k, n in sorted(wins.items())) + "\n")


if __name__ == "__main__":
    main()
