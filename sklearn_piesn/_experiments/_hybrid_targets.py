"""The mismatch study's targets for the hybrid, and the means they are read from."""

import numpy as np

__all__ = ["HYBRID_TARGETS", "hybrid_targets", "worse_than_baselines", "EXACT_NMSE"]


#: A normalised MSE at or below which the physics alone counts as exact
#: (issue 19's never-worse target): a ratio to a model exact to rounding says
#: nothing, so the hybrid then passes at or below this too.
EXACT_NMSE = 1e-6


def worse_than_baselines(hybrid, esn, physics, hybrid_nmse, physics_nmse, factor=1.1):
    """Whether a run's hybrid ends worse than ``factor`` x its better baseline.

    The never-worse criterion of issue 19, one run at a time:

    .. math::

        \\text{worse} = \\begin{cases}
            \\mathrm{nMSE}_{hyb} > 10^{-6} & \\mathrm{nMSE}_{phys} \\le 10^{-6}
            \\text{ (the physics alone exact)}, \\\\
            \\mathrm{MSE}_{hyb} > f \\min(\\mathrm{MSE}_{ESN}, \\mathrm{MSE}_{phys})
            & \\text{otherwise,}
        \\end{cases}

    with the normalised MSE divided by each output's variance over the test
    region and averaged over the outputs, and the physics alone the better of
    the user's and the estimated.

    Examples
    --------
    >>> from sklearn_piesn._experiments._hybrid_targets import worse_than_baselines
    >>> worse_than_baselines(0.12, esn=0.5, physics=0.1, hybrid_nmse=0.01, physics_nmse=0.008)
    True
    >>> worse_than_baselines(3e-7, esn=0.5, physics=1e-9, hybrid_nmse=4e-8, physics_nmse=1e-10)
    False
    """
    if physics_nmse <= EXACT_NMSE:
        return hybrid_nmse > EXACT_NMSE
    return hybrid > factor * min(esn, physics)


def _mean(records, plant, scenario, model, key="mse_test"):
    vals = [r[key] for r in records if r["table"] == plant and r["condition"] == scenario
            and r["model"] == model and r.get("ok") and key in r]
    return float(np.mean(vals)) if vals else np.nan


def _pct(a, b):
    return 100.0 * (1.0 - a / b) if b and np.isfinite(a) and np.isfinite(b) else np.nan


#: Issue 19's targets for the hybrid: (scenario prefix, plants, factor, baselines);
#: the hybrid's mean test MSE at most ``factor`` times the best of the baselines.
HYBRID_TARGETS = [
    ("(c) term missing", ("four-tank", "esp"), 0.1,
     ("ESN", "physics (estimated)", "PI-ESN-a (estimated)")),
    ("(c) term missing", ("vdp-forced",), 1.0,
     ("ESN", "physics (estimated)", "PI-ESN-a (estimated)")),
    ("(c) term missing, noise", ("four-tank", "esp"), 0.5, ("ESN", "physics (estimated)")),
    ("(c) term missing, noise", ("vdp-forced",), 1.0, ("ESN", "physics (estimated)")),
    ("(b) parameters off", None, 1.1, ("physics (estimated)",)),
    ("(d) params off", None, 1.1, ("physics (estimated)",)),
    ("(a) exact", None, 2.0, ("physics (user's)",)),
]


def hybrid_targets(records):
    """Issue 19's targets for the hybrid on mismatch records: one line per check."""
    lines = []
    for plant in sorted({r["table"] for r in records}):
        for sc in sorted({r["condition"] for r in records if r["table"] == plant}):
            hyb = _mean(records, plant, sc, "hybrid")
            if not np.isfinite(hyb):
                continue
            for prefix, plants, factor, baselines in HYBRID_TARGETS:
                if not (sc == prefix or (prefix.endswith("noise") and sc.startswith(prefix))
                        or (prefix == "(d) params off" and sc.startswith(prefix))):
                    continue
                if plants is not None and plant not in plants:
                    continue
                best = np.nanmin([_mean(records, plant, sc, b) for b in baselines])
                ratio = hyb / best if best > 0 else np.inf
                target = f"target <= {factor:g} x"
                ok = hyb <= factor * best * (1 + 1e-9)
                if sc.startswith("(a)"):
                    # exact physics: a ratio to a physics exact to rounding says
                    # nothing, so a normalised MSE of 1e-6 passes too
                    nmse = _mean(records, plant, sc, "hybrid", "nmse_test")
                    target += f" or a normalised MSE <= 1e-6, here {nmse:.3g}"
                    ok = ok or nmse <= 1e-6
                kinds = [r.get("winner_kind") for r in records if r["table"] == plant
                         and r["condition"] == sc and r["model"] == "hybrid"]
                lines.append(f"{plant} {sc}: hybrid mean test MSE {hyb:.4g}, {ratio:.3g} x the "
                             f"best of {', '.join(baselines)} ({best:.4g}; {target}): "
                             f"{'met' if ok else 'MISSED'}; the rule chose a hybrid in "
                             f"{kinds.count('hybrid')} of {len(kinds)} runs")
    return lines
