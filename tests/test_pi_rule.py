"""The PI-ESN-a's readouts through the one rule (``training._pi_rule``).

The rule itself (``training._rule.choose``) is tested in test_hybrid.py; here,
how the PI-ESN-a's candidates enter it: their order of simplicity, their
held-out free runs against a direct computation, and the probe's charge.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sklearn_piesn import PhysicsInformedESNRegressor
from sklearn_piesn._pretraining import Candidate
from sklearn_piesn.training._pi_rule import HeldOutEnd, choose_readout, readout_candidates
from sklearn_piesn.training._rule import CandidateScore, choose, simplicity

from test_piesn import DT, first_order_data, first_order_fit, first_order_residual


def _pi(weight, ridge, score):
    return CandidateScore(f"PI-ESN-a w={weight:g}", "pi", weight, ridge, score, 0.0)


def test_the_esn_is_simplest_and_a_lighter_physics_weight_simpler():
    esn = CandidateScore("ESN", "esn", None, 1e-6, 0.0, 0.0)
    light, heavy = _pi(0.3, 1e-6, 0.0), _pi(3.0, 1e-6, 0.0)
    strong = _pi(3.0, 1e-4, 0.0)
    order = sorted([heavy, strong, light, esn], key=simplicity)
    assert order == [esn, light, strong, heavy]
    # every hybrid and the physics alone are simpler than the ESN
    input_hybrid = CandidateScore("input hybrid", "hybrid", "input", 1e-6, 0.0, 0.0)
    assert simplicity(input_hybrid) < simplicity(esn)


def test_a_physics_taught_readout_replaces_the_esn_only_beyond_the_standard_error():
    rng = np.random.default_rng(0)
    noise = rng.normal(1.0, 0.3, 400) ** 2
    esn = CandidateScore("ESN", "esn", None, 1e-6, float(noise.mean()), 0.0)
    # a physics-taught readout 1% better than the ESN, within the noise: the ESN
    pi = _pi(1.0, 1e-6, float(0.99 * noise.mean()))
    assert choose([esn, pi], step_errors=np.stack([noise, 0.99 * noise])).winner is esn
    # half as bad, far beyond it: the physics-taught readout
    pi2 = _pi(1.0, 1e-6, float(0.5 * noise.mean()))
    assert choose([esn, pi2], step_errors=np.stack([noise, 0.5 * noise])).winner is pi2


def test_the_readout_candidates_carry_their_weight_and_ridge():
    cands = [Candidate("physics w=0.3, ridge x10", 0.3, 10.0, np.ones((1, 2))),
             Candidate("physics w=3, ridge x0.1", 3.0, 0.1, np.zeros((1, 2)))]
    out = readout_candidates(np.full((1, 2), 2.0), cands, 1e-5)
    assert [(r.score.kind, r.score.variant) for r in out] == [("esn", None), ("pi", 0.3),
                                                              ("pi", 3.0)]
    assert [r.score.ridge for r in out] == pytest.approx([1e-5, 1e-4, 1e-6])
    assert out[0].W_out[0, 0] == 2.0 and out[2].W_out is cands[1].W_out


@pytest.fixture(scope="module")
def fitted():
    return first_order_fit(first_order_residual)


def test_exact_physics_wins_with_a_physics_taught_readout(fitted):
    pi, _, _ = fitted
    choice = pi.model_choice_
    assert choice.validated and choice.winner.kind == "pi"
    assert pi.physics_weight_ == choice.winner.variant
    # one candidate per readout of the grid, and the ESN
    assert len(choice.candidates) == 1 + 12


def test_the_fit_hands_the_rule_the_held_out_end_it_describes(monkeypatch):
    """What _rule_choice passes: the head, the held-out end, the collocation
    inputs after it, the physics alone's state at its end, the output envelope."""
    from sklearn_piesn import _piesn_fit

    seen = {}
    real = _piesn_fit.choose_readout

    def spy(net, readouts, end, observed):
        seen["end"] = end
        return real(net, readouts, end, observed)

    monkeypatch.setattr(_piesn_fit, "choose_readout", spy)
    pi, U, Y = first_order_fit(first_order_residual)
    end = seen["end"]
    n_head = 400 - len(end.U_held)
    assert n_head == 320                      # validation_fraction=0.2 of 400
    assert_allclose(end.U_history, U[:n_head])
    assert_allclose(end.U_held, U[n_head:400])
    assert_allclose(end.Y_held, Y[n_head:400])
    assert_allclose(end.u_colloc, U[400:900])
    assert_allclose([end.lo, end.hi], [pi.output_envelope_.lo, pi.output_envelope_.hi])
    # the exact physics from the head's last state to the end of the stretch
    assert_allclose(end.physics_end, Y[399], atol=1e-12)
    assert_allclose(end.physics_step(Y[399:400], U[399:400]), Y[399:400] + DT * (
        -Y[399:400] + U[399:400]), rtol=1e-12)


def test_without_held_out_data_the_model_is_named_and_not_validated():
    U, Y = first_order_data(1200, seed=4)
    pi = PhysicsInformedESNRegressor(n_reservoir=40, washout=20, random_state=0,
                                     input_range=(0, 1), output_range=(0, 1),
                                     residual=first_order_residual, validation_fraction=0)
    pi.fit(U[:400], Y[:400], u_colloc=[U[400:900]])
    choice = pi.model_choice_
    assert not choice.validated and choice.candidates == ()
    assert choice.winner.kind == "pi" and choice.winner.variant == pi.physics_weight_ > 0
    assert pi.validation_scores_ == {}


def _end(pi, U, Y, hi=1.0, n_head=320, n=400, **kw):
    net = pi._network()
    X_s = pi.output_scaler_.transform(Y[:n])
    return net, HeldOutEnd(U[:n_head], X_s[:n_head], U[n_head:n], Y[n_head:n],
                           np.zeros(1), np.full(1, hi), np.zeros(1), np.ones(1), **kw)


def test_the_held_out_error_is_the_normalised_mse_of_the_free_run(fitted):
    pi, U, Y = fitted
    net, end = _end(pi, U, Y, hi=2.0)
    choice = choose_readout(net, readout_candidates(pi.W_out_, [], 1e-6), end, np.array([0]))
    # the same free run through the estimator's own predict, over the span 2 squared
    P = pi.predict(U[320:400], U_past=U[:320], Y_past=Y[:320])
    assert_allclose(choice.winner.held_out_error, np.mean((P - Y[320:400]) ** 2) / 4.0,
                    rtol=1e-9)


def test_a_readout_whose_loop_diverges_loses(fitted):
    pi, U, Y = fitted
    net, end = _end(pi, U, Y)
    W = pi.W_out_
    # the fitted readout scaled up 40 x: its feedback loop is unstable
    unstable = Candidate("physics w=3, ridge x1", 3.0, 1.0, 40.0 * W)
    choice = choose_readout(net, readout_candidates(W, [unstable], 1e-6), end,
                            np.array([0]))
    bad = choice.best("pi")
    assert not bad.score < 1.0
    assert choice.winner.kind == "esn"


def test_the_physics_alone_widens_the_probe_envelope(fitted):
    # a readout that follows the physics beyond the record's range is not
    # charged for it: the probe's envelope takes in where the physics goes
    pi, U, Y = fitted

    def step(s, u):
        return s + DT * (-s + u)

    net, narrow = _end(pi, U, Y, hi=0.5)
    _, wide = _end(pi, U, Y, hi=0.5, physics_step=step, physics_end=Y[399])
    readouts = readout_candidates(pi.W_out_, [], 1e-6)
    charged = choose_readout(net, readouts, narrow, np.array([0])).winner
    free = choose_readout(net, readouts, wide, np.array([0])).winner
    # held at u = 1 the plant settles at 1, above the envelope's 0.5
    assert charged.probe_penalty > 0
    assert free.probe_penalty < 1e-3 * charged.probe_penalty
