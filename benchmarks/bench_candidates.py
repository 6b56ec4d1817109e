"""How far the rule's choice is from the best of its candidates, over the test.

For one plant and scenario of the mismatch study (the study's seeds, data and
reservoirs), each run fits the default ``HybridESNRegressor`` (the rule) and
then every candidate the rule scores, refitted on the whole record at its own
variant and ridge (``validation_fraction=0``), and runs each over the test.
It prints, as multiples of the estimated physics alone:

- the rule's test MSE;
- the best single candidate (one variant at one ridge for every run);
- the best candidate of each run, chosen on the test itself (no rule could
  do better with these candidates).

So it tells whether a missed goal is the candidates' (the last column misses
it too) or the choice's.

Run: ``python benchmarks/bench_candidates.py --plant four-tank --scenario
"(c) term missing, noise 5%" --runs 10 --n-jobs 2`` (about 10 minutes on 2
cores for the four-tank).
"""

import argparse
import warnings

import numpy as np

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._greybox import SCENARIOS, MismatchCase
from sklearn_piesn.training._hybrid_fit import RIDGE_GRID
from sklearn_piesn.training._hybrid_network import AUTO_VARIANTS


def candidates_run(task):
    """One run: the rule's model, the estimated physics and every candidate, over the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _candidates(task)


def _candidates(task):
    case = MismatchCase.of(dict(task, profile="full"))
    d, nt = case.data, case.n_train
    U, Y = d.U, d.Y
    residual = case.user.residual(d.dt, estimate=case.estimate)
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    rule = HybridESNRegressor(**case.esn_kw, residual=residual).fit(
        U[:nt], Y[:nt], u_colloc=[d.u_colloc])
    out = dict(seed=task["seed"], winner=rule.model_choice_.winner.label,
               rule=case.test_mse(rule.predict(U[nt:], **hist)),
               physics=case.test_mse(rule.predict_physics(U[nt:], **hist, estimated=True)))
    for variant in AUTO_VARIANTS:
        for ridge in RIDGE_GRID:
            model = HybridESNRegressor(**case.esn_kw, residual=residual,
                                       validation_fraction=0.0, hybrid=variant,
                                       correction_ridge=ridge)
            try:
                model.fit(U[:nt], Y[:nt], u_colloc=[d.u_colloc])
                out[(variant, ridge)] = case.test_mse(model.predict(U[nt:], **hist))
            except FloatingPointError:      # a free run that diverged
                out[(variant, ridge)] = np.inf
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="four-tank")
    parser.add_argument("--scenario", default="(c) term missing", choices=tuple(SCENARIOS))
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    args = parser.parse_args()
    tasks = [dict(plant=args.plant, scenario=args.scenario, seed=k) for k in range(args.runs)]
    runs = run_tasks(candidates_run, tasks, args.n_jobs)
    keys = [(v, r) for v in AUTO_VARIANTS for r in RIDGE_GRID]
    print(f"{args.plant}, {args.scenario}: test MSE, {args.runs} runs")
    print(f"  {'run':>3}  {'rule':>9}  {'physics':>9}  {'best':>9}  best candidate    rule's winner")
    for r in runs:
        # the estimated physics alone is a candidate of the rule too
        best = min(keys, key=lambda k: r[k])
        label = f"{best[0]:>8} {best[1]:<8g}"
        if r["physics"] <= r[best]:
            best, label = "physics", f"{'physics':>8} {'':<8}"
        print(f"  {r['seed']:>3}  {r['rule']:>9.4g}  {r['physics']:>9.4g}  {r[best]:>9.4g}  "
              f"{label} {r['winner']}")
    physics = np.mean([r["physics"] for r in runs])
    rule = np.mean([r["rule"] for r in runs])
    fixed = {k: np.mean([r[k] for r in runs]) for k in keys}
    k_fixed = min(fixed, key=fixed.get)
    oracle = np.mean([min(min(r[k] for k in keys), r["physics"]) for r in runs])
    print(f"\n  mean: estimated physics {physics:.4g}; as multiples of it: the rule "
          f"{rule / physics:.3g} x, the best single candidate {fixed[k_fixed] / physics:.3g} x "
          f"({k_fixed[0]}, ridge {k_fixed[1]:g}), the best of each run on the test "
          f"{oracle / physics:.3g} x")


if __name__ == "__main__":
    main()
