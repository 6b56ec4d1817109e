"""The experiments' table arithmetic and their tiny runs (files, rows, no exclusions)."""

import json
import math
import os

import numpy as np
import pytest

from sklearn_piesn._experiments import (
    EXPERIMENT_NAMES,
    PUBLISHED,
    Context,
    format_table,
    mean_std,
    reduction_pct,
    run_experiment,
    summarize,
)

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def _rec(model, run, colloc, test, ok=True, table="t", condition="c"):
    r = dict(table=table, condition=condition, model=model, run=run, ok=ok)
    if ok:
        r.update(mse_colloc=colloc, mse_test=test)
    return r


def test_mean_std_known_values():
    assert mean_std([1.0, 2.0, 3.0]) == (2.0, 1.0)  # sample std, ddof=1
    assert mean_std([5.0]) == (5.0, 0.0)
    m, s = mean_std([])
    assert math.isnan(m) and math.isnan(s)


def test_reduction_pct_matches_the_dissertations_table_6():
    # table 6 prints these reductions as (-92%), (-90%), (-91%), (-72%), (-80%)
    for ref, val, printed in [(0.415, 0.032, 92), (0.289, 0.028, 90), (0.510, 0.044, 91),
                              (0.366, 0.101, 72), (0.465, 0.094, 80)]:
        assert round(reduction_pct(ref, val)) == printed
    assert reduction_pct(2.0, 3.0) == pytest.approx(-50.0)
    assert math.isnan(reduction_pct(0.0, 1.0))
    assert math.isnan(reduction_pct(None, 1.0))


def test_summarize_statistics_exclusions_and_reduction():
    records = [
        _rec("ESN", 0, 1.0, 2.0), _rec("ESN", 1, 3.0, 4.0),
        _rec("PI-ESN-a", 0, 0.1, 0.2), _rec("PI-ESN-a", 1, 0.3, 0.6),
        _rec("PI-ESN-a", 2, None, None, ok=False),
    ]
    published = {("t", "c", "ESN", "test"): 1.0, ("t", "c", "PI-ESN-a", "test"): 0.25}
    rows = summarize(records, published)
    by = {(r["model"], r["region"]): r for r in rows}
    assert [(r["model"], r["region"]) for r in rows] == [
        ("ESN", "colloc"), ("ESN", "test"), ("PI-ESN-a", "colloc"), ("PI-ESN-a", "test")]
    e, p = by["ESN", "test"], by["PI-ESN-a", "test"]
    assert (e["mean"], e["std"], e["n_runs"], e["n_excluded"]) == (3.0, pytest.approx(np.sqrt(2)), 2, 0)
    assert (p["mean"], p["n_runs"], p["n_excluded"]) == (pytest.approx(0.4), 2, 1)
    assert p["reduction_pct"] == pytest.approx(100 * (1 - 0.4 / 3.0))
    assert p["published_reduction_pct"] == pytest.approx(75.0)
    assert math.isnan(e["reduction_pct"])
    assert math.isnan(by["ESN", "colloc"]["published"])


def test_summarize_keeps_a_group_whose_runs_all_failed():
    rows = summarize([_rec("ESN", 0, 1.0, 2.0), _rec("PI-ESN", 0, None, None, ok=False)])
    failed = [r for r in rows if r["model"] == "PI-ESN"]
    assert failed and all(r["n_runs"] == 0 and r["n_excluded"] == 1 for r in failed)
    assert all(math.isnan(r["mean"]) for r in failed)


def test_format_table_shows_measured_and_published():
    rows = summarize([_rec("ESN", 0, 0.5, 1.5), _rec("PI-ESN-a", 0, 0.05, 0.15)],
                     {("t", "c", "ESN", "test"): 1.5485})
    text = format_table(rows)
    assert "measured mean" in text and "published" in text
    assert "1.5485" in text and "90%" in text


def test_published_values_are_the_dissertations():
    assert PUBLISHED[("table 3", "Nx=100", "PI-ESN-a", "test")] == 0.1912
    assert PUBLISHED[("table 6", "Nx=800", "ESN", "colloc")] == 0.366
    assert PUBLISHED[("fig. 41", "Nx=300", "PI-ESN-a", "colloc")] == 0.0004
    assert PUBLISHED[("runtime", "ESP", "Gekko", "seconds")] == 98.5


@pytest.mark.parametrize("name", EXPERIMENT_NAMES)
def test_tiny_run_of_each_experiment_writes_its_files(name, tmp_path):
    ctx = Context(profile="tiny", seed=0, progress=False)
    result = run_experiment(name, ctx)
    files = result.save(str(tmp_path))
    names = {os.path.basename(f) for f in files}
    assert {"summary.csv", "runs.csv", "results.json"} <= names
    assert any(n.endswith(".png") for n in names)
    for f in files:
        assert os.path.getsize(f) > 0
    payload = json.loads((tmp_path / "results.json").read_text())
    assert payload["experiment"] == name and payload["summary"]
    assert result.n_excluded == 0, [r.get("error") for r in result.records if not r["ok"]]
    models = {r["model"] for r in result.rows}
    assert "ESN" in models and models & {"PI-ESN", "PI-ESN-a"}
    mse_rows = [r for r in result.rows if r["table"] != "runtime"]
    assert all(np.isfinite(r["mean"]) and r["mean"] >= 0 for r in mse_rows)
    if name == "esp":
        speed = [r for r in result.rows if r["region"] == "speed-up" and r["n_runs"]]
        assert speed and all(r["mean"] > 0 for r in speed)


def test_seed_fixes_the_numbers():
    a = run_experiment("vdp-unforced", Context(profile="tiny", seed=3, progress=False))
    b = run_experiment("vdp-unforced", Context(profile="tiny", seed=3, progress=False))
    assert [r["mean"] for r in a.rows] == [r["mean"] for r in b.rows]


def test_unknown_profile_is_refused():
    with pytest.raises(ValueError, match="profile"):
        run_experiment("vdp-forced", Context(profile="huge"))
