"""Shared machinery of the experiments: statistics, tables, files, progress, parallelism.

Nothing here knows about a particular plant.  An experiment produces a list of
per-run records (one per reservoir, model and condition) and a list of summary
rows; this module turns the records into the summary (mean, spread, number of
runs, excluded runs, reduction against the ESN), prints it beside the
dissertation's published numbers and writes CSV, JSON and PNG files.
"""

import csv
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field

import numpy as np

#: The order in which models are shown.
MODEL_ORDER = ("ESN", "PI-ESN", "PI-ESN-a")
#: The order in which regions are shown.
REGION_ORDER = ("colloc", "test", "total")


# --------------------------------------------------------------------- stats
def mean_std(values):
    """Mean and sample standard deviation (ddof=1; 0 for a single value).

    Non-finite values are not expected here (failed runs are excluded before);
    an empty input gives ``(nan, nan)``.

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
    std = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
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
        (bool) and one ``mse_<region>`` key per region.  Records with
        ``ok=False`` are counted as excluded and left out of the statistics.
    published : dict, optional
        ``(table, condition, model, region) -> float``, the dissertation's
        values.
    baseline : str, default="ESN"
        The model the reductions are computed against (same table, condition
        and region).

    Returns
    -------
    rows : list of dict
        Keys ``table, condition, model, region, mean, std, n_runs,
        n_excluded, published, reduction_pct, published_reduction_pct``.
        Conditions keep their first-seen order; models and regions follow
        :data:`MODEL_ORDER` and :data:`REGION_ORDER`.
    """
    published = published or {}
    groups = {}
    for rec in records:
        key = (rec["table"], rec["condition"], rec["model"])
        groups.setdefault(key, []).append(rec)
    seen = {}
    for rec in records:
        lst = seen.setdefault((rec["table"], rec["condition"]), [])
        for k in rec:
            if k.startswith("mse_") and k[4:] not in lst:
                lst.append(k[4:])

    def regions_of(table, condition):
        lst = seen.get((table, condition), [])
        return [r for r in REGION_ORDER if r in lst] + [r for r in lst if r not in REGION_ORDER]

    order = {m: i for i, m in enumerate(MODEL_ORDER)}
    cond_order = {}
    for rec in records:
        cond_order.setdefault((rec["table"], rec["condition"]), len(cond_order))
    keys = sorted(groups, key=lambda k: (cond_order[k[:2]], order.get(k[2], 99), k[2]))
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
                    mean=mean,
                    std=std,
                    n_runs=len(good),
                    n_excluded=len(recs) - len(good),
                    published=published.get((table, condition, model, region), math.nan),
                )
            )
    for row in rows:
        base = (row["table"], row["condition"], baseline, row["region"])
        if row["model"] == baseline:
            row["reduction_pct"] = math.nan
            row["published_reduction_pct"] = math.nan
        else:
            row["reduction_pct"] = reduction_pct(stats.get(base), row["mean"])
            row["published_reduction_pct"] = reduction_pct(published.get(base), row["published"])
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
    return "-" if x is None or not math.isfinite(x) else f"{x:.0f}%"


def format_table(rows):
    """Render summary rows as a fixed-width text table.

    Parameters
    ----------
    rows : list of dict
        As returned by :func:`summarize`.

    Returns
    -------
    str
    """
    header = ("table", "condition", "region", "model", "measured mean", "std", "runs",
              "excl.", "published", "reduction", "publ. red.")
    lines = []
    for r in rows:
        lines.append(
            (
                r["table"], r["condition"] or "-", r["region"], r["model"],
                _fmt(r["mean"]), _fmt(r["std"]), str(r["n_runs"]), str(r["n_excluded"]),
                _fmt(r["published"]), _fmt_pct(r["reduction_pct"]),
                _fmt_pct(r["published_reduction_pct"]),
            )
        )
    widths = [max(len(h), *(len(line[i]) for line in lines)) if lines else len(h)
              for i, h in enumerate(header)]
    right = {4, 5, 6, 7, 8, 9, 10}

    def render(cells):
        return "  ".join(c.rjust(w) if i in right else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [render(header), render(tuple("-" * w for w in widths))]
    prev = None
    for line in lines:
        if prev is not None and line[:2] != prev[:2]:
            out.append("")
        out.append(render(line))
        prev = line
    return "\n".join(out)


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
        Caveats printed under the table (units, lost values, choices).
    figures : dict
        ``file name -> matplotlib Figure``.
    extra : dict
        Anything else to store in the JSON (runtimes, histories).
    wall_time : float
        Seconds the experiment took.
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

    @property
    def n_excluded(self):
        return int(sum(r.get("n_excluded", 0) for r in self.rows))

    def report(self):
        """The printed report: title, table and notes."""
        title = f"== {self.name}  ({self.wall_time:.1f} s) =="
        parts = [title, format_table(self.rows)]
        if self.notes:
            parts.append("\n".join(f"note: {n}" for n in self.notes))
        return "\n".join(parts)

    def save(self, output):
        """Write ``summary.csv``, ``runs.csv``, ``results.json`` and the PNGs."""
        os.makedirs(output, exist_ok=True)
        files = []
        p = os.path.join(output, "summary.csv")
        write_csv(p, self.rows, ["table", "condition", "region", "model", "mean", "std", "n_runs",
                                 "n_excluded", "published", "reduction_pct",
                                 "published_reduction_pct"])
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
            notes=self.notes, summary=self.rows, runs=self.records, extra=self.extra,
            environment=environment(), figures=list(self.figures),
        )
        with open(p, "w") as fh:
            json.dump(_jsonable(payload), fh, indent=1)
        files.append(p)
        self.files = files
        return files


# ------------------------------------------------------------------ progress
class _SimpleBar:
    """Minimal progress bar on stderr for when tqdm is not installed."""

    def __init__(self, total, desc, disable):
        self.total, self.desc, self.n = total, desc, 0
        self.disable = disable
        self.t0 = time.perf_counter()
        self._draw()

    def _draw(self):
        if self.disable:
            return
        width = 24
        done = int(width * self.n / self.total) if self.total else width
        sys.stderr.write(
            f"\r{self.desc}: [{'#' * done}{'.' * (width - done)}] {self.n}/{self.total} "
            f"{time.perf_counter() - self.t0:.0f}s"
        )
        sys.stderr.flush()

    def update(self, k=1):
        self.n += k
        self._draw()

    def close(self):
        if not self.disable:
            sys.stderr.write("\n")
            sys.stderr.flush()


def progress_bar(total, desc, disable=False):
    """A tqdm bar if tqdm is importable, else a simple text bar (both on stderr)."""
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - depends on the environment
        return _SimpleBar(total, desc, disable)
    return tqdm(total=total, desc=desc, disable=disable, leave=False, file=sys.stderr)


def run_tasks(func, tasks, n_jobs=1, desc="runs", progress=True):
    """Run ``func(task)`` for each task, in parallel with joblib, with a progress bar.

    Parameters
    ----------
    func : callable
        A module-level function (picklable for joblib's process workers).
    tasks : list
    n_jobs : int, default=1
        joblib's ``n_jobs``; 1 runs in this process.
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
            for t in tasks:
                out.append(func(t))
                bar.update(1)
        else:
            from joblib import Parallel, delayed

            gen = Parallel(n_jobs=n_jobs, return_as="generator")(delayed(func)(t) for t in tasks)
            for res in gen:
                out.append(res)
                bar.update(1)
    finally:
        bar.close()
    return out
