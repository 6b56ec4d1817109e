"""The dissertation's sweeps: reservoir size (tables 4, 6), data size (figs. 30, 36), mu.

Each experiment function takes a :class:`~._definitions.Context` and returns an
:class:`~sklearn_piesn._experiments._core.ExperimentResult`, built from the
shared pieces of :mod:`._definitions`.
"""

import math

from ._core import run_tasks, summarize
from ._definitions import (SWEEP_MODELS, VDP_FORCED_ESN, _collect, _models, _result, _task,
                           _with_n)
from ._published import PUBLISHED, PUBLISHED_EXCLUDED
from ._runs import run_one
from ._settings import FOUR_TANK_ESN, PHYSICS_ALONE

def _size_sweep(ctx, plant, table, esn, sizes, nxs, n_res, n_inputs):
    tasks = []
    for nx in nxs:
        cond = dict(table=table, condition=f"Nx={nx}", models=_models(ctx, *SWEEP_MODELS))
        for k in range(n_res):
            for j in range(n_inputs):
                tasks.append(_task(ctx, plant, _with_n(esn, nx), sizes, [cond], ctx.seed + k,
                                   ctx.seed + j))
    return tasks


def _mse_label(rows, table, region="test"):
    unit = next((r["unit"] for r in rows if r["table"] == table and r.get("unit")), "")
    return f"{region} MSE [{unit}]" if unit else f"{region} MSE"


def reservoir_size(ctx):
    """Error against reservoir size: forced Van der Pol (table 4), four-tank (table 6)."""
    from ..plotting import plot_error_vs_size

    vdp_nx = ctx.pick([100, 200, 300, 400], [50, 100], [10, 20])
    ft_nx = ctx.pick([200, 400, 800], [100, 200], [10, 20])
    vdp_sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 200),
                     n_test=ctx.pick(3000, 3000, 200), washout=50)
    ft_sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 200),
                    n_test=ctx.pick(4000, 2000, 200), washout=50)
    vdp_rep = (ctx.pick(5, 2, 1), ctx.pick(6, 1, 1))
    ft_rep = (ctx.pick(5, 2, 1), ctx.pick(4, 1, 1))
    tasks = _size_sweep(ctx, "vdp-forced", "table 4", VDP_FORCED_ESN, vdp_sizes, vdp_nx, *vdp_rep)
    tasks += _size_sweep(ctx, "four-tank", "table 6", FOUR_TANK_ESN, ft_sizes, ft_nx, *ft_rep)
    records, _, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "reservoir-size",
                                              ctx.progress))
    rows = summarize(records, PUBLISHED)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, table, nxs, name in ((axes[0], "table 4", vdp_nx, "forced Van der Pol (table 4)"),
                                 (axes[1], "table 6", ft_nx, "four-tank (table 6)")):
        res = {}
        for model in SWEEP_MODELS:
            m = [_row(rows, table, f"Nx={nx}", model, "test") for nx in nxs]
            res[model] = ([r["mean"] for r in m], [r["std"] for r in m])
        published = {
            f"{model}, published": [PUBLISHED.get((table, f"Nx={nx}", model, "test"), math.nan)
                                    for nx in nxs]
            for model in ("ESN", "PI-ESN-a")
        }
        plot_error_vs_size(nxs, res, published=published, xlabel="reservoir size $N_x$",
                           ylabel=_mse_label(rows, table), title=name, ax=ax)
    fig.tight_layout()
    notes = [
        f"table 4: {vdp_rep[0]} reservoirs x {vdp_rep[1]} input signals per N_x "
        f"(dissertation: 5 x 6 = 30, of which 22 of 120 runs excluded); table 6: "
        f"{ft_rep[0]} x {ft_rep[1]} per N_x (dissertation 5 x 4 = 20, 6 of 60 excluded); "
        f"four-tank test length {ft_sizes['n_test']} steps.",
        "settings of fig. 29 (Van der Pol) and fig. 35 (four-tank) except N_x.",
    ]
    return _result(ctx, "reservoir-size", records, searches, notes,
                   {"table4_table6_error_vs_nx.png": fig}, rows, vdp_esn=VDP_FORCED_ESN,
                   four_tank_esn=FOUR_TANK_ESN, vdp_sizes=vdp_sizes, four_tank_sizes=ft_sizes,
                   vdp_nx=vdp_nx, four_tank_nx=ft_nx, vdp_runs=vdp_rep, four_tank_runs=ft_rep,
                   published_excluded=PUBLISHED_EXCLUDED)


def _row(rows, table, condition, model, region):
    for r in rows:
        if (r["table"], r["condition"], r["model"], r["region"]) == (table, condition, model,
                                                                     region):
            return r
    return dict(mean=math.nan, std=math.nan)


def data_size(ctx):
    """Error against training-set size and collocation points (figs. 30 and 36)."""
    from ..plotting import plot_error_vs_size

    specs = [
        dict(plant="vdp-forced", table="fig. 30", esn=_with_n(VDP_FORCED_ESN, ctx.pick(100, 100, 20)),
             nts=ctx.pick([200, 300, 400, 500, 600, 800], [200, 400, 800], [100, 200]),
             nfs=ctx.pick([1000, 1500, 2000], [1000, 2000], [200]),
             n_test=ctx.pick(2100, 2100, 200), n_res=ctx.pick(6, 2, 1)),
        dict(plant="four-tank", table="fig. 36", esn=_with_n(FOUR_TANK_ESN, ctx.pick(400, 100, 20)),
             nts=ctx.pick([250, 300, 350, 400, 450, 500], [250, 500], [100, 200]),
             nfs=ctx.pick([2000, 3000], [2000], [200]),
             n_test=ctx.pick(4000, 2000, 200), n_res=ctx.pick(5, 2, 1)),
    ]
    tasks = []
    for s in specs:
        for nt in s["nts"]:
            conds = [dict(table=s["table"], condition=f"Nt={nt} Nf={nf}", n_colloc=nf,
                          models=_models(ctx, *SWEEP_MODELS)) for nf in s["nfs"]]
            sizes = dict(n_train=nt, n_colloc=max(s["nfs"]), n_test=s["n_test"], washout=50)
            for k in range(s["n_res"]):
                tasks.append(_task(ctx, s["plant"], s["esn"], sizes, conds, ctx.seed + k, ctx.seed))
    records, _, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "data-size",
                                              ctx.progress))
    rows = summarize(records, PUBLISHED)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, s in zip(axes, specs):
        nf0 = s["nfs"][0]
        res = {}
        for model in ("ESN", PHYSICS_ALONE):
            rr = [_row(rows, s["table"], f"Nt={nt} Nf={nf0}", model, "test") for nt in s["nts"]]
            res[model] = ([r["mean"] for r in rr], [r["std"] for r in rr])
        for model in SWEEP_MODELS[1:]:
            for nf in s["nfs"]:
                rr = [_row(rows, s["table"], f"Nt={nt} Nf={nf}", model, "test")
                      for nt in s["nts"]]
                res[f"{model}, N_f={nf}"] = ([r["mean"] for r in rr], [r["std"] for r in rr])
        plot_error_vs_size(s["nts"], res, xlabel="training steps $N_t$",
                           ylabel=_mse_label(rows, s["table"]),
                           title=f"{'forced Van der Pol' if s['plant'] == 'vdp-forced' else 'four-tank'}"
                                 f" ({s['table']})", ax=ax)
    fig.tight_layout()
    notes = [
        "training on the first N_t steps, collocation on the next N_f steps, test on a fixed "
        "window after the largest N_f (Van der Pol 2100 steps, four-tank 4000 steps in the "
        "full profile), so that all N_f share one test window; the ESN does not depend on N_f "
        "and is repeated per N_f.",
        "reservoir seeds vary (--seed + k), the input signal is fixed (data seed --seed), as "
        "in the dissertation; its N_t grid for fig. 30 is not stated (chosen here).",
        "the dissertation published these as plots only: no published column. The physics "
        "alone is zero on both plants (their data are made by the same Euler steps), so it "
        "does not show on the logarithmic plot.",
    ]
    return _result(ctx, "data-size", records, searches, notes,
                   {"fig30_fig36_error_vs_training_size.png": fig}, rows, specs=specs)


def mu_robustness(ctx):
    """Wrong mu in the physics loss only (fig. 31); data keep mu = 1."""
    from ..plotting import plot_error_vs_size

    mus = ctx.pick([0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2], [0.9, 1.0, 1.1], [0.9, 1.1])
    esn = _with_n(VDP_FORCED_ESN, ctx.pick(200, 200, 20))
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 200), n_test=ctx.pick(3000, 3000, 200),
                 washout=50)
    n_res = ctx.pick(5, 1, 1)
    conds = [dict(table="fig. 31", condition=f"mu={mu:g}", residual_params={"mu": mu}, total=True,
                  models=_models(ctx, *SWEEP_MODELS)) for mu in mus]
    tasks = [_task(ctx, "vdp-forced", esn, sizes, conds, ctx.seed + k, ctx.seed)
             for k in range(n_res)]
    records, _, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "mu-robustness",
                                              ctx.progress))
    rows = summarize(records, PUBLISHED)
    res, base = {}, {}
    for model in (PHYSICS_ALONE,) + SWEEP_MODELS[1:]:
        rr = [_row(rows, "fig. 31", f"mu={mu:g}", model, "total") for mu in mus]
        res[f"{model}, total"] = ([r["mean"] for r in rr], [r["std"] for r in rr])
    for region in ("colloc", "test"):
        rr = [_row(rows, "fig. 31", f"mu={mu:g}", "PI-ESN-a", region) for mu in mus]
        res[f"PI-ESN-a, {region}"] = ([r["mean"] for r in rr], [r["std"] for r in rr])
        base[f"ESN, {region}"] = _row(rows, "fig. 31", f"mu={mus[0]:g}", "ESN", region)["mean"]
    fig = plot_error_vs_size(mus, res, baselines=base, xlabel=r"$\mu$ in the physics loss",
                             ylabel=f"MSE [{rows[0]['unit']}]" if rows else "MSE",
                             title="forced Van der Pol, robustness to mu (fig. 31)")
    notes = [
        "data simulated with mu = 1; only the physics (the physics loss, and the physics alone "
        "row) uses the perturbed mu. total = collocation + test steps. Settings of fig. 29 "
        "(N_x 200).",
        "the dissertation published a plot only: PI-ESN-a beats the ESN for mu in [0.95, 1.1].",
    ]
    return _result(ctx, "mu-robustness", records, searches, notes,
                   {"fig31_mu_robustness.png": fig}, rows, esn_params=esn, sizes=sizes, mus=mus,
                   n_reservoirs=n_res)
