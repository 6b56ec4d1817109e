"""Shared machinery of the experiments: statistics, tables, files, progress, parallelism.

Nothing here knows about a particular plant.  An experiment produces a list of
per-run records (one per reservoir, model and condition) and a list of summary
rows; this module turns the records into the summary (mean, spread, number of
runs, excluded runs, reduction against the ESN), prints it beside the
dissertation's published numbers and writes CSV, JSON and PNG files.
"""

import contextlib
import csv
import json
import math
import os
import platform
import signal
import sys
import textwrap
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from ._settings import COUNTED_WARNINGS, PHYSICS_ALONE

#: The order in which models are shown (variants such as "PI-ESN-a, Alg. 1
#: (L-BFGS)" follow the model they are a variant of).
MODEL_ORDER = (PHYSICS_ALONE, "ESN", "PI-ESN", "PI-ESN-a")
#: The columns of ``summary.csv``.
SUMMARY_COLUMNS = ("table", "condition", "region", "model", "quantity", "unit", "mean", "std",
                   "n_runs", "n_excluded", "published", "reduction_pct",
                   "published_reduction_pct")
#: The order in which regions are shown.
REGION_ORDER = ("colloc", "test", "total")
#: Width the printed notes are wrapped at, as the verdict is.
NOTE_WIDTH = 100


def base_model(name):
    """The model a row's name is a variant of: ``"PI-ESN-a, Alg. 1 (L-BFGS)"`` -> ``"PI-ESN-a"``.

    The published numbers are keyed by the base name, so that the package's
    default training and the dissertation's Algorithm 1 are both compared with
    the number the dissertation printed for that model.
    """
    return name.split(",")[0].strip()


def _model_key(name):
    base = base_model(name)
    return (MODEL_ORDER.index(base) if base in MODEL_ORDER else len(MODEL_ORDER),
            name != base, name)


# --------------------------------------------------------------------- stats
def mean_std(values):
    """Mean and sample standard deviation (ddof=1).

    Non-finite values are not expected here (failed runs are excluded before);
    an empty input gives ``(nan, nan)`` and a single value ``(value, nan)``:
    one run has no sample spread, and a 0 would read as a measured one.

    Parameters
    ----------
    values : sequence of float

    Returns
    -------
    mean, std : float
    """
    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    std = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
    return float(np.mean(v)), std


def reduction_pct(reference, value):
    """Error reduction of ``value`` against ``reference`` in percent.

    ``100 * (1 - value / reference)``: positive when ``value`` is the smaller
    error (the dissertation prints the same number with a minus sign, as a
    change: 0.415 -> 0.032 is "(-92%)" there and 92.3 here).

    Parameters
    ----------
    reference, value : float or None

    Returns
    -------
    float
        NaN when either number is missing or the reference is not positive.
    """
    if reference is None or value is None:
        return math.nan
    reference, value = float(reference), float(value)
    if not (math.isfinite(reference) and math.isfinite(value)) or reference <= 0:
        return math.nan
    return 100.0 * (1.0 - value / reference)


def summarize(records, published=None, baseline="ESN"):
    """Aggregate per-run records into summary rows.

    Parameters
    ----------
    records : list of dict
        Each with keys ``table``, ``condition``, ``model``, ``run``, ``ok``
        (bool), one ``mse_<region>`` key per region and optionally ``unit``
        (of the MSE, e.g. ``"cm^2"``).  Records with ``ok=False`` are
        counted as excluded and left out of the statistics.
    published : dict, optional
        ``(table, condition, model, region) -> float``, the dissertation's
        values.  A variant ``"M, ..."`` of model ``M`` is compared with
        ``M``'s published value (:func:`base_model`).
    baseline : str, default="ESN"
        The model the reductions are computed against (same table, condition
        and region).

    Returns
    -------
    rows : list of dict
        Keys ``table, condition, model, region, quantity, unit, mean, std,
        n_runs, n_excluded, published, reduction_pct,
        published_reduction_pct``.  Conditions keep their first-seen order;
        models and regions follow :data:`MODEL_ORDER` and
        :data:`REGION_ORDER`.

    Examples
    --------
    >>> from sklearn_piesn._experiments import summarize
    >>> recs = [dict(table="t", condition="c", model=m, run=0, ok=True, mse_test=v)
    ...         for m, v in [("ESN", 2.0), ("PI-ESN-a", 0.5)]]
    >>> [round(r["reduction_pct"], 1) for r in summarize(recs) if r["model"] == "PI-ESN-a"]
    [75.0]
    """
    published = published or {}
    groups = {}
    for rec in records:
        key = (rec["table"], rec["condition"], rec["model"])
        groups.setdefault(key, []).append(rec)
    seen, units = {}, {}
    for rec in records:
        lst = seen.setdefault((rec["table"], rec["condition"]), [])
        units.setdefault((rec["table"], rec["condition"]), rec.get("unit", ""))
        for k in rec:
            if k.startswith("mse_") and k[4:] not in lst:
                lst.append(k[4:])

    def regions_of(table, condition):
        lst = seen.get((table, condition), [])
        return [r for r in REGION_ORDER if r in lst] + [r for r in lst if r not in REGION_ORDER]

    def published_of(table, condition, model, region):
        return published.get((table, condition, base_model(model), region), math.nan)

    cond_order = {}
    for rec in records:
        cond_order.setdefault((rec["table"], rec["condition"]), len(cond_order))
    keys = sorted(groups, key=lambda k: (cond_order[k[:2]], _model_key(k[2])))
    rows = []
    stats = {}
    for table, condition, model in keys:
        recs = groups[(table, condition, model)]
        good = [r for r in recs if r["ok"]]
        # a group whose runs all failed still gets its rows (n_runs = 0)
        for region in regions_of(table, condition) or ["test"]:
            vals = [r[f"mse_{region}"] for r in good if f"mse_{region}" in r]
            mean, std = mean_std(vals)
            stats[(table, condition, model, region)] = mean
            rows.append(
                dict(
                    table=table,
                    condition=condition,
                    model=model,
                    region=region,
                    quantity="MSE",
                    unit=units[(table, condition)],
                    mean=mean,
                    std=std,
                    n_runs=len(good),
                    n_excluded=len(recs) - len(good),
                    published=published_of(table, condition, model, region),
                )
            )
    for row in rows:
        key = (row["table"], row["condition"], baseline, row["region"])
        if row["model"] == baseline:
            row["reduction_pct"] = math.nan
            row["published_reduction_pct"] = math.nan
        else:
            row["reduction_pct"] = reduction_pct(stats.get(key), row["mean"])
            row["published_reduction_pct"] = reduction_pct(published.get(key),
                                                           row["published"])
    return rows


# -------------------------------------------------------------------- tables
def _fmt(x, digits=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 10 ** -(digits):
        return f"{x:.3g}"
    return f"{x:.{digits}f}"


def _fmt_pct(x):
    # + 0.0: a reduction of -0.3 % prints 0 %, not -0 %
    return "-" if x is None or not math.isfinite(x) else f"{round(x) + 0.0:.0f}%"


def _fmt_ratio(measured, published):
    if not (isinstance(measured, float) and isinstance(published, float)):
        return "-"
    if not (math.isfinite(measured) and math.isfinite(published)) or published <= 0:
        return "-"
    r = measured / published
    if r >= 10:
        return f"{r:.0f}x"
    return f"{r:.2f}x" if r >= 0.1 else f"{r:.2g}x"


def block_title(row):
    """The heading of a row's block: table, condition, quantity and unit."""
    unit = f" [{row['unit']}]" if row.get("unit") else ""
    cond = f", {row['condition']}" if row["condition"] else ""
    return f"{row['table']}{cond}: {row.get('quantity', 'MSE')}{unit}"


def format_table(rows):
    """Render summary rows as fixed-width text tables, one per block.

    A block is one table and condition of the dissertation and one quantity;
    its heading and column headers name the quantity and its unit (MSE in
    cm^2 for the four-tank, dimensionless for Van der Pol, on min-max scaled
    outputs for the ESP; wall time in s).  A block without a published
    number (the studies beyond the dissertation) has no published columns.

    Parameters
    ----------
    rows : list of dict
        As returned by :func:`summarize` (``quantity`` and ``unit`` optional).

    Returns
    -------
    str

    Examples
    --------
    >>> from sklearn_piesn._experiments import format_table, summarize
    >>> recs = [dict(table="fig. 35", condition="Nx=400", model="ESN", run=0, ok=True,
    ...              mse_test=0.5, unit="cm^2")]
    >>> print(format_table(summarize(recs)).splitlines()[0])
    fig. 35, Nx=400: MSE [cm^2]
    """
    blocks = {}
    for r in rows:
        blocks.setdefault(block_title(r), []).append(r)
    out = []
    for title, block in blocks.items():
        # region by region, each with its models in the order of the rows
        ranks = {reg: i for i, reg in enumerate(REGION_ORDER)}
        block = sorted(block, key=lambda r: ranks.get(r["region"], len(ranks)))
        unit = block[0].get("unit", "")
        u = f" [{unit}]" if unit else ""
        is_mse = block[0].get("quantity", "MSE") == "MSE"
        header = ("region", "model", f"measured{u}", "std", "runs", "excl.", f"published{u}",
                  "measured/published", "reduction vs ESN", "published reduction")
        lines = [
            # a spread needs two runs: "-" for one, whatever std the row carries
            (r["region"], r["model"], _fmt(r["mean"]),
             _fmt(r["std"]) if r.get("n_runs", 0) > 1 else "-", str(r["n_runs"]),
             str(r["n_excluded"]), _fmt(r["published"]),
             # a wall time is not comparable across machines: no ratio
             _fmt_ratio(r["mean"], r["published"]) if r.get("quantity") != "wall time" else "-",
             _fmt_pct(r["reduction_pct"]), _fmt_pct(r["published_reduction_pct"]))
            for r in block
        ]
        # the region and the reductions only mean something for the MSE of the models,
        # and the published columns only where the dissertation has a number
        published = any(math.isfinite(r.get("published", math.nan)) for r in block)
        keep = [i for i in range(len(header)) if (is_mse or i not in (0, 8, 9))
                and (published or i not in (6, 7, 9))]
        header = tuple(header[i] for i in keep)
        lines = [tuple(line[i] for i in keep) for line in lines]
        n_left = 2 if is_mse else 1
        widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(header)]

        def render(cells):
            return "  ".join(c.ljust(w) if i < n_left else c.rjust(w)
                             for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

        if out:
            out.append("")
        out += [title, render(header), render(tuple("-" * w for w in widths))]
        prev = None
        for line in lines:
            if is_mse and prev is not None and line[0] != prev[0]:
                out.append("")
            out.append(render(line))
            prev = line
    return "\n".join(out)


# --------------------------------------------------------------------- notes
def warning_notes(records):
    """One note counting the warnings the runs recorded instead of printing them.

    Parameters
    ----------
    records : list of dict
        Per-run records, each with the ``True``/``False`` columns of
        :data:`~sklearn_piesn._experiments._settings.COUNTED_WARNINGS`
        where its model can raise them.

    Returns
    -------
    list of str
        Empty, or one note: per warning, the runs of each model that raised it.

    Examples
    --------
    >>> from sklearn_piesn._experiments._core import warning_notes
    >>> recs = [dict(model="PI-ESN-a", physics_not_used=flag) for flag in (True, False, True)]
    >>> print(warning_notes(recs)[0])
    warnings recorded per run in runs.csv, not printed: physics_not_used (PhysicsNotUsedWarning) in 2 of 3 runs of PI-ESN-a.
    """
    said = []
    for column, cls in COUNTED_WARNINGS.items():
        counts = {}
        for r in records:
            if column in r:
                hit, total = counts.get(r["model"], (0, 0))
                counts[r["model"]] = (hit + bool(r[column]), total + 1)
        parts = [f"{hit} of {total} runs of {model}"
                 for model, (hit, total) in sorted(counts.items(), key=lambda kv: _model_key(kv[0]))
                 if hit]
        if parts:
            said.append(f"{column} ({cls.__name__}) in " + ", ".join(parts))
    if not said:
        return []
    return ["warnings recorded per run in runs.csv, not printed: " + "; ".join(said) + "."]


def refinement_notes(records):
    """One note per model whose fits ran Algorithm 1's refinement: the steps it kept.

    A refinement step is kept only if, on the regenerated free run, it lowers
    the total loss without raising the physics loss; the held-out end of the
    record, checked with readouts fitted without it, sets how many steps the
    final run proposes (early stopping).  A fit that keeps none returns the readout it started
    from.  Started from
    the ridge readout (Algorithm 1 as published), that is the ESN's, and the
    model's rows then repeat the ESN's to the last digit: the note says so
    rather than leave the reader to wonder at two identical rows.

    Parameters
    ----------
    records : list of dict
        Per-run records; those of a physics-informed fit carry
        ``refinement_steps``, ``refinement_kept`` and ``ridge_readout`` (see
        :func:`~sklearn_piesn._experiments._runs.refinement_record`).

    Returns
    -------
    list of str

    Examples
    --------
    >>> from sklearn_piesn._experiments._core import refinement_notes
    >>> rec = dict(model="PI-ESN-a, Alg. 1 (L-BFGS)", ok=True, algorithm_1=True,
    ...            refinement_steps=2, refinement_kept=0, ridge_readout=True)
    >>> print(refinement_notes([rec])[0][:74])
    refinement: PI-ESN-a, Alg. 1 (L-BFGS) kept none of the 2 steps it proposed
    """
    groups = {}
    for r in records:
        if r.get("ok") and r.get("algorithm_1"):
            groups.setdefault(r["model"], []).append(r)
    notes = []
    for model in sorted(groups, key=_model_key):
        recs = groups[model]
        n, kept = len(recs), sum(r["refinement_kept"] for r in recs)
        proposed = sum(r["refinement_steps"] for r in recs)
        none = [r for r in recs if r["refinement_kept"] == 0]
        as_esn = sum(bool(r.get("ridge_readout")) for r in none)
        fits = f"{n} fit{'s' if n > 1 else ''}"
        if proposed == 0:
            notes.append(
                f"refinement: {model} ran no step in its {fits}: on the held-out end of the "
                "record, checked with readouts fitted without it, no iteration beat the "
                "start, so the fit keeps the readout it started from"
                + (" (the ESN's ridge readout: its rows repeat the ESN's)." if as_esn == n
                   else "."))
            continue
        text = (f"refinement: {model} kept {'none' if kept == 0 else kept} of the {proposed} "
                f"steps it proposed ({fits}; column refinement_kept of runs.csv, from the "
                "estimator's history_['accepted'])")
        if none and len(none) < n:
            text += f"; {len(none)} of the {n} fits kept none"
        if as_esn == n:
            text += (": its readout is the ESN's ridge readout it started from, so its rows "
                     "repeat the ESN's")
        elif as_esn:
            text += (f" ({as_esn} returned the ESN's ridge readout they started from: the "
                     "ESN's free run)")
        notes.append(text + ". A step is kept only if, on the regenerated free run, it lowers "
                     "the total loss without raising the physics loss; the held-out end of "
                     "the record set how many steps each final run proposed.")
    return notes


# --------------------------------------------------------------------- files
def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_csv(path, rows, columns=None):
    """Write a list of dicts to CSV (columns from the first row by default)."""
    if columns is None:
        columns = []
        for r in rows:
            for k in r:
                if k not in columns:
                    columns.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if (isinstance(v, float) and not math.isfinite(v)) else v)
                        for k, v in r.items()})


def environment():
    """Versions and machine, recorded with every result."""
    import joblib
    import scipy
    import sklearn
    import torch

    from .. import __version__

    return dict(
        sklearn_piesn=__version__,
        python=sys.version.split()[0],
        numpy=np.__version__,
        scipy=scipy.__version__,
        scikit_learn=sklearn.__version__,
        torch=torch.__version__,
        joblib=joblib.__version__,
        platform=platform.platform(),
        processor=platform.processor() or platform.machine(),
        cpu_count=os.cpu_count(),
    )


@dataclass
class ExperimentResult:
    """What one experiment produced.

    Attributes
    ----------
    name : str
        Experiment name (``"vdp-forced"``...).
    rows : list of dict
        Summary rows (:func:`summarize`, possibly with extra rows such as
        runtimes).
    records : list of dict
        Per-run records.
    settings : dict
        Hyperparameters and sizes actually used.
    notes : list of str
        Caveats printed under the table (units, lost values, choices),
        followed by the :func:`refinement_notes` of ``records``.
    figures : dict
        ``file name -> matplotlib Figure``.
    extra : dict
        Anything else to store in the JSON (runtimes, histories).
    wall_time : float
        Seconds the experiment took.
    files : list of str
        The files :meth:`save` wrote.
    targets : list of str
        For a study beyond the dissertation: its targets, each line ending
        in met or MISSED.
    """

    name: str
    rows: list
    records: list
    settings: dict
    notes: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    wall_time: float = 0.0
    files: list = field(default_factory=list)
    targets: list = field(default_factory=list)

    def __post_init__(self):
        # derived from the records, so that no experiment can leave them out
        self.notes = (list(self.notes) + refinement_notes(self.records)
                      + warning_notes(self.records))

    @property
    def n_excluded(self):
        return int(sum(r.get("n_excluded", 0) for r in self.rows))

    @property
    def verdict(self):
        """Lines saying which published numbers were reproduced (see :mod:`._verdict`).

        A study beyond the dissertation has no published numbers; its verdict
        lists its ``targets`` instead, each met or missed.
        """
        from ._verdict import verdict

        if self.targets:
            missed = sum("MISSED" in t for t in self.targets)
            return ([f"verdict: {len(self.targets) - missed} of {len(self.targets)} targets met "
                     "(no published numbers: a study beyond the dissertation)."]
                    + [f"  {t}" for t in self.targets])
        return verdict(self.rows)

    def report(self):
        """The printed report: title, tables, notes and, last, the verdict."""
        title = f"== {self.name}  ({self.wall_time:.1f} s) =="
        parts = [title, format_table(self.rows)]
        if self.notes:
            # wrapped as the verdict is: a note of 300 characters on one line
            # is unreadable in a terminal
            parts.append("\n".join(textwrap.fill(f"note: {n}", NOTE_WIDTH,
                                                  subsequent_indent="      ")
                                    for n in self.notes))
        parts.append("\n".join(self.verdict))
        return "\n".join(parts)

    def save(self, output):
        """Write ``summary.csv``, ``runs.csv``, ``results.json`` and the PNGs."""
        os.makedirs(output, exist_ok=True)
        files = []
        p = os.path.join(output, "summary.csv")
        write_csv(p, self.rows, SUMMARY_COLUMNS)
        files.append(p)
        p = os.path.join(output, "runs.csv")
        write_csv(p, self.records)
        files.append(p)
        for fname, fig in self.figures.items():
            p = os.path.join(output, fname)
            fig.savefig(p, dpi=110, bbox_inches="tight")
            files.append(p)
        p = os.path.join(output, "results.json")
        payload = dict(
            experiment=self.name, wall_time_s=self.wall_time, settings=self.settings,
            notes=self.notes, verdict=self.verdict, summary=self.rows, runs=self.records,
            extra=self.extra, environment=environment(), figures=list(self.figures),
        )
        with open(p, "w") as fh:
            json.dump(_jsonable(payload), fh, indent=1)
        files.append(p)
        self.files = files
        return files


# ------------------------------------------------------------------ progress
class _NoBar:
    """Draws nothing (progress off, or a single step that a bar would not inform on)."""

    def update(self, k=1):
        pass

    def close(self):
        pass


class _LogLines:
    """Progress as whole lines, for a log file or pipe (no carriage returns)."""

    def __init__(self, total, desc, stream):
        self.total, self.desc, self.n, self.stream = total, desc, 0, stream
        self.t0 = time.perf_counter()
        # about ten lines per bar, however many steps
        self.every = max(1, math.ceil(total / 10))

    def update(self, k=1):
        self.n += k
        if self.n % self.every == 0 or self.n == self.total:
            self.stream.write(f"{self.desc}: {self.n}/{self.total} runs done "
                              f"({time.perf_counter() - self.t0:.0f} s)\n")
            self.stream.flush()

    def close(self):
        pass


def progress_bar(total, desc, disable=False, stream=None):
    """A progress display of ``total`` steps on ``stream`` (default stderr).

    Nothing is drawn when ``disable`` is set or ``total <= 1`` (a bar from 0
    to 1 says nothing the report does not).  On a terminal it is a tqdm bar
    (if tqdm is installed); otherwise, for a log file or pipe, a few whole
    lines ``desc: k/total runs done (t s)``, never carriage returns that
    would garble the log.

    Parameters
    ----------
    total : int
    desc : str
    disable : bool, default=False
    stream : file-like, optional

    Returns
    -------
    object
        With ``update(k=1)`` and ``close()``.
    """
    stream = sys.stderr if stream is None else stream
    if disable or total <= 1:
        return _NoBar()
    isatty = getattr(stream, "isatty", None)
    if not (isatty and isatty()):
        return _LogLines(total, desc, stream)
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - depends on the environment
        return _LogLines(total, desc, stream)
    return tqdm(total=total, desc=desc, leave=False, file=stream)


@contextlib.contextmanager
def _workers_deaf_to_ctrl_c():
    """Start worker processes with SIGINT blocked, so that only this process handles Ctrl-C.

    A terminal's Ctrl-C reaches the whole process group. A joblib worker hit
    while it is still importing printed a traceback of its own after the
    command's one-line message. The signal mask is inherited across fork and
    exec, so workers spawned inside the block never see SIGINT; this thread's
    mask is restored on exit and an interrupt that arrived meanwhile is then
    delivered, not lost. The parent ends the workers when it is interrupted.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        yield
        return
    # Python 3.11's own resource tracker unblocks SIGINT (instead of restoring
    # the mask) when it first starts, which would happen inside the block.
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def run_tasks(func, tasks, n_jobs=1, desc="runs", progress=True):
    """Run ``func(task)`` for each task, in parallel with joblib, with a progress bar.

    Parameters
    ----------
    func : callable
        A module-level function (picklable for joblib's process workers).
    tasks : list
    n_jobs : int, default=1
        joblib's ``n_jobs``; 1 runs in this process, on one BLAS thread as
        joblib's workers on two cores are (a reservoir's small matrix
        products run slower on more, several times slower on a busy machine).
    desc : str
        Label of the progress bar.
    progress : bool, default=True
        Show the bar (on stderr).

    Returns
    -------
    list
        The results, in the order of ``tasks``.
    """
    bar = progress_bar(len(tasks), desc, disable=not progress)
    out = []
    try:
        if n_jobs == 1 or len(tasks) <= 1:
            with threadpool_limits(1):
                for t in tasks:
                    out.append(func(t))
                    bar.update(1)
        else:
            from joblib import Parallel, delayed

            with _workers_deaf_to_ctrl_c():
                gen = Parallel(n_jobs=n_jobs, return_as="generator")(
                    delayed(func)(t) for t in tasks)
            try:
                for res in gen:
                    out.append(res)
                    bar.update(1)
            finally:
                _close_quietly(gen)
    finally:
        bar.close()
    return out


def _close_quietly(gen):
    """Close a joblib generator now, without its warning about the tasks left unused.

    After a Ctrl-C the generator holds tasks that will not be used.  Left to
    the garbage collector, joblib warns about them whenever it collects it,
    which can be after the command's own last line (``interrupted; ...``),
    and the user was told already why the run stopped.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*(but not used|have been cancelled)",
                                category=UserWarning)
        gen.close()
