"""The mismatch study's targets for the hybrid, and the means they are read from."""

import numpy as np

__all__ = ["HYBRID_TARGETS", "hybrid_targets"]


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
