"""The grey-box studies (reproduce mismatch, hidden-states): tiny runs and their targets."""

import json
import os
import re

import numpy as np
import pytest

from sklearn_piesn._experiments import Context, run_experiment
from sklearn_piesn._experiments._greybox import (ESPWithChokeOffset, FourTankWithLeaks,
                                                 VanDerPolWithFriction, hybrid_targets,
                                                 mismatch_targets)
from sklearn_piesn.systems import ElectricSubmersiblePump, FourTank, VanDerPol


@pytest.mark.parametrize("name", ["mismatch", "hidden-states"])
def test_tiny_study_writes_files_and_checks_its_targets(name, tmp_path):
    result = run_experiment(name, Context(profile="tiny", seed=0, progress=False))
    names = {os.path.basename(f) for f in result.save(str(tmp_path))}
    assert {"summary.csv", "runs.csv", "results.json"} <= names
    assert any(n.endswith(".png") for n in names)
    payload = json.loads((tmp_path / "results.json").read_text())
    assert payload["verdict"] == result.verdict
    assert result.verdict[0].startswith("verdict: ")
    # every target line states its outcome as a word of its own after ': ' or '('
    assert result.targets and all(re.search(r"(: |\()(met|MISSED)\b", t)
                                  for t in result.targets), result.targets
    assert result.n_excluded == 0
    # the warnings recorded per run are counted in a note, as cli.rst says
    from sklearn_piesn._experiments._settings import COUNTED_WARNINGS
    hits = {col: sum(bool(r.get(col)) for r in result.records) for col in COUNTED_WARNINGS}
    counted = [n for n in result.notes if n.startswith("warnings recorded per run")]
    assert len(counted) == (1 if any(hits.values()) else 0)
    for col, hit in hits.items():
        assert (f"{col} (" in counted[0]) == bool(hit) if counted else not hit
    models = {r["model"] for r in result.records}
    if name == "mismatch":
        assert {"ESN", "physics (user's)", "physics (estimated)", "PI-ESN-a (frozen)",
                "PI-ESN-a (estimated)", "hybrid"} <= models
        # exact physics: the user's physics alone is the plant's own Euler run
        exact = [r for r in result.records if r["condition"] == "(a) exact"
                 and r["model"] == "physics (user's)"]
        assert all(r["mse_test"] < 1e-12 for r in exact)
    else:
        for model in ("PI-ESN-a", "hybrid"):
            rows = [r for r in result.records if r["model"] == model]
            assert rows and all(k in r for r in rows for k in ("hidden_rmse_h3",
                                                               "hidden_rmse_h4"))


def test_targets_count_runs_worse_than_their_esn():
    recs = []
    for run, (esn, frozen) in enumerate([(1.0, 1.05), (1.0, 1.2)]):
        base = dict(table="p", condition="(a) exact", run=run, ok=True)
        recs += [dict(base, model="ESN", mse_test=esn),
                 dict(base, model="physics (user's)", mse_test=0.5),
                 dict(base, model="PI-ESN-a (frozen)", mse_test=frozen),
                 dict(base, model="PI-ESN-a (estimated)", mse_test=0.4)]
    lines = mismatch_targets(recs)
    assert any("1 of 2" in line and "MISSED: runs [1]" in line for line in lines)
    assert any("0.4 against the better of ESN and user's physics 0.5: met" in line
               for line in lines)


def test_hybrid_targets_compare_with_the_best_baseline():
    recs = []
    for run in range(2):
        base = dict(table="four-tank", condition="(c) term missing", run=run, ok=True)
        recs += [dict(base, model="ESN", mse_test=1.0),
                 dict(base, model="physics (estimated)", mse_test=0.02),
                 dict(base, model="PI-ESN-a (estimated)", mse_test=0.5),
                 dict(base, model="hybrid", mse_test=0.001 if run else 0.003,
                      winner_kind="hybrid" if run else "physics")]
    lines = hybrid_targets(recs)
    assert len(lines) == 1
    # mean 0.002 against the best baseline 0.02: 0.1 x, the target's bound
    assert "0.1 x the best" in lines[0] and ": met" in lines[0]
    assert "a hybrid in 1 of 2 runs" in lines[0]
    recs[-1]["mse_test"] = 0.01
    assert ": MISSED" in hybrid_targets(recs)[0]


@pytest.mark.parametrize("true, base, extra", [
    (FourTankWithLeaks(leak=0.01), FourTank(), np.array([-0.01 * 5.0, -0.01 * 6.0, 0, 0])),
    (VanDerPolWithFriction(friction=0.3), VanDerPol(), np.array([0.0, -0.3 * 0.5])),
])
def test_missing_terms_are_one_term_on_the_plant(true, base, extra):
    y = np.array([5.0, 6.0, 2.0, 1.0]) if isinstance(base, FourTank) else np.array([1.0, 0.5])
    u = np.array([2.0, 3.0]) if isinstance(base, FourTank) else np.array([0.7])
    np.testing.assert_allclose(true.rhs(y, u) - base.rhs(y, u), extra, atol=1e-12)


def test_the_choke_offset_opens_the_choke():
    y, u = np.array([8e6, 3e6, 0.01]), np.array([50.0, 0.5])
    shifted = ElectricSubmersiblePump().algebraic(y, u + np.array([0.0, 0.08]))
    assert ESPWithChokeOffset(choke_offset=0.08).algebraic(y, u).q_c == pytest.approx(
        shifted.q_c, rel=1e-12)
