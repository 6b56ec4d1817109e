"""Sphinx configuration of the sklearn-piesn documentation.

Build (no network needed)::

    PIESN_EXAMPLES_FAST=1 sphinx-build -W -b html docs docs/_build/html

Environment variables:

- ``PIESN_EXAMPLES_FAST=1``: the gallery examples shrink themselves (smaller
  reservoirs and data, two MPC loops a minute each) so the build takes about
  three minutes on 2 cores, the examples run one per core;
- ``PIESN_DOCS_INTERSPHINX=1``: link to the numpy, scipy, scikit-learn, torch
  and matplotlib docs (needs network; off by default);
- ``PIESN_DOCS_NO_GALLERY=1``: do not run the examples at all;
- ``PIESN_DOCS_GALLERY_JOBS=N``: run the examples in N processes (default:
  one per usable core, at most 4; 1 runs them in the build's own process,
  where sphinx-gallery's warnings also fail ``-W``);
- ``PIESN_RESULTS=DIR``: fill the "measured" columns of the results page from
  the ``summary.csv`` written by ``python -m sklearn_piesn reproduce all
  --output DIR``.
"""

import csv
import math
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import sklearn_piesn  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")

project = "sklearn-piesn"
author = "sklearn-piesn developers"
copyright = "2024-2025, sklearn-piesn developers"
release = sklearn_piesn.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    # MathJax served from the built site (_static/mathjax), not a CDN: equations
    # render offline too
    "sphinx-mathjax-offline",
    "sphinx.ext.viewcode",
    "numpydoc",
]
if os.environ.get("PIESN_DOCS_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable/", None),
        "scipy": ("https://docs.scipy.org/doc/scipy/", None),
        "sklearn": ("https://scikit-learn.org/stable/", None),
        "torch": ("https://pytorch.org/docs/stable/", None),
        "matplotlib": ("https://matplotlib.org/stable/", None),
    }

WITH_GALLERY = os.environ.get("PIESN_DOCS_NO_GALLERY") != "1"


def _gallery_jobs():
    """Processes for the gallery: ``PIESN_DOCS_GALLERY_JOBS``, else the usable cores (at most 4)."""
    if os.environ.get("PIESN_DOCS_GALLERY_JOBS"):
        return max(1, int(os.environ["PIESN_DOCS_GALLERY_JOBS"]))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, 4))

if WITH_GALLERY:
    extensions.append("sphinx_gallery.gen_gallery")
    sphinx_gallery_conf = {
        "examples_dirs": str(ROOT / "examples"),
        "gallery_dirs": "auto_examples",
        "filename_pattern": r"/plot_",
        "ignore_pattern": r"__init__\.py",
        "download_all_examples": False,
        "remove_config_comments": True,
        "within_subsection_order": "FileNameSortKey",
        "matplotlib_animations": False,
        "image_scrapers": ("matplotlib",),
        "reset_modules": ("matplotlib",),
        "abort_on_example_error": True,
        "show_memory": False,
        "plot_gallery": "True",
        # results are printed; an estimator's HTML repr after fit() is noise
        "capture_repr": (),
        # the examples in worker processes, one per core: each is mostly
        # single-threaded, and the two MPC examples take a minute each.  A
        # failing example still aborts the build, but sphinx-gallery's own
        # warnings from a worker (a missing thumbnail) do not fail -W there:
        # PIESN_DOCS_GALLERY_JOBS=1 runs them here, as a strict check
        "parallel": _gallery_jobs(),
    }

autosummary_generate = True
# scikit-learn's generated set_*_request methods and the plants' bounds arrays
# (documented in the class docstrings) would pull in foreign docstrings
autodoc_default_options = {
    "members": True,
    "inherited-members": False,
    "exclude-members": "set_fit_request,set_score_request,set_predict_request,"
                       "set_partial_fit_request,state_bounds,input_bounds",
}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

templates_path = []
exclude_patterns = ["_build", "generated/*.inc", "**.ipynb_checkpoints", "auto_examples/*.py",
                    "auto_examples/*.ipynb", "auto_examples/*.zip", "auto_examples/*.json",
                    "auto_examples/*.md5", "sg_execution_times.rst"]
suppress_warnings = []
if not WITH_GALLERY:
    exclude_patterns.append("auto_examples")
    # the pages' links to the examples have no target in this quick build
    # (the full build, which CI runs with -W, checks every one of them)
    suppress_warnings += ["ref.ref", "ref.doc", "toc.excluded", "toc.not_readable"]

html_theme = "pydata_sphinx_theme"
html_title = f"sklearn-piesn {release}"
html_static_path = ["_static"]
# long API titles and signatures wrap instead of widening the page
html_css_files = ["piesn.css"]
html_theme_options = {
    "navigation_with_keys": False,
    # the search field ("Search Ctrl+K") beside six page titles overflowed the
    # header and wrapped onto a second row below about 1200 px, sooner where
    # a sidebar toggle joins it; the button opens the same search (Ctrl+K too)
    "navbar_persistent": ["search-button"],
    "show_toc_level": 2,
    "navbar_align": "left",
    # the page's own table of contents where it helps; the gallery pages give
    # their width to the code cells instead
    "secondary_sidebar_items": {
        **{page: ["page-toc"] for page in ("api", "install", "results", "cli",
                                             "generated/*", "user_guide/*")},
        "index": [], "auto_examples/*": [],
    },
}
# top-level pages without sub-pages need no section navigation
html_sidebars = {page: [] for page in ("index", "install", "results", "cli")}
html_show_sourcelink = False


# -------------------------------------------------------- generated parts
def _write_if_changed(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _user_guide_toc():
    """The user guide's toctree, of the pages that exist (others add theirs as they land)."""
    pages = ["model", "residuals", "imperfect_physics", "hybrid", "hidden_states",
             "hyperparameters", "model_selection", "noisy_data", "control",
             "when_physics_helps"]
    pages = [p for p in pages if (HERE / "user_guide" / f"{p}.rst").exists()]
    body = "\n".join(f"   {p}" for p in pages)
    _write_if_changed(HERE / "generated" / "user_guide_toc.inc",
                      f".. toctree::\n   :maxdepth: 2\n\n{body}\n")


def _fmt(x):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    return f"{x:.3g}" if abs(x) < 1e-3 or abs(x) >= 1e3 else f"{x:.4f}"


def _measured_rows():
    """The rows of ``summary.csv`` under ``PIESN_RESULTS`` (empty when unset)."""
    src = os.environ.get("PIESN_RESULTS")
    if not src:
        return []
    p = Path(src)
    p = p / "summary.csv" if p.is_dir() else p
    with open(p, newline="") as fh:
        return list(csv.DictReader(fh))


def _results_tables():
    """List tables of the published numbers, with every measured row if PIESN_RESULTS is set.

    Measured rows include the physics alone and Algorithm 1 beside the
    package's default; each table's header names the unit.
    """
    from sklearn_piesn._experiments._core import REGION_ORDER, _model_key, base_model
    from sklearn_piesn._experiments._published import PUBLISHED, PUBLISHED_UNITS

    measured = _measured_rows()
    rows = {}
    for (table, cond, model, region), pub in PUBLISHED.items():
        rows.setdefault(table, {})[(cond, region, model)] = dict(published=pub)
    for r in measured:
        key = (r["condition"], r["region"], r["model"])
        entry = rows.setdefault(r["table"], {}).setdefault(key, {})
        pub = PUBLISHED.get((r["table"], r["condition"], base_model(r["model"]), r["region"]))
        entry.update(published=pub, unit=r.get("unit", ""), mean=float(r["mean"] or "nan"),
                     std=float(r["std"] or "nan"), runs=f"{r['n_runs']} / {r['n_excluded']}")
    out = []
    if not measured:
        out.append(".. note::\n\n   The measured column is empty in this build: run "
                   "``python -m sklearn_piesn reproduce all --output DIR`` and build the docs "
                   "with ``PIESN_RESULTS=DIR`` to fill it.\n")
    for table, entries in rows.items():
        if not any("published" in e and e["published"] is not None for e in entries.values()):
            continue  # plots only: see the reproduce output
        units = {e.get("unit") for e in entries.values() if e.get("unit")}
        mixed = len(units) > 1  # the runtime: seconds and speed-ups
        unit = "" if mixed else (units.pop() if units else PUBLISHED_UNITS.get(table, ""))
        u = f" [{unit}]" if unit else ""
        out.append(f".. list-table:: {table}{u}\n   :header-rows: 1\n"
                   "   :widths: 14 10 28 12 24 10\n")
        out.append(f"   * - condition\n     - region\n     - model\n     - published{u}\n"
                   f"     - measured{u} (mean ± std)\n     - runs / excl.")
        conds = list(dict.fromkeys(k[0] for k in entries))

        def order(key):
            cond, region, model = key
            rank = REGION_ORDER.index(region) if region in REGION_ORDER else len(REGION_ORDER)
            return conds.index(cond), rank, _model_key(model)

        for (cond, region, model), e in sorted(entries.items(), key=lambda kv: order(kv[0])):
            mean, std = e.get("mean", math.nan), e.get("std", math.nan)
            meas = _fmt(mean) + (f" ± {_fmt(std)}" if math.isfinite(std) else "")
            cell_unit = f" {e.get('unit', '')}" if mixed else ""
            pub = _fmt(e.get("published"))
            out.append(f"   * - {cond}\n     - {region}\n     - {model}\n"
                       f"     - {pub}{cell_unit if pub else ''}\n"
                       f"     - {meas}{cell_unit if meas else ''}\n"
                       f"     - {e.get('runs', '')}")
        out.append("")
    _write_if_changed(HERE / "generated" / "results_tables.inc", "\n".join(out) + "\n")


def _main_toc():
    pages = ["install", "user_guide/index", "api", "results", "cli", "developers"]
    if WITH_GALLERY:
        pages.insert(2, "auto_examples/index")
    body = "\n".join(f"   {p}" for p in pages)
    _write_if_changed(HERE / "generated" / "main_toc.inc",
                      f".. toctree::\n   :maxdepth: 2\n   :hidden:\n\n{body}\n")


_main_toc()
_user_guide_toc()
_results_tables()
