"""PhysicsInformedESNRegressor: physics loss, refinement, trust, defects and errors."""

import pickle
import re
import warnings

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor, PhysicsLossESNRegressor
from sklearn_piesn._physics import CollocationDesign, PhysicsLoss
from sklearn_piesn.exceptions import PhysicsMismatchWarning, PhysicsNotUsedWarning
from sklearn_piesn._refinement import HISTORY_KEYS, adaptive_loss, optimal_log_variances
from sklearn_piesn._rollout import solve_forward
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.systems import FourTank

DT = 0.1


def first_order_residual(y_next, y, u):
    """Euler residual of dy/dt = -y + u (module level, so it pickles)."""
    return y_next - y - DT * (-y + u)


def wrong_first_order_residual(y_next, y, u):
    """Euler residual of dy/dt = -y + 2 u: twice the plant's gain."""
    return y_next - y - DT * (-y + 2.0 * u)


def first_order_data(n_steps=900, seed=0):
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(0, 1, n_steps // 30 + 1), 30)[:n_steps, None]
    Y = np.zeros((n_steps, 1))
    for n in range(n_steps - 1):
        Y[n + 1] = Y[n] + DT * (-Y[n] + U[n])
    return U, Y


@pytest.fixture(scope="module")
def tank():
    return make_four_tank(n_train=350, n_val=0, n_colloc=500, n_test=400, random_state=2)


def tank_kwargs(d=None, **kw):
    base = dict(n_reservoir=80, feedback_scaling=0.2, ridge=1e-5, washout=50, random_state=0)
    if d is not None:
        base.update(input_range=d.input_range, output_range=d.output_range)
    base.update(kw)
    return base


def mse(a, b):
    return float(np.mean((a - b) ** 2))


# ------------------------------------------------------------- physics loss
def test_physics_loss_of_hand_computed_case():
    """J_phy of two collocation rows, the first from a measured output."""
    Phi = np.array([[1.0, 2.0], [0.5, -1.0]])
    W = np.array([[0.2, 0.1]])                     # scaled outputs 0.4 and 0.0
    design = CollocationDesign(Phi=Phi, prev=np.array([-1, 0]),
                               y_meas=np.array([[0.3], [0.0]]),
                               u=np.array([[1.0], [2.0]]), mask=np.array([True, True]))
    # Outputs in physical units: y = 10 + 2 * y_scaled.
    loss = PhysicsLoss(first_order_residual, np.array([10.0]), np.array([2.0]),
                       np.array([4.0]), torch.device("cpu"), torch.float64)
    y = 10 + 2 * np.array([0.4, 0.0])
    y_prev = 10 + 2 * np.array([0.3, 0.4])
    u = np.array([1.0, 2.0])
    expected = (y - y_prev - DT * (-y_prev + u)) / 4.0
    r = loss.evaluate(design, W)
    assert_allclose(r[:, 0], expected, rtol=1e-12)
    j = loss.torch_loss(loss.to_torch(design), torch.as_tensor(W))
    assert float(j) == pytest.approx(np.mean(expected ** 2), rel=1e-12)


def _captured_problem(d, monkeypatch, **kw):
    """Fit and return the refinement problem the estimator built."""
    import sklearn_piesn._refinement as ref

    captured = {}
    orig = ref.refine

    def spy(problem, W0, step, **kws):
        captured["problem"] = problem
        return orig(problem, W0, step, **kws)

    monkeypatch.setattr(ref, "refine", spy)
    est = PhysicsLossESNRegressor(**tank_kwargs(d, n_reservoir=20),
                                  residual=d.plant.residual(d.dt), **kw)
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    return est, captured["problem"]


def test_gauss_newton_gradient_matches_finite_differences(tank, monkeypatch):
    from sklearn_piesn._refinement import _gn_system

    est, problem = _captured_problem(tank, monkeypatch, pretraining="ridge", max_iter=1)
    W = est.W_out_ + 0.01 * np.random.default_rng(0).normal(size=est.W_out_.shape)
    design = problem.collocation.design(W)
    w_d, w_p = 0.7, 1.3

    def frozen_loss(Wv):
        r = problem.physics.evaluate(design, Wv)
        return (w_d * problem.data.mse(Wv) + problem.data.penalty(Wv)
                + w_p * np.sum(r ** 2) / max(r.size, 1))

    grad, _, _, _ = _gn_system(problem, design, W, w_d, w_p)
    h = 1e-6
    for idx in [(0, 0), (1, 3), (2, 7), (3, 19)]:
        Wp, Wm = W.copy(), W.copy()
        Wp[idx] += h
        Wm[idx] -= h
        fd = (frozen_loss(Wp) - frozen_loss(Wm)) / (2 * h)
        # _gn_system returns half the gradient (least-squares convention).
        assert grad[idx] == pytest.approx(fd / 2, rel=1e-4, abs=1e-9)
    # Autograd of the torch loss agrees with finite differences too.
    W_t = torch.as_tensor(W).clone().requires_grad_(True)
    problem.physics.torch_loss(problem.physics.to_torch(design), W_t).backward()

    def phys(Wv):
        return np.mean(problem.physics.evaluate(design, Wv) ** 2)
    Wp, Wm = W.copy(), W.copy()
    Wp[1, 3] += h
    Wm[1, 3] -= h
    assert float(W_t.grad[1, 3]) == pytest.approx((phys(Wp) - phys(Wm)) / (2 * h), rel=1e-4)


def test_adaptive_weights_reach_closed_form_optimum():
    """Minimising eq. 37 over s for frozen losses lands on s = log(J / 2)."""
    j_d, j_p = 3.0e-7, 4.2e-5
    s = torch.tensor([1.0, 1.0], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([s], max_iter=200, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-14, tolerance_change=1e-16)

    def closure():
        opt.zero_grad()
        L = adaptive_loss(torch.tensor(j_d), torch.tensor(j_p), s[0], s[1])
        L.backward()
        return L
    for _ in range(5):
        opt.step(closure)
    assert_allclose(s.detach().numpy(), optimal_log_variances(j_d, j_p), atol=1e-6)


def test_gauss_newton_records_closed_form_adaptive_weights(tank):
    d = tank
    est = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                  pretraining="ridge", max_iter=3)
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    h = est.history_
    var_d = np.maximum(h["j_data"], h["j_data"][0])
    assert_allclose(h["s_d"], np.log(var_d / 2))
    assert_allclose(h["s_f"], np.log(h["j_physics"] / 2))
    assert_allclose(h["lambda_data"], 1 / var_d)
    assert_allclose(h["lambda_physics"], 1 / h["j_physics"])
    assert est.s_d_ == pytest.approx(h["s_d"][-1])


def test_s_init_does_not_change_the_gauss_newton_result(tank):
    d = tank
    with pytest.warns(UserWarning, match=r"s_init=\(5.0, -3.0\): optimizer='gauss-newton'"):
        fits = [PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                        s_init=s, pretraining="physics", max_iter=3).fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc]) for s in [(1.0, 1.0), (5.0, -3.0)]]
    assert_array_equal(fits[0].W_out_, fits[1].W_out_)


def test_settings_without_effect_warn_and_the_defaults_do_not():
    U, Y = first_order_data(1200, seed=4)
    kw = dict(n_reservoir=40, washout=20, random_state=0, input_range=(0, 1),
              output_range=(0, 1), residual=first_order_residual)
    fit = dict(u_colloc=[U[400:900]])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)   # the defaults: nothing to say
        PhysicsInformedESNRegressor(**kw).fit(U[:400], Y[:400], **fit)
    # Algorithm 1 with no iterations: its optimizer is ignored
    with pytest.warns(UserWarning, match=r"optimizer='adam'.*refinement does not run") as rec:
        PhysicsLossESNRegressor(**kw, optimizer="adam", max_iter=0).fit(U[:400], Y[:400],
                                                                       **fit)
    assert any(w.filename == __file__ for w in rec)
    # running it with Gauss-Newton, a learning rate has no effect; damping does
    with pytest.warns(UserWarning, match=r"learning_rate=0.01: optimizer='gauss-newton'"):
        PhysicsLossESNRegressor(**kw, pretraining="physics", max_iter=2, learning_rate=0.01,
                                damping=0.1).fit(U[:400], Y[:400], **fit)


def test_data_variance_floor_is_the_closed_form_of_the_bounded_problem():
    floor = 1e-6
    assert optimal_log_variances(1e-8, 1e-4, floor)[0] == pytest.approx(np.log(floor / 2))
    assert optimal_log_variances(1e-5, 1e-4, floor)[0] == pytest.approx(np.log(1e-5 / 2))
    s_star = optimal_log_variances(1e-8, 1e-4, floor)[0]
    for s_d in s_star + np.array([0.1, 1.0, 3.0]):
        assert adaptive_loss(1e-8, 1e-4, s_star, 0.0) < adaptive_loss(1e-8, 1e-4, s_d, 0.0)


def test_physics_trajectory_solves_the_residual():
    plant = FourTank()
    U = np.full((50, 2), 3.0)
    y0 = np.array([5.0, 6.0, 2.0, 3.0])
    res = plant.residual(1.0, scheme="trapezoidal")
    Y = solve_forward(res, y0, U, np.ones(4) * 10)
    prev = np.vstack([y0, Y[:-1]])
    # solved to the solver's tolerance, |F| <= 1e-9 (|x| + scale), at every step
    assert np.all(np.abs(res(Y, prev, U)) <= 1e-9 * (np.abs(Y) + 10))
    euler = solve_forward(plant.residual(1.0), y0, U, np.ones(4) * 10)
    assert_allclose(euler, plant.simulate(np.vstack([U, U[:1]]), y0, 1.0, method="euler")[1:],
                    rtol=1e-10)
    # a batch of scenarios equals the scenarios one by one
    y0s = np.array([y0, y0 * 0.5])
    Us = np.stack([U, U * 0.7], axis=1)
    batch = solve_forward(plant.residual(1.0), y0s, Us, np.ones(4) * 10)
    assert_allclose(batch[:, 1], solve_forward(plant.residual(1.0), y0s[1], Us[:, 1],
                                               np.ones(4) * 10), rtol=1e-12)


# --------------------------------------------------------------- behaviour
def test_exact_physics_beats_the_esn_and_is_trusted(tank):
    d = tank
    kw = tank_kwargs(d)
    esn = ESNRegressor(**kw).fit(d.U_train, d.Y_train)
    pi = PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    P = pi.predict(np.vstack([d.u_colloc, d.U_test]), U_past=d.U_train, Y_past=d.Y_train)
    E = esn.predict(np.vstack([d.u_colloc, d.U_test]), U_past=d.U_train, Y_past=d.Y_train)
    truth = np.vstack([d.Y_colloc, d.Y_test])
    assert pi.physics_weight_ > 0
    # at most half the ESN's error (0.38 against 0.95 cm^2): the best-ranked
    # candidate left the envelope by 0.26 spans at a corner of the input box
    # where the ESN stays in, so the gate keeps the next one
    assert mse(P, truth) < 0.5 * mse(E, truth)
    # the ESN inside the PI model is the plain ESN, exactly
    assert_array_equal(pi.W_out_ridge_, esn.W_out_)
    assert pi.validation_scores_["ESN"] > 0
    # exact physics on Euler data: the physics check is at the noise floor
    assert np.all(pi.physics_check_.simulation_error < 1e-6)


def test_wrong_physics_is_never_worse_than_the_esn_on_held_out_data():
    U, Y = first_order_data(1200, seed=4)
    kw = dict(n_reservoir=40, washout=20, random_state=0, input_range=(0, 1),
              output_range=(0, 1))
    esn = ESNRegressor(**kw).fit(U[:400], Y[:400])
    with pytest.warns(PhysicsMismatchWarning) as rec:
        pi = PhysicsInformedESNRegressor(**kw, residual=wrong_first_order_residual)
        with pytest.warns(PhysicsNotUsedWarning):
            pi.fit(U[:400], Y[:400], u_colloc=[U[400:900]])
    assert pi.physics_weight_ == 0.0
    assert all(w.filename == __file__ for w in rec)   # the user's line, not the package's
    # the fallback is the plain ESN, bit for bit
    assert_array_equal(pi.predict(U[400:], U_past=U[:400], Y_past=Y[:400]),
                       esn.predict(U[400:], U_past=U[:400], Y_past=Y[:400]))
    # the physics check says why: solved forward it misses the record by far
    # more than the 1% a trusted physics may
    assert not pi.physics_check_.consistent
    assert np.max(pi.physics_check_.excess_error) > 0.01


def test_no_warning_when_the_physics_is_right():
    U, Y = first_order_data(1200, seed=4)
    kw = dict(n_reservoir=40, washout=20, random_state=0, input_range=(0, 1),
              output_range=(0, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", PhysicsMismatchWarning)
        warnings.simplefilter("error", PhysicsNotUsedWarning)
        pi = PhysicsInformedESNRegressor(**kw, residual=first_order_residual)
        pi.fit(U[:400], Y[:400], u_colloc=[U[400:900]])
    assert pi.physics_weight_ > 0


def test_zero_physics_weight_is_the_plain_esn(tank):
    d = tank
    esn = ESNRegressor(**tank_kwargs(d)).fit(d.U_train, d.Y_train)
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                 loss_weighting="fixed", lambda_physics=0.0)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert_array_equal(pi.W_out_, esn.W_out_)


def test_algorithm_1_steps_never_raise_the_loss_or_the_physics_loss(tank):
    # (the held-out error chooses the number of steps instead: see the next test)
    d = tank
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                 pretraining="ridge", max_iter=6, validation_fraction=0)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    h = pi.history_
    kept = h["accepted"].astype(bool)
    assert kept[1:].any()   # some step was taken, so the property is tested
    for key in ("j_physics", "loss"):
        assert np.all(np.diff(h[key][kept]) <= 1e-12 * np.abs(h[key][kept][:-1]))
    assert np.all(np.isnan(h["deviation"]))  # ridge pretraining: no physics trajectory


def test_algorithm_1_checks_on_held_out_rows_a_readout_not_fitted_on_them(tank, monkeypatch):
    """The held-out acceptance runs on the head's rows; the final run on all, unchecked."""
    import sklearn_piesn._refinement as ref

    d = tank
    problems, orig = [], ref.refine

    def spy(problem, W0, step, **kws):
        out = orig(problem, W0, step, **kws)
        problems.append((problem, kws["max_iter"], out))
        return out

    monkeypatch.setattr(ref, "refine", spy)
    kw = tank_kwargs(d, n_reservoir=30)
    pi = PhysicsLossESNRegressor(**kw, residual=d.plant.residual(d.dt), max_iter=4)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    n, w = len(d.U_train), kw["washout"]
    n_head = n - int(round(pi.validation_fraction * n))
    (choose, _, first), (final, n_final, _) = problems
    assert choose.held_out is not None and final.held_out is None
    assert choose.data.Phi.shape[0] == n_head - w      # fitted without the stretch
    assert final.data.Phi.shape[0] == n - w            # the whole record
    # the final run has as many outer iterations as the choice took to its lowest
    # held-out error (early stopping); the choice's steps are not gated by it
    errors = np.asarray(first.history["held_out_error"])
    assert n_final == int(first.history["iteration"][int(np.argmin(errors))])
    assert not choose.held_out_gates and final.held_out is None
    assert_allclose(pi.held_out_errors_, first.history["held_out_error"])
    assert np.all(np.isnan(pi.history_["held_out_error"]))   # no check in the final run


def test_history_keys_are_the_documented_ones(tank):
    d = tank
    calls = []
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                 pretraining="ridge", max_iter=4,
                                 callback=lambda h: calls.append(len(h["loss"])))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    doc = PhysicsInformedESNRegressor.__doc__
    para = doc[doc.index("    history_ :"):doc.index("    W_, W_in_")]
    documented = set(re.findall(r"``(\w+)``", para))
    assert documented == set(pi.history_)
    assert set(HISTORY_KEYS) <= documented
    n_rows = len(pi.history_["loss"])
    assert pi.n_iter_ == n_rows
    assert all(len(v) == n_rows for v in pi.history_.values())
    assert calls == list(range(1, n_rows + 1))


def test_callback_stops_training(tank):
    d = tank
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                 pretraining="ridge", max_iter=10, callback=lambda h: True)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert pi.n_iter_ == 1


def test_no_physics_is_plain_esn(tank):
    d = tank
    # collocation inputs without a residual teach nothing: said, not ignored
    with pytest.warns(UserWarning, match=r"residual=None: the model is the plain ESN, so "
                                         r"u_colloc have no effect.*plant.residual\(dt\)"):
        pi = PhysicsInformedESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train,
                                                              u_colloc=[d.u_colloc])
    esn = ESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train)
    assert_array_equal(pi.W_out_, esn.W_out_)
    assert pi.n_iter_ == 1 and pi.history_ == {}
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        PhysicsInformedESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train)
    # a bad u_colloc is refused with or without physics
    with pytest.raises(ValueError, match=r"u_colloc\[0\] has shape .* needs 2 input columns"):
        PhysicsInformedESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train,
                                                         u_colloc=[d.u_colloc[:, :1]])


def test_a_physics_informed_fit_checks_its_history_against_the_range_of_fit(tank):
    # its output scaler covers every state, so the check reads the range fit kept
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    with pytest.warns(UserWarning, match=r"^Y_past reaches .* spans outside output_range"):
        pi.predict(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train * 100)


def test_setting_checks_run_without_a_residual_too():
    U, Y = first_order_data(300)
    with pytest.raises(ValueError, match=r"s_init must be a pair"):
        PhysicsLossESNRegressor(n_reservoir=10, s_init=(1, 2, 3)).fit(U, Y)


def test_a_right_hand_side_passed_as_the_residual_names_the_residual(tank):
    d = tank
    # a TypeError inside a residual of the right signature is its own
    base = d.plant.residual(d.dt)

    def two(a, b):
        return a

    def residual(y_next, y, u):
        return base(y_next, y, u) + 0 * two(y_next)

    with pytest.raises(TypeError, match=r"two\(\) missing 1 required positional argument"):
        PhysicsInformedESNRegressor(**tank_kwargs(), residual=residual).fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    for est in (PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.rhs),
                PhysicsLossESNRegressor(**tank_kwargs(), residual=d.plant.rhs)):
        with pytest.raises(TypeError, match=r"residual must be called as residual\(x_next, x, "
                                            r"u\).*pass plant.residual\(dt\)"):
            est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])


def test_a_second_collocation_sequence_teaches_its_region(tank):
    # Collocation inputs over a second input region improve the free run
    # there only when they are passed: the rows of both sequences are used.
    d = tank
    rng = np.random.default_rng(5)
    U_b = np.repeat(rng.uniform(3.5, 5.0, (6, 2)), 80, axis=0)
    kw = dict(tank_kwargs(d), residual=d.plant.residual(d.dt), validation_fraction=0.0)
    one = PhysicsInformedESNRegressor(**kw).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    two = PhysicsInformedESNRegressor(**kw).fit(d.U_train, d.Y_train,
                                                u_colloc=[d.u_colloc, U_b])
    truth = solve_forward(d.plant.residual(d.dt), d.Y_train[-1],
                          np.vstack([d.U_train[-1:], U_b[:-1]]), np.ones(4) * 10)
    err = [mse(e.predict(U_b, U_past=d.U_train, Y_past=d.Y_train), truth) for e in (one, two)]
    assert err[1] < 0.5 * err[0]


def test_pickle_round_trip_with_builtin_and_user_residuals(tank):
    d = tank
    U, Y = first_order_data()
    cases = [
        (PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt, "rk4"),
                                 pretraining="physics", max_iter=2),
         d.U_train, d.Y_train, d.u_colloc, d.U_test),
        (PhysicsLossESNRegressor(n_reservoir=30, residual=first_order_residual, washout=10,
                                 random_state=0, pretraining="physics", max_iter=2),
         U[:300], Y[:300], U[300:600], U[600:]),
    ]
    for pi, Ut, Yt, Uf, Up in cases:
        pi.fit(Ut, Yt, u_colloc=[Uf])
        again = pickle.loads(pickle.dumps(pi))
        assert_array_equal(again.predict(Up, U_past=Ut, Y_past=Yt),
                           pi.predict(Up, U_past=Ut, Y_past=Yt))


class BoxedResidual:
    """The four-tank residual, NaN wherever a level exceeds ``limit``."""

    def __init__(self, inner, limit):
        self.inner, self.limit = inner, limit

    def __call__(self, y_next, y, u):
        r = self.inner(y_next, y, u)
        if not isinstance(r, torch.Tensor):
            return r
        bad = (y_next > self.limit).any(dim=1, keepdim=True)
        return torch.where(bad, torch.nan, r)


def test_steps_into_a_nan_region_are_rejected(tank):
    # The box is just above the ridge readout's collocation free run, so that
    # Gauss-Newton steps with almost no damping do step into it.
    # Without a held-out stretch Algorithm 1 runs once, from that readout.
    d = tank
    esn = ESNRegressor(**tank_kwargs(d)).fit(d.U_train, d.Y_train)
    top = esn.predict(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train).max() + 0.05
    residual = BoxedResidual(d.plant.residual(d.dt), top)
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=residual, validation_fraction=0,
                                 pretraining="ridge", damping=1e-12, max_iter=6)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert not np.all(pi.history_["accepted"][1:])       # some step was rejected
    assert np.all(np.isfinite(pi.W_out_))
    assert np.all(np.isfinite(pi.history_["j_physics"]))


def test_four_tank_negative_levels_have_finite_gradients():
    res = FourTank().residual(1.0)
    y = torch.tensor([[-1.0, 0.0, -3.0, 2.0]], dtype=torch.float64, requires_grad=True)
    y_next = torch.tensor([[-0.5, 0.1, -2.0, 2.1]], dtype=torch.float64, requires_grad=True)
    r = res(y_next, y, torch.tensor([[1.0, 2.0]], dtype=torch.float64))
    (r ** 2).sum().backward()
    assert torch.isfinite(y.grad).all() and torch.isfinite(y_next.grad).all()


def test_batched_prediction_equals_single_scenarios(tank):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    scen = np.stack([d.U_test[:100], d.U_test[100:200], d.U_test[200:300]])
    batch = pi.predict(scen, U_past=d.U_train, Y_past=d.Y_train)
    states = pi.predict_states(scen, U_past=d.U_train, Y_past=d.Y_train)
    for k in range(3):
        assert_allclose(batch[k], pi.predict(scen[k], U_past=d.U_train, Y_past=d.Y_train),
                        rtol=0, atol=1e-10)
    assert_allclose(states, batch, rtol=0, atol=0)


def test_predict_physics_is_the_physics_alone(tank):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    P = pi.predict_physics(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(P, d.Y_colloc, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------- defects (13)
def detached_residual(y_next, y, u):
    return (y_next - y).detach() - DT * (-y.detach() + u)


def constant_residual(y_next, y, u):
    return torch.zeros_like(y_next)


@pytest.mark.parametrize("residual", [detached_residual, constant_residual])
def test_non_differentiable_residual_is_refused(residual):
    U, Y = first_order_data(600)
    for optimizer in ("gauss-newton", "adam", "lbfgs"):
        with pytest.raises(ValueError, match="does not depend differentiably"):
            PhysicsLossESNRegressor(n_reservoir=20, washout=10, residual=residual,
                                    optimizer=optimizer).fit(U[:300], Y[:300],
                                                                 u_colloc=[U[300:]])


def test_failed_fit_leaves_the_estimator_as_it_was():
    U, Y = first_order_data(600)
    est = PhysicsInformedESNRegressor(n_reservoir=20, washout=10, random_state=0,
                                      residual=first_order_residual)
    est.fit(U[:300], Y[:300], u_colloc=[U[300:]])
    before = {k: v for k, v in vars(est).items()}
    W = est.W_out_.copy()
    est.set_params(residual=detached_residual)
    with pytest.raises(ValueError):
        est.fit(U[:300], Y[:300], u_colloc=[U[300:]])
    assert_array_equal(est.W_out_, W)
    assert set(vars(est)) == set(before)
    fresh = PhysicsInformedESNRegressor(residual=detached_residual)
    with pytest.raises(ValueError):
        fresh.fit(U[:300], Y[:300], u_colloc=[U[300:]])
    assert not hasattr(fresh, "W_out_")


def test_refit_resets_every_fitted_attribute(tank):
    d = tank
    pi = PhysicsLossESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt),
                                 pretraining="ridge", max_iter=2)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert hasattr(pi, "s_d_") and pi.history_
    pi.set_params(loss_weighting="fixed").fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert not hasattr(pi, "s_d_") and not hasattr(pi, "s_f_")
    pi.set_params(residual=None).fit(d.U_train, d.Y_train)
    assert pi.history_ == {} and pi.residual_scale_ is None and pi.physics_params_ == {}


def test_lambda_data_zero_is_refused(tank):
    d = tank
    with pytest.raises(ValueError, match="lambda_data"):
        PhysicsLossESNRegressor(residual=d.plant.residual(d.dt), loss_weighting="fixed",
                                lambda_data=0.0).fit(d.U_train, d.Y_train,
                                                         u_colloc=[d.u_colloc])


def test_pandas_inputs():
    pd = pytest.importorskip("pandas")
    U, Y = first_order_data(600)
    Uf = pd.DataFrame(np.hstack([U, 1 - U]), columns=["valve", "pump"])
    Yf = pd.Series(Y[:, 0], name="level")
    est = PhysicsInformedESNRegressor(n_reservoir=20, washout=10, random_state=0)
    est.fit(Uf[:300], Yf[:300])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est.score(Uf[300:], Yf[300:])
    res = PhysicsLossESNRegressor(n_reservoir=20, washout=10, random_state=0,
                                  residual=two_input_residual, pretraining="physics")
    with pytest.raises(ValueError, match="feature names"):
        res.fit(Uf[:300], Yf[:300], u_colloc=[Uf[["pump", "valve"]][300:]])
    # pandas' copy-on-write arrays are read-only: handed to torch as they are,
    # they give torch's "not writable" warning (once a process, unless warn_always)
    warn_always = torch.is_warn_always_enabled()
    torch.set_warn_always(True)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=".*not writable")
            res.set_params(max_iter=1).fit(Uf[:300], Yf[:300], u_colloc=[Uf[300:]])
    finally:
        torch.set_warn_always(warn_always)


def two_input_residual(y_next, y, u):
    return y_next - y - DT * (-y + u[:, :1])


def test_collocation_input_forms():
    U, Y = first_order_data(600)
    est = PhysicsInformedESNRegressor(n_reservoir=20, washout=10, random_state=0,
                                      residual=first_order_residual)
    a = est.fit(U[:300], Y[:300], u_colloc=[U[300:, 0]]).W_out_     # 1-D, one input
    b = clone(est).fit(U[:300], Y[:300], u_colloc=[U[300:]]).W_out_
    assert_array_equal(a, b)
    import scipy.sparse as sp
    with pytest.raises(ValueError, match=r"u_colloc\[0\] is a sparse matrix"):
        est.fit(U[:300], Y[:300], u_colloc=[sp.csr_matrix(U[300:])])
    # two inputs: a 1-D array is named as such, not read as one row of 300 columns
    U2 = np.hstack([U, 1 - U])
    two = clone(est).set_params(residual=two_input_residual)
    with pytest.raises(ValueError, match=r"u_colloc\[0\] is a 1-D array of 300 values, but "
                                         r"the model has 2 inputs"):
        two.fit(U2[:300], Y[:300], u_colloc=[U2[300:, 0]])
    pd = pytest.importorskip("pandas")
    frame = pd.DataFrame(U2, columns=["valve", "pump"])
    bad = frame[300:].copy()
    bad.iloc[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"^Input u_colloc\[0\] contains NaN"):
        two.fit(frame[:300], Y[:300], u_colloc=[bad])
    two.fit(U2[:300], Y[:300], u_colloc=[U2[300:]])
    with pytest.raises(ValueError, match=r"^U_past has 1 input columns"):
        two.predict_physics(U2[300:], U_past=U2[:300, :1], Y_past=Y[:300])


def test_score_names_y():
    U, Y = first_order_data(600)
    est = ESNRegressor(n_reservoir=20, washout=10).fit(U, Y)
    with pytest.raises(ValueError, match="but y has 99"):
        est.score(U[:100], Y[:99])


# --------------------------------------------------------------- bad input
def wrong_shape_residual(y_next, y, u):
    return (y_next - y).sum()


def nan_residual(y_next, y, u):
    return torch.full_like(y_next, float("nan"))


def test_bad_inputs(tank):
    d = tank
    kw = tank_kwargs()
    with pytest.raises(ValueError, match="u_colloc is missing"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(d.U_train, d.Y_train)
    with pytest.raises(ValueError, match="input columns"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc[:, :1]])
    with pytest.raises(ValueError, match="residual returned shape"):
        PhysicsInformedESNRegressor(**kw, residual=wrong_shape_residual).fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    with pytest.raises(FloatingPointError, match="NaN"):
        PhysicsInformedESNRegressor(**kw, residual=nan_residual).fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    with pytest.raises(ValueError, match="as many rows"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(
            d.U_train, d.Y_train, u_colloc=d.u_colloc[:350])
    Ub = d.u_colloc.copy()
    Ub[3, 1] = np.inf
    with pytest.raises(ValueError, match=r"u_colloc\[0\] contains NaN"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(
            d.U_train, d.Y_train, u_colloc=[Ub])
    with pytest.raises(ValueError, match=r"^u_colloc must hold numbers, one row per step: "
                                         r"could not convert string"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(
            d.U_train, d.Y_train, u_colloc="colloc")
    with pytest.raises(ValueError, match="loss_weighting"):
        PhysicsLossESNRegressor(loss_weighting="magic").fit(d.U_train, d.Y_train)
    with pytest.raises(ValueError, match="device"):
        PhysicsLossESNRegressor(**kw, residual=d.plant.residual(d.dt), pretraining="ridge",
                                device="no-such-device").fit(
            d.U_train, d.Y_train, u_colloc=[d.u_colloc])


def test_grid_search_cannot_slice_u_colloc_by_accident(tank):
    d = tank
    U = np.vstack([d.U_train, d.u_colloc])[:700]
    Y = np.vstack([d.Y_train, d.Y_colloc])[:700]
    est = PhysicsLossESNRegressor(**tank_kwargs(d, n_reservoir=30),
                                  residual=d.plant.residual(d.dt), pretraining="physics",
                                  max_iter=1)
    grid = {"ridge": [1e-5, 1e-3]}
    U_f_same_length = np.vstack([d.u_colloc, d.U_test])[:700]
    search = GridSearchCV(est, grid, cv=TimeSeriesSplit(2), error_score="raise")
    with pytest.raises(ValueError, match="as many rows"):
        search.fit(U, Y, u_colloc=U_f_same_length)
    search.fit(U, Y, u_colloc=[U_f_same_length])
    assert search.best_params_["ridge"] in grid["ridge"]
    assert search.best_estimator_.physics_weight_ >= 0


def test_a_candidate_must_stay_in_the_envelope_wherever_the_esn_does():
    from sklearn_piesn._free_run import _probe_segments
    from sklearn_piesn._selection import Selection

    sel = Selection(esn_score=1.0, esn_restart_excess=np.array([0.0, 3.0, 0.1]))
    assert sel.stable_where_the_esn_is([0.2, 50.0, 0.0], 0.25)     # out only where the ESN is
    assert not sel.stable_where_the_esn_is([0.0, 0.0, 0.4], 0.25)  # out where the ESN stays in
    assert not sel.stable_where_the_esn_is([np.inf, 0.0, 0.0], 0.25)
    # the segments: every corner held twice the longest hold, then the random levels
    U = np.repeat(np.random.default_rng(0).uniform(0.2, 0.8, (40, 2)), 25, axis=0)
    seg = _probe_segments(U, np.zeros(2), np.ones(2), n_random=500)
    assert seg.shape == (50, 4 + 500 // 50, 2)
    corners = {tuple(seg[0, k]) for k in range(4)}
    assert corners == {(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)}
    assert np.all(seg[:, :4] == seg[:1, :4])                        # each corner held


def _slightly_wrong_residual(y_next, y, u):
    """Euler residual of dy/dt = -y + 1.01 u: a gain 1% off."""
    return y_next - y - DT * (-y + 1.01 * u)


def test_the_trust_warning_states_the_rule_and_the_numbers_that_decided():
    # 1% noise on a plant whose physics has its gain 1% off: the physics
    # alone misses the bar (noise floor plus half the ESN's excess), so no
    # candidate is considered; the warning says so with the numbers, which
    # trust_decision_ holds, and points at the caller's line.
    U, Y = first_order_data(1200, seed=4)
    Y = Y + np.random.default_rng(1).normal(0, 0.01, Y.shape)
    pi = PhysicsInformedESNRegressor(n_reservoir=40, washout=20, random_state=0,
                                     input_range=(0, 1), output_range=(-0.1, 1.1),
                                     residual=_slightly_wrong_residual)
    with pytest.warns(PhysicsNotUsedWarning, match="physics alone scored") as rec:
        pi.fit(U[:400], Y[:400], u_colloc=[U[400:900]])
    d = pi.trust_decision_
    assert not d["trusted"] and d["physics_error"] > d["bar"]
    assert d["bar"] == pytest.approx(d["noise_floor"]
                                     + d["margin"] * (d["esn_error"] - d["noise_floor"]))
    message = str(rec[-1].message)
    for key in ("physics_error", "bar", "esn_error", "noise_floor"):
        assert f"{d[key]:.3g}" in message, key
    assert d["reason"] in message
    assert rec[-1].filename == __file__


def test_algorithm_1_from_a_rejected_physics_start_says_it_did_not_run():
    U, Y = first_order_data(1200, seed=4)
    kw = dict(n_reservoir=40, washout=20, random_state=0, input_range=(0, 1),
              output_range=(0, 1), residual=wrong_first_order_residual)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pi = PhysicsLossESNRegressor(**kw, pretraining="physics", max_iter=3).fit(
            U[:400], Y[:400], u_colloc=[U[400:900]])
    said = [str(w.message) for w in caught if w.category is UserWarning]
    assert pi.physics_weight_ == 0.0 and pi.history_ == {}
    assert any("max_iter=3" in s and "refinement does not run" in s for s in said)


@pytest.fixture
def exact_tank():
    """A PI-ESN fitted on Euler four-tank data with its exact residual, and the data."""
    d = make_four_tank(n_train=400, n_val=0, n_colloc=200, n_test=100, random_state=0)
    est = PhysicsInformedESNRegressor(40, washout=20, residual=FourTank().residual(d.dt),
                                      random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    return est, d


def test_a_fitted_piesn_steps_the_residual_it_was_fitted_with(exact_tank):
    est, d = exact_tank
    hist = dict(U_past=d.U[:600], Y_past=d.Y[:600])    # the test follows the collocation
    nominal = est.predict_physics(d.U_test, **hist, estimated=False)
    assert_allclose(nominal, d.Y_test, atol=1e-9)      # Euler data, exact physics
    # a new residual and a fit that fails: the fitted model is as it was
    est.set_params(residual=FourTank(a1=0.06, gamma1=0.6).residual(d.dt))
    with pytest.raises(ValueError):
        est.fit(d.U_train, d.Y_train[:-1], u_colloc=[d.u_colloc])
    assert_array_equal(est.predict_physics(d.U_test, **hist, estimated=False), nominal)


def test_predict_physics_names_what_it_needs_and_takes_a_batch(exact_tank):
    est, d = exact_tank
    with pytest.raises(ValueError, match="pass the measured history with U_past= and Y_past="):
        est.predict_physics(d.U_test, U_past=None, Y_past=None)
    hist = dict(U_past=d.U[:600], Y_past=d.Y[:600])
    with pytest.raises(ValueError, match="U_past holds 2 scenario histories but U holds a "
                                         "single sequence"):
        est.predict_physics(d.U_test, U_past=np.stack([d.U[:600]] * 2),
                            Y_past=np.stack([d.Y[:600]] * 2))
    B = np.stack([d.U_test[:50], d.U_test[50:]])
    batch = est.predict_physics(B, **hist)
    assert batch.shape == (2, 50, 4)
    assert_array_equal(batch[1], est.predict_physics(d.U_test[50:], **hist))
    # Y_pred of the wrong shape, or not finite, is refused naming it
    with pytest.raises(ValueError, match=r"Y_pred must hold every state.*\(100, 4\)"):
        est.physics_residual(d.U_test, np.zeros((90, 4)))
    with pytest.raises(ValueError, match="Y_pred contains NaN"):
        est.physics_residual(d.U_test, np.full((100, 4), np.nan))
    U_nan = d.U_test.copy()
    U_nan[3] = np.nan
    with pytest.raises(ValueError, match="U contains NaN"):
        est.physics_residual(U_nan, np.zeros((100, 4)))


def _trapezoidal_tank(y_next, y, u):
    """A hand-written implicit tank (residuals.rst): outflow ~ sqrt(h), clamped at empty."""
    f = lambda h: (2.0 * u - 0.5 * torch.sqrt(2 * 981.0 * h.clamp(min=0.0) + 1e-12)) / 30.0  # noqa: E731
    return y_next - y - 0.5 * (f(y) + f(y_next))


def test_rows_solved_together_converge_where_their_slopes_differ_from_the_first():
    # one step ahead from every level of a record at once, from full to nearly
    # empty: the shared chord matrix of the first (full) row cannot solve the
    # near-empty rows, whose outflow's slope is ~100 x steeper; each is then
    # solved alone and must match its own solve to the tolerance
    levels = np.array([[5.0], [1.0], [0.1357], [5.6e-5], [0.02]])
    inputs = np.array([[3.185], [1.0], [0.01369], [0.08264], [0.0]])
    scale = np.array([20.0])
    together = solve_forward(_trapezoidal_tank, levels, inputs[None], scale)[0]
    alone = np.array([solve_forward(_trapezoidal_tank, x, u[None], scale)[0] for x, u in
                      zip(levels, inputs)])
    assert_allclose(together, alone, rtol=0, atol=1e-7 * scale[0])
    r = _trapezoidal_tank(torch.as_tensor(together), torch.as_tensor(levels),
                          torch.as_tensor(inputs)).numpy()
    assert np.all(np.abs(r) <= 1e-9 * (np.abs(together) + scale))


def test_a_row_without_a_solution_is_named_in_the_error():
    from sklearn_piesn.exceptions import PhysicsSolveError

    def square_root(y_next, y, u):  # x_next = sqrt(x): none for x < 0
        return y_next * y_next - y
    with pytest.raises(PhysicsSolveError, match=r"at step 0 \(row 1 of the 3 solved together\): "
                                                r"starting from x = \[-1\]"):
        solve_forward(square_root, np.array([[4.0], [-1.0], [9.0]]), np.zeros((1, 3, 1)),
                      np.ones(1))
