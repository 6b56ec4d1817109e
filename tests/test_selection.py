"""The PI-ESN-a's trust decision (``_selection``), on given held-out runs.

The checks here stand in for :class:`~sklearn_piesn._refinement.HeldOutCheck`
with fixed runs per readout, so that the bar, the ordering and the
acceptance are tested against their closed forms, not through seeds of an
end-to-end fit.
"""

import numpy as np
import pytest

from sklearn_piesn._pretraining import Candidate
from sklearn_piesn._refinement import HeldOutRun
from sklearn_piesn._selection import TRUST_MARGIN, select


class _FixedRuns:
    """A held-out check whose runs are given per readout (keyed by ``W[0, 0]``)."""

    def __init__(self, runs, restarts=None):
        self.runs, self.restarts = runs, restarts or {}

    def run(self, W, with_probe=True):
        r = self.runs[float(W[0, 0])]
        return r if with_probe else HeldOutRun(r.stretch_error, r.stretch_error,
                                               r.deviation, r.max_excess)

    def restart_excess(self, W, run=None):
        return np.asarray(self.restarts.get(float(W[0, 0]), []), float)


def _cand(key, label=None):
    return Candidate(label or f"physics w={key}", 1.0, 1.0, np.full((1, 1), key))


def _run(stretch, probe=0.0, deviation=0.0):
    return HeldOutRun(stretch, stretch + probe, deviation, 0.0)


ESN = np.zeros((1, 1))


def test_the_bar_is_the_noise_floor_plus_the_margin_of_the_esn_excess():
    esn = _FixedRuns({0.0: _run(0.010)})
    sel = select([_cand(1.0)], ESN, esn, _FixedRuns({1.0: _run(0.004)}),
                 physics_error=0.003, noise_floor=0.002)
    assert sel.bar == pytest.approx(0.002 + TRUST_MARGIN * (0.010 - 0.002))
    assert [c.label for c in sel.ranking] == ["physics w=1.0"]
    # a floor above the ESN's own error is no floor: the bar is the ESN's error
    sel = select([_cand(1.0)], ESN, esn, _FixedRuns({1.0: _run(0.004)}),
                 physics_error=0.003, noise_floor=0.05)
    assert sel.bar == pytest.approx(0.010) and sel.noise_floor == pytest.approx(0.010)


def test_physics_that_misses_the_bar_confirms_no_candidate():
    esn = _FixedRuns({0.0: _run(0.010)})
    sel = select([_cand(1.0)], ESN, esn, _FixedRuns({1.0: _run(0.001)}),
                 physics_error=0.006, noise_floor=0.0)   # bar 0.005
    assert sel.ranking == [] and sel.bar == pytest.approx(0.005)
    assert "physics alone scored 0.006" in sel.explain()


def test_candidates_rank_by_error_unless_the_physics_is_validated():
    esn = _FixedRuns({0.0: _run(0.010)})
    runs = {1.0: _run(0.0030, deviation=0.5), 2.0: _run(0.0040, deviation=0.1),
            3.0: _run(0.0070)}                             # above the bar 0.005
    cands = [_cand(k) for k in (1.0, 2.0, 3.0)]
    # the physics no better than a rough prior (0.0045 > best 0.003): by error
    sel = select(cands, ESN, esn, _FixedRuns(runs), physics_error=0.0045)
    assert not sel.physics_validated
    assert [c.label for c in sel.ranking] == ["physics w=1.0", "physics w=2.0"]
    # the physics as good as the best candidate: by closeness to its trajectory
    sel = select(cands, ESN, esn, _FixedRuns(runs), physics_error=0.0030)
    assert sel.physics_validated
    assert [c.label for c in sel.ranking] == ["physics w=2.0", "physics w=1.0"]
    assert sel.deviations == {"physics w=1.0": 0.5, "physics w=2.0": 0.1}


def test_a_candidate_is_accepted_only_within_the_bar_and_the_esn_probe_charge():
    esn = _FixedRuns({0.0: _run(0.010, probe=0.002)})
    sel = select([_cand(1.0)], ESN, esn, _FixedRuns({1.0: _run(0.001)}), physics_error=0.001)
    assert sel.esn_penalty == pytest.approx(0.002)
    assert sel.accepts(_run(0.004, probe=0.002))            # as stable as the ESN
    assert not sel.accepts(_run(0.004, probe=0.0021))       # charged more on the probe
    assert not sel.accepts(_run(0.0051))                    # above the bar 0.005


def test_restarted_segments_reject_a_candidate_that_leaves_where_the_esn_stays():
    esn = _FixedRuns({0.0: _run(0.010)}, restarts={0.0: [0.0, 2.0, 0.0]})
    sel = select([_cand(1.0)], ESN, esn, _FixedRuns({1.0: _run(0.001)}), physics_error=0.001)
    assert sel.stable_where_the_esn_is([0.0, 5.0, 0.0], tolerance=0.5)   # the ESN left too
    assert not sel.stable_where_the_esn_is([0.9, 0.0, 0.0], tolerance=0.5)
