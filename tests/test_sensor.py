"""Sensors that saturate: ``sensor_range`` in the reconstruction, the fit, predict and the exports."""

import warnings

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._sensor import SensorRange
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.training._hybrid_fit import measured_rows, reconstruct
from sklearn_piesn.training._hybrid_network import TrainingRows
from casadi_steps import casadi_run
from tank_plant import DT, Tank

TOP = 12.0  # cm: where the level sensor saturates


def _record(plant=None, n=1400, seed=0, noise=0.0):
    """Euler steps of ``plant`` (exact for the user's Euler residual) and the clipped readings."""
    plant = Tank() if plant is None else plant
    U = aprbs(n, 0.5, 5.0, 15, 60, random_state=seed).reshape(-1, 1)
    H = plant.simulate(U, y0=[5.0], dt=DT, method="euler")
    Y = H + np.random.default_rng(seed).normal(0.0, noise * np.ptp(H), H.shape)
    return U, H, np.minimum(Y, TOP)


def _fit(U, Y, **kw):
    kw = dict(dict(n_reservoir=80, washout=40, random_state=0, input_range=(0.5, 5.0),
                   output_range=(0.0, 40.0), residual=Tank().residual(DT)), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        return HybridESNRegressor(**kw).fit(U, Y)


# ------------------------------------------------------------ the range itself
def test_the_range_reads_clips_and_puts_back_as_a_saturating_sensor_does():
    s = SensorRange.check((None, [12.0, 5.0]), 2)
    assert s.lo.tolist() == [-np.inf, -np.inf] and s.hi.tolist() == [12.0, 5.0]
    Y = np.array([[12.0, 1.0], [3.0, 5.0]])
    assert s.saturated(Y).tolist() == [[True, False], [False, True]]
    assert s.read(np.array([[20.0, -3.0]])).tolist() == [[12.0, -3.0]]
    # a saturated reading keeps an estimate beyond its bound and raises one below it
    assert s.put_back(np.array([[15.0, 0.0], [2.0, 4.0]]), Y).tolist() == [[15.0, 1.0],
                                                                             [3.0, 5.0]]
    err, active = s.one_sided(np.array([[2.0, 0.5], [-1.0, -2.0]]), Y)
    assert err.tolist() == [[0.0, 0.5], [-1.0, -2.0]]
    assert active.tolist() == [[False, True], [True, True]]
    assert SensorRange.check((None, np.inf), 3) is None     # saturates nowhere


@pytest.mark.parametrize("value, match", [
    ((0.0,), "pair"), ((0.0, [1.0, 2.0, 3.0]), "one value per"), ((5.0, 1.0), "hi > lo"),
    ((np.nan, 1.0), "NaN"),
])
def test_a_bad_sensor_range_is_refused_by_name(value, match):
    U, _, Y = _record(n=300)
    est = HybridESNRegressor(20, washout=20, residual=Tank().residual(DT), sensor_range=value)
    with pytest.raises(ValueError, match=match) as info:
        est.fit(U, Y)
    assert "sensor_range" in str(info.value)
    assert not hasattr(est, "model_choice_")      # the failed fit left nothing


def test_a_range_that_does_not_match_the_readings_is_said_to_be_wrong():
    # found by a newcomer: a top in mm (121 for 12.1 cm) was taken silently,
    # one in m refused nothing, one a little off blamed the units
    U, _, Y = _record(n=800, noise=0.01)
    with pytest.warns(UserWarning, match=r"may be wrong: .*beyond it"):
        _fit(U, Y, sensor_range=(None, 0.5 * TOP), validation_fraction=0)
    for top in (10 * TOP, TOP + 0.4):     # above what the sensor reads when saturated
        with pytest.warns(UserWarning, match=r"reads exactly 12, its maximum.*hi for it is"):
            _fit(U, Y, sensor_range=(None, top), validation_fraction=0)
    with pytest.raises(ValueError, match=r"Every reading of output 0 .* beyond sensor_range"):
        _fit(U, Y, sensor_range=(2 * TOP, None), validation_fraction=0)   # lo above them all


# ------------------------------------------------------------ the reconstruction
def test_the_reconstruction_recovers_the_level_above_the_sensor():
    U, H, Y = _record(n=1400)
    above = Y[:, 0] >= TOP
    assert 0.2 < above.mean() < 0.8          # the record spends a while saturated
    scale = np.array([40.0])
    fit = reconstruct(Tank().residual(DT), [U], [Y], np.array([0]), 1, scale,
                      estimate=False, sensor=SensorRange.check((None, TOP), 1))
    S = fit.states[0]
    # exact physics: the trajectory the unsaturated readings and the one-sided
    # ones allow is the true one (to the shooting's tolerances)
    assert np.max(np.abs(S[above] - H[above])) < 1e-3 * np.ptp(H)
    assert_allclose(S[~above], Y[~above], rtol=0, atol=0)     # measured where it reads
    assert np.max(H[above]) > TOP + 5                       # what the sensor never saw
    plain = reconstruct(Tank().residual(DT), [U], [Y], np.array([0]), 1, scale,
                        estimate=False)
    assert np.max(np.abs(plain.states[0] - H)) > 5          # the readings as states


def test_a_parameter_estimated_from_clipped_readings_is_unbiased():
    plant = Tank(a=0.07)
    U, _, Y = _record(plant, n=1400)
    user = Tank(a=0.091).residual(DT, estimate=("a",))
    kw = dict(estimate=True)
    fits = [reconstruct(user, [U], [Y], np.array([0]), 1, np.array([40.0]), **kw,
                        sensor=s) for s in (SensorRange.check((None, TOP), 1), None)]
    a_sensor, a_plain = (f.parameters["a"].value for f in fits)
    assert abs(a_sensor - 0.07) < 1e-4
    assert abs(a_plain - 0.07) > 0.002         # the clipped level read as the level


def test_a_row_with_a_saturated_target_adds_nothing_to_the_regression():
    F, T = np.arange(12.0).reshape(6, 2), np.ones((6, 1))
    saturated = np.array([0, 0, 1, 0, 1, 0, 0], bool)   # one step more than rows
    rows = measured_rows(TrainingRows(F, T, T), saturated, washout=1)
    assert rows.features.shape == F.shape            # the steps keep their rows
    assert_allclose(rows.features[[1, 3]], 0.0) and rows.targets[[1, 3]].sum() == 0
    assert_allclose(rows.features[[0, 2, 4, 5]], F[[0, 2, 4, 5]])


# ------------------------------------------------------------ fit and predict
@pytest.fixture(scope="module")
def exact():
    """Exact physics, a record and a test that both saturate, a history ending saturated."""
    U, H, Y = _record(n=1400)
    cut = int(np.flatnonzero(Y[:1000, 0] >= TOP)[-1]) + 1   # the history ends saturated
    assert Y[cut - 1, 0] >= TOP and H[cut - 1, 0] > TOP + 0.5
    return U, H, Y, cut


def test_the_physics_alone_continues_a_history_that_ends_saturated(exact):
    U, H, Y, cut = exact
    hist = dict(U_past=U[:cut], Y_past=Y[:cut])
    est = _fit(U[:cut], Y[:cut], sensor_range=(None, TOP))
    P = est.predict_physics(U[cut:cut + 300], **hist)
    # the start is reconstructed above the top, and the physics is exact
    assert np.max(np.abs(P - np.minimum(H[cut:cut + 300], TOP))) < 1e-3
    S = est.predict_states(U[cut:cut + 300], **hist)
    assert S.max() > TOP + 1 and est.predict(U[cut:cut + 300], **hist).max() <= TOP
    plain = _fit(U[:cut], Y[:cut])
    P0 = plain.predict_physics(U[cut:cut + 300], **hist)
    assert np.max(np.abs(P0 - np.minimum(H[cut:cut + 300], TOP))) > 0.3   # started at 12


def test_the_hybrid_with_a_missing_leak_beats_both_baselines_through_the_sensor():
    true = Tank(leak=0.03)
    U, H, Y = _record(true, n=1600, seed=1)
    nt = 800
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    truth = np.minimum(H[nt:], TOP)
    user = Tank(a=0.091).residual(DT, estimate=("a",))
    mse = {}
    for name, sr in (("plain", None), ("sensor", (None, TOP))):
        est = _fit(U[:nt], Y[:nt], residual=user, sensor_range=sr, n_reservoir=100)
        mse[name] = np.mean((est.predict(U[nt:], **hist) - truth) ** 2)
        mse[name + " physics"] = np.mean((est.predict_physics(U[nt:], **hist) - truth) ** 2)
    from sklearn_piesn import ESNRegressor

    esn = ESNRegressor(100, washout=40, random_state=0, input_range=(0.5, 5.0),
                       output_range=(0.0, 40.0)).fit(U[:nt], Y[:nt])
    mse["ESN"] = np.mean((esn.predict(U[nt:], **hist) - truth) ** 2)
    # knowing the sensor makes the physics a backbone again: well below both
    # baselines, and far below the same hybrid that reads 12 cm as the level
    assert mse["sensor"] < 0.5 * min(mse["ESN"], mse["sensor physics"])
    assert mse["sensor"] < 0.2 * mse["plain"]


def test_every_candidate_is_scored_as_the_sensor_reads_it(exact):
    U, H, Y, cut = exact
    est = _fit(U[:cut], Y[:cut], sensor_range=(None, TOP))
    # exact physics read through the sensor: the physics wins with a held-out
    # error at rounding (unclipped it would be scored against the clip)
    best = min(c.held_out_error for c in est.model_choice_.candidates if c.kind == "physics")
    assert best < 1e-10


def test_the_components_add_up_before_the_sensor_reads_them(leaky_fit):
    est, U, Y, nt = leaky_fit
    c = est.predict_components(U[nt:], U_past=U[:nt], Y_past=Y[:nt])
    total = c.physics + c.correction
    assert total.max() > TOP
    assert_allclose(c.prediction, np.minimum(total, TOP), rtol=0, atol=0)


# ------------------------------------------------------------ the exports
@pytest.fixture(scope="module")
def leaky_fit():
    true = Tank(leak=0.03)
    U, H, Y = _record(true, n=1200, seed=0)
    nt = 900
    est = _fit(U[:nt], Y[:nt], residual=Tank(a=0.091).residual(DT), hybrid="output",
               validation_fraction=0, correction_ridge=1e-2, sensor_range=(None, TOP))
    return est, U, Y, nt


def test_the_exports_read_through_the_sensor_as_predict_does(leaky_fit):
    est, U, Y, nt = leaky_fit
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    expected = est.predict(U[nt:], **hist)
    assert expected.max() == TOP and est.predict_states(U[nt:], **hist).max() > TOP
    net = est.to_torch()
    Y_t = net.rollout(torch.tensor(U[nt:]), U[:nt], Y[:nt]).numpy()
    assert_allclose(Y_t, expected, rtol=0, atol=1e-8)
    assert_allclose(casadi_run(est, U[:nt], Y[:nt], U[nt:]), expected, rtol=0, atol=1e-8)


def test_a_saturated_measurement_fed_to_the_module_keeps_the_state_above_it(leaky_fit):
    est, U, Y, nt = leaky_fit
    net = est.to_torch()
    state = net.initial_state(U[:nt], Y[:nt])
    u = torch.tensor(U[nt:nt + 1])
    y_own, after = net.step(u, state)
    own = after.states[0, 0].item()
    _, fed = net.step(u, state, y_measured=torch.tensor([[TOP]]))
    # the reading says only "at the top or above": a state above is kept,
    # one below is raised to it
    assert fed.states[0, 0].item() == max(own, TOP)
    _, low = net.step(u, state, y_measured=torch.tensor([[3.0]]))
    assert low.states[0, 0].item() == 3.0


def test_the_predictor_horizon_reads_through_the_sensor_with_its_adjoint(leaky_fit):
    from sklearn_piesn.control import HybridPredictor

    est, U, Y, nt = leaky_fit
    net = est.to_torch()
    pred = HybridPredictor(net)
    pred.reset(U[:nt - 1], Y[:nt - 1])
    V = torch.tensor(U[nt:nt + 60], requires_grad=True)
    Y_h = pred.predict(V, Y[nt - 1])
    assert Y_h.max().item() <= TOP
    (Y_h ** 2).sum().backward()
    # the reference: finite differences of the horizon run itself
    loss = lambda W: float((pred.predict(torch.tensor(W), Y[nt - 1]) ** 2).sum())  # noqa: E731
    rng = np.random.default_rng(0)
    for n in rng.integers(0, 50, 4):
        W_p, W_m = U[nt:nt + 60].copy(), U[nt:nt + 60].copy()
        W_p[n, 0] += 1e-5
        W_m[n, 0] -= 1e-5
        fd = (loss(W_p) - loss(W_m)) / 2e-5
        assert abs(V.grad[n, 0].item() - fd) <= 1e-4 * max(abs(fd), 1.0)


# ------------------------------------------------------------ from a review
def test_without_a_residual_a_sensor_range_is_checked_and_said_to_do_nothing():
    U, _, Y = _record(n=300)
    with pytest.raises(ValueError, match="sensor_range needs hi > lo"):
        HybridESNRegressor(20, washout=20, sensor_range=(5.0, 1.0)).fit(U, Y)
    with pytest.warns(UserWarning, match=r"sensor_range=\(None, 12.0\).*no effect"):
        HybridESNRegressor(20, washout=20, sensor_range=(None, 12.0)).fit(U, Y)


def test_a_none_entry_leaves_that_output_unbounded():
    s = SensorRange.check(([None, 0.0], [10.0, None]), 2)
    assert s.lo.tolist() == [-np.inf, 0.0] and s.hi.tolist() == [10.0, np.inf]
    with pytest.raises(ValueError, match="pair"):
        SensorRange.check(("0", "10"), 1)


def test_the_rules_starts_do_not_see_past_a_saturated_head(exact):
    # a later fold's history must be reconstructed from its own readings, as
    # predict reconstructs a history: the record's reconstruction has seen
    # what follows the block
    from sklearn_piesn.training._hybrid_fit import head_starts
    from sklearn_piesn.training._hybrid_start import history_states

    U, H, Y, cut = exact
    est = _fit(U[:cut], Y[:cut], sensor_range=(None, TOP))
    sensor = est._sensor
    S_record = est.reconstructed_states_[0]
    assert abs(S_record[cut - 1, 0] - H[cut - 1, 0]) < 1e-3    # the record's, with hindsight

    class Data:   # what head_starts reads of HybridData
        observed, n_states, scale = np.array([0]), 1, est._scale

    Data.sensor = sensor
    saturated = np.flatnonzero(Y[:cut - 50, 0] >= TOP)
    k = int(saturated[len(saturated) // 2]) + 1      # a head that ends saturated
    assert Y[k - 1, 0] >= TOP
    held = [(U[:k], S_record[:k], U[k:cut], Y[k:cut])]
    got = head_starts(held, Data, 40)(est.residual_, "measured")[0]
    alone = history_states(est.residual_, U[:k], Y[:k], np.array([0]), 1, est._scale,
                           sensor=sensor)
    assert_allclose(got, alone, rtol=0, atol=1e-12)


def test_the_parallel_predictor_keeps_the_rows_a_saturated_history_needs(exact):
    # the parallel hybrid warms up again before each prediction from the rows
    # the predictor kept: they must give the state predict starts from
    from sklearn_piesn.control import HybridPredictor

    U, H, Y, cut = exact
    est = _fit(U[:cut], Y[:cut], residual=Tank(a=0.091).residual(DT), hybrid="parallel",
               validation_fraction=0, correction_ridge=1e-2, sensor_range=(None, TOP))
    net = est.to_torch()
    pred = HybridPredictor(net)
    pred.reset(U[:cut], Y[:cut])
    kept = net.initial_state(np.array(pred._recent[0]), np.array(pred._recent[1]))
    whole = net.initial_state(U[:cut], Y[:cut])
    for a, b in zip(kept, whole):
        assert_allclose(a.numpy(), b.numpy(), rtol=0, atol=1e-9)


def test_flat_saturated_stretches_do_not_hide_the_noise():
    from sklearn_piesn._estimation import noise_level

    rng = np.random.default_rng(0)
    level = 10 + 5 * np.sin(np.linspace(0, 20, 3000))[:, None]
    Y = np.minimum(level + rng.normal(0, 0.1, level.shape), 8.5)   # saturated 60%
    sensor = SensorRange.check((None, 8.5), 1)
    assert sensor.saturated(Y).mean() > 0.5
    span = np.array([10.0])
    masked = noise_level(Y, span, sensor.saturated(Y))[0]
    assert abs(masked - 0.1) < 0.02               # the noise of the readings that read
    assert noise_level(Y, span)[0] < 0.05          # the flat rows pull it to the floor


def test_a_record_that_looks_clipped_gets_sensor_range_suggested():
    # a user who does not know the sensor saturates: the record says so
    U, _, Y = _record(n=800, noise=0.01)
    with pytest.warns(UserWarning, match=r"looks clipped.*sensor_range=\(None, 12.0\)"):
        _fit(U, Y, validation_fraction=0)
    # noise-free simulations settle in steady states to the last bit: no alarm
    from sklearn_piesn._sensor import looks_clipped
    from sklearn_piesn.datasets import make_four_tank

    for seed in range(5):
        assert looks_clipped(make_four_tank(random_state=seed).Y_train) == []
    assert looks_clipped(make_four_tank(n_train=300, n_val=0, n_colloc=100, n_test=0,
                                        random_state=0).Y_train) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        _fit(U, Y, validation_fraction=0, sensor_range=(None, TOP))   # told: quiet


def test_the_clip_test_tells_an_adc_peak_from_a_clip_and_a_sequence_start_from_a_step():
    # found by a review: a quantised sine dwells at its top level as much as
    # below it (no clip); an 8-bit record clipped at 255 piles up on one level
    from sklearn_piesn._sensor import looks_clipped

    rng = np.random.default_rng(0)
    t = np.linspace(0, 12 * np.pi, 800)
    false_alarms = 0
    for k in range(50):
        wave = 5 + 4 * np.sin(t + rng.uniform(0, 6)) + rng.normal(0, 0.005, t.shape)
        false_alarms += bool(looks_clipped(np.round(wave * 4095 / 10)[:, None]))
    assert false_alarms <= 1
    wave = 128 + 150 * np.sin(t) + rng.normal(0, 2, t.shape)
    assert looks_clipped(np.clip(np.round(wave), 0, 255)[:, None]) == [
        (0, "lo", 0.0), (0, "hi", 255.0)]
    # eight noise-free records, each from rest at 2.0: no step into 2.0 at all
    seqs = [2.0 + np.r_[np.zeros(10), rng.uniform(3, 13) * (1 - np.exp(-np.arange(90) / 9))]
            for _ in range(8)]
    Y = np.concatenate(seqs)[:, None]
    assert looks_clipped(Y, lengths=[100] * 8) == []


def test_auto_takes_the_extremes_the_record_sits_at():
    U, _, Y = _record(n=800, noise=0.01)
    auto = _fit(U, Y, validation_fraction=0, sensor_range="auto")
    lo, hi = auto.sensor_range_
    assert lo.tolist() == [-np.inf] and hi.tolist() == [12.0]
    given = _fit(U, Y, validation_fraction=0, sensor_range=(None, TOP))
    hist = dict(U_past=U[:600], Y_past=Y[:600])
    assert_allclose(auto.predict(U[600:], **hist), given.predict(U[600:], **hist),
                    rtol=0, atol=0)
    # a record that does not look clipped: no range, and none said
    U2, H2, _ = _record(n=800, noise=0.0)
    H2 = H2 + np.random.default_rng(5).normal(0, 0.05, H2.shape)
    assert _fit(U2, H2, validation_fraction=0, sensor_range="auto").sensor_range_ is None
    with pytest.raises(ValueError, match="sensor_range"):
        _fit(U, Y, sensor_range="on")
