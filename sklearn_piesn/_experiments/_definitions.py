"""The dissertation's experiments (chapter 5), one function each.

Every experiment function takes a :class:`Context` and returns an
:class:`~sklearn_piesn._experiments._core.ExperimentResult`.  Sizes and numbers
of runs come from :meth:`Context.pick`, which chooses between the full
(dissertation) setting, ``--quick`` and the test-only ``tiny`` profile.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from ._core import ExperimentResult, run_tasks, summarize
from ._published import PUBLISHED, PUBLISHED_EXCLUDED
from ._runs import run_one
from ._runtime import gekko_available, gekko_simulate, median_time

PROFILES = ("full", "quick", "tiny")


@dataclass
class Context:
    """How to run: profile, base seed, parallelism, search and progress."""

    profile: str = "full"
    seed: int = 0
    n_jobs: int = 1
    search: bool = False
    progress: bool = True
    debug: bool = False

    def pick(self, full, quick, tiny=None):
        """The value for the current profile (``tiny`` defaults to ``quick``)."""
        if self.profile == "full":
            return full
        if self.profile == "quick" or tiny is None:
            return quick
        return tiny

    @property
    def pi_extra(self):
        """Estimator settings that only the tiny (test) profile changes."""
        return {"max_iter": 3} if self.profile == "tiny" else {}


# --------------------------------------------------------------- settings
#: PI-ESN with fixed weights lambda_data = lambda_phy = 1 (table 3).
PI_ESN = dict(loss_weighting="fixed", lambda_data=1.0, lambda_physics=1.0)
#: PI-ESN-a, self-adaptive weights started at s = [1, 1] (table 3).
PI_ESN_A = dict(loss_weighting="adaptive", s_init=(1.0, 1.0))

VDP_UNFORCED_ESN = dict(n_reservoir=50, spectral_radius=0.4, leak_rate=1.0, input_scaling=0.0,
                        feedback_scaling=0.15, bias_scaling=0.0, ridge=1e-5)
VDP_FORCED_ESN = dict(n_reservoir=200, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                      feedback_scaling=1.0, bias_scaling=0.0, ridge=1e-4)
FOUR_TANK_ESN = dict(n_reservoir=400, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                     feedback_scaling=0.2, bias_scaling=0.0, ridge=1e-5)
ESP_ESN = dict(n_reservoir=300, spectral_radius=0.8, leak_rate=0.15, input_scaling=0.1,
               feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599)

COMMON_NOTES = [
    "MSE over all outputs and steps of the region, in physical units, of a free run started "
    "at the end of the training data; mean and sample std (ddof=1) over random reservoirs.",
    "ESN and PI models of one run share the reservoir and the scaling (same random_state "
    "and ranges); the PI readout starts from its physics teacher-forced pretraining when "
    "that free run strays less from the physics-solved collocation trajectory than the "
    "ESN's ridge readout does, else from the ridge readout.",
    "excluded = runs whose fit or free run failed or gave non-finite outputs; they are "
    "counted, never silently dropped. reduction = 100 (1 - MSE_PI / MSE_ESN) of the means "
    "(the dissertation prints it with a minus sign).",
    "scaling (eq. 28): inputs by the input signal's bounds and outputs by the plant's "
    "operating envelope (data.input_range, data.output_range: constant-input responses over "
    "the input box), for ESN and PI models alike; min-max over the few input levels that "
    "800 training steps visit maps the rest of the operating range far outside [0, 1].",
    "physics loss: explicit-Euler residual (eq. 29) with the package's default optimizer "
    "and residual normalisation (the dissertation used Adam or L-BFGS).",
]


def _with_n(params, n):
    return dict(params, n_reservoir=n)


def _task(ctx, plant, esn, sizes, conditions, seed, data_seed, keep=False):
    return dict(plant=plant, esn_params=esn, conditions=conditions, seed=int(seed),
                data_seed=int(data_seed), keep=keep, search=ctx.search,
                quick=ctx.profile != "full", debug=ctx.debug, **sizes)


def _models(ctx, *names, unforced=False):
    pi = dict(PI_ESN, lambda_physics=0.01) if unforced else PI_ESN
    table = {"ESN": None, "PI-ESN": dict(pi, **ctx.pi_extra),
             "PI-ESN-a": dict(PI_ESN_A, **ctx.pi_extra)}
    return [(n, table[n]) for n in names]


def _collect(results):
    records, kept, searches = [], [], []
    for r in results:
        records.extend(r["records"])
        if r["kept"]:
            kept.append(r["kept"])
        if r.get("search"):
            searches.append(r["search"])
    return records, kept, searches


def _settings(ctx, **kw):
    return dict(profile=ctx.profile, seed=ctx.seed, search=ctx.search, n_jobs=ctx.n_jobs, **kw)


def _search_notes(ctx, searches):
    if not ctx.search:
        return ["hyperparameters: the dissertation's (see settings); --search reruns a grid "
                "search of delta_in, delta_fb, gamma per run instead."]
    scores = [s["best_score"] for s in searches]
    return [f"--search: grid search of delta_in, delta_fb, gamma per run on a contiguous "
            f"fit/validation split ({searches[0]['n_candidates'] if searches else 0} "
            f"candidates; validation R^2 of the free run {min(scores):.3f}..{max(scores):.3f})."
            if scores else "--search: no search was run."]


def _prediction_figure(kept, title, models):
    from ..plotting import plot_prediction

    d = kept["data"]
    nt, nf = d["n_train"], d["n_colloc"]
    t = d["t"][nt:]
    preds = {m: kept["pred"].get(m) for m in models}
    fig = plot_prediction(
        t, d["Y"][nt:], preds, boundaries=[d["t"][nt + nf]],
        output_names=list(d["state_names"]), output_units=list(d["state_units"]), title=title,
    )
    return fig


def _history_figure(kept, model, title):
    from ..plotting import plot_training_history

    h = kept["history"].get(model)
    if not h:
        return None
    return plot_training_history(h, title=title)


# ------------------------------------------------------------ experiments
def _runs_with_figures(ctx, plant, esn, sizes, cond, n_res, figures):
    """Run ``n_res`` reservoirs of one condition on the ``--seed`` data set.

    ``figures`` is ``(prediction file, title, models, history file, history
    model, history title)``; both figures show the first run.
    """
    tasks = [_task(ctx, plant, esn, sizes, [cond], ctx.seed + k, ctx.seed, keep=k == 0)
             for k in range(n_res)]
    records, kept, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, plant, ctx.progress))
    figs = {}
    if kept:
        pred_file, title, models, hist_file, hist_model, hist_title = figures
        figs[pred_file] = _prediction_figure(kept[0], title, models)
        h = _history_figure(kept[0], hist_model, hist_title)
        if h is not None:
            figs[hist_file] = h
    return records, kept, searches, figs


def vdp_unforced(ctx):
    """Unforced Van der Pol (sec. 5.1.1, fig. 23): ESN against PI-ESN."""
    esn = dict(VDP_UNFORCED_ESN)
    sizes = dict(n_train=90, n_colloc=ctx.pick(1000, 1000, 200), n_test=ctx.pick(1000, 1000, 200),
                 washout=5)
    n_res = ctx.pick(10, 3, 1)
    cond = dict(table="fig. 23", condition="Nx=50",
                models=_models(ctx, "ESN", "PI-ESN", unforced=True))
    records, kept, searches, figs = _runs_with_figures(
        ctx, "vdp-unforced", esn, sizes, cond, n_res,
        ("fig23_prediction.png", "Unforced Van der Pol: ESN vs PI-ESN (fig. 23)",
         ["ESN", "PI-ESN"], "fig22_training.png", "PI-ESN", "PI-ESN training (fig. 22)"))
    notes = COMMON_NOTES + [
        "u = 0 (the plant's single input held at zero) and input_scaling = 0: no input weights.",
        "PI-ESN with fixed weights lambda_data = 1, lambda_phy = 0.01 as in the dissertation.",
        f"test region: the {sizes['n_test']} steps after the {sizes['n_colloc']} collocation "
        "steps (the dissertation does not state its test length). The published figures are "
        "one run; measured ones are over several reservoirs on the same data.",
    ] + _search_notes(ctx, searches)
    return ExperimentResult("vdp-unforced", summarize(records, PUBLISHED), records,
                            _settings(ctx, esn_params=esn, sizes=sizes, n_reservoirs=n_res),
                            notes, figs)


def vdp_forced(ctx):
    """Forced Van der Pol (sec. 5.1.2): fig. 29 (N_x 200) and table 3 (N_x 100)."""
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 300), n_test=ctx.pick(3000, 3000, 300),
                 washout=50)
    nx29, nx3 = ctx.pick(200, 200, 30), ctx.pick(100, 100, 20)
    n29, n3 = ctx.pick(5, 1, 1), ctx.pick(5, 2, 1)
    esn29, esn3 = _with_n(VDP_FORCED_ESN, nx29), _with_n(VDP_FORCED_ESN, nx3)
    c29 = dict(table="fig. 29", condition=f"Nx={nx29}", models=_models(ctx, "ESN", "PI-ESN-a"))
    c3 = dict(table="table 3", condition=f"Nx={nx3}",
              models=_models(ctx, "ESN", "PI-ESN", "PI-ESN-a"))
    tasks = [_task(ctx, "vdp-forced", esn29, sizes, [c29], ctx.seed + k, ctx.seed, keep=k == 0)
             for k in range(n29)]
    # table 3: "five different randomly generated ESNs and input values"
    tasks += [_task(ctx, "vdp-forced", esn3, sizes, [c3], ctx.seed + k, ctx.seed + k)
              for k in range(n3)]
    records, kept, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "vdp-forced",
                                                 ctx.progress))
    figs = {}
    if kept:
        figs["fig29_prediction.png"] = _prediction_figure(
            kept[0], "Forced Van der Pol: ESN vs PI-ESN-a (fig. 29)", ["ESN", "PI-ESN-a"])
        h = _history_figure(kept[0], "PI-ESN-a", "PI-ESN-a training (fig. 28)")
        if h is not None:
            figs["fig28_training.png"] = h
    notes = COMMON_NOTES + [
        "delta_in = 0.1, delta_b = 0 (table 2), delta_fb = 1 and gamma = 1e-4: table 2 lost the "
        "exponent of gamma and the 500/300 validation split cannot choose the scalings (its 800 "
        "steps visit one or two input levels; every gamma of the dissertation's grid gives a "
        "negative validation R^2). delta_fb = 1, gamma = 1e-4 came from a study of ESNs "
        "trained on the true trajectories of data seeds 0-3 (the best free runs of a "
        "delta_fb x delta_in x gamma grid); with delta_fb = 0.1, gamma = 1e-2 the PI models "
        "gain little (5.7% over 10 runs). Table 3 searched the scalings per run: use --search "
        "for that.",
        "fig. 29: several reservoirs on the dissertation's data set (data seed = --seed); "
        "table 3: run k uses reservoir seed and input seed --seed + k.",
    ] + _search_notes(ctx, searches)
    settings = _settings(ctx, esn_params_fig29=esn29, esn_params_table3=esn3, sizes=sizes,
                         n_reservoirs_fig29=n29, n_runs_table3=n3)
    return ExperimentResult("vdp-forced", summarize(records, PUBLISHED), records, settings,
                            notes, figs)


def _size_sweep(ctx, plant, table, esn, sizes, nxs, n_res, n_inputs):
    tasks = []
    for nx in nxs:
        cond = dict(table=table, condition=f"Nx={nx}", models=_models(ctx, "ESN", "PI-ESN-a"))
        for k in range(n_res):
            for j in range(n_inputs):
                tasks.append(_task(ctx, plant, _with_n(esn, nx), sizes, [cond], ctx.seed + k,
                                   ctx.seed + j))
    return tasks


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
        for model in ("ESN", "PI-ESN-a"):
            m = [_row(rows, table, f"Nx={nx}", model, "test") for nx in nxs]
            res[model] = ([r["mean"] for r in m], [r["std"] for r in m])
        plot_error_vs_size(nxs, res, xlabel="reservoir size $N_x$", ylabel="test MSE",
                           title=name, ax=ax)
    fig.tight_layout()
    notes = COMMON_NOTES + [
        f"table 4: {vdp_rep[0]} reservoirs x {vdp_rep[1]} input signals per N_x "
        f"(dissertation: 5 x 6 = 30, of which 22 of 120 runs excluded); table 6: "
        f"{ft_rep[0]} x {ft_rep[1]} per N_x (dissertation 5 x 4 = 20, 6 of 60 excluded); "
        f"four-tank test length {ft_sizes['n_test']} steps.",
        "settings of fig. 29 (Van der Pol) and fig. 35 (four-tank) except N_x.",
    ] + _search_notes(ctx, searches)
    settings = _settings(ctx, vdp_esn=VDP_FORCED_ESN, four_tank_esn=FOUR_TANK_ESN,
                         vdp_sizes=vdp_sizes, four_tank_sizes=ft_sizes, vdp_nx=vdp_nx,
                         four_tank_nx=ft_nx, vdp_runs=vdp_rep, four_tank_runs=ft_rep,
                         published_excluded=PUBLISHED_EXCLUDED)
    return ExperimentResult("reservoir-size", rows, records, settings, notes,
                            {"table4_table6_error_vs_nx.png": fig})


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
                          models=_models(ctx, "ESN", "PI-ESN-a")) for nf in s["nfs"]]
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
        esn_rows = [_row(rows, s["table"], f"Nt={nt} Nf={nf0}", "ESN", "test") for nt in s["nts"]]
        res = {"ESN": ([r["mean"] for r in esn_rows], [r["std"] for r in esn_rows])}
        for nf in s["nfs"]:
            rr = [_row(rows, s["table"], f"Nt={nt} Nf={nf}", "PI-ESN-a", "test") for nt in s["nts"]]
            res[f"PI-ESN-a, N_f={nf}"] = ([r["mean"] for r in rr], [r["std"] for r in rr])
        plot_error_vs_size(s["nts"], res, xlabel="training steps $N_t$", ylabel="test MSE",
                           title=f"{'forced Van der Pol' if s['plant'] == 'vdp-forced' else 'four-tank'}"
                                 f" ({s['table']})", ax=ax)
    fig.tight_layout()
    notes = COMMON_NOTES + [
        "training on the first N_t steps, collocation on the next N_f steps, test on a fixed "
        "window after the largest N_f (Van der Pol 2100 steps, four-tank 4000 steps in the "
        "full profile), so that all N_f share one test window; the ESN does not depend on N_f "
        "and is repeated per N_f.",
        "reservoir seeds vary (--seed + k), the input signal is fixed (data seed --seed), as "
        "in the dissertation; its N_t grid for fig. 30 is not stated (chosen here).",
        "the dissertation published these as plots only: no published column.",
    ] + _search_notes(ctx, searches)
    settings = _settings(ctx, specs=specs)
    return ExperimentResult("data-size", rows, records, settings, notes,
                            {"fig30_fig36_error_vs_training_size.png": fig})


def mu_robustness(ctx):
    """Wrong mu in the physics loss only (fig. 31); data keep mu = 1."""
    from ..plotting import plot_error_vs_size

    mus = ctx.pick([0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2], [0.9, 1.0, 1.1], [0.9, 1.1])
    esn = _with_n(VDP_FORCED_ESN, ctx.pick(200, 200, 20))
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 200), n_test=ctx.pick(3000, 3000, 200),
                 washout=50)
    n_res = ctx.pick(5, 1, 1)
    conds = [dict(table="fig. 31", condition=f"mu={mu:g}", residual_params={"mu": mu}, total=True,
                  models=_models(ctx, "ESN", "PI-ESN-a")) for mu in mus]
    tasks = [_task(ctx, "vdp-forced", esn, sizes, conds, ctx.seed + k, ctx.seed)
             for k in range(n_res)]
    records, _, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "mu-robustness",
                                              ctx.progress))
    rows = summarize(records, PUBLISHED)
    res, base = {}, {}
    for region in ("colloc", "test", "total"):
        rr = [_row(rows, "fig. 31", f"mu={mu:g}", "PI-ESN-a", region) for mu in mus]
        res[f"PI-ESN-a {region}"] = ([r["mean"] for r in rr], [r["std"] for r in rr])
        e = _row(rows, "fig. 31", f"mu={mus[0]:g}", "ESN", region)
        if region != "total":
            base[f"ESN {region}"] = e["mean"]
    fig = plot_error_vs_size(mus, res, baselines=base, xlabel=r"$\mu$ in the physics loss",
                             ylabel="MSE", title="forced Van der Pol, robustness to mu (fig. 31)")
    notes = COMMON_NOTES + [
        "data simulated with mu = 1; only the physics loss uses the perturbed mu. total = "
        "collocation + test steps. Settings of fig. 29 (N_x 200).",
        "the dissertation published a plot only: PI-ESN-a beats the ESN for mu in [0.95, 1.1].",
    ] + _search_notes(ctx, searches)
    return ExperimentResult("mu-robustness", rows, records,
                            _settings(ctx, esn_params=esn, sizes=sizes, mus=mus, n_reservoirs=n_res),
                            notes, {"fig31_mu_robustness.png": fig})


def four_tank(ctx):
    """Four-tank process from 800 samples (sec. 5.2.2, fig. 35)."""
    esn = _with_n(FOUR_TANK_ESN, ctx.pick(400, 400, 30))
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 300), n_test=ctx.pick(2000, 2000, 300),
                 washout=50)
    n_res = ctx.pick(5, 1, 1)
    cond = dict(table="fig. 35", condition=f"Nx={esn['n_reservoir']}", models=_models(ctx, "ESN", "PI-ESN-a"))
    records, kept, searches, figs = _runs_with_figures(
        ctx, "four-tank", esn, sizes, cond, n_res,
        ("fig35_prediction.png", "Four-tank: ESN vs PI-ESN-a (fig. 35)", ["ESN", "PI-ESN-a"],
         "fig34_training.png", "PI-ESN-a", "PI-ESN-a training (fig. 34)"))
    notes = COMMON_NOTES + [
        "four-tank with a2 = a4 = 0.071 cm^2 and k1, k2 = 3.33, 3.35 (the dissertation lost "
        "k; Johansson's minimum-phase values). Published figures are one run.",
    ] + _search_notes(ctx, searches)
    return ExperimentResult("four-tank", summarize(records, PUBLISHED), records,
                            _settings(ctx, esn_params=esn, sizes=sizes, n_reservoirs=n_res),
                            notes, figs)


def esp(ctx):
    """ESP-lifted well, a DAE (sec. 5.3.2, fig. 41), and the runtime comparison."""
    esn = _with_n(ESP_ESN, ctx.pick(300, 300, 30))
    sizes = dict(n_train=ctx.pick(6000, 6000, 1000), n_colloc=ctx.pick(2000, 2000, 300),
                 n_test=ctx.pick(4000, 4000, 500), washout=50)
    n_res = ctx.pick(3, 1, 1)
    cond = dict(table="fig. 41", condition=f"Nx={esn['n_reservoir']}", models=_models(ctx, "ESN", "PI-ESN-a"))
    records, kept, searches, figs = _runs_with_figures(
        ctx, "esp", esn, sizes, cond, n_res,
        ("fig41_prediction.png", "ESP: ESN vs PI-ESN-a (fig. 41)", ["ESN", "PI-ESN-a"],
         "fig40_training.png", "PI-ESN-a", "PI-ESN-a training (fig. 40)"))
    rows = summarize(records, PUBLISHED)
    extra = {}
    notes = COMMON_NOTES + [
        "ESP MSE on min-max scaled outputs (each output divided by its training range), as "
        "the dissertation evidently did: raw pressures in Pa would give MSE ~1e10.",
        "ESP parameters with the corrected typos (L2 = 1200 m, PI = 2.32e-9, p_bh(0) = 70e5 Pa);"
        " data from the plant's accurate integrator (LSODA), not Gekko.",
    ] + _search_notes(ctx, searches)
    if kept:
        k0 = kept[0]
        ests = k0.get("estimators", {})
        label = "PI-ESN-a" if "PI-ESN-a" in ests else "ESN"
        if label in ests:  # the PI-ESN-a, or the plain ESN (same cost) if its fit failed
            rt_rows, extra["runtime"] = _esp_runtime(ctx, k0, ests[label], label)
            rows += rt_rows
            notes.append(extra["runtime"]["note"])
    return ExperimentResult("esp", rows, records,
                            _settings(ctx, esn_params=esn, sizes=sizes, n_reservoirs=n_res),
                            notes, figs, extra)


def _esp_runtime(ctx, kept, est, label="PI-ESN-a"):
    """Time the network's free run over the test inputs against DAE solvers."""
    from ..systems import ElectricSubmersiblePump

    d = kept["data"]
    start = d["n_train"] + d["n_colloc"]
    U, Y, dt = d["U"], d["Y"], d["dt"]
    U_test, y0 = U[start:], Y[start]
    w = est.washout
    repeats = ctx.pick(5, 3, 1)
    plant = ElectricSubmersiblePump()
    timings = {}
    t_net, s_net, _ = median_time(
        lambda: est.predict(U_test, U_past=U[start - w:start], Y_past=Y[start - w:start]), repeats)
    timings[f"{label} free run"] = (t_net, s_net, repeats)
    for method in ("Radau", "LSODA"):
        t, s, _ = median_time(lambda: plant.simulate(U_test, y0, dt, method=method), repeats)
        timings[f"scipy {method}"] = (t, s, repeats)
    gekko_msg = "Gekko not installed (pip install 'sklearn-piesn[gekko]'): not timed."
    if gekko_available():
        try:
            t, s, Yg = median_time(lambda: gekko_simulate(plant, U_test, y0, dt), 1)
            ref = plant.simulate(U_test, y0, dt, method="Radau")
            dev = float(np.max(np.abs(Yg - ref) / (ref.max(0) - ref.min(0) + 1e-30)))
            timings["Gekko"] = (t, s, 1)
            gekko_msg = f"Gekko (local, IMODE 4): max deviation from Radau {dev:.2e} of range."
        except Exception as exc:  # pragma: no cover - depends on gekko's solver binaries
            gekko_msg = f"Gekko failed: {type(exc).__name__}: {exc}"
    if "Gekko" not in timings:  # keep the published row visible
        timings["Gekko"] = (math.nan, math.nan, 0)
    rows = []
    for name, (t, s, n) in timings.items():
        rows.append(dict(table="runtime", condition="ESP", model=name, region="seconds", mean=t,
                         std=s, n_runs=n, n_excluded=0,
                         published=PUBLISHED.get(("runtime", "ESP", name, "seconds"), math.nan),
                         reduction_pct=math.nan, published_reduction_pct=math.nan))
    for name, (t, s, n) in timings.items():
        if name.endswith("free run"):
            continue
        rows.append(dict(table="runtime", condition="ESP", model=name, region="speed-up",
                         mean=t / t_net, std=math.nan, n_runs=n, n_excluded=0,
                         published=PUBLISHED.get(("runtime", "ESP", name, "speed-up"), math.nan),
                         reduction_pct=math.nan, published_reduction_pct=math.nan))
    note = (f"runtime: {len(U_test)} test steps ({len(U_test) * dt:g} s of plant time); the "
            f"network free-runs after a {w}-step measured history, the solvers start from the "
            f"measured state; median of {repeats} in this process; speed-up = solver time / "
            f"network time. {gekko_msg} Published: PI-ESN 3.9 s vs Gekko 98.5 s (i7-9750H).")
    return rows, dict(note=note, timings={k: list(v) for k, v in timings.items()},
                      n_steps=len(U_test))


EXPERIMENTS = {
    "vdp-unforced": vdp_unforced,
    "vdp-forced": vdp_forced,
    "reservoir-size": reservoir_size,
    "data-size": data_size,
    "mu-robustness": mu_robustness,
    "four-tank": four_tank,
    "esp": esp,
}


def run_experiment(name, ctx):
    """Run one experiment by name and time it.

    Parameters
    ----------
    name : str
        A key of :data:`EXPERIMENTS`.
    ctx : Context

    Returns
    -------
    ExperimentResult
    """
    if ctx.profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {ctx.profile!r}.")
    if name not in EXPERIMENTS:
        raise KeyError(name)
    t0 = time.perf_counter()
    result = EXPERIMENTS[name](ctx)
    result.wall_time = time.perf_counter() - t0
    return result
