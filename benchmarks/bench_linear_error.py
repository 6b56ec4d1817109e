"""The physics with a linear error term, estimated by multiple shooting (issue 19).

Where the user's equations miss a term, the hybrid's rule now also tries the
physics with a term linear in the scaled state and input added to every
state's equation (``HybridESNRegressor(error_term="linear")``, the default;
:func:`sklearn_piesn.systems.with_linear_error`), its coefficients estimated
with the plant's uncertain parameters by the output-error multiple shooting
the hybrid already runs.  Any smooth missing term is linear to first order
about the operating region, and an output-error fit keeps the measurement
noise out of the regressors, where a one-step (teacher-forced) fit of the
same term on a noisy record is biased and its feedback loop amplifies the
bias.

Per reservoir and noise level (the mismatch study's scenario (c), a term
missing; test MSE against the noise-free truth) it fits the default
``HybridESNRegressor`` with and without the error term (``error_term=None``,
the default before) on the same reservoir and reports:

- the plain ESN;
- the physics alone, the user's and the estimated parameters;
- the physics with its estimated linear error term, alone
  (``predict_physics(..., error_term=True)``);
- the default without the error term, and with it (the rule's winners);

and how many runs of the default end more than 1.1 x the better of the ESN
and the physics alone (the user's or the estimated, the better over the
test).

``--plants four-tank-pump`` runs the four-tank of scenario (c) with another
missing term instead of the leak, one the linear error term cannot
represent: pumps whose flow falls off quadratically away from mid-voltage
(``k V - c (V - 2.5)^2``, ``c = 0.3`` cm^3/s/V^2).

Run: ``python benchmarks/bench_linear_error.py --runs 10 --n-jobs 2``
(about 3 minutes on 2 cores), ``--plants four-tank --noise 0.01`` for one row,
``--plants four-tank-pump --noise 0,0.01`` for the pump curve.
"""

import argparse
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._greybox import MISMATCH_PLANTS, _scale_of, _sizes
from sklearn_piesn._experiments._hybrid_targets import worse_than_baselines
from sklearn_piesn._experiments._runs import mse as _mse
from sklearn_piesn.systems import FourTank, namespace


class FourTankWithPumpCurve(FourTank):
    """The four-tank whose pumps deliver ``k V - c (V - 2.5)^2``, split as the pumps' flows are."""

    def __init__(self, curve=0.3):
        super().__init__()
        self.curve = curve

    def rhs(self, y, u):
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        loss1, loss2 = (self.curve * (u[..., i] - 2.5) ** 2 for i in (0, 1))
        return super().rhs(y, u) - xp.stack([
            self.gamma1 * loss1 / self.A1, self.gamma2 * loss2 / self.A2,
            (1 - self.gamma2) * loss2 / self.A3, (1 - self.gamma1) * loss1 / self.A4])


#: The studies' plants by name, and the truth each is simulated with.
TRUTHS = {"four-tank-pump": ("four-tank", FourTankWithPumpCurve)}


def linear_error_run(task):
    """One plant, reservoir and noise level: the baselines and the default with and without."""
    name, truth = TRUTHS.get(task["plant"], (task["plant"], None))
    cfg = MISMATCH_PLANTS[name]
    sizes = _sizes(cfg, "full")
    seed, noise = task["seed"], task["noise"]
    true_plant = cfg["missing"]() if truth is None else truth()
    data = cfg["make"](plant=true_plant, random_state=seed, noise=noise, **sizes)
    nt, nf = sizes["n_train"], sizes["n_colloc"]
    U, Y = data.U, data.Y
    truth = data.Y_true[nt + nf:]
    scale = _scale_of(data.Y_true[:nt], cfg["scaled"])
    kw = dict(cfg["esn"], input_range=data.input_range, output_range=data.output_range,
              random_state=seed,
              residual=cfg["plant"]().residual(data.dt, estimate=cfg["missing_estimate"]))
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    out = dict(plant=task["plant"], seed=seed, noise=noise)

    def nmse(P):
        return float(np.mean((P - truth) ** 2 / truth.var(axis=0)))

    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        esn = ESNRegressor(**{k: v for k, v in kw.items() if k != "residual"})
        out["ESN"] = _mse(esn.fit(U[:nt], Y[:nt]).predict(U[nt:], **hist)[nf:], truth, scale)
        for tag, term in (("before", None), ("default", "linear")):
            t0 = time.perf_counter()
            hyb = HybridESNRegressor(**kw, error_term=term)
            hyb.fit(U[:nt], Y[:nt], u_colloc=[data.u_colloc])
            out[f"{tag}_fit_s"] = time.perf_counter() - t0
            P = hyb.predict(U[nt:], **hist)[nf:]
            out[tag], out[f"{tag}_nmse"] = _mse(P, truth, scale), nmse(P)
            out[f"{tag}_winner"] = hyb.model_choice_.winner.label
        phys = [hyb.predict_physics(U[nt:], **hist, estimated=e)[nf:] for e in (False, True)]
        out["physics_user"], out["physics_estimated"] = (_mse(p, truth, scale) for p in phys)
        best = min(phys, key=lambda p: _mse(p, truth, scale))
        out["physics"], out["physics_nmse"] = _mse(best, truth, scale), nmse(best)
        if hyb.error_term_residual_ is None:
            # its estimate failed (a start the physics diverges from): the
            # candidate was not offered
            out["error_term"] = np.nan
        else:
            try:
                P = hyb.predict_physics(U[nt:], **hist, error_term=True)[nf:]
                out["error_term"] = _mse(P, truth, scale)
            except FloatingPointError:  # the error term's own run may leave the numbers
                out["error_term"] = np.inf
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--plants", default="four-tank,vdp-forced")
    parser.add_argument("--noise", default="0,0.01,0.05",
                        help="comma-separated noise levels (fractions)")
    args = parser.parse_args()
    plants = args.plants.split(",")
    noises = [float(z) for z in args.noise.split(",")]
    tasks = [dict(plant=p, noise=z, seed=k) for p in plants for z in noises
             for k in range(args.runs)]
    rows = run_tasks(linear_error_run, tasks, args.n_jobs, "linear error term", True)
    print("\nScenario (c), a term missing: mean test MSE over the runs (four-tank cm^2, "
          "Van der Pol dimensionless, the ESP min-max scaled)")
    head = (f"{'plant':<11} {'noise':>5} {'runs':>4} {'ESN':>9} {'phys user':>9} "
            f"{'phys est':>9} {'err term':>9} {'before':>9} {'default':>9} {'ratio':>6} "
            f"{'worse':>9} {'fit s':>10}")
    print(head)
    print("-" * len(head))
    for p in plants:
        for z in noises:
            rs = [r for r in rows if r["plant"] == p and r["noise"] == z]
            # nan: a run whose error term was not estimated (counted below)
            mean = {k: float(np.nanmean([r[k] for r in rs])) for k in (
                "ESN", "physics_user", "physics_estimated", "error_term", "before",
                "default")}
            best = min(mean["ESN"], mean["physics_estimated"])
            worse = {tag: [r["seed"] for r in rs if worse_than_baselines(
                r[tag], r["ESN"], r["physics"], r[f"{tag}_nmse"], r["physics_nmse"])]
                for tag in ("before", "default")}
            fits = "/".join(f"{np.median([r[f'{t}_fit_s'] for r in rs]):.1f}"
                            for t in ("before", "default"))
            print(f"{p:<11} {z:>5.2f} {len(rs):>4} {mean['ESN']:>9.3g} "
                  f"{mean['physics_user']:>9.3g} {mean['physics_estimated']:>9.3g} "
                  f"{mean['error_term']:>9.3g} {mean['before']:>9.3g} {mean['default']:>9.3g} "
                  f"{mean['default'] / best:>6.3g} "
                  f"{len(worse['before']):>4}/{len(worse['default']):<4} {fits:>10}"
                  + (f"  (worse now: seeds {worse['default']})" if worse["default"] else "")
                  + "".join(f"  (no error term: seed {r['seed']})" for r in rs
                            if np.isnan(r["error_term"])))
    print("\nerr term: the physics with its estimated linear error term alone; before: the "
          "default with error_term=None; ratio: the default's mean over the better of the "
          "ESN's and the estimated physics' means (issue 19: <= 0.1 x without noise on the "
          "four-tank and the ESP, <= 0.5 x with; <= 1 x on Van der Pol); worse: runs above "
          "1.1 x the better of their ESN and physics alone, before/now; fit s: median fit "
          "time before/now (one BLAS thread)")
    winners = {}
    for r in rows:
        key = (r["plant"], r["noise"], r["default_winner"].split(" (ridge")[0])
        winners[key] = winners.get(key, 0) + 1
    print("winners now: " + "; ".join(f"{p} {z:g}: {w} {n}"
                                       for (p, z, w), n in sorted(winners.items())))


if __name__ == "__main__":
    main()
