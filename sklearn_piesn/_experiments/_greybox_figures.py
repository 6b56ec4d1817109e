"""The figures of the grey-box studies (``mismatch``, ``hidden-states``).

Each takes the studies' records (or a kept run) and returns a matplotlib
figure with units, a legend and the collocation/test boundary labelled.
"""

import numpy as np

from ._hybrid_targets import _mean
from ._mismatch_setup import _UNITS, PLANT_TITLES

__all__ = ["MISMATCH_MODELS", "NOISE_SWEEP", "mismatch_figure", "noise_figure",
           "hidden_figure", "sweep"]

MISMATCH_MODELS = ("ESN", "physics (user's)", "physics (estimated)", "PI-ESN-a (frozen)",
                   "PI-ESN-a (estimated)")


#: Noise levels of the four-tank's error-against-noise figure.
NOISE_SWEEP = (0.0, 0.01, 0.02, 0.05, 0.1)


def _scenario_label(name):
    """A scenario's name on two short lines, e.g. ``(c) missing`` / ``noise 1%``."""
    short = name.replace("term missing", "missing").replace("parameters off", "params off")
    return short.replace(", noise ", "\nnoise ")


def mismatch_figure(records, plants, scenarios):
    """Mean test MSE of every model per scenario, one log-scale panel per plant."""
    import matplotlib.pyplot as plt

    models = MISMATCH_MODELS + ("hybrid",)
    fig, axes = plt.subplots(1, len(plants), figsize=(5.6 * len(plants), 4.6), squeeze=False)
    width = 0.84 / len(models)
    for ax, plant in zip(axes[0], plants):
        x = np.arange(len(scenarios))
        for j, model in enumerate(models):
            vals = [_mean(records, plant, s, model) for s in scenarios]
            ax.bar(x + (j - (len(models) - 1) / 2) * width, vals, width, label=model,
                   color="black" if model == "hybrid" else None)
        ax.set_yscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([_scenario_label(s) for s in scenarios], rotation=35, ha="right",
                           fontsize=8)
        ax.set_ylabel(f"mean test MSE [{_UNITS[plant]}]")
        ax.set_title(PLANT_TITLES.get(plant, plant))
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.suptitle("Imperfect physics: ESN, physics alone, PI-ESN-a and hybrid on the same test "
                 "data (a mean of exactly 0 has no bar on the log scale)")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=len(models), fontsize=8)
    return fig


def sweep(records, model):
    """Per four-tank noise level, the test MSEs of a model's runs: [(noise, [mse, ...]), ...]."""
    levels = sorted({float(r["condition"].split()[1].rstrip("%")) / 100 for r in records
                     if r["table"] == "four-tank" and "mse_test" in r})
    out = []
    for z in levels:
        vals = [r["mse_test"] for r in records if r["table"] == "four-tank"
                and r["model"] == model and r["condition"] == f"noise {z:.0%}"
                and "mse_test" in r]
        out.append((z, vals))
    return out


def noise_figure(records):
    """Four-tank test MSE against the measurement noise: each run, and the median line.

    A log axis cannot show an exact 0 (the physics alone, which the hybrid
    keeps, reproduces noise-free levels to rounding): runs below
    ``1e-12`` times the largest median are drawn on a labelled floor line.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    models = (("ESN", "tab:orange"), ("PI-ESN-a", "tab:blue"), ("hybrid", "k"))
    runs = {m: sweep(records, m) for m, _ in models}
    medians = [np.median(v) for r in runs.values() for _, v in r if len(v)]
    floor = 1e-12 * max(max(medians, default=1.0), 1e-300)
    for model, color in models:
        for z, vals in runs[model]:
            v = np.maximum(np.asarray(vals, float), floor)
            ax.plot([100 * z] * len(v), v, "o", color=color, alpha=0.35, ms=4)
        ax.plot([100 * z for z, _ in runs[model]],
                [max(np.median(v), floor) for _, v in runs[model]], "-",
                color=color, lw=2, label=f"{model} (median; points: runs)")
    ax.axhline(floor, color="0.5", ls=":", lw=1)
    ax.annotate(f"at or below {floor:.0e}: exact to rounding (0 included)", (0.02, floor),
                xycoords=("axes fraction", "data"), xytext=(0, 4),
                textcoords="offset points", fontsize=7, color="0.3")
    ax.set_yscale("log")
    ax.set_xlabel("measurement noise [% of each level's range]")
    ax.set_ylabel("test MSE of h1, h2 against the truth [cm^2]")
    ax.set_title("Four-tank, h3 and h4 unmeasured: error against noise")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def hidden_figure(kept):
    """One four-tank run with h3, h4 unmeasured: every level, measured or reconstructed."""
    import matplotlib.pyplot as plt

    data, S, P = kept["data"], kept["states"], kept["pred"]
    S_h, P_h = kept.get("hybrid_states"), kept.get("hybrid_pred")
    nt = len(data.U_train)
    t = data.t[nt:]
    E = kept["esn"].predict(data.U[nt:], U_past=data.U[:nt], Y_past=data.Y[:nt])
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    observed = list(data.observed_states)
    for i, ax in enumerate(axes):
        name, unit = data.state_names[i], data.state_units[i]
        ax.plot(t, data.states[nt:, i], color="k", lw=1.2, label="truth")
        if i in observed:
            j = observed.index(i)
            ax.plot(t, data.Y[nt:, j], color="0.6", lw=0.5, label="measured")
            ax.plot(t, E[:, j], color="tab:orange", lw=1, label="ESN")
            ax.plot(t, P[:, j], color="tab:blue", lw=1, ls="--", label="PI-ESN-a")
            if P_h is not None:
                ax.plot(t, P_h[:, j], color="tab:green", lw=1, ls="-.", label="hybrid")
        else:
            ax.plot(t, S[:, i], color="tab:blue", lw=1, ls="--",
                    label="PI-ESN-a reconstruction (unmeasured)")
            if S_h is not None:
                ax.plot(t, S_h[:, i], color="tab:green", lw=1, ls="-.",
                        label="hybrid reconstruction (unmeasured)")
        ax.axvline(t[len(data.u_colloc)], color="0.3", ls=":", lw=1)
        ax.text(t[len(data.u_colloc)], ax.get_ylim()[1], " collocation | test", va="top",
                fontsize=7)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Four-tank with h3, h4 unmeasured: free run from the end of the training data")
    fig.tight_layout()
    return fig
