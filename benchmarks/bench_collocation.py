"""The hybrid's physics loss over the collocation inputs, both ways (issue 19, requirement 2).

For each plant of the mismatch study and each reservoir, the hybrid (the
default estimator, rule included) is fitted with ``collocation_weight`` 0
(the default: the collocation inputs only probe the stability) and with each
weight asked for, on the same record, reservoir and collocation inputs.  Beside
them, the two baselines: the plain ESN on the same reservoir, and the physics
alone (the user's, and with the hybrid's own parameter estimates), simulated
from the last measured state.  Test MSE over the test steps after the
collocation steps, against the noise-free truth, in the mismatch study's units.

    python benchmarks/bench_collocation.py --runs 10 --n-jobs 2
    python benchmarks/bench_collocation.py --scenario "(a) exact" --plants four-tank

The full default (three plants, scenario (c), ten reservoirs, weights 0, 1e-3
and 1e-2) takes about 30 minutes on 2 cores.
"""

import argparse
import warnings

import numpy as np

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._greybox import MismatchCase
from sklearn_piesn._experiments._mismatch_setup import MISMATCH_PLANTS

BASELINES = ("ESN", "physics (user's)", "physics (estimated)")


def collocation_run(task):
    """One reservoir: the baselines and the hybrid at each collocation weight."""
    warnings.simplefilter("ignore")
    case = MismatchCase.of(task)
    d, nt = case.data, case.n_train
    U, Y, hist = d.U[nt:], d.Y[:nt], dict(U_past=d.U[:nt], Y_past=d.Y[:nt])
    out = dict(task)
    esn = ESNRegressor(**case.esn_kw).fit(d.U[:nt], Y)
    out["ESN"] = case.test_mse(esn.predict(U, **hist))
    residual = case.user.residual(d.dt, estimate=case.estimate)
    for w in task["weights"]:
        est = HybridESNRegressor(**case.esn_kw, residual=residual, collocation_weight=w)
        est.fit(d.U[:nt], Y, u_colloc=[d.u_colloc])
        out[f"w={w:g}"] = case.test_mse(est.predict(U, **hist))
        out[f"winner w={w:g}"] = est.model_choice_.winner.label
        if w == task["weights"][0]:
            out["physics (user's)"] = case.test_mse(est.predict_physics(U, **hist,
                                                                        estimated=False))
            out["physics (estimated)"] = case.test_mse(est.predict_physics(U, **hist))
    return out


def report(rows, weights):
    base = f"w={weights[0]:g}"
    for plant in dict.fromkeys(r["plant"] for r in rows):
        rs = [r for r in rows if r["plant"] == plant]
        print(f"\n{plant}, {rs[0]['scenario']}: mean test MSE over {len(rs)} reservoirs")
        for name in BASELINES:
            print(f"  {name:<22} {np.mean([r[name] for r in rs]):>11.4g}")
        for w in weights:
            key = f"w={w:g}"
            vals = np.array([r[key] for r in rs])
            best = np.array([min(r[b] for b in BASELINES) for r in rs])
            line = (f"  hybrid, weight {w:<7g} {vals.mean():>11.4g}   worse than 1.1 x the "
                    f"better baseline: {int(np.sum(vals > 1.1 * best))}/{len(rs)}")
            if key != base:
                ref = np.array([r[base] for r in rs])
                line += (f"   runs above / below weight {weights[0]:g}: "
                         f"{int(np.sum(vals > ref * (1 + 1e-9)))}/"
                         f"{int(np.sum(vals < ref * (1 - 1e-9)))}")
            print(line)
        print("  per run (seed: " + ", ".join(f"w={w:g}" for w in weights) + "; winner at "
              f"weight {weights[0]:g})")
        for r in rs:
            print(f"    {r['seed']:>2}: " + "  ".join(f"{r[f'w={w:g}']:.3g}" for w in weights)
                  + f"   {r[f'winner w={weights[0]:g}']}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--plants", nargs="+", default=list(MISMATCH_PLANTS))
    parser.add_argument("--scenario", default="(c) term missing")
    parser.add_argument("--weights", type=float, nargs="+", default=[0.0, 1e-3, 1e-2])
    parser.add_argument("--profile", default="full", choices=("full", "quick", "tiny"))
    args = parser.parse_args()
    weights = tuple(args.weights)
    tasks = [dict(plant=p, scenario=args.scenario, seed=s, profile=args.profile,
                  weights=weights) for p in args.plants for s in range(args.runs)]
    rows = run_tasks(collocation_run, tasks, args.n_jobs, progress=True,
                     desc="collocation weights")
    report(rows, weights)


if __name__ == "__main__":
    main()
