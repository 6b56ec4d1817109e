"""The dissertation's experiments (chapter 5), one function each.

Every experiment function takes a :class:`Context` and returns an
:class:`~sklearn_piesn._experiments._core.ExperimentResult`.  Sizes and numbers
of runs come from :meth:`Context.pick`, which chooses between the full
(dissertation) setting, ``--quick`` and the test-only ``tiny`` profile.
"""

from dataclasses import dataclass

from ._core import ExperimentResult, base_model, run_tasks, summarize
from ._published import PUBLISHED
from ._runs import run_one
from ._settings import ESP_ESN, FOUR_TANK_ESN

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
        """Algorithm 1's settings that only the tiny (test) profile changes."""
        return {"max_iter": 3} if self.profile == "tiny" else {}


# --------------------------------------------------------------- settings
#: PI-ESN with fixed weights lambda_data = lambda_phy = 1 (table 3).
PI_ESN = dict(loss_weighting="fixed", lambda_data=1.0, lambda_physics=1.0)
#: PI-ESN-a, self-adaptive weights started at s = [1, 1] (table 3).
PI_ESN_A = dict(loss_weighting="adaptive", s_init=(1.0, 1.0))
#: Algorithm 1 as published (PhysicsLossESNRegressor): the ESN's ridge readout
#: as the start, then the dissertation's optimizer (L-BFGS in sec. 5.1.2.2,
#: "similarly" for the four-tank and the ESP; Adam with learning rate 1e-5 in
#: sec. 5.1.1.2).
ALGORITHM_1 = {
    "L-BFGS": dict(estimator="algorithm-1", pretraining="ridge", optimizer="lbfgs",
                   learning_rate=1.0),
    "Adam": dict(estimator="algorithm-1", pretraining="ridge", optimizer="adam",
                 learning_rate=1e-5),
}


def algorithm_1(model, optimizer="L-BFGS"):
    """The row name of ``model`` trained by Algorithm 1 with ``optimizer``."""
    return f"{model}, Alg. 1 ({optimizer})"


VDP_UNFORCED_ESN = dict(n_reservoir=50, spectral_radius=0.4, leak_rate=1.0, input_scaling=0.0,
                        feedback_scaling=0.15, bias_scaling=0.0, ridge=1e-5)
VDP_FORCED_ESN = dict(n_reservoir=200, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                      feedback_scaling=1.0, bias_scaling=0.0, ridge=1e-4)

COMMON_NOTES = [
    "how to read: MSE = mean squared error over all outputs and steps of a region, in the "
    "unit of the table heading; Nx = the reservoir's size (n_reservoir); measured = this "
    "package's result, published = the dissertation's. Every model predicts in one free run: it starts at the end "
    "of the training data and feeds back its own predictions, with no measured output after "
    "that. colloc = the steps right after the training data (the physics-informed models are "
    "given their inputs, never their outputs); test = the steps after those.",
    "models: physics alone = the plant model the physics-informed models are given, stepped "
    "by explicit Euler at the data's time step (the scheme of their physics loss) from the "
    "last training row, with no network: the error floor of that physics (zero where the "
    "data were made by the same Euler steps). ESN = the network's readout by ridge "
    "regression on the training data. PI-ESN and PI-ESN-a = the package's default training "
    "(PhysicsInformedESNRegressor), one model under the two published names: readouts "
    "fitted to the trajectory the physics gives over the colloc inputs with several "
    "weights, one kept only if it beats the ESN on the held-out end of the training data "
    "and stays in the plant's envelope, with no refinement after it (so the loss weighting, "
    "fixed as in eq. 31 or self-adaptive as in eq. 37, has nothing to act on). "
    "'..., Alg. 1 (L-BFGS)' or '(Adam)' = the dissertation's Algorithm 1 "
    "(PhysicsLossESNRegressor): start from the ESN's readout (pretraining='ridge') and "
    "refine it with the dissertation's optimizer and that row's loss weighting. hybrid = "
    "HybridESNRegressor: the same physics steps every prediction and the network learns only "
    "what it misses; its fit compares the ESN, the physics alone and the hybrids on held-out "
    "stretches of the training data and keeps the simplest model the data support (with "
    "exact physics, a correction that is zero to rounding).",
    "published = the dissertation's number for the model of that name; the default and the "
    "Algorithm 1 row are both compared with it. reduction vs ESN = 100 (1 - MSE / MSE of the "
    "ESN), of the means: positive when the model beats the ESN (the dissertation prints it "
    "with a minus sign).",
    "runs = random reservoirs (and input signals where stated); measured = their mean, std "
    "= sample standard deviation (ddof=1). excl. = runs whose fit or free run failed or gave "
    "non-finite outputs: counted, never dropped silently. All models of a run share the "
    "reservoir and the input/output scaling (min-max, eq. 28, by the input signal's bounds "
    "and the plant's operating envelope, not by the few levels 800 training steps visit).",
]


def _with_n(params, n):
    return dict(params, n_reservoir=n)


def _task(ctx, plant, esn, sizes, conditions, seed, data_seed, keep=False):
    return dict(plant=plant, esn_params=esn, conditions=conditions, seed=int(seed),
                data_seed=int(data_seed), keep=keep, search=ctx.search,
                quick=ctx.profile != "full", debug=ctx.debug, **sizes)


def _models(ctx, *names, unforced=False):
    """``(name, estimator settings)`` of the named models (None: the plain ESN).

    "PI-ESN" and "PI-ESN-a" are the package's default training (their loss
    weightings act only in Algorithm 1); a name ``algorithm_1(model,
    optimizer)`` gives Algorithm 1 with ``model``'s loss weighting and the
    dissertation's ``optimizer``.
    """
    weighting = {"PI-ESN": dict(PI_ESN, lambda_physics=0.01) if unforced else PI_ESN,
                 "PI-ESN-a": PI_ESN_A}
    table = {"ESN": None, "PI-ESN": {}, "PI-ESN-a": {}, "hybrid": {"estimator": "hybrid"}}
    out = []
    for name in names:
        model = base_model(name)
        params = table[model]
        if name != model:
            params = dict(weighting[model], **ALGORITHM_1[name[name.index("(") + 1:-1]],
                          **ctx.pi_extra)
        out.append((name, params))
    return out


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


def _result(ctx, name, records, searches, notes, figures, rows=None, extra=None, **settings):
    """The :class:`ExperimentResult`: summary rows (unless given), the common notes first."""
    rows = summarize(records, PUBLISHED) if rows is None else rows
    return ExperimentResult(name, rows, records, _settings(ctx, **settings),
                            COMMON_NOTES + notes + _search_notes(ctx, searches)
                            + _range_notes(records), figures, extra or {})


#: What each recorded warning means, for the notes.
_WARNING_NOTES = {
    "left_output_range": "network free runs left the known output range by far "
                         "(OutputRangeWarning: an unstable feedback loop, counted in the MSE)",
    "physics_not_used": "physics-informed fits kept the plain ESN readout "
                        "(PhysicsNotUsedWarning: the physics did not earn its place on held-out "
                        "measurements)",
    "physics_mismatch": "physics-informed fits found that the physics explains the training "
                        "record poorly (PhysicsMismatchWarning)",
}


def _range_notes(records):
    """How many runs raised each of the estimators' recorded warnings, and in which models."""
    out = []
    for column, text in _WARNING_NOTES.items():
        runs = [r for r in records if column in r]
        hit = [r for r in runs if r[column]]
        if hit:
            models = sorted({r["model"] for r in hit})
            out.append(f"{len(hit)} of {len(runs)} {text}; models: {' | '.join(models)} "
                       f"(column {column} of runs.csv).")
    return out


def _search_notes(ctx, searches):
    if not ctx.search:
        return ["hyperparameters: the dissertation's (see settings); --search reruns a grid "
                "search of the input and feedback scalings, the ridge factor and the leak rate "
                "per run instead."]
    scores = [s["best_score"] for s in searches]
    if not scores:
        return ["--search: no search was run."]
    leaks = sorted({s["best_params"].get("leak_rate") for s in searches} - {None})
    return [f"--search: grid search of {', '.join(searches[0]['searched'])} per run on a "
            f"contiguous fit/validation split of the training data ({searches[0]['n_candidates']}"
            f" candidates; validation R^2 of the free run {min(scores):.3f}..{max(scores):.3f}; "
            f"leak rates chosen: {', '.join(f'{x:g}' for x in leaks) or '-'})."]


def _figures(kept, prediction, history):
    """The prediction and training figures of the first run.

    ``prediction`` is ``(file, title, models)``, ``history`` is ``(file,
    model, title)``; a model whose fit failed is left out.
    """
    from ..plotting import plot_prediction, plot_training_history

    if not kept:
        return {}
    k = kept[0]
    d = k["data"]
    nt, nf = d["n_train"], d["n_colloc"]
    file, title, models = prediction
    figs = {file: plot_prediction(
        d["t"][nt:], d["Y"][nt:], {m: k["pred"].get(m) for m in models},
        boundaries={"collocation | test": d["t"][nt + nf]},
        output_names=list(d["state_names"]), output_units=list(d["state_units"]),
        time_unit="s", title=title,
    )}
    file, model, title = history
    # a history of the start alone (no step run) has no curve to draw
    if len(k["history"].get(model, {}).get("iteration", ())) > 1:
        figs[file] = plot_training_history(k["history"][model], title=title)
    return figs


# ------------------------------------------------------------ experiments
def _runs_with_figures(ctx, plant, esn, sizes, cond, n_res, prediction, history):
    """Run ``n_res`` reservoirs of one condition on the ``--seed`` data set.

    ``prediction`` and ``history`` describe the figures of the first run
    (see :func:`_figures`).
    """
    tasks = [_task(ctx, plant, esn, sizes, [cond], ctx.seed + k, ctx.seed, keep=k == 0)
             for k in range(n_res)]
    records, kept, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, plant, ctx.progress))
    return records, kept, searches, _figures(kept, prediction, history)


def vdp_unforced(ctx):
    """Unforced Van der Pol (sec. 5.1.1, fig. 23): ESN against PI-ESN."""
    esn = dict(VDP_UNFORCED_ESN)
    sizes = dict(n_train=90, n_colloc=ctx.pick(1000, 1000, 200), n_test=ctx.pick(1000, 1000, 200),
                 washout=5)
    n_res = ctx.pick(10, 3, 1)
    models = ("ESN", "PI-ESN", algorithm_1("PI-ESN", "Adam"))
    cond = dict(table="fig. 23", condition="Nx=50", models=_models(ctx, *models, unforced=True))
    records, kept, searches, figs = _runs_with_figures(
        ctx, "vdp-unforced", esn, sizes, cond, n_res,
        ("fig23_prediction.png", "Unforced Van der Pol: ESN vs PI-ESN (fig. 23)",
         ["ESN", "PI-ESN"]),
        ("fig22_training.png", algorithm_1("PI-ESN", "Adam"),
         "PI-ESN, Algorithm 1 (Adam) training (fig. 22)"))
    notes = [
        "u = 0 (the plant's single input held at zero) and input_scaling = 0: no input weights.",
        "PI-ESN, Alg. 1 (Adam): fixed weights lambda_data = 1, lambda_phy = 0.01 as in the "
        "dissertation, and its learning rate 1e-5 (sec. 5.1.1.2), which moves the readout "
        "little in at most max_iter x inner_iter = 10 x 50 steps (the held-out end of the "
        "training data may stop it earlier; the dissertation does not state its number of "
        "epochs). The PI-ESN row is the package's default training, which has no loss "
        "weights.",
        f"test region: the {sizes['n_test']} steps after the {sizes['n_colloc']} collocation "
        "steps (the dissertation does not state its test length). The published figures are "
        "one run; measured ones are over several reservoirs on the same data.",
    ]
    return _result(ctx, "vdp-unforced", records, searches, notes, figs, esn_params=esn,
                   sizes=sizes, n_reservoirs=n_res)


def vdp_forced(ctx):
    """Forced Van der Pol (sec. 5.1.2): fig. 29 (N_x 200) and table 3 (N_x 100)."""
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 300), n_test=ctx.pick(3000, 3000, 300),
                 washout=50)
    nx29, nx3 = ctx.pick(200, 200, 30), ctx.pick(100, 100, 20)
    n29, n3 = ctx.pick(5, 1, 1), ctx.pick(5, 2, 1)
    esn29, esn3 = _with_n(VDP_FORCED_ESN, nx29), _with_n(VDP_FORCED_ESN, nx3)
    c29 = dict(table="fig. 29", condition=f"Nx={nx29}",
               models=_models(ctx, "ESN", "PI-ESN-a", algorithm_1("PI-ESN-a")))
    c3 = dict(table="table 3", condition=f"Nx={nx3}",
              models=_models(ctx, "ESN", "PI-ESN", "PI-ESN-a", algorithm_1("PI-ESN"),
                             algorithm_1("PI-ESN-a")))
    tasks = [_task(ctx, "vdp-forced", esn29, sizes, [c29], ctx.seed + k, ctx.seed, keep=k == 0)
             for k in range(n29)]
    # table 3: "five different randomly generated ESNs and input values"
    tasks += [_task(ctx, "vdp-forced", esn3, sizes, [c3], ctx.seed + k, ctx.seed + k)
              for k in range(n3)]
    records, kept, searches = _collect(run_tasks(run_one, tasks, ctx.n_jobs, "vdp-forced",
                                                 ctx.progress))
    figs = _figures(kept, ("fig29_prediction.png", "Forced Van der Pol: ESN vs PI-ESN-a (fig. 29)",
                           ["ESN", "PI-ESN-a"]),
                    ("fig28_training.png", algorithm_1("PI-ESN-a"),
                     "PI-ESN-a, Algorithm 1 (L-BFGS) training (fig. 28)"))
    notes = [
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
    ]
    return _result(ctx, "vdp-forced", records, searches, notes, figs, esn_params_fig29=esn29,
                   esn_params_table3=esn3, sizes=sizes, n_reservoirs_fig29=n29, n_runs_table3=n3)


#: The models of the sweeps and of the single-setting experiments: the package
#: default and Algorithm 1 beside the ESN, and the hybrid.
SWEEP_MODELS = ("ESN", "PI-ESN-a", algorithm_1("PI-ESN-a"), "hybrid")


def _one_setting(ctx, plant, name, esn, sizes, n_res, fig):
    """The sweep models on one setting published as fig. ``fig`` (training curves: ``fig - 1``)."""
    cond = dict(table=f"fig. {fig}", condition=f"Nx={esn['n_reservoir']}",
                models=_models(ctx, *SWEEP_MODELS))
    return _runs_with_figures(
        ctx, plant, esn, sizes, cond, n_res,
        (f"fig{fig}_prediction.png", f"{name}: ESN vs PI-ESN-a (fig. {fig})", ["ESN", "PI-ESN-a"]),
        (f"fig{fig - 1}_training.png", algorithm_1("PI-ESN-a"),
         f"PI-ESN-a, Algorithm 1 (L-BFGS) training (fig. {fig - 1})"))


def four_tank(ctx):
    """Four-tank process from 800 samples (sec. 5.2.2, fig. 35)."""
    esn = _with_n(FOUR_TANK_ESN, ctx.pick(400, 400, 30))
    sizes = dict(n_train=800, n_colloc=ctx.pick(2000, 2000, 300), n_test=ctx.pick(2000, 2000, 300),
                 washout=50)
    records, kept, searches, figs = _one_setting(ctx, "four-tank", "Four-tank", esn, sizes,
                                                 ctx.pick(5, 1, 1), 35)
    notes = [
        "four-tank with a2 = a4 = 0.071 cm^2 and k1, k2 = 3.33, 3.35 (the dissertation lost "
        "k; Johansson's minimum-phase values). Published figures are one run.",
    ]
    return _result(ctx, "four-tank", records, searches, notes, figs, esn_params=esn,
                   sizes=sizes, n_reservoirs=ctx.pick(5, 1, 1))


def esp(ctx):
    """ESP-lifted well, a DAE (sec. 5.3.2, fig. 41), and the runtime comparison."""
    esn = _with_n(ESP_ESN, ctx.pick(300, 300, 30))
    sizes = dict(n_train=ctx.pick(6000, 6000, 1000), n_colloc=ctx.pick(2000, 2000, 300),
                 n_test=ctx.pick(4000, 4000, 500), washout=50)
    n_res = ctx.pick(3, 1, 1)
    records, kept, searches, figs = _one_setting(ctx, "esp", "ESP", esn, sizes, n_res, 41)
    rows = summarize(records, PUBLISHED)
    extra = {}
    notes = [
        "ESP MSE on min-max scaled outputs (each output divided by its training range), as "
        "the dissertation evidently did: raw pressures in Pa would give MSE ~1e10.",
        "ESP parameters with the corrected typos (L2 = 1200 m, PI = 2.32e-9, p_bh(0) = 70e5 Pa);"
        " data from the plant's accurate integrator (LSODA), not Gekko; the physics alone "
        "(explicit Euler at dt = 0.01 s) therefore has a small error of its own.",
    ]
    if kept:
        k0 = kept[0]
        ests = k0.get("estimators", {})
        label = "PI-ESN-a" if "PI-ESN-a" in ests else "ESN"
        if label in ests:  # the PI-ESN-a, or the plain ESN (same cost) if its fit failed
            from ._runtime import esp_runtime

            runtime = esp_runtime(k0, ests[label], label, seed=ctx.seed,
                                  scenarios=ctx.pick((1, 100), (1, 20), (1, 2)),
                                  repeats=ctx.pick(5, 3, 1))
            rows += runtime.rows
            notes.append(runtime.note)
            extra["runtime"] = runtime.extra
    return _result(ctx, "esp", records, searches, notes, figs, rows, extra, esn_params=esn,
                   sizes=sizes, n_reservoirs=n_res)
