"""PhysicsInformedESNRegressor: physics loss, optimizers, stability, errors."""

import pickle

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn._physics import CollocationDesign, PhysicsLoss, solve_trajectory
from sklearn_piesn._training import adaptive_loss, optimal_log_variances
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.systems import FourTank

DT = 0.1


def first_order_residual(y_next, y, u):
    """Euler residual of dy/dt = -y + u (module level, so it pickles)."""
    return y_next - y - DT * (-y + u)


def first_order_data(n_steps=900, seed=0):
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(0, 1, n_steps // 30 + 1), 30)[:n_steps, None]
    Y = np.zeros((n_steps, 1))
    for n in range(n_steps - 1):
        Y[n + 1] = Y[n] + DT * (-Y[n] + U[n])
    return U, Y


@pytest.fixture(scope="module")
def tank():
    d = make_four_tank(n_train=350, n_val=0, n_colloc=500, n_test=400, random_state=2)
    return d


def tank_kwargs(**kw):
    base = dict(n_reservoir=80, feedback_scaling=0.2, ridge=1e-5, washout=50, random_state=0)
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
    design_t = loss.to_torch(design)
    j = loss.torch_loss(design_t, torch.as_tensor(W))
    assert float(j) == pytest.approx(np.mean(expected ** 2), rel=1e-12)


def test_gradients_match_finite_differences(tank):
    d = tank
    est = PhysicsInformedESNRegressor(**tank_kwargs(n_reservoir=20), residual=d.plant.residual(d.dt),
                                      max_iter=0)
    from sklearn_piesn._training import _gn_system
    captured = {}
    # Capture the training problem the estimator builds.
    import sklearn_piesn._piesn as mod
    orig = mod.gauss_newton

    def spy(problem, W0, **kw):
        captured["problem"] = problem
        return orig(problem, W0, **kw)
    mod.gauss_newton = spy
    try:
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    finally:
        mod.gauss_newton = orig
    problem = captured["problem"]
    W = est.W_out_ + 0.01 * np.random.default_rng(0).normal(size=est.W_out_.shape)
    design = problem.regenerate(W)
    w_d, w_p = 0.7, 1.3

    def frozen_loss(Wv):
        r = problem.physics.evaluate(design, Wv)
        n = max(r.size, 1)
        return (w_d * problem.data.mse(Wv) + problem.data.penalty(Wv)
                + w_p * np.sum(r ** 2) / n)

    grad, hess, _, _ = _gn_system(problem, design, W, w_d, w_p)
    fd = np.zeros_like(W)
    h = 1e-6
    for idx in [(0, 0), (1, 3), (2, 7), (3, 19)]:
        Wp, Wm = W.copy(), W.copy()
        Wp[idx] += h
        Wm[idx] -= h
        fd[idx] = (frozen_loss(Wp) - frozen_loss(Wm)) / (2 * h)
        # _gn_system returns half the gradient (least-squares convention).
        assert grad[idx] == pytest.approx(fd[idx] / 2, rel=1e-4, abs=1e-9)
    # Autograd of the torch loss agrees with the same finite differences.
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
    est = PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.residual(d.dt),
                                      pretraining="ridge", max_iter=3)
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    h = est.history_
    # The data variance is bounded below by the ridge readout's J_data (row 0).
    var_d = np.maximum(h["j_data"], h["j_data"][0])
    assert_allclose(h["s_d"], np.log(var_d / 2))
    assert_allclose(h["s_f"], np.log(h["j_physics"] / 2))
    assert_allclose(h["lambda_data"], 1 / var_d)
    assert_allclose(h["lambda_physics"], 1 / h["j_physics"])
    assert est.s_d_ == pytest.approx(h["s_d"][-1])


def test_data_variance_floor_is_the_closed_form_of_the_bounded_problem():
    """Under the bound, s_d sits on it; above it, the unbounded optimum."""
    floor = 1e-6
    assert optimal_log_variances(1e-8, 1e-4, floor)[0] == pytest.approx(np.log(floor / 2))
    assert optimal_log_variances(1e-5, 1e-4, floor)[0] == pytest.approx(np.log(1e-5 / 2))
    # The bounded minimiser beats any other feasible s_d.
    s_star = optimal_log_variances(1e-8, 1e-4, floor)[0]
    for s_d in s_star + np.array([0.1, 1.0, 3.0]):
        assert adaptive_loss(1e-8, 1e-4, s_star, 0.0) < adaptive_loss(1e-8, 1e-4, s_d, 0.0)


# --------------------------------------------------------------- behaviour
@pytest.mark.parametrize("optimizer", ["gauss-newton", "lbfgs", "adam"])
def test_zero_physics_weight_equals_plain_esn(tank, optimizer):
    d = tank
    esn = ESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train)
    pi = PhysicsInformedESNRegressor(
        **tank_kwargs(), residual=d.plant.residual(d.dt), loss_weighting="fixed",
        lambda_physics=0.0, optimizer=optimizer, max_iter=3, inner_iter=5,
        learning_rate=1e-6,
    ).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert_allclose(pi.W_out_ridge_, esn.W_out_, rtol=1e-10, atol=1e-12)
    assert_allclose(pi.W_out_, esn.W_out_, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("pretraining", ["physics", "ridge"])
def test_piesn_a_lowers_collocation_mse_of_its_esn(tank, pretraining):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.residual(d.dt),
                                     pretraining=pretraining, max_iter=5)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    esn = ESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train)
    P = pi.predict(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train)
    E = esn.predict(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train)
    assert mse(P, d.Y_colloc) < mse(E, d.Y_colloc)
    assert pi.history_["j_physics"][-1] <= pi.history_["j_physics"][0]
    if pretraining == "physics":
        assert mse(P, d.Y_colloc) < 0.2 * mse(E, d.Y_colloc)


def test_deviation_is_the_collocation_free_run_error_and_never_rises():
    # On Euler-simulated data the physics-solved trajectory is the true
    # collocation output, so the recorded deviation must equal the scaled MSE
    # of the estimator's own free run over the collocation inputs.
    U, Y = first_order_data(900, seed=3)
    pi = PhysicsInformedESNRegressor(n_reservoir=40, washout=20, random_state=1,
                                     residual=first_order_residual, max_iter=6)
    pi.fit(U[:200], Y[:200], u_colloc=[U[200:700]])
    h = pi.history_
    scale = pi.output_scaler_.scale_

    def deviation(W):
        est = pickle.loads(pickle.dumps(pi))
        est.W_out_ = W
        P = est.predict(U[200:700], U_past=U[:200], Y_past=Y[:200]).reshape(-1, 1)
        return mse(P / scale, Y[200:700] / scale)

    assert_allclose(h["deviation"][-1], deviation(pi.W_out_), rtol=1e-8)
    kept = h["deviation"][h["accepted"].astype(bool)]
    assert np.all(np.diff(kept) <= 1e-12 * kept[:-1])
    # the start is kept only if its free run beats the ridge readout's
    assert h["deviation"][0] <= deviation(pi.W_out_ridge_)


def test_physics_trajectory_solves_the_residual():
    plant = FourTank()
    U = np.full((50, 2), 3.0)
    y0 = np.array([5.0, 6.0, 2.0, 3.0])
    res = plant.residual(1.0, scheme="trapezoidal")
    Y = solve_trajectory(res, y0, U, np.ones(4) * 10)
    prev = np.vstack([y0, Y[:-1]])
    assert np.abs(res(Y, prev, U)).max() < 1e-8
    euler = solve_trajectory(plant.residual(1.0), y0, U, np.ones(4) * 10)
    assert_allclose(euler, plant.simulate(np.vstack([U, U[:1]]), y0, 1.0, method="euler")[1:],
                    rtol=1e-10)


def test_history_and_attributes(tank):
    d = tank
    calls = []
    pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.residual(d.dt),
                                     pretraining="ridge", max_iter=4,
                                     callback=lambda h: calls.append(len(h["loss"])))
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    h = pi.history_
    n_rows = len(h["loss"])
    assert pi.n_iter_ == n_rows  # row 0 is the pretrained readout
    for key in ("j_data", "j_physics", "loss", "lambda_data", "lambda_physics",
                "s_d", "s_f", "time", "accepted"):
        assert len(h[key]) == n_rows
    assert np.all(np.diff(h["time"]) >= 0)
    assert calls == list(range(1, n_rows + 1))  # after the pretraining row, then each iteration
    assert np.all(np.isfinite(pi.W_out_))


def test_callback_stops_training(tank):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.residual(d.dt),
                                     max_iter=10, callback=lambda h: True)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert pi.n_iter_ == 2


def test_no_physics_is_plain_esn(tank):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    esn = ESNRegressor(**tank_kwargs()).fit(d.U_train, d.Y_train)
    assert_allclose(pi.W_out_, esn.W_out_)
    assert pi.n_iter_ == 1


def test_several_collocation_sequences(tank):
    d = tank
    pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=d.plant.residual(d.dt), max_iter=2)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc[:250], d.u_colloc[250:]])
    assert np.all(np.isfinite(pi.W_out_))
    assert len(pi.pretraining_scores_) > 1


def test_pickle_round_trip_with_builtin_and_user_residuals(tank):
    d = tank
    for residual in (d.plant.residual(d.dt, scheme="rk4"), first_order_residual):
        if residual is first_order_residual:
            U, Y = first_order_data()
            pi = PhysicsInformedESNRegressor(n_reservoir=30, residual=residual, washout=10,
                                             random_state=0, max_iter=2)
            pi.fit(U[:300], Y[:300], u_colloc=[U[300:600]])
            Ut = U[600:]
        else:
            pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=residual, max_iter=2)
            pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
            Ut = d.U_test
        again = pickle.loads(pickle.dumps(pi))
        assert_allclose(again.predict(Ut), pi.predict(Ut))


def test_out_of_domain_predictions_never_give_nan_weights(tank):
    """A residual that is NaN outside a box: steps there are rejected."""
    d = tank

    pi = PhysicsInformedESNRegressor(**tank_kwargs(), residual=BoxedResidual(d.plant.residual(d.dt)),
                                     pretraining="ridge", damping=1e-9, max_iter=6)
    pi.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert np.all(np.isfinite(pi.W_out_))
    assert np.all(np.isfinite(pi.predict(d.U_test)))


class BoxedResidual:
    """The four-tank residual, NaN wherever a level exceeds 45 cm."""

    def __init__(self, inner):
        self.inner = inner

    def __call__(self, y_next, y, u):
        r = self.inner(y_next, y, u)
        bad = (y_next > 45).any(dim=1, keepdim=True) if isinstance(r, torch.Tensor) else None
        return torch.where(bad, torch.nan, r) if bad is not None else r


def test_four_tank_negative_levels_have_finite_gradients():
    res = FourTank().residual(1.0)
    y = torch.tensor([[-1.0, 0.0, -3.0, 2.0]], dtype=torch.float64, requires_grad=True)
    y_next = torch.tensor([[-0.5, 0.1, -2.0, 2.1]], dtype=torch.float64, requires_grad=True)
    r = res(y_next, y, torch.tensor([[1.0, 2.0]], dtype=torch.float64))
    (r ** 2).sum().backward()
    assert torch.isfinite(y.grad).all() and torch.isfinite(y_next.grad).all()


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
    with pytest.raises(ValueError, match="u_colloc contains NaN"):
        PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt)).fit(
            d.U_train, d.Y_train, u_colloc=[Ub])
    with pytest.raises(ValueError, match="loss_weighting"):
        PhysicsInformedESNRegressor(loss_weighting="magic").fit(d.U_train, d.Y_train)


def test_grid_search_cannot_slice_u_colloc_by_accident(tank):
    d = tank
    U = np.vstack([d.U_train, d.u_colloc])[:700]
    Y = np.vstack([d.Y_train, d.Y_colloc])[:700]
    est = PhysicsInformedESNRegressor(**tank_kwargs(n_reservoir=30), residual=d.plant.residual(d.dt),
                                      max_iter=1)
    grid = {"ridge": [1e-5, 1e-3]}
    U_f_same_length = np.vstack([d.u_colloc, d.U_test])[:700]
    search = GridSearchCV(est, grid, cv=TimeSeriesSplit(2), error_score="raise")
    with pytest.raises(ValueError, match="as many rows"):
        search.fit(U, Y, u_colloc=U_f_same_length)
    # Wrapped in a list, the collocation inputs pass through untouched.
    search.fit(U, Y, u_colloc=[U_f_same_length])
    assert search.best_params_["ridge"] in grid["ridge"]
    assert search.best_estimator_.history_["j_physics"].size >= 1


@pytest.mark.parametrize("optimizer", ["gauss-newton", "adam"])
def test_start_and_steps_never_raise_the_free_run_deviation(tank, monkeypatch, optimizer):
    # Make the reference trajectory the ridge readout's own free run, so that
    # its deviation is exactly 0: no physics start can beat it and every step
    # that changes the readout raises it, so the fit must return the ridge
    # readout.  The control shows that without a reference the same optimizer
    # does move the readout (its steps lower the loss and J_phy).
    d = tank
    kw = dict(tank_kwargs(), residual=d.plant.residual(d.dt), max_iter=4, optimizer=optimizer,
              learning_rate=1e-3)
    est = PhysicsInformedESNRegressor(**kw)

    def own_free_run(segments, rows):
        Y = [est._free_run_scaled(seg[3], seg[0], seg[1], est.W_out_ridge_)[1]
             for seg in segments]
        return np.ones(sum(len(y) for y in Y), dtype=bool), np.vstack(Y)

    monkeypatch.setattr(est, "_reference", own_free_run)
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert len(est.pretraining_scores_) > 1        # physics candidates were tried
    assert est.history_["deviation"][0] == 0.0
    assert_allclose(est.W_out_, est.W_out_ridge_, rtol=0, atol=0)
    assert not any(est.history_["accepted"][1:])

    control = PhysicsInformedESNRegressor(**kw, pretraining="ridge")
    control.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert any(control.history_["accepted"][1:])
    assert np.all(np.isnan(control.history_["deviation"]))
