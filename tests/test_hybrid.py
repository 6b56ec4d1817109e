"""The hybrid model: the physics step, the hybrid network, the rule, the estimator."""

import pickle
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import clone

from sklearn_piesn import ESNRegressor, HybridESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn._experiments._mismatch_setup import FourTankWithLeaks
from sklearn_piesn._experiments._rig import rig_run
from sklearn_piesn._rollout import solve_forward
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.datasets import aprbs, make_four_tank
from sklearn_piesn.physics._step import PhysicsStep
from sklearn_piesn.systems import FourTank, Plant
from sklearn_piesn.training._hybrid_fit import split_record
from sklearn_piesn.training._hybrid_network import VARIANTS
from sklearn_piesn.training._rule import (EXACT_SCORE, CandidateScore, choose, penalised_error,
                                          standard_error)

SMALL = dict(n_train=600, n_val=0, n_colloc=0, n_test=300)


def _leaky_tank(noise=0.0, seed=0, observed=None):
    """Four-tank data from a plant with leaks that FourTank's equations lack."""
    return make_four_tank(plant=FourTankWithLeaks(leak=0.006), noise=noise, random_state=seed,
                          observed=observed, **SMALL)


def _fit(d, **kw):
    kw = dict(dict(n_reservoir=80, feedback_scaling=0.2, washout=30,
                   input_range=d.input_range, output_range=d.output_range,
                   residual=FourTank().residual(d.dt), random_state=0), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        return HybridESNRegressor(**kw).fit(d.U_train, d.Y_train)


def _mse(P, T):
    return float(np.mean((P - T) ** 2))


# ------------------------------------------------------------ the physics step
@pytest.mark.parametrize("scheme", ["euler", "rk4", "trapezoidal"])
def test_physics_step_is_one_step_of_the_forward_solve(scheme):
    residual = FourTank().residual(1.0, scheme=scheme)
    rng = np.random.default_rng(0)
    X = rng.uniform(1, 15, (7, 4))
    U = rng.uniform(0, 5, (7, 2))
    step = PhysicsStep.of(residual, X[0], U[0], np.full(4, 10.0))
    assert step.explicit == (scheme != "trapezoidal")
    expected = np.array([solve_forward(residual, x, u[None], np.full(4, 10.0))[0]
                         for x, u in zip(X, U)])
    # both solve F = 0 to the forward solve's tolerance (1e-9 of the state)
    assert_allclose(step(X, U), expected, rtol=1e-8, atol=1e-8)


def test_physics_step_of_a_plain_function_detects_an_explicit_scheme():
    def euler(x_next, x, u):
        return x_next - x - 0.1 * (-x + u)

    def implicit(x_next, x, u):
        return x_next - x - 0.1 * (-x_next ** 3 + u)

    one = np.ones((1, 1))
    assert PhysicsStep.of(euler, one, one, np.ones(1)).explicit
    step = PhysicsStep.of(implicit, one, one, np.ones(1))
    assert not step.explicit
    x_next = step(one, one)
    assert abs(float(implicit(x_next, one, one)[0, 0])) < 1e-9


# ------------------------------------------------------------ the rule
def test_rule_picks_the_lowest_score_and_the_first_on_a_tie():
    a = CandidateScore("ESN", "esn", None, 1e-5, 0.3, 0.0)
    b = CandidateScore("physics (user)", "physics", "user", None, 0.1, 0.05)
    c = CandidateScore("output hybrid", "hybrid", "output", 1e-3, 0.1, 0.05)
    d = CandidateScore("full hybrid", "hybrid", "full", 1e-3, 0.01, np.inf)
    choice = choose([a, b, c, d])
    assert choice.winner is b                  # 0.15 beats 0.3; tie with c goes to b
    assert choice.best("hybrid") is c          # d's probe left the envelope for good
    assert choose([d, a]).winner is a
    assert "physics (user): 0.15" in choice.summary()


def test_penalised_error_closed_form():
    Y = np.array([[0.0, 1.0], [2.0, 1.0]])
    pred = np.array([[[1.0, 1.0], [2.0, 3.0]]])
    probe = np.array([[[0.0, 5.0], [-3.0, 1.0]]])     # output 1 at 5 > hi 2; output 0 at -3 < lo -1
    lo, hi = np.array([-1.0, 0.0]), np.array([3.0, 2.0])
    held, pen = penalised_error(Y, pred, probe, lo, hi)
    # SSE per output (1, 4), spans (4, 2): mean(1/(2*16), 4/(2*4))
    assert held[0] == pytest.approx(np.mean([1 / 32, 4 / 8]))
    # charges d^2: output 0 2^2, output 1 3^2
    assert pen[0] == pytest.approx(np.mean([4 / 32, 9 / 8]))
    # the probe charged against a wider envelope (where the physics goes):
    # nothing outside, nothing charged; the held-out error keeps its spans
    held_w, pen_w = penalised_error(Y, pred, probe, lo, hi, np.array([-3.0, 0.0]),
                                    np.array([3.0, 5.0]))
    assert pen_w[0] == 0.0 and held_w[0] == held[0]
    held, pen = penalised_error(Y, np.full((1, 2, 2), np.nan), probe, lo, hi)
    assert held[0] == np.inf


def test_probe_charge_grows_from_zero_with_the_excursion():
    # a model parked a hair below an empty tank is charged that hair squared,
    # not the output's variance: the charge is continuous at the bound
    Y = np.array([[0.0], [5.0], [10.0]])          # variance 16.7
    pred = Y[None].copy()
    lo, hi = np.array([0.0]), np.array([10.0])
    pens = [penalised_error(Y, pred, np.full((1, 50, 1), -d), lo, hi)[1][0]
            for d in (0.0, 1e-3, 1e-2, 1e-1, 1.0)]
    assert pens[0] == 0.0
    assert pens[1] == pytest.approx(50 * 1e-6 / (3 * 100))
    assert np.allclose(np.diff(np.log10(pens[1:])), 2.0)   # d^2: two decades a decade


def test_split_holds_out_the_end_of_each_long_enough_sequence():
    assert split_record([500, 60, 500], 0.2, 20).head == [400, 60, 400]
    assert not split_record([500], 0.0, 20).validated
    assert not split_record([80], 0.2, 50).validated


# ------------------------------------------------------------ the hybrid network
@pytest.mark.parametrize("variant", ["output", "full", "parallel"])
def test_a_zero_correction_is_the_physics_alone(variant):
    d = make_four_tank(**SMALL)
    est = _fit(d, hybrid=variant, correction_ridge=1.0, validation_fraction=0.0)
    net = est.hybrid_network_
    W0 = np.zeros_like(est.W_correction_)
    hist = est.reconstructed_states_[0]
    start = net.warm_up(d.U_train, hist)
    S, P, _ = net.run(W0, start, d.U_test[:, None, :])
    physics = est.predict_physics(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(S[:, 0], physics, rtol=1e-12, atol=1e-12)
    assert_allclose(P[:, 0], physics, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("variant", VARIANTS)
def test_batched_rows_run_as_each_row_alone(variant):
    d = _leaky_tank()
    est = _fit(d, hybrid=variant, correction_ridge=1e-3, readout_input=variant == "output",
               fit_intercept=variant == "input", validation_fraction=0.0)
    U = np.stack([d.U_test[:100], d.U_test[100:200], d.U_test[200:300]])
    batch = est.predict(U, U_past=d.U_train, Y_past=d.Y_train)
    for k in range(3):
        one = est.predict(U[k], U_past=d.U_train, Y_past=d.Y_train)
        assert_allclose(batch[k], one, rtol=1e-10, atol=1e-10)


def _run_by_the_equations(net, W_out, x0, s0, u0, U):
    """The free run of one row, transcribed from the module's equations in scaled units."""
    res, obs = net.reservoir, net.observed
    z = lambda s: (s - net.s_offset) / net.s_scale          # noqa: E731
    x, s, u, out = x0.copy(), s0.copy(), u0.copy(), []
    for u_n in U:
        p = net.physics(s[None], u[None])[0]
        u_s = (u_n - net.u_offset) / net.u_scale
        pre = res.W_in @ u_s + res.W @ x + res.W_b
        if net.feedback:
            pre += res.W_fb @ z(s)[obs]
        if net.physics_drives_reservoir:
            pre += net.W_p @ z(p)
        x = (1 - res.leak_rate) * x + res.leak_rate * np.tanh(pre)
        phi = np.concatenate([x, z(p) if net.backbone else [], u_s if net.readout_input else [],
                              [1.0] if net.fit_intercept else []])
        z_obs = W_out @ phi + (z(p)[obs] if net.backbone else 0.0)
        s_new = p.copy()
        s_new[obs] = z_obs * net.s_scale[obs] + net.s_offset[obs]
        out.append(s_new)
        s, u = (s_new if net.feedback else p), u_n
    return np.array(out)


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_free_run_is_the_modules_equations_for_shared_and_per_row_readouts(variant):
    # The run folds the scalings into its matrices and steps one row vector;
    # a line-by-line transcription of the equations must give the same
    # states, with one readout for every row and with one readout per row.
    d = _leaky_tank(observed=("h1", "h2"))
    est = _fit(d, hybrid=variant, correction_ridge=1e-3, readout_input=True,
               fit_intercept=True, validation_fraction=0.0, observed_states=[0, 1])
    net, W = est.hybrid_network_, est.W_correction_
    start = net.warm_up(d.U_train, est.reconstructed_states_[0]).repeat(3)
    rng = np.random.default_rng(1)
    W_rows = W * (1.0 + 0.3 * rng.standard_normal((3,) + W.shape))
    U = np.stack([d.U_test[:60], d.U_test[60:120], d.U_test[120:180]], axis=1)
    S_shared = net.run(W, start, U)[0]
    S_rows = net.run(W_rows, start, U)[0]
    for k in range(3):
        args = (start.x[k], start.s[k], start.u[k], U[:, k])
        assert_allclose(S_shared[:, k], _run_by_the_equations(net, W, *args),
                        rtol=1e-9, atol=1e-9)
        assert_allclose(S_rows[:, k], _run_by_the_equations(net, W_rows[k], *args),
                        rtol=1e-9, atol=1e-9)
    assert np.abs(S_rows[:, 0] - S_shared[:, 0]).max() > 1e-6


def test_a_parallel_run_shares_the_runs_of_rows_alike_and_reads_them_out_in_blocks(
        monkeypatch):
    # Nothing is fed back, so rows that start alike under the same inputs are
    # one run whatever their readouts; the readout comes after, in blocks of
    # steps (forced here to 7 steps).  Each row must still be its equations.
    from sklearn_piesn.training import _hybrid_network

    d = _leaky_tank(observed=("h1", "h2"))
    est = _fit(d, hybrid="parallel", correction_ridge=1e-3, readout_input=True,
               fit_intercept=True, validation_fraction=0.0, observed_states=[0, 1])
    net, W = est.hybrid_network_, est.W_correction_
    start = net.warm_up(d.U_train, est.reconstructed_states_[0]).repeat(4)
    W_rows = W * (1.0 + 0.3 * np.random.default_rng(2).standard_normal((4,) + W.shape))
    # rows 0 and 2, and 1 and 3, see the same inputs
    U = np.stack([d.U_test[:50], d.U_test[50:100]] * 2, axis=1)
    width = net.reservoir.n_units + len(net.s_scale)    # the run's row: x and p
    monkeypatch.setattr(_hybrid_network, "_READ_BLOCK", 7 * 4 * width)
    stepped, blocks = [], []
    step, read = PhysicsStep.rows, _hybrid_network.HybridNetwork._read_block
    monkeypatch.setattr(PhysicsStep, "rows",
                        lambda self, x, u: stepped.append(len(x)) or step(self, x, u))
    monkeypatch.setattr(_hybrid_network.HybridNetwork, "_read_block",
                        lambda self, lay, V, *a: blocks.append(len(V)) or read(self, lay, V, *a))
    S, P, end = net.run(W_rows, start, U)
    assert stepped == [2] * 50                           # two runs for four rows
    assert blocks == [7] * 7 + [1]                       # 50 steps in blocks of 7
    monkeypatch.undo()
    for k in range(4):
        ref = _run_by_the_equations(net, W_rows[k], start.x[k], start.s[k], start.u[k], U[:, k])
        assert_allclose(S[:, k], ref, rtol=1e-9, atol=1e-9)
    assert_array_equal(P[:, 0], P[:, 2])
    assert np.abs(S[:, 0] - S[:, 2]).max() > 1e-6
    assert_array_equal(end.x[1], end.x[3])
    assert_array_equal(end.u, U[-1])
    # the end carries on as the run would have: the second half from it
    # continues the run over the whole
    S_half = net.run(W_rows, net.run(W_rows, start, U[:20])[2], U[20:])[0]
    assert_allclose(S_half, S[20:], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("variant, readout_input, fit_intercept",
                         [("full", False, False), ("output", True, True),
                          ("input", True, False), ("full", False, True)])
def test_teacher_forcing_and_free_run_agree_on_their_first_step(variant, readout_input,
                                                                fit_intercept):
    # The teacher-forced rows and the free run are two paths through the same
    # equations: one step after the history they see the same state.
    d = _leaky_tank()
    est = _fit(d, hybrid=variant, correction_ridge=1e-3, readout_input=readout_input,
               fit_intercept=fit_intercept, validation_fraction=0.0)
    net, W = est.hybrid_network_, est.W_correction_
    U = np.vstack([d.U_train, d.U_test[:1]])
    S = np.vstack([d.Y_train, d.Y_test[:1]])
    rows = net.teacher_forced_rows(U, S, washout=len(U) - 1)
    z = rows.features @ W.T + (rows.physics if net.backbone else 0.0)
    tf = z * est.state_scaler_.scale_ + est.state_scaler_.offset_
    free = est.predict(d.U_test[:1], U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(tf, free, rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------ the estimator
def test_exact_physics_is_not_spoiled():
    d = make_four_tank(**SMALL)
    est = _fit(d)
    P = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    # Euler data, Euler physics: the physics alone is exact, and so is the model
    assert _mse(P, d.Y_test) / np.var(d.Y_test) < 1e-6


def test_a_missing_term_is_learned_beyond_both_baselines():
    d = _leaky_tank()
    # the hybrid itself: the rule's physics with a linear error term, which
    # this leak is exactly, has its own tests (test_linear_error.py)
    est = _fit(d, error_term=None)
    P = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    physics = est.predict_physics(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    esn = ESNRegressor(**{k: v for k, v in est.get_params().items()
                          if k in ESNRegressor().get_params()}).fit(d.U_train, d.Y_train)
    P_esn = esn.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert est.model_choice_.winner.kind == "hybrid"
    # the ESN inside is the plain ESN, bit for bit
    assert_array_equal(est.W_out_, esn.W_out_)
    better = min(_mse(physics, d.Y_test), _mse(P_esn, d.Y_test))
    assert _mse(P, d.Y_test) < 0.1 * better
    # the leak drains tanks 1 and 2; the physics of tanks 3 and 4 is exact, and
    # their targets are zero, so their correction vanishes
    assert np.all(est.correction_share_[:2] > 1e-3)
    assert np.all(est.correction_share_[2:] < 1e-9)
    c = est.predict_components(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(c.physics + c.correction, c.prediction, rtol=1e-12, atol=1e-12)
    assert_allclose(c.prediction, P)


def test_a_fit_builds_one_physics_step_per_residual(monkeypatch):
    # the folds, probes and refit share each residual's step (and its
    # compiled form); a step per network was built 21 times for these 3
    from sklearn_piesn.training import _hybrid_fit

    made = []
    make = _hybrid_fit.make_step
    monkeypatch.setattr(_hybrid_fit, "make_step",
                        lambda residual, *a: made.append(residual) or make(residual, *a))
    d = _leaky_tank()
    est = _fit(d, residual=FourTank().residual(1.0, estimate=("a1",)), error_term=None)
    assert est.model_choice_.winner.kind == "hybrid"  # the refit stepped a residual too
    # the user's, the heads' and the record's estimates
    assert len(made) == len({id(r) for r in made}) == 3


def test_hidden_states_are_stepped_by_the_physics():
    d = _leaky_tank(observed=("h1", "h2"))
    est = _fit(d, observed_states=[0, 1], residual=FourTank().residual(1.0))
    S = est.predict_states(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert S.shape == (len(d.U_test), 4)
    assert_allclose(S[:, [0, 1]], est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train))
    truth = d.states[len(d.U_train):]
    span = np.ptp(d.states, axis=0)
    rmse = np.sqrt(np.mean((S - truth) ** 2, axis=0)) / span
    # h3, h4 follow the user's leak-free physics from reconstructed states:
    # within 10% of their range (the leak acts on h1, h2 only)
    assert np.all(rmse[2:] < 0.10), rmse


def test_without_validation_the_named_variant_is_used():
    d = _leaky_tank()
    est = _fit(d, validation_fraction=0.0, hybrid="parallel")
    choice = est.model_choice_
    assert not choice.validated and choice.candidates == ()
    assert choice.winner.variant == "parallel"
    assert est.hybrid_network_.variant == "parallel"


def test_the_warning_names_the_rule_and_points_at_the_caller():
    d = make_four_tank(**SMALL)       # exact physics: the physics alone wins
    est = HybridESNRegressor(60, washout=30, residual=FourTank().residual(1.0),
                             output_range=d.output_range, random_state=0)
    with pytest.warns(ModelChoiceWarning, match="within one standard error") as rec:
        est.fit(d.U_train, d.Y_train)
    assert rec[0].filename == __file__
    assert est.model_choice_.winner.kind == "physics"
    assert est.model_choice_.summary() in str(rec[0].message)
    decision = est.model_choice_.decision()
    assert decision[1:] in str(rec[0].message) and est.model_choice_.winner.label in decision


def test_predict_needs_a_history_and_network_exports_refuse_the_physics():
    d = _leaky_tank()
    est = _fit(d)
    with pytest.raises(ValueError, match="U_past"):
        est.predict(d.U_test)
    # the network-only exports read the network alone: refused (the hybrid's own
    # exports are tested in test_hybrid_export.py)
    from sklearn_piesn.control import NetworkModule, casadi_step
    with pytest.raises(NotImplementedError, match="physics"):
        NetworkModule(est)
    with pytest.raises(NotImplementedError, match="physics"):
        casadi_step(est)


def test_several_sequences_hold_out_the_end_of_each():
    d = _leaky_tank()
    U, Y = d.U_train, d.Y_train
    est = HybridESNRegressor(60, washout=30, residual=FourTank().residual(1.0),
                             output_range=d.output_range, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        est.fit([U[:300], U[300:]], [Y[:300], Y[300:]])
    assert est.model_choice_.validated
    assert len(est.reconstructed_states_) == 2
    P = est.predict(d.U_test, U_past=U, Y_past=Y)
    assert np.all(np.isfinite(P))


def test_a_hybrid_at_washout_zero_scores_after_one_row_of_history():
    # the physics steps from the last measured state: washout=0 keeps one row
    d = _leaky_tank()
    est = _fit(d, washout=0, hybrid="output", correction_ridge=1.0, validation_fraction=0)
    assert est.model_choice_.winner.kind == "hybrid"
    U, Y = d.U_test, d.Y_test
    P = est.predict(U[1:], U_past=U[:1], Y_past=Y[:1])
    from sklearn.metrics import r2_score
    assert est.score(U, Y) == pytest.approx(r2_score(Y[1:], P), rel=1e-12)
    w = np.linspace(1.0, 2.0, len(U))
    assert est.score(U, Y, sample_weight=w) == est.score(U, Y, sample_weight=w[1:])
    with pytest.raises(ValueError, match="at least 1 step of inputs"):
        est.predict(U)
    # half a history is named as such, as the plain ESN names it
    with pytest.raises(ValueError, match=r"^U_past was given without Y_past: pass U_past and "
                                         r"Y_past together"):
        est.predict(U[1:], U_past=U[:1])
    with pytest.raises(ValueError, match=r"^Y_past was given without U_past"):
        est.predict(U[1:], Y_past=Y[:1])
    # fitted without a residual, no rule chose: the message says which
    plain = clone(est).set_params(residual=None).fit(d.U_train, d.Y_train)
    with pytest.raises(ValueError, match=r"^It was fitted with residual=None, so it is the "
                                         r"plain ESN: the prediction has no physics part"):
        plain.predict_components(U[1:], U_past=U[:1], Y_past=Y[:1])
    with pytest.raises(ValueError, match=r"washout=0, and at least one where the physics"):
        est.score(U[:1], Y[:1])


def test_a_plain_esn_too_short_to_score_names_its_washout_alone():
    d = _leaky_tank()
    esn = ESNRegressor(n_reservoir=30, washout=20, random_state=0).fit(d.U_train, d.Y_train)
    with pytest.raises(ValueError, match=r"history: washout=20\); got 10") as info:
        esn.score(d.U_test[:10], d.Y_test[:10])
    assert "physics" not in str(info.value)


def test_a_failed_fit_leaves_the_estimator_as_it_was():
    d = _leaky_tank()
    est = _fit(d, error_term=None)
    before = est.W_correction_.copy()
    with pytest.raises(ValueError):
        est.set_params(observed_states=[0, 7]).fit(d.U_train, d.Y_train)
    assert_array_equal(est.W_correction_, before)


def test_one_standard_error_rule_prefers_the_simpler_model():
    rng = np.random.default_rng(0)
    noise = rng.normal(1.0, 0.2, 200)             # per-step errors of the physics alone
    physics = CandidateScore("physics (estimated)", "physics", "estimated", None,
                             float(noise.mean()), 0.0)
    # a hybrid better on average, by less than the standard error of the
    # difference: not evidence enough to leave the user's equations
    slightly = noise - 0.005 + np.repeat([0.1, -0.1] * 5, 20)   # block SE 0.033
    hyb = CandidateScore("output hybrid", "hybrid", "output", 1e-4, float(slightly.mean()), 0.0)
    errors = np.stack([noise, slightly])
    assert hyb.score < physics.score
    assert physics.score - hyb.score < standard_error(noise - slightly)
    assert choose([physics, hyb], step_errors=errors).winner is physics
    # a hybrid far better than the physics beyond its standard error wins
    much = 0.1 * noise
    hyb = CandidateScore("output hybrid", "hybrid", "output", 1e-4, float(much.mean()), 0.0)
    assert choose([physics, hyb], step_errors=np.stack([noise, much])).winner is hyb
    # without per-step errors: the lowest score
    assert choose([physics, replace_score(hyb, 0.5)]).winner.kind == "hybrid"


def test_the_choice_keeps_each_candidates_bar_and_the_winner_is_the_simplest_under_it():
    rng = np.random.default_rng(3)
    noise = rng.normal(1.0, 0.2, 200)
    slightly = noise - 0.005 + np.repeat([0.1, -0.1] * 5, 20)
    errors = np.stack([noise, slightly])
    cands = [CandidateScore("physics (estimated)", "physics", "estimated", None,
                            float(noise.mean()), 0.0),
             CandidateScore("output hybrid", "hybrid", "output", 1e-4,
                            float(slightly.mean()), 0.0)]
    choice = choose(cands, step_errors=errors)
    best = slightly.mean()
    # the bar: the best score plus the larger of the paired and the best's own SE
    expected = [best + max(standard_error(e - slightly), standard_error(slightly))
                for e in errors]
    assert_allclose(choice.bars, expected, rtol=1e-12)
    within = [c for c, b in zip(choice.candidates, choice.bars) if c.score <= b]
    assert choice.winner is cands[0] and cands[0] in within
    # without per-step errors there is no bar: the lowest score won outright
    assert choose(cands).bars == ()


def test_the_decision_line_gives_the_winners_score_its_bar_and_the_lowest():
    phys = CandidateScore("physics (estimated)", "physics", "estimated", None, 1.0, 0.0)
    hyb = CandidateScore("output hybrid", "hybrid", "output", 1.0, 0.9, 0.0)
    errors = np.array([[1.0, 1.0, 1.0, 1.0], [0.6, 1.2, 0.6, 1.2]])
    choice = choose([phys, hyb], step_errors=errors)
    bar = choice.bars[0]
    assert choice.winner is phys and bar == pytest.approx(0.9 + standard_error(errors[1] - 1.0))
    assert choice.decision() == (
        f"physics (estimated) scored 1, under its bar {bar:.3g}: the lowest score (output "
        f"hybrid (ridge 1), 0.9) plus the standard error of the two's per-step difference "
        f"({bar - 0.9:.3g})")
    # the lowest wins outright: said so
    far = choose([phys, replace_score(hyb, 0.1)],
                 step_errors=np.stack([errors[0], 0.1 * errors[1]]))
    assert far.decision() == "output hybrid (ridge 1) scored 0.1, the lowest score"
    # both exact to rounding: a tie, not a standard error
    tiny = [replace_score(phys, 1e-30), replace_score(hyb, 1e-31)]
    tie = choose(tiny, step_errors=np.stack([np.full(4, 1e-30), np.full(4, 1e-31)]))
    assert tie.winner.kind == "physics" and tie.decision().endswith("exact to rounding, a tie")
    assert choose([phys, hyb]).decision() == "output hybrid (ridge 1) scored 0.9"


def test_a_hair_within_the_best_scores_own_error_is_no_evidence():
    # Every candidate at the noise floor: the estimated physics differs from
    # the best hybrid by a hair, consistently (paired standard error tiny),
    # while the user's wrong physics differs more, noisily.  Paired errors
    # alone admitted the wrong physics and not the right one; the bar is at
    # least the best score's own standard error.
    rng = np.random.default_rng(1)
    floor = rng.normal(1.0, 0.3, 200) ** 2               # the noise floor, step by step
    best = floor
    hair = floor * 1.001                                  # +0.1%, every step
    noisy = floor + 0.002 + np.repeat([0.05, -0.05] * 5, 20)   # +0.2%, noisily
    cands = [CandidateScore("physics (estimated)", "physics", "estimated", None,
                            float(hair.mean()), 0.0),
             CandidateScore("physics (user)", "physics", "user", None, float(noisy.mean()), 0.0),
             CandidateScore("full hybrid", "hybrid", "full", 1e4, float(best.mean()), 0.0)]
    errors = np.stack([hair, noisy, best])
    assert standard_error(hair - best) < hair.mean() - best.mean() < standard_error(best)
    assert 0 < noisy.mean() - best.mean() < standard_error(noisy - best)
    assert choose(cands, step_errors=errors).winner.variant == "estimated"


def test_scores_exact_to_rounding_tie_and_the_simplest_wins():
    # the physics alone and a hybrid fitted to its rounding: the hybrid's lead
    # is consistent (a tiny standard error) but below EXACT_SCORE, so no evidence
    rng = np.random.default_rng(2)
    rounding = rng.uniform(0.5, 1.5, 200)
    for level, expected in ((1e-10 * EXACT_SCORE, "physics"), (0.1 * EXACT_SCORE, "physics"),
                            (1e10 * EXACT_SCORE, "hybrid")):
        physics_err, hybrid_err = level * rounding, 0.03 * level * rounding
        cands = [CandidateScore("physics (estimated)", "physics", "estimated", None,
                                float(physics_err.mean()), 0.0),
                 CandidateScore("output hybrid", "hybrid", "output", 1e-3,
                                float(hybrid_err.mean()), 0.0)]
        errors = np.stack([physics_err, hybrid_err])
        assert standard_error(physics_err - hybrid_err) < 0.1 * physics_err.mean()
        assert choose(cands, step_errors=errors).winner.kind == expected, level


def replace_score(c, held):
    from dataclasses import replace
    return replace(c, held_out_error=held)


def test_each_winner_predicts_as_its_own_model():
    # Two measured levels in swapped column order, two hidden, a1 estimated:
    # whichever model the rule names, predict is that model.
    from dataclasses import replace

    d = _leaky_tank(observed=("h2", "h1"))
    kw = dict(n_reservoir=60, feedback_scaling=0.2, washout=30, input_range=d.input_range,
              random_state=0)
    est = _fit(d, observed_states=[1, 0], residual=FourTank().residual(1.0, estimate=("a1",)))
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    choice = est.model_choice_
    for kind, variant in (("esn", None), ("physics", "user"), ("physics", "estimated")):
        est.model_choice_ = replace(choice, winner=CandidateScore(
            kind, kind, variant, None, 0.0, 0.0))
        P = est.predict(d.U_test, **hist)
        if kind == "esn":
            esn = ESNRegressor(**dict(kw, n_reservoir=80, output_range=d.output_range)).fit(
                d.U_train, d.Y_train)
            assert_array_equal(est.W_out_, esn.W_out_)
            assert_allclose(P, esn.predict(d.U_test, **hist), rtol=1e-12, atol=1e-12)
            assert np.all(np.isnan(est.predict_states(d.U_test, **hist)[:, 2:]))
        else:
            expected = est.predict_physics(d.U_test, **hist, estimated=variant == "estimated")
            assert_allclose(P, expected, rtol=1e-12, atol=1e-12)
    other = est.predict_physics(d.U_test, **hist, estimated=False)
    assert np.abs(other - est.predict_physics(d.U_test, **hist)).max() > 1e-6


def test_a_long_free_run_is_what_teacher_forcing_on_its_own_states_gives():
    # Teacher-forced on the free run's own states, the network must predict
    # them again at every step: the free run feeds back exactly what it
    # predicted (the corrected states, and the physics' for hidden ones).
    d = _leaky_tank(observed=("h1", "h2"))
    for variant in ("output", "full", "input"):
        est = _fit(d, hybrid=variant, correction_ridge=1e-3, validation_fraction=0.0,
                   observed_states=[0, 1])
        net, W = est.hybrid_network_, est.W_correction_
        S_hist = est.reconstructed_states_[0]
        S_free = est.predict_states(d.U_test[:40], U_past=d.U_train, Y_past=d.Y_train)
        U_all = np.vstack([d.U_train, d.U_test[:40]])
        S_all = np.vstack([S_hist, S_free])
        rows = net.teacher_forced_rows(U_all, S_all, washout=len(d.U_train))
        z = rows.features @ W.T + (rows.physics if net.backbone else 0.0)
        sc = est.state_scaler_
        assert_allclose(z * sc.scale_[:2] + sc.offset_[:2], S_free[:, :2], rtol=1e-9,
                        atol=1e-9)
        # the hidden states are the physics' steps from the model's own states
        prev = np.vstack([S_hist[-1:], S_free[:-1]])
        U_prev = np.vstack([d.U_train[-1:], d.U_test[:39]])
        assert_allclose(S_free[:, 2:], net.physics(prev, U_prev)[:, 2:], rtol=1e-12,
                        atol=1e-12)


def test_per_scenario_histories_run_as_each_scenario_alone():
    d = _leaky_tank(observed=("h1", "h2"))
    est = _fit(d, hybrid="parallel", correction_ridge=1e-2, validation_fraction=0.0,
               observed_states=[0, 1])
    U_past = np.stack([d.U_train[:300], d.U_train[300:600]])
    Y_past = np.stack([d.Y_train[:300], d.Y_train[300:600]])
    U = np.stack([d.U_test[:100], d.U_test[100:200]])
    batch = est.predict_states(U, U_past=U_past, Y_past=Y_past)
    for k in range(2):
        one = est.predict_states(U[k], U_past=U_past[k], Y_past=Y_past[k])
        assert_allclose(batch[k], one, rtol=1e-10, atol=1e-10)


def test_a_short_history_warns_and_a_short_record_says_what_it_uses():
    from sklearn_piesn.exceptions import ShortHistoryWarning

    d = _leaky_tank()
    est = _fit(d, hybrid="parallel", correction_ridge=1e-2, validation_fraction=0.0)
    with pytest.warns(ShortHistoryWarning, match="30"):
        P = est.predict(d.U_test[:50], U_past=d.U_train[-10:], Y_past=d.Y_train[-10:])
    assert np.all(np.isfinite(P))
    short = HybridESNRegressor(40, washout=30, residual=FourTank().residual(1.0),
                               random_state=0)
    with pytest.warns(ModelChoiceWarning, match="too short"):
        short.fit(d.U_train[:90], d.Y_train[:90])
    winner = short.model_choice_.winner
    assert not short.model_choice_.validated
    assert (winner.variant, winner.ridge) == ("output", 0.1)


def test_lazy_probing_chooses_as_probing_every_candidate():
    rng = np.random.default_rng(1)
    for trial in range(200):
        n = int(rng.integers(2, 9))
        steps = rng.gamma(2.0, 1.0, (n, 60)) * rng.uniform(0.5, 2.0, (n, 1))
        pens = np.where(rng.uniform(size=n) < 0.4, rng.exponential(1.0, n), 0.0)
        kinds = [("physics", "user", None), ("physics", "estimated", None)] + [
            ("hybrid", v, r) for v in ("output", "input") for r in (1e-3, 1.0)]
        cands = [CandidateScore(f"c{i}", *kinds[int(rng.integers(len(kinds)))][:2],
                                kinds[0][2], float(steps[i].mean()), np.nan)
                 for i in range(n)]
        cands = [c if c.kind != "hybrid" else CandidateScore(
            c.name, c.kind, c.variant, 1e-3, c.held_out_error, np.nan) for c in cands]
        probed = []
        lazy = choose(cands, lambda i: probed.append(i) or pens[i], steps)
        from dataclasses import replace
        full = choose([replace(c, probe_penalty=p) for c, p in zip(cands, pens)],
                      step_errors=steps)
        assert lazy.winner.name == full.winner.name, trial


# ------------------------------------------------------------ where runs start
def _noisy_oscillator(seed):
    from sklearn_piesn.datasets import make_van_der_pol

    return make_van_der_pol(n_train=800, n_val=0, n_colloc=0, n_test=1000, noise=0.05,
                            random_state=seed)


def test_history_states_of_clean_data_are_the_measurements():
    # exact physics, no noise: the smoothed reconstruction is the measured
    # trajectory, to the estimate's convergence (two paths, one answer)
    from sklearn_piesn.training._hybrid_start import SMOOTHING_STEPS, history_states

    d = make_four_tank(**SMALL)
    obs = np.arange(4)
    S = history_states(FourTank().residual(d.dt), d.U_train, d.Y_train, obs, 4,
                       np.ptp(d.Y_train, axis=0), smoothed=True)
    assert_allclose(S, d.Y_train, rtol=0, atol=1e-6 * np.ptp(d.Y_train))
    raw = history_states(FourTank().residual(d.dt), d.U_train, d.Y_train, obs, 4,
                         np.ptp(d.Y_train, axis=0))
    assert_array_equal(raw, d.Y_train)
    assert SMOOTHING_STEPS < len(d.U_train)  # only the tail was reconstructed


@pytest.mark.parametrize("seed", [0, 2])
def test_a_noisy_oscillator_starts_from_the_physics_smoothed_state(seed):
    # 5% noise on a Van der Pol limit cycle: a noisy start puts the physics on
    # the wrong phase for good; a smoothed start (the reconstruction's end, or
    # the physics run on from it a warm-up back) must be chosen, and over the
    # test it must be far better than the last measurement
    from dataclasses import replace

    from sklearn_piesn.systems import VanDerPol
    from sklearn_piesn.training._hybrid_start import STARTS

    d = _noisy_oscillator(seed)
    est = _fit(d, n_reservoir=60, washout=50, residual=VanDerPol().residual(d.dt),
               random_state=seed)
    choice = est.model_choice_
    assert choice.start.startswith("smoothed")
    scores = dict(zip(STARTS, choice.start_scores))
    assert scores[choice.start].held_out_error == min(
        c.held_out_error for c in choice.start_scores)
    assert scores[choice.start].held_out_error < scores["measured"].held_out_error
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    truth = d.Y_true[len(d.U_train):]
    P_smoothed = est.predict_physics(d.U_test, **hist)
    est.model_choice_ = replace(choice, start="measured")
    P_measured = est.predict_physics(d.U_test, **hist)
    assert _mse(P_smoothed, truth) < 0.2 * _mse(P_measured, truth)


@pytest.mark.parametrize("start", ["simulated", "smoothed-simulated"])
def test_a_simulated_start_is_the_physics_run_on_from_a_warm_up_back(start):
    # two paths: from the simulated start, the physics' prediction over U is
    # the tail of a prediction from the state a warm-up back (measured, or
    # smoothed there) over the last inputs of the history and then U
    from dataclasses import replace

    from sklearn_piesn.training._hybrid_start import HistoryStart

    d = make_four_tank(noise=0.02, random_state=0, **SMALL)  # exact physics
    est = _fit(d, validation_fraction=0.0, washout=40)
    k = est.washout  # the simulated tail: a warm-up, the washout's steps
    est.model_choice_ = replace(est.model_choice_, start=start)
    U_p, Y_p = d.U_train, d.Y_train
    P = est.predict_physics(d.U_test, U_past=U_p, Y_past=Y_p)
    base = "smoothed" if start.startswith("smoothed") else "measured"
    S = HistoryStart(None, est.residual_, est.observed_states_, est.n_states_, est._scale,
                     base).states(U_p, Y_p)
    # the state a warm-up back, as the chosen start sees it, then the physics
    est.model_choice_ = replace(est.model_choice_, start="measured")
    P_long = est.predict_physics(np.vstack([U_p[-k + 1:], d.U_test]),
                                 U_past=U_p[:-k + 1], Y_past=S[:-k + 1])
    assert_allclose(P, P_long[k - 1:], rtol=1e-12, atol=1e-12 * np.ptp(d.Y_train))
    # with exact physics, a stable plant forgets the noisy measured state
    # over the warm-up
    truth = d.Y_true[len(U_p):]
    est.model_choice_ = replace(est.model_choice_, start="measured")
    P_measured = est.predict_physics(d.U_test[:20], U_past=U_p, Y_past=Y_p)
    assert _mse(P[:20], truth[:20]) < _mse(P_measured, truth[:20])


def test_few_blocks_cannot_make_the_standard_error_smaller_than_the_iid_one():
    # two blocks of 80 steps whose means happen to agree: the block estimate
    # is ~0, but the steps themselves scatter, so the mean is not known better
    # than std / sqrt(n)
    rng = np.random.default_rng(0)
    diff = rng.normal(0.0, 1.0, 160)
    diff[80:] += diff[:80].mean() - diff[80:].mean()   # equal block means
    iid = np.std(diff, ddof=1) / np.sqrt(160)
    assert standard_error(diff, min_block=80) == pytest.approx(iid)
    # many correlated blocks: the block estimate, larger, stands
    slow = np.repeat(rng.normal(0.0, 1.0, 10), 16)
    assert standard_error(slow, min_block=16) > 2 * np.std(slow, ddof=1) / np.sqrt(160)


def test_a_hybrid_that_has_predicted_still_pickles_and_predicts_the_same():
    # a physics step keeps its plant's explicit step after the first call; a
    # lambda there made every fitted hybrid unpicklable once it had predicted
    d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=50)
    est = HybridESNRegressor(30, random_state=0, hybrid="output", validation_fraction=0,
                             residual=d.plant.residual(d.dt)).fit(d.U_train, d.Y_train)
    P = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    again = pickle.loads(pickle.dumps(est))
    assert_array_equal(again.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train), P)


# a whole run of the rig benchmark (13 s since its hidden tank is
# reconstructed in numpy, 35 s before); the charge itself, the squared
# distance outside the envelope, is test_penalised_error_closed_form's, and a
# hair outside costing next to nothing
# test_probe_charge_grows_from_zero_with_the_excursion's
@pytest.mark.slow
def test_a_rig_at_its_bounds_is_not_charged_for_a_hair_below_empty():
    # the simulated cascaded tanks (hidden upper tank, overflow the equations
    # lack, a sensor that saturates at 10 V): the tank sits empty at a held
    # input of 0 V, where every model dips a few hundredths of a volt below
    # 0.  Charging each such probe step the output's variance (the free-run
    # scorers' rule) chose a hybrid with 1.8 x the ESN's validation RMSE
    # here; the squared distance alone keeps the models' held-out ranking
    r = rig_run(dict(seed=0, noise=0.02))
    assert r["hybrid"] <= 1.1 * min(r["esn"], r["user"], r["estimated"])
    assert r["hybrid"] < 0.5 * r["estimated"]       # the correction learns the overflow


def test_exact_physics_stays_exact_where_a_tank_empties():
    # Low pump voltages: tanks run empty in the training and the test region,
    # where the simulator clips them at 0.  The physics alone steps the plant
    # as the simulator does (Plant.advance), so it reproduces the data to
    # rounding and the rule keeps it; solving the unprojected residual, it went
    # below 0 there and a correction that learned the gap drifted (four-tank
    # (a) run 29 of the never-worse study).
    d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=300, input_low=0.0,
                       input_high=1.0, random_state=2)
    assert (d.Y_train == 0).any() and (d.Y_test == 0).any()
    est = _fit(d)
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(est.predict_physics(d.U_test, **hist), d.Y_test, rtol=1e-12, atol=1e-12)
    assert est.model_choice_.winner.kind == "physics"
    assert_allclose(est.predict(d.U_test, **hist), d.Y_test, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_hidden_tank_levels_with_noise_keep_the_exact_physics():
    # the hidden-state study's four-tank, 2% noise, the reservoir on which the
    # start was once chosen on the held-out end alone: there the measured and
    # the smoothed start tied, the measured one lost the block before it, and
    # a parallel hybrid won the rule and ended at 1.6e-4 cm^2 where the exact
    # physics alone is exact.  Chosen on every fold, the start lets the exact
    # physics win, and the default estimator is no worse than it over the test
    d = make_four_tank(observed=("h1", "h2"), noise=0.02, random_state=3, n_train=800,
                       n_val=0, n_colloc=2000, n_test=2000)
    est = HybridESNRegressor(n_reservoir=400, spectral_radius=0.8, leak_rate=1.0,
                             input_scaling=0.1, feedback_scaling=0.2, bias_scaling=0.0,
                             ridge=1e-5, washout=50, input_range=d.input_range,
                             output_range=d.output_range, residual=FourTank().residual(d.dt),
                             observed_states=list(d.observed_states), random_state=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    truth = d.Y_true[len(d.U_train) + len(d.u_colloc):]
    U_after = np.vstack([d.u_colloc, d.U_test])
    P = est.predict(U_after, **hist)[len(d.u_colloc):]
    P_phys = est.predict_physics(U_after, **hist)[len(d.u_colloc):]
    assert est.model_choice_.winner.kind == "physics"
    assert _mse(P, truth) <= 1.1 * _mse(P_phys, truth) + 1e-12


class _Runaway(Plant):
    """``x' = c x^2 - x + u``: for ``c`` above ``1 / (4 u)`` the level runs away."""

    state_names, state_units = ("x",), ("m",)
    input_names, input_units = ("u",), ("m/s",)
    state_bounds = np.array([[0.0], [2.0]])
    input_bounds = np.array([[0.5], [1.5]])
    default_dt = 0.1

    def __init__(self, c=0.05):
        self.c = c

    def rhs(self, y, u):
        return self.c * y ** 2 - y + u


def test_a_variant_whose_physics_runs_away_over_the_record_is_passed_over():
    # The user's c = 0.5 lets the level run away under every input the record
    # holds, where the plant (c = 0.05) settles.  The parallel hybrid runs
    # that physics alone over the record, so its readout's rows are not
    # finite: it must score infinite and lose, not abort the fit (it raised
    # "The ridge solution for W_out is not finite" on a stirred-tank reactor
    # whose equations let it ignite), and the physics alone, asked for
    # anyway, must say that it is what diverged and where.
    U = aprbs(600, 0.5, 1.5, 20, 60, random_state=0)
    X = _Runaway().simulate(U, y0=[1.0], method="rk4")
    est = HybridESNRegressor(30, random_state=0, washout=30,
                             residual=_Runaway(c=0.5).residual(0.1, scheme="rk4"),
                             input_range=(0.5, 1.5), output_range=(0.0, 2.0))
    est.fit(U[:400], X[:400])
    choice = est.model_choice_
    parallel = [c for c in choice.candidates if c.variant == "parallel"]
    assert parallel and all(np.isinf(c.held_out_error) for c in parallel)
    assert np.isfinite(choice.winner.score) and choice.winner.variant != "parallel"
    P = est.predict(U[400:], U_past=U[:400], Y_past=X[:400])
    assert np.all(np.isfinite(P))
    with pytest.raises(FloatingPointError,
                       match=r"physics alone \(the residual as passed\) left the finite "
                             r"numbers at step \d+ of 200"):
        est.predict_physics(U[400:], U_past=U[:400], Y_past=X[:400], estimated=False)


# ------------------------------------------------------------ what a fitted model holds
def test_a_fitted_model_steps_the_residual_it_was_fitted_with():
    d = make_four_tank(**SMALL)
    est = _fit(d)
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    nominal = est.predict_physics(d.U_test, **hist, estimated=False)
    assert_allclose(nominal, d.Y_test, atol=1e-9)      # Euler data, exact physics
    wrong = FourTank(a1=0.06, gamma1=0.6).residual(d.dt)
    # a new residual, then a fit that fails: the fitted model is untouched
    est.set_params(residual=wrong)
    with pytest.raises(ValueError):
        est.fit(d.U_train, d.Y_train[:-1])
    assert_array_equal(est.predict_physics(d.U_test, **hist, estimated=False), nominal)
    assert est.nominal_residual_ == FourTank().residual(d.dt)
    # and a refit takes it
    refit = _fit(d, residual=wrong)
    assert _mse(refit.predict_physics(d.U_test, **hist, estimated=False), d.Y_test) > 1.0


def test_a_collocation_weight_without_collocation_rows_says_so():
    d = make_four_tank(n_train=600, n_val=0, n_colloc=100, n_test=0)
    for u_colloc, why in ((None, "fit was given none"),
                          ([d.u_colloc[:30]], "u_colloc has 30 steps")):
        with pytest.warns(UserWarning, match=f"collocation_weight=10 has no effect.*{why}"):
            _fit_colloc(d, u_colloc, validation_fraction=0, collocation_weight=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        _fit_colloc(d, [d.u_colloc[:31]], validation_fraction=0, collocation_weight=10.0)


def _colloc_est(d, **kw):
    return HybridESNRegressor(60, washout=30, residual=FourTank().residual(d.dt),
                              hybrid="output", correction_ridge=1.0, random_state=0, **kw)


def _fit_colloc(d, u_colloc, **kw):
    return _colloc_est(d, **kw).fit(d.U_train, d.Y_train, u_colloc=u_colloc)


def test_several_collocation_sequences_are_one_run_after_the_last_training_sequence():
    d = _leaky_tank()
    U, Y, A = d.U_train, d.Y_train, aprbs(120, 0.0, 5.0, 10, 30, n_inputs=2, random_state=1)
    U_seq, Y_seq = [U[:300], U[300:]], [Y[:300], Y[300:]]
    kw = dict(validation_fraction=0, collocation_weight=0.5)
    split = _colloc_est(d, **kw).fit(U_seq, Y_seq, u_colloc=[A[:40], A[40:]])
    # cut elsewhere, or in three: the same run of the physics, the same readout
    for parts in ([A[:10], A[10:]], [A[:20], A[20:70], A[70:]]):
        other = _colloc_est(d, **kw).fit(U_seq, Y_seq, u_colloc=parts)
        assert_array_equal(other.W_correction_, split.W_correction_)
    whole = _colloc_est(d, **kw).fit(U_seq, Y_seq, u_colloc=[A])
    assert_array_equal(whole.W_correction_, split.W_correction_)


def test_without_a_residual_the_physics_settings_warn_and_u_colloc_is_still_checked():
    d = make_four_tank(n_train=400, n_val=0, n_colloc=50, n_test=0)
    est = HybridESNRegressor(40, washout=20, collocation_weight=5.0, hybrid="parallel",
                             random_state=0)
    with pytest.warns(UserWarning, match=r"residual=None.*hybrid='parallel', "
                                         r"collocation_weight=5\.0, u_colloc have no effect"):
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert est.model_choice_.winner.kind == "esn"
    with pytest.raises(ValueError, match=r"u_colloc\[0\] contains NaN"):
        est.fit(d.U_train, d.Y_train, u_colloc=[np.full((10, 2), np.nan)])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        HybridESNRegressor(40, washout=20, random_state=0).fit(d.U_train, d.Y_train)


def test_the_physics_alone_needs_no_history_to_warm_a_reservoir():
    from sklearn_piesn.exceptions import ShortHistoryWarning
    d = _leaky_tank()
    est = _fit(d, validation_fraction=0, hybrid="output", correction_ridge=1.0)
    full = est.predict_physics(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortHistoryWarning)
        short = est.predict_physics(d.U_test, U_past=d.U_train[-1:], Y_past=d.Y_train[-1:])
    # the measured start: the last state and input are all the physics needs
    assert_array_equal(short, full)
    # the hybrid's reservoir does remember where a short history was cut
    with pytest.warns(ShortHistoryWarning, match="fewer than washout=30"):
        est.predict(d.U_test, U_past=d.U_train[-5:], Y_past=d.Y_train[-5:])


def test_scoring_data_frames_raises_no_feature_name_warning():
    pd = pytest.importorskip("pandas")
    d = _leaky_tank()
    U = pd.DataFrame(d.U_train, columns=["v1", "v2"])
    Y = pd.DataFrame(d.Y_train, columns=["h1", "h2", "h3", "h4"])
    est = _fit(d, validation_fraction=0, hybrid="output", correction_ridge=1.0)
    est = est.fit(U, Y)
    U_t = pd.DataFrame(d.U_test, columns=["v1", "v2"])
    Y_t = pd.DataFrame(d.Y_test, columns=["h1", "h2", "h3", "h4"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        score = est.score(U_t, Y_t)
    with pytest.warns(UserWarning, match="valid feature names"):  # scikit-learn's, for arrays
        assert score == est.score(d.U_test, d.Y_test)


def test_the_components_have_the_shape_of_the_prediction():
    d = make_four_tank(observed=("h1",), **SMALL)
    est = _fit(d, observed_states=[0], validation_fraction=0, hybrid="output",
               correction_ridge=1.0)
    y = d.Y_train[:, 0]
    est = est.fit(d.U_train, y)
    hist = dict(U_past=d.U_train, Y_past=y)
    c = est.predict_components(d.U_test, **hist)
    P = est.predict(d.U_test, **hist)
    assert P.shape == c.physics.shape == c.correction.shape == c.prediction.shape == (300,)
    assert_array_equal(c.prediction, P)


def test_a_residual_over_more_states_than_y_has_columns_asks_for_observed_states():
    d = make_four_tank(observed=("h1", "h2"), **SMALL)
    with pytest.raises(ValueError, match=r"Y has 2 columns but the residual covers 4 states.*"
                                         r"observed_states=\[0, 1\]"):
        HybridESNRegressor(40, residual=FourTank().residual(d.dt)).fit(d.U_train, d.Y_train)
    with pytest.raises(ValueError, match=r"one value per state \(4\)"):
        HybridESNRegressor(40, residual=FourTank().residual(d.dt), observed_states=[0, 1],
                           state_range=((0, 0, 0), (1, 1, 1))).fit(d.U_train, d.Y_train)


def test_an_implicit_step_solves_each_row_as_it_would_alone():
    residual = FourTank().residual(1.0, scheme="trapezoidal")
    rng = np.random.default_rng(1)
    X, U = rng.uniform(0.5, 20, (9, 4)), rng.uniform(0, 5, (9, 2))
    step = PhysicsStep.of(residual, X[0], U[0], np.full(4, 10.0))
    together = step(X, U)
    alone = np.vstack([step(X[i:i + 1], U[i:i + 1]) for i in range(len(X))])
    # each row iterates until it has converged, whatever the others need
    assert_allclose(together, alone, rtol=1e-14, atol=0)


def test_a_batch_of_implicit_physics_runs_is_each_scenario_alone():
    d = make_four_tank(**SMALL)
    est = _fit(d, residual=FourTank().residual(d.dt, scheme="trapezoidal"))
    B = np.stack([d.U_test[:100], d.U_test[100:200], d.U_test[200:300]])
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    batch = est.predict_physics(B, **hist)
    alone = np.stack([est.predict_physics(b, **hist) for b in B])
    # one chord matrix for all of them, each row converged on its own: the
    # same solve, to rounding (the tolerance of a step is 1e-9 of the state)
    assert_allclose(batch, alone, rtol=1e-12, atol=0)


def test_an_empty_history_names_u_past():
    d = make_four_tank(**SMALL)
    for est in (ESNRegressor(40, washout=20, random_state=0).fit(d.U_train, d.Y_train),
                _fit(d)):
        with pytest.raises(ValueError, match=r"U_past has no steps \(shape \(0, 2\)\)"):
            est.predict(d.U_test, U_past=d.U_train[:0], Y_past=d.Y_train[:0])


def test_measured_states_far_outside_a_declared_state_range_warn():
    d = make_four_tank(observed=("h1", "h2"), **SMALL)
    with pytest.warns(UserWarning, match=r"Y reaches .* spans outside state_range .*likely in "
                                         r"other units .* scales the unmeasured states"):
        _fit(d, observed_states=[0, 1], state_range=(0.0, 0.3), validation_fraction=0,
             hybrid="output", correction_ridge=1.0)


def test_a_state_range_with_every_state_measured_says_it_has_no_effect():
    # the hybrid scales measured states as Y is: state_range scales the
    # unmeasured ones only, so with none it changes nothing, and says so
    d = _leaky_tank()
    kw = dict(validation_fraction=0, hybrid="output", correction_ridge=1.0)
    with pytest.warns(UserWarning, match="state_range has no effect: every state is measured"):
        est = _fit(d, state_range=(0.0, 12.0), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        ref = _fit(d, **kw)
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    np.testing.assert_array_equal(est.predict(d.U_test, **hist), ref.predict(d.U_test, **hist))


def _numpy_residual(y_next, y, u):
    return np.asarray(y_next) - np.asarray(y)


@pytest.mark.parametrize("cls", [HybridESNRegressor, PhysicsInformedESNRegressor])
def test_a_residual_written_in_numpy_is_refused_by_name_and_the_model_is_kept(cls):
    # torch's own "Can't call numpy() on Tensor that requires grad" named
    # neither the parameter nor the cure
    d = _leaky_tank()
    est = cls(n_reservoir=30, residual=FourTank().residual(d.dt), random_state=0)
    colloc = {} if cls is HybridESNRegressor else dict(u_colloc=[d.U_test])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(d.U_train, d.Y_train, **colloc)
    before = est.predict(d.U_test[:20], U_past=d.U_train, Y_past=d.Y_train)
    est.set_params(residual=_numpy_residual)
    with pytest.raises(TypeError, match=r"residual must work on torch tensors.*namespace"):
        est.fit(d.U_train, d.Y_train, **colloc)
    est.set_params(residual=FourTank().residual(d.dt))
    assert_array_equal(est.predict(d.U_test[:20], U_past=d.U_train, Y_past=d.Y_train), before)


def test_a_string_scorer_is_told_to_use_the_free_run_scorer_which_works():
    # scikit-learn's string scorers call predict(U) with no history, which a
    # model that steps the physics cannot start from
    from sklearn.metrics import mean_squared_error
    from sklearn.model_selection import cross_val_score

    from sklearn_piesn.model_selection import ContiguousSplit, make_free_run_scorer
    d = _leaky_tank()
    est = HybridESNRegressor(n_reservoir=40, washout=30, residual=FourTank().residual(d.dt),
                             validation_fraction=0, hybrid="output", correction_ridge=1.0,
                             input_range=d.input_range, output_range=d.output_range,
                             random_state=0)
    cv = ContiguousSplit(n_val=0.25)
    with pytest.raises(ValueError, match="make_free_run_scorer"):
        cross_val_score(est, d.U_train, d.Y_train, cv=cv, scoring="neg_mean_squared_error",
                        error_score="raise")
    scorer = make_free_run_scorer(mean_squared_error, greater_is_better=False)
    scores = cross_val_score(est, d.U_train, d.Y_train, cv=cv, scoring=scorer,
                             error_score="raise")
    assert np.all(np.isfinite(scores)) and np.all(scores < 0)


@pytest.mark.parametrize("make", [
    lambda r: HybridESNRegressor(40, residual=r),
    lambda r: PhysicsInformedESNRegressor(40, residual=r),
])
def test_inputs_that_are_not_the_plants_name_u_and_the_plants_inputs(make):
    d = make_four_tank(**SMALL)
    U3 = np.hstack([d.U_train, d.U_train[:, :1]])
    with pytest.raises(ValueError, match=r"U has 3 columns but the residual's plant FourTank "
                                         r"takes 2 inputs \(V1, V2\)"):
        make(FourTank().residual(d.dt)).fit(U3, d.Y_train)
