"""The experiments' table arithmetic and their tiny runs (files, rows, no exclusions)."""

import json
import math
import os

import numpy as np
import pytest

from sklearn_piesn._experiments import (
    DISSERTATION_EXPERIMENTS,
    PUBLISHED,
    Context,
    format_table,
    mean_std,
    reduction_pct,
    run_experiment,
    summarize,
)
from sklearn_piesn._experiments._core import PHYSICS_ALONE, base_model, refinement_notes
from sklearn_piesn._experiments._published import (
    KNOWN_MISPRINTS,
    PRINTED_REDUCTIONS,
    PRINTED_WEIGHTS,
)
from sklearn_piesn._experiments._runs import physics_alone, recording
from sklearn_piesn._experiments._runtime import euler_rollout
from sklearn_piesn._experiments._search import QUICK_GRID, grid_search_esn
from sklearn_piesn._experiments._verdict import (REDUCTION_POINTS, VALUE_FACTOR, checks,
                                                 physics_floor, verdict)

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def _rec(model, run, colloc, test, ok=True, table="t", condition="c"):
    r = dict(table=table, condition=condition, model=model, run=run, ok=ok)
    if ok:
        r.update(mse_colloc=colloc, mse_test=test)
    return r


def test_mean_std_known_values():
    assert mean_std([1.0, 2.0, 3.0]) == (2.0, 1.0)  # sample std, ddof=1
    m, s = mean_std([5.0])  # one run has no sample spread: not 0
    assert m == 5.0 and math.isnan(s)
    m, s = mean_std([])
    assert math.isnan(m) and math.isnan(s)


def test_a_single_run_prints_no_spread():
    one = summarize([_rec("ESN", 0, 1.0, 2.0), _rec("PI-ESN", 0, 0.5, 0.7),
                     _rec("PI-ESN", 1, 0.3, 0.9)])
    by = {(r["model"], r["region"]): r for r in one}
    assert math.isnan(by["ESN", "test"]["std"]) and by["PI-ESN", "test"]["n_runs"] == 2
    text = format_table([r for r in one if r["region"] == "test"])
    row = {line.split()[1]: line.split() for line in text.splitlines()[3:]}
    assert row["ESN"][3] == "-"  # region, model, measured, std
    assert row["PI-ESN"][3] == "0.1414"
    # rows built elsewhere with std = 0 for one run (the MPC study) print no spread either
    single = dict(by["ESN", "test"], std=0.0)
    assert format_table([single]).splitlines()[3].split()[3] == "-"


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


def test_format_table_shows_measured_and_published_with_units():
    rows = summarize([_rec("ESN", 0, 0.5, 1.5), _rec("PI-ESN-a", 0, 0.05, 0.15)],
                     {("t", "c", "ESN", "test"): 1.5485})
    for r in rows:
        r["unit"] = "cm^2"
    text = format_table(rows)
    assert text.splitlines()[0] == "t, c: MSE [cm^2]"
    assert "measured [cm^2]" in text and "published [cm^2]" in text
    assert "1.5485" in text and "90%" in text
    assert "0.97x" in text  # measured / published of the ESN's test MSE


def test_a_table_without_published_numbers_leaves_their_columns_out():
    rows = summarize([_rec("ESN", 0, 0.5, 1.5), _rec("PI-ESN-a", 0, 0.05, 1.503)])
    for r in rows:
        r["unit"] = "cm^2"
    header = format_table(rows).splitlines()[1]
    assert "published" not in header and "measured/published" not in header
    assert "reduction vs ESN" in header
    # a reduction of -0.2 % prints 0 %, never -0 %
    assert "-0%" not in format_table(rows) and " 0%" in format_table(rows)


def test_variants_are_compared_with_their_models_published_number():
    recs = [_rec("ESN", 0, 1.0, 2.0), _rec("PI-ESN-a", 0, 0.1, 0.2),
            _rec("PI-ESN-a, Alg. 1 (L-BFGS)", 0, 0.5, 1.0), _rec(PHYSICS_ALONE, 0, 0.0, 0.0)]
    published = {("t", "c", "ESN", "test"): 1.0, ("t", "c", "PI-ESN-a", "test"): 0.25}
    rows = summarize(recs, published)
    assert [r["model"] for r in rows if r["region"] == "test"] == [
        PHYSICS_ALONE, "ESN", "PI-ESN-a", "PI-ESN-a, Alg. 1 (L-BFGS)"]
    by = {r["model"]: r for r in rows if r["region"] == "test"}
    assert by["PI-ESN-a, Alg. 1 (L-BFGS)"]["published"] == 0.25
    assert by["PI-ESN-a, Alg. 1 (L-BFGS)"]["reduction_pct"] == pytest.approx(50.0)
    assert math.isnan(by[PHYSICS_ALONE]["published"])
    assert base_model("PI-ESN, Alg. 1 (Adam)") == "PI-ESN"


def _row(mean, published, red=math.nan, pub_red=math.nan, quantity="MSE"):
    return dict(table="t", condition="c", model="PI-ESN-a", region="test", quantity=quantity,
                unit="cm^2", mean=mean, std=0.0, n_runs=1, n_excluded=0, published=published,
                reduction_pct=red, published_reduction_pct=pub_red)


def test_verdict_tolerance_bands():
    f = VALUE_FACTOR
    outcomes = [c.outcome for c in checks([_row(f * 0.1, 0.1), _row(f * 0.1 * 1.01, 0.1),
                                           _row(0.1 / f / 1.01, 0.1)])]
    assert outcomes == ["reproduced", "worse", "better"]
    # a speed-up is better when larger
    assert checks([_row(3 * f, 3.0, quantity="speed-up")])[0].outcome == "reproduced"
    assert checks([_row(3 * f * 1.1, 3.0, quantity="speed-up")])[0].outcome == "better"
    # reductions: within REDUCTION_POINTS percentage points
    red = [c for c in checks([_row(0.1, math.nan, 80.0, 80.0 + REDUCTION_POINTS),
                              _row(0.1, math.nan, 50.0, 80.0)]) if c.what == "reduction"]
    assert [c.outcome for c in red] == ["reproduced", "worse"]
    # every run excluded: not measured, not silently dropped
    r = _row(math.nan, 0.1)
    r["n_runs"] = 0
    assert checks([r])[0].outcome == "not measured"
    # wall times in seconds are not compared across machines
    assert checks([_row(1.0, 3.9, quantity="wall time")]) == []


def test_verdict_names_counts_and_the_physics_floor():
    rows = [_row(0.4, 0.1, 10.0, 83.0)]
    phys = dict(rows[0], model=PHYSICS_ALONE, mean=0.0, published=math.nan,
                published_reduction_pct=math.nan)
    lines = verdict(rows + [phys])
    assert lines[0].startswith("verdict: 0 of 2 published numbers reproduced")
    assert "0 better, 2 worse, 0 not measured" in lines[0]
    assert any("MSE 0.4 against 0.1 cm^2 (4x the published)" in line for line in lines)
    last = " ".join(lines[-1].split())  # one wrapped line
    assert last.startswith("physics alone: t c test MSE 0 against 0.4 cm^2")
    assert last.endswith("the networks do not beat the physics they are given.")
    assert any("Read this first" in line for line in lines)  # 2 worse: where it is explained


def test_the_physics_floor_calls_two_errors_at_rounding_a_tie():
    # data made by the physics' own steps: physics 0 and a hybrid at 1e-31
    # against an ESN at 8.6 are both exact, and neither beats the other
    rows = [dict(_row(8.6, 0.1), model="ESN"), dict(_row(1.06e-31, 0.1), model="hybrid")]
    phys = dict(rows[0], model=PHYSICS_ALONE, mean=0.0, published=math.nan)
    last = " ".join(physics_floor(rows + [phys])[-1].split())
    assert last.endswith("for the best network (hybrid): a tie: both are exact to rounding "
                         "(below 1e-20 of the ESN's MSE).")
    rows[1]["mean"] = 1e-6  # a real error, if a small one, is not a tie
    last = " ".join(physics_floor(rows + [phys])[-1].split())
    assert last.endswith("do not beat the physics they are given.")


def test_published_values_agree_with_the_dissertations_own_relations():
    # table 6 prints a reduction beside each pair of MSEs: recompute it from the stored MSEs;
    # a mismatch is either a mistyped MSE here or one of the text's known slips
    for key, printed in PRINTED_REDUCTIONS.items():
        table, cond, region = key
        esn = PUBLISHED[(table, cond, "ESN", region)]
        pi = PUBLISHED[(table, cond, "PI-ESN-a", region)]
        matches = round(reduction_pct(esn, pi)) == printed
        assert matches != (key in KNOWN_MISPRINTS), (key, reduction_pct(esn, pi), printed)
    # the text derives the data loss's share of the weight from the final s_d, s_f
    for fig, ((s_d, s_f), share) in PRINTED_WEIGHTS.items():
        w_d, w_f = math.exp(-s_d), math.exp(-s_f)
        assert 100 * w_d / (w_d + w_f) == pytest.approx(share, abs=0.1), fig  # 1 decimal
    # every published table has the ESN and a physics-informed model in both regions
    tables = {}
    for (table, cond, model, region) in PUBLISHED:
        tables.setdefault((table, cond), set()).add((model, region))
    for (table, cond), entries in tables.items():
        if table == "runtime":
            continue
        assert {("ESN", "colloc"), ("ESN", "test")} <= entries, (table, cond)
        pis = {m for m, _ in entries} - {"ESN"}
        assert pis and all({(m, "colloc"), (m, "test")} <= entries for m in pis), (table, cond)
    # the published speed-up is the ratio of the published times
    rt = {k[2:]: v for k, v in PUBLISHED.items() if k[0] == "runtime"}
    assert rt[("Gekko", "speed-up")] == pytest.approx(
        rt[("Gekko", "seconds")] / rt[("PI-ESN-a free run", "seconds")])


def test_physics_alone_is_the_plants_euler_run_and_the_vectorised_rollout_agrees():
    from sklearn_piesn.datasets import make_four_tank
    from sklearn_piesn.systems import ElectricSubmersiblePump

    data = make_four_tank(n_train=300, n_val=0, n_colloc=200, n_test=200)
    pred = physics_alone(data.plant, data.U[300:], U_past=data.U[:300], Y_past=data.Y[:300],
                         dt=data.dt)
    # the four-tank data are explicit Euler at dt: the physics alone is exact
    np.testing.assert_allclose(pred, data.Y[300:], rtol=0, atol=1e-9)
    # a batched rollout of many scenarios equals one simulate call per scenario
    plant = ElectricSubmersiblePump()
    rng = np.random.default_rng(0)
    U = np.repeat(rng.uniform([35, 0.1], [65, 1.0], (3, 8, 2)), 40, axis=1)
    y0 = np.array([70e5, 20e5, 0.01])
    Y = euler_rollout(plant, U, y0, 0.01)
    for k in range(3):
        np.testing.assert_allclose(Y[k], plant.simulate(U[k], y0, 0.01, method="euler"),
                                   rtol=1e-12)
    with pytest.raises(ValueError, match="full measured state"):
        physics_alone(data.plant, data.U[300:], U_past=data.U[:300], Y_past=data.Y[:300, :2],
                      dt=data.dt)


def test_the_estimators_warnings_become_run_columns_and_others_pass_on():
    import warnings

    from sklearn_piesn.exceptions import OutputRangeWarning

    def call():
        warnings.warn("far outside", OutputRangeWarning)
        warnings.warn("something else", RuntimeWarning)
        return 3

    with pytest.warns(RuntimeWarning, match="something else"):
        result, flags = recording(call)
    assert result == 3
    assert flags == {"left_output_range": True, "physics_not_used": False,
                     "physics_mismatch": False, "hybrid_not_chosen": False}


def test_search_covers_the_leak_rate_and_keeps_the_experiments_own():
    from sklearn_piesn.datasets import make_four_tank

    data = make_four_tank(n_train=300, n_val=0, n_colloc=10, n_test=10)
    params = dict(n_reservoir=20, leak_rate=0.15, washout=20, random_state=0,
                  input_range=data.input_range, output_range=data.output_range)
    best, info = grid_search_esn(params, data.U[:300], data.Y[:300], 100, QUICK_GRID)
    assert "leak_rate" in info["searched"]
    n_leak = len(set(QUICK_GRID["leak_rate"]) | {0.15})
    others = np.prod([len(v) for k, v in QUICK_GRID.items() if k != "leak_rate"])
    assert info["n_candidates"] == n_leak * others
    assert best["leak_rate"] in set(QUICK_GRID["leak_rate"]) | {0.15}


# the two longest sweeps (8 to 12 s each on 2 cores) run with -m slow; the
# default run keeps the others, which go through the same runner, tables and
# files (the ESP's too, whose speed-up rows only it checks)
_LONG_TINY = ("reservoir-size", "data-size")


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in _LONG_TINY
                                  else n for n in DISSERTATION_EXPERIMENTS])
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
    assert {"ESN", PHYSICS_ALONE} <= models and models & {"PI-ESN", "PI-ESN-a"}
    if name in DISSERTATION_EXPERIMENTS:  # Algorithm 1 as published beside the default
        assert any(", Alg. 1 (" in m for m in models)
    mse_rows = [r for r in result.rows if r["table"] != "runtime"]
    assert all(np.isfinite(r["mean"]) and r["mean"] >= 0 for r in mse_rows)
    assert all(r["unit"] in ("dimensionless", "cm^2", "min-max scaled") for r in mse_rows)
    report = result.report()
    assert "verdict:" in report and payload["verdict"] == result.verdict
    assert report.endswith("\n".join(result.verdict))
    if name == "esp":
        speed = [r for r in result.rows if r["region"] == "speed-up" and r["n_runs"]]
        assert speed and all(r["mean"] > 0 for r in speed)
        for cond in ("1 scenario", "2 scenarios"):
            timed = {r["model"] for r in result.rows if r["condition"] == cond
                     and r["region"] == "seconds" and r["n_runs"]}
            assert {"explicit Euler, vectorised", "scipy LSODA", "scipy Radau"} <= timed
            assert any(m.endswith("free run") for m in timed)
        # the published Gekko speed-up is checked (not measured without gekko)
        gekko = [c for c in checks(result.rows) if c.what == "speed-up"]
        assert len(gekko) == 1 and gekko[0].published == pytest.approx(98.5 / 3.9)


@pytest.fixture(scope="module")
def tiny_four_tank():
    return run_experiment("four-tank", Context(profile="tiny", seed=0, progress=False))


def test_physics_alone_is_exact_on_euler_data_and_not_with_a_wrong_mu(tiny_four_tank):
    four = tiny_four_tank
    phys = [r for r in four.rows if r["model"] == PHYSICS_ALONE]
    assert phys and all(r["mean"] < 1e-20 for r in phys)
    assert "MSE [cm^2]" in four.report()
    mu = run_experiment("mu-robustness", Context(profile="tiny", seed=0, progress=False))
    wrong = [r for r in mu.rows if r["model"] == PHYSICS_ALONE and r["region"] == "test"]
    assert wrong and all(r["mean"] > 1e-12 for r in wrong)


def _fit(model, steps, kept, ridge, ok=True, ran=None):
    return dict(model=model, ok=ok, algorithm_1="Alg. 1" in model if ran is None else ran,
                refinement_steps=steps, refinement_kept=kept, ridge_readout=ridge)


def test_refinement_notes_count_the_kept_steps():
    alg1 = "PI-ESN-a, Alg. 1 (L-BFGS)"
    (note,) = refinement_notes([_fit(alg1, 2, 0, True), _fit("ESN", 0, 0, True)])
    assert note.startswith(f"refinement: {alg1} kept none of the 2 steps it proposed (1 fit;")
    assert "its rows repeat the ESN's" in note
    (note,) = refinement_notes([_fit(alg1, 3, 0, True), _fit(alg1, 4, 2, False),
                                _fit(alg1, 9, 9, False, ok=False)])  # a failed fit: not counted
    assert "kept 2 of the 7 steps it proposed (2 fits;" in note
    assert "1 of the 2 fits kept none (1 returned the ESN's ridge readout" in note
    # no refinement ran (the package's default training): nothing to say
    assert refinement_notes([_fit("PI-ESN-a", 0, 0, False)]) == []
    # Algorithm 1 ran, but the held-out check admitted no step
    (note,) = refinement_notes([_fit(alg1, 0, 0, True), _fit(alg1, 0, 0, True)])
    assert note.startswith(f"refinement: {alg1} ran no step in its 2 fits")
    assert note.endswith("its rows repeat the ESN's).")


def test_the_headline_table_says_when_algorithm_1_kept_no_step(tiny_four_tank):
    recs = {r["model"]: r for r in tiny_four_tank.records}
    alg1, esn = recs["PI-ESN-a, Alg. 1 (L-BFGS)"], recs["ESN"]
    assert alg1["algorithm_1"] and alg1["refinement_steps"] == alg1["n_iter"] - 1 >= 0
    assert not recs["PI-ESN-a"]["algorithm_1"]   # the default runs no refinement
    notes = [n for n in tiny_four_tank.notes if n.startswith("refinement: PI-ESN-a, Alg. 1")]
    # printed wrapped at the report's width
    assert len(notes) == 1 and " ".join(notes[0].split()) in " ".join(
        tiny_four_tank.report().split())
    assert max(len(line) for line in tiny_four_tank.report().splitlines()
               if line.startswith(("note:", "      "))) <= 100
    kept, steps = alg1["refinement_kept"], alg1["refinement_steps"]
    said = ("ran no step in its 1 fit" if steps == 0 else
            f"kept {'none' if kept == 0 else kept} of the {steps}")
    assert said in notes[0]
    if alg1["ridge_readout"]:  # the ESN's readout: its free run, to the last digit
        assert (alg1["mse_colloc"], alg1["mse_test"]) == (esn["mse_colloc"], esn["mse_test"])
        assert "its rows repeat the ESN's" in notes[0]


def test_seed_fixes_the_numbers():
    a = run_experiment("vdp-unforced", Context(profile="tiny", seed=3, progress=False))
    b = run_experiment("vdp-unforced", Context(profile="tiny", seed=3, progress=False))
    assert [r["mean"] for r in a.rows] == [r["mean"] for r in b.rows]


def test_unknown_profile_is_refused():
    with pytest.raises(ValueError, match="profile"):
        run_experiment("vdp-forced", Context(profile="huge"))
