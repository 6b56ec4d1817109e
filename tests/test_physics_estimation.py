"""Imperfect physics and hidden states: estimation, reconstruction, trust, errors."""

import copy
import pickle
import warnings

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn._estimation import estimate_physics
from sklearn_piesn._rollout import for_solving, plant_step, solve_forward
from sklearn_piesn.datasets import aprbs, make_four_tank
from sklearn_piesn.exceptions import IdentifiabilityWarning
from sklearn_piesn.model_selection import ContiguousSplit
from sklearn_piesn.systems import FourTank, ODEPlant, Plant, namespace

DT = 0.1


def cascade(y, u):
    """Two first-order tanks in series: the lower level x1 is measured."""
    xp = namespace(y, u)
    x1, x2 = y[..., 0], y[..., 1]
    return xp.stack([-0.5 * x1 + 0.5 * x2, -0.3 * x2 + 0.3 * u[..., 0]])


CASCADE = ODEPlant(cascade, ("x1", "x2"), ("u",), default_dt=DT)


def cascade_data(n=1500, seed=0):
    U = aprbs(n, 0.0, 1.0, 40, 80, random_state=seed)
    X = CASCADE.simulate(U, y0=[0.2, 0.4], dt=DT, method="euler")
    return U, X


@pytest.fixture(scope="module")
def tank():
    return make_four_tank(n_train=600, n_val=0, n_colloc=600, n_test=400, random_state=1)


def tank_kwargs(d, **kw):
    base = dict(n_reservoir=80, feedback_scaling=0.2, ridge=1e-5, washout=50, random_state=0,
                input_range=d.input_range)
    base.update(kw)
    return base


# ---------------------------------------------------------------- estimation
def test_estimation_recovers_exact_parameters_on_noise_free_euler_data():
    # Pumps never below 1 V: no tank runs dry, so the simulator never clips a
    # level at zero and the data are exactly explicit Euler.
    d = make_four_tank(n_train=600, n_val=0, n_colloc=600, n_test=400, input_low=1.0,
                       y0=(10.0, 10.0, 3.0, 3.0), random_state=1)
    assert d.states.min() > 0.1
    wrong = FourTank(a1=0.071 * 1.15, a2=0.071 * 0.85)
    est = PhysicsInformedESNRegressor(**tank_kwargs(d, output_range=d.output_range),
                                      residual=wrong.residual(d.dt, estimate=("a1", "a2")))
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    for name in ("a1", "a2"):
        p = est.physics_params_[name]
        assert p.value == pytest.approx(0.071, rel=1e-6)
        assert p.std_error < 1e-3 * 0.071
    # the value as written, not its round trip through the bounded parameterisation
    assert est.physics_params_["a1"].initial == wrong.a1
    assert est.physics_params_["a2"].initial == wrong.a2
    # the estimated physics alone now predicts the collocation region exactly
    P = est.predict_physics(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(P, d.Y_colloc, rtol=1e-5, atol=1e-5)
    assert est.physics_weight_ > 0


def test_start_of_lowest_finite_cost_is_taken(tank):
    # Noisy data bias the equation-error start (errors in the variables); on
    # the ESP at 5 % noise it once started the simulation where it diverged.
    # The start must then fall back to the user's values: never a non-finite
    # one, and of two finite ones the cheaper.
    from sklearn_piesn._estimation import _best_start, _Problem, trainable_parameters
    from sklearn_piesn.physics._shooting import ShootingRecord

    d = tank
    residual = FourTank(a1=0.08).residual(d.dt, estimate=("a1",))
    params = trainable_parameters(residual)
    seqs = [(d.U_train, d.Y_train)]
    scale = d.Y_train.max(0) - d.Y_train.min(0)
    record = ShootingRecord(residual, seqs, np.arange(4), 4, scale, params, np.full(4, 1e-3),
                            torch.float64, torch.device("cpu"))
    problem = _Problem(record, 30)
    wrong = np.array([float(params[0][1].detach())])
    true = np.array([np.log(0.071)])
    assert np.isclose(np.exp(wrong[0]), 0.08)  # the parameter is log-scaled
    z = _best_start(problem, seqs, [np.array([np.nan]), wrong], None)
    assert_array_equal(z[:1], wrong)
    z = _best_start(problem, seqs, [wrong, true], None)
    assert_array_equal(z[:1], true)
    e = problem.residual_vector(z)  # prepared at the chosen start
    assert np.all(np.isfinite(e))


def _shooting_problem(residual, U, Y, window=20):
    from sklearn_piesn._estimation import _Problem, trainable_parameters
    from sklearn_piesn.physics._shooting import ShootingRecord

    params = trainable_parameters(residual)
    scale = Y.max(0) - Y.min(0)
    record = ShootingRecord(residual, [(U, Y)], np.arange(Y.shape[1]), Y.shape[1], scale,
                            params, 1e-3 * scale, torch.float64, torch.device("cpu"))
    theta = np.concatenate([p.detach().numpy().reshape(-1) for _, p in params])
    theta = theta + 0.01 * np.random.default_rng(0).standard_normal(len(theta))
    problem = _Problem(record, window)
    S0 = np.array([Y[w.start] for w in problem.windows])
    problem.prepare(theta, S0[:1])
    return problem, theta, np.concatenate([theta, (S0 / scale).reshape(-1)])


@pytest.mark.parametrize("plant_name", ["four-tank", "vdp-forced", "esp"])
def test_the_jacobians_parameters_stepped_as_one_batch_agree_with_one_plant_each(plant_name,
                                                                                 monkeypatch):
    # the multiple shooting's parameter columns: every perturbed plant stepped
    # at once (parameters as columns of a batch) against one rollout per
    # parameter; the plants with their linear error term (30 parameters on
    # the four-tank), whose coefficients fold into a batch of matrices
    from sklearn_piesn._estimation import _equation_error_start
    from sklearn_piesn._experiments._greybox import MISMATCH_PLANTS
    from sklearn_piesn.training._hybrid_error_term import _extended

    cfg = MISMATCH_PLANTS[plant_name]
    d = cfg["make"](plant=cfg["missing"](), random_state=0, **cfg["sizes"])
    U, Y = d.U[:300], d.Y[:300]
    residual, names = _extended(
        cfg["plant"]().residual(d.dt, estimate=tuple(cfg["missing_estimate"])),
        np.array([Y.min(0), Y.max(0)]), np.array([U.min(0), U.max(0)]), True,
        np.arange(Y.shape[1]))
    assert len(names) >= 6
    from sklearn_piesn.physics import _shooting

    out = []
    # None: tested, then batched (all parameters at once, then in batches of
    # 4: a long record's rollouts are split); False: one plant each
    for broadcasts, batch in ((None, None), (None, 4), (False, None)):
        problem, theta, z = _shooting_problem(residual, U, Y)
        if batch:
            per = (problem.L + 1) * problem.K * problem.n
            monkeypatch.setattr(_shooting, "BATCH_FLOATS", batch * per)
            assert len(_shooting.parameter_batches(problem.n_theta, per)) == -(
                -problem.n_theta // batch)
        problem._broadcasts = broadcasts
        e, J = problem.jacobian(z)
        start = _equation_error_start(problem, [(U, Y)], theta, max_iter=3)
        out.append((e, J, start, problem._broadcasts))
        monkeypatch.undo()
    e2, J2, g2, _ = out[-1]
    for e1, J1, g1, used in out[:2]:
        assert used is True  # the batch was taken
        assert_array_equal(e1, e2)
        # the same floating-point operations row by row: equal up to the rounding
        # of the matrix products, which forward differences divide by their step
        assert_allclose(J1, J2, rtol=1e-7, atol=1e-9 * np.abs(J2).max())
        assert_allclose(g1, g2, rtol=1e-6, atol=1e-9)


class _FloatGain(Plant):
    """A tank whose equation reads its gain as a float: a batch of plants cannot broadcast."""

    state_names, state_units = ("h",), ("m",)
    input_names, input_units = ("q",), ("m/s",)
    state_bounds = np.array([[0.0], [10.0]])
    input_bounds = np.array([[0.0], [1.0]])

    def __init__(self, k=0.5):
        self.k = k

    def rhs(self, y, u):
        return u - float(self.k) * y


class _TwoTanks(Plant):
    """Two tanks in series whose equations index rows as ``y[:, 0]``, ``u[:, 0]``.

    :meth:`Plant.rhs` asks for ``y[..., 0]`` (the simulator steps 1-D
    states); the 2-D spelling worked in the estimate with one plant per
    parameter, and must still (the states of a batch of plants have a
    leading axis, its inputs have not).
    """

    state_names, state_units = ("h1", "h2"), ("m", "m")
    input_names, input_units = ("q",), ("m/s",)
    state_bounds = np.array([[0.0, 0.0], [10.0, 10.0]])
    input_bounds = np.array([[0.0], [1.0]])

    def __init__(self, k1=0.4, k2=0.2, rows_2d=()):
        self.k1, self.k2, self.rows_2d = k1, k2, rows_2d

    def rhs(self, y, u):
        h1, h2 = (y[:, 0], y[:, 1]) if "y" in self.rows_2d else (y[..., 0], y[..., 1])
        q = u[:, 0] if "u" in self.rows_2d else u[..., 0]
        return np.stack([q - self.k1 * h1, self.k1 * h1 - self.k2 * h2], axis=-1)


@pytest.mark.parametrize("rows_2d", [(), ("u",), ("y", "u")])
def test_a_plant_that_indexes_rows_in_2d_is_estimated_as_before(rows_2d):
    U = aprbs(600, 0.0, 1.0, 10, 30, random_state=0)
    Y = _TwoTanks().simulate(U, y0=[0.5, 0.5], dt=DT, method="euler")
    wrong = _TwoTanks(k1=0.5, k2=0.3, rows_2d=rows_2d)
    problem, theta, z = _shooting_problem(wrong.residual(DT, estimate=("k1", "k2")), U, Y)
    e, J = problem.jacobian(z)
    # u[:, 0] is the same column batched or not; y[:, 0] of a batch of
    # states is a window, not a column: found out, and stepped one by one
    assert problem._broadcasts is ("y" not in rows_2d)
    problem._broadcasts = False
    assert_allclose(J, problem.jacobian(z)[1], rtol=1e-7, atol=1e-9 * np.abs(J).max())
    fit = estimate_physics(wrong.residual(DT, estimate=("k1", "k2")), [(U, Y)], [0, 1], 2,
                           np.ones(2))
    assert fit.parameters["k1"].value == pytest.approx(0.4, rel=1e-6)
    assert fit.parameters["k2"].value == pytest.approx(0.2, rel=1e-6)


def test_a_plant_that_does_not_broadcast_its_parameters_is_stepped_one_plant_each():
    plant = _FloatGain(k=0.3)
    U = aprbs(400, 0.0, 1.0, 10, 30, random_state=0)
    Y = plant.simulate(U, y0=[0.5], dt=DT, method="euler")
    problem, theta, z = _shooting_problem(_FloatGain(k=0.5).residual(DT, estimate="k"), U, Y)
    e, J = problem.jacobian(z)
    assert problem._broadcasts is False  # tested once, then stepped one by one
    problem._broadcasts = None
    assert problem.perturbed(theta, np.full(1, 1e-6), range(1), Y, U, lambda f: 0.0) is None
    fit = estimate_physics(_FloatGain(k=0.5).residual(DT, estimate="k"), [(U, Y)], [0], 1,
                           np.ones(1))
    assert fit.parameters["k"].value == pytest.approx(0.3, rel=1e-6)


def test_passed_module_is_unchanged_and_the_fitted_copy_is_residual_(tank):
    d = tank
    residual = FourTank(a1=0.08).residual(d.dt, estimate=("a1",))
    before = copy.deepcopy(residual.state_dict())
    est = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=residual)
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    for k, v in residual.state_dict().items():
        assert torch.equal(v, before[k])
    assert est.residual_ is not residual
    assert est.residual_.parameter_values()["a1"] == pytest.approx(0.071, rel=1e-5)


def test_frozen_module_fits_like_the_plain_function(tank):
    d = tank
    plain = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=d.plant.residual(d.dt))
    module = d.plant.residual(d.dt, estimate=("a1", "a2"))
    for p in module.parameters():
        p.requires_grad_(False)
    frozen = PhysicsInformedESNRegressor(**tank_kwargs(d), residual=module)
    switched = PhysicsInformedESNRegressor(**tank_kwargs(d),
                                           residual=d.plant.residual(d.dt, estimate=("a1",)),
                                           estimate_parameters=False)
    preds = []
    for est in (plain, frozen, switched):
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
        preds.append(est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train))
        assert est.physics_params_ == {}
    # the same fit up to the rounding of torch against numpy arithmetic
    span = np.ptp(d.Y_test, axis=0)
    assert np.all(np.abs(preds[1] - preds[0]) <= 1e-5 * span)
    assert np.all(np.abs(preds[2] - preds[0]) <= 1e-5 * span)


def test_clone_pickle_and_grid_search_with_a_module_residual(tank):
    d = tank
    est = PhysicsInformedESNRegressor(**tank_kwargs(d, n_reservoir=40),
                                      residual=FourTank(a1=0.08).residual(d.dt, estimate=("a1",)))
    twin = clone(est)
    assert twin.residual is not est.residual
    est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    again = pickle.loads(pickle.dumps(est))
    assert_array_equal(again.predict(d.U_test), est.predict(d.U_test))
    search = GridSearchCV(est, {"ridge": [1e-5, 1e-4]}, cv=ContiguousSplit(400, 200, history=50))
    search.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert search.best_estimator_.physics_params_["a1"].value == pytest.approx(0.071, rel=1e-4)


class ProductResidual(torch.nn.Module):
    """dy/dt = -k c y + u: only the product k c can be estimated."""

    def __init__(self):
        super().__init__()
        self.k = torch.nn.Parameter(torch.tensor(1.0, dtype=torch.float64))
        self.c = torch.nn.Parameter(torch.tensor(1.5, dtype=torch.float64))
        self.unused = torch.nn.Parameter(torch.tensor(2.0, dtype=torch.float64),
                                         requires_grad=False)

    def forward(self, y_next, y, u):
        return y_next - y - DT * (-self.k * self.c * y + u)


class UnusedParameterResidual(ProductResidual):
    def forward(self, y_next, y, u):
        return y_next - y - DT * (-self.k * y + u)


def first_order_data(n_steps=900, seed=0, gain=1.0):
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(0, 1, n_steps // 30 + 1), 30)[:n_steps, None]
    Y = np.zeros((n_steps, 1))
    for n in range(n_steps - 1):
        Y[n + 1] = Y[n] + DT * (-gain * Y[n] + U[n])
    return U, Y


def test_a_flat_direction_warns_and_names_the_parameters():
    U, Y = first_order_data()
    est = PhysicsInformedESNRegressor(n_reservoir=30, washout=20, random_state=0,
                                      residual=ProductResidual())
    with pytest.warns(IdentifiabilityWarning, match="'k'.*'c'|'c'.*'k'") as rec:
        est.fit(U[:500], Y[:500], u_colloc=[U[500:]])
    # at the user's call, whatever the depth of the estimate inside the fit
    assert all(w.filename == __file__ for w in rec if w.category is IdentifiabilityWarning)
    # the product is determined even though the factors are not
    kc = est.physics_params_["k"].value * est.physics_params_["c"].value
    assert kc == pytest.approx(1.0, rel=1e-6)


def test_bad_parameter_input():
    U, Y = first_order_data()
    with pytest.raises(ValueError, match="does not depend on its trainable parameter 'c'"):
        PhysicsInformedESNRegressor(n_reservoir=20, washout=20,
                                    residual=UnusedParameterResidual()).fit(
            U[:500], Y[:500], u_colloc=[U[500:]])
    bad = ProductResidual()
    with torch.no_grad():
        bad.c.fill_(float("nan"))
    with pytest.raises((ValueError, FloatingPointError), match="NaN"):
        PhysicsInformedESNRegressor(n_reservoir=20, washout=20, residual=bad).fit(
            U[:500], Y[:500], u_colloc=[U[500:]])
    with pytest.raises(ValueError, match="no trainable parameters"):
        PhysicsInformedESNRegressor(n_reservoir=20, washout=20, estimate_parameters=True,
                                    residual=FourTank().residual(1.0)).fit(
            np.ones((300, 2)), np.ones((300, 4)), u_colloc=[np.ones((100, 2))])
    with pytest.raises(ValueError, match="must contain the initial value"):
        FourTank().residual(1.0, estimate=("gamma1",), bounds={"gamma1": (0.0, 0.5)})


# ------------------------------------------------------------- hidden states
def test_hidden_state_of_an_observable_linear_plant_is_reconstructed():
    U, X = cascade_data()
    span = np.ptp(X, axis=0)
    est = PhysicsInformedESNRegressor(n_reservoir=60, washout=30, random_state=0,
                                      residual=CASCADE.residual(DT), observed_states=[0],
                                      input_range=(0, 1))
    est.fit(U[:600], X[:600, :1], u_colloc=[U[600:1100]])
    R = est.reconstructed_states_
    assert R.shape == (600, 2)
    assert np.max(np.abs(R[:, 1] - X[:600, 1])) < 1e-3 * span[1]
    # the network's free run carries the hidden state on past the record
    S = est.predict_states(U[600:], U_past=U[:600], Y_past=X[:600, :1])
    assert np.sqrt(np.mean((S[500:, 1] - X[1100:, 1]) ** 2)) < 0.05 * span[1]
    P = est.predict(U[600:], U_past=U[:600], Y_past=X[:600, :1])
    assert_array_equal(P, S[:, [0]])
    assert est.n_states_ == 2 and list(est.observed_states_) == [0]


def test_observed_states_none_is_every_state_in_order(tank):
    d = tank
    kw = tank_kwargs(d, output_range=d.output_range)
    a = PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt))
    b = PhysicsInformedESNRegressor(**kw, residual=d.plant.residual(d.dt),
                                    observed_states=[0, 1, 2, 3])
    for est in (a, b):
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert_array_equal(a.W_out_, b.W_out_)
    assert_array_equal(a.predict(d.U_test), b.predict(d.U_test))


def test_clone_pickle_grid_search_with_observed_states():
    U, X = cascade_data()
    est = PhysicsInformedESNRegressor(n_reservoir=30, washout=30, random_state=0,
                                      residual=CASCADE.residual(DT), observed_states=[0])
    assert clone(est).get_params()["observed_states"] == [0]
    est.fit(U[:600], X[:600, :1], u_colloc=[U[600:1100]])
    again = pickle.loads(pickle.dumps(est))
    assert_array_equal(again.predict_states(U[1100:]), est.predict_states(U[1100:]))
    search = GridSearchCV(est, {"ridge": [1e-6, 1e-4]}, cv=ContiguousSplit(400, 200, history=30))
    search.fit(U[:600], X[:600, :1], u_colloc=[U[600:1100]])
    assert search.best_estimator_.n_states_ == 2


def short_residual(y_next, y, u):
    return (y_next - y)[:, :1]


short_residual.n_states = 2


@pytest.mark.parametrize("kwargs, Y_cols, match", [
    (dict(observed_states=[0, 2]), 2, "outside 0..1"),
    (dict(observed_states=[0, 0]), 2, "repeats a state"),
    (dict(observed_states=[0]), 2, "Y has 2 columns but observed_states lists 1"),
    (dict(observed_states=[1], residual=short_residual), 1, "1 components per row but covers"),
])
def test_observed_states_errors(kwargs, Y_cols, match):
    U, X = cascade_data(400)
    kw = dict(residual=CASCADE.residual(DT), n_reservoir=20, washout=20)
    kw.update(kwargs)
    with pytest.raises(ValueError, match=match):
        PhysicsInformedESNRegressor(**kw).fit(U, X[:, :Y_cols], u_colloc=[U[:100]])


def test_observed_states_is_not_a_parameter_of_the_plain_esn():
    with pytest.raises(TypeError, match="observed_states"):
        ESNRegressor(observed_states=[0])
    with pytest.raises(ValueError, match="Invalid parameter 'observed_states'"):
        ESNRegressor().set_params(observed_states=[0])
    U, X = cascade_data(400)
    with pytest.raises(ValueError, match="observed_states needs a residual"):
        PhysicsInformedESNRegressor(observed_states=[0]).fit(U, X[:, :1])


def test_estimate_physics_with_noise_recovers_parameters_and_hidden_states(tank):
    d = tank
    rng = np.random.default_rng(0)
    Y = d.states[:600] + rng.normal(0, 0.01 * np.ptp(d.states[:600], axis=0), (600, 4))
    residual = FourTank(a1=0.08, a2=0.062).residual(d.dt, estimate=("a1", "a2"))
    scale = np.ptp(d.states, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        est = estimate_physics(residual, [(d.U[:600], Y[:, :2])], [0, 1], 4, scale)
    for name in ("a1", "a2"):
        assert est.parameters[name].value == pytest.approx(0.071, rel=0.02)
    rmse = np.sqrt(np.mean((est.states[0] - d.states[:600]) ** 2, axis=0)) / scale
    assert np.all(rmse[2:] < 0.02)


def test_states_at_fixed_trainable_parameters_are_reconstructed_in_numpy(tank, monkeypatch):
    # With the parameters kept (a hybrid reconstructing hidden states at its
    # estimate, at every fold and every prediction), a trainable plant
    # residual is the plain plant residual at its values: it must run in
    # numpy, not step by step through torch (37 s instead of 8 s for one fit
    # of the cascaded-tanks rig), and reconstruct what the plain one does.
    from sklearn_piesn.systems._trainable import PlantResidual

    d = tank
    rng = np.random.default_rng(1)
    Y = d.states[:300, :2] + rng.normal(0, 0.01, (300, 2))
    scale = np.ptp(d.states, axis=0)
    seqs = [(d.U[:300], Y)]
    plain = estimate_physics(FourTank(a1=0.08).residual(d.dt), seqs, [0, 1], 4, scale)

    def no_torch(self, *args):
        raise AssertionError("the reconstruction stepped the residual through torch")

    monkeypatch.setattr(PlantResidual, "forward", no_torch)
    trainable = FourTank(a1=0.08).residual(d.dt, estimate=("a1",))
    est = estimate_physics(trainable, seqs, [0, 1], 4, scale, estimate=False)
    # the same equations in the same arithmetic; only the chord matrix's
    # finite differences see the parameter's log-scale round trip
    assert_allclose(est.states[0], plain.states[0], rtol=1e-9, atol=1e-9 * scale.max())


class _LeakyEquations(FourTank):
    """The four-tank with a leak of 0.01 h (1/s) from every tank."""

    def rhs(self, y, u):
        return super().rhs(y, u) - 0.01 * namespace(y, u).cast(y, u)[0]


def test_a_plant_residual_whose_forward_is_overridden_keeps_its_own_equations(tank):
    # The numpy view is the plant's plain residual; a subclass that changes
    # forward has other equations, so it must be solved as it is written.
    from sklearn_piesn.systems._trainable import PlantResidual

    class LeakyResidual(PlantResidual):
        def forward(self, y_next, y, u):
            r = super().forward(y_next, y, u)
            return r + self.dt * 0.01 * torch.as_tensor(y, dtype=r.dtype)

    d = tank
    Y = d.states[:200, :2]
    scale = np.ptp(d.states, axis=0)
    seqs = [(d.U[:200], Y)]
    leaky = LeakyResidual(FourTank(a1=0.08), d.dt, estimate=("a1",))
    assert for_solving(leaky) is leaky
    est = estimate_physics(leaky, seqs, [0, 1], 4, scale, estimate=False)
    same = estimate_physics(_LeakyEquations(a1=0.08).residual(d.dt), seqs, [0, 1], 4, scale)
    without = estimate_physics(FourTank(a1=0.08).residual(d.dt), seqs, [0, 1], 4, scale)
    assert_allclose(est.states[0], same.states[0], rtol=1e-7, atol=1e-7 * scale.max())
    assert np.abs(est.states[0] - without.states[0]).max() > 1e-3 * scale.max()
    # the forward solve (the physics alone, the hybrid's physics step) too: it
    # took the plant's own step, without the leak and at a1 as built
    with torch.no_grad():
        leaky.unconstrained["a1"].fill_(np.log(0.05))
    assert plant_step(leaky) is None
    X = solve_forward(for_solving(leaky), d.states[0], d.U[:200], scale)
    with torch.no_grad():
        r = leaky(X[1:], X[:-1], d.U[1:200]).numpy()
    assert np.abs(r).max() < 1e-8 * scale.max()


def test_a_step_residual_that_overrides_its_call_is_solved_not_stepped(tank):
    from sklearn_piesn.systems import StepResidual

    class Damped(StepResidual):
        def __call__(self, y_next, y, u):
            return super().__call__(y_next, y, u) + 0.01 * self.dt * y

    d = tank
    damped = Damped(FourTank(), d.dt)
    assert plant_step(damped) is None and plant_step(FourTank().residual(d.dt)) is not None
    scale = np.ptp(d.states, axis=0)
    X = solve_forward(damped, d.states[0], d.U[:100], scale)
    assert np.abs(damped(X[1:], X[:-1], d.U[1:100])).max() < 1e-8 * scale.max()


# ------------------------------------------------- residuals that give NaN
def unguarded_four_tank(h_next, h, u):
    """The four-tank's explicit Euler step (dt = 1 s) with a bare torch.sqrt."""
    q = 0.071 * (2 * 981.0) ** 0.5 * torch.sqrt(h)
    V1, V2 = u[:, 0], u[:, 1]
    f = torch.stack([(-q[:, 0] + q[:, 2] + 0.7 * 3.33 * V1) / 28.0,
                     (-q[:, 1] + q[:, 3] + 0.6 * 3.35 * V2) / 32.0,
                     (-q[:, 2] + 0.4 * 3.35 * V2) / 28.0,
                     (-q[:, 3] + 0.3 * 3.33 * V1) / 32.0], dim=1)
    return h_next - h - f


def test_physics_solve_error_is_public_and_the_private_name_is_the_same_class():
    from sklearn_piesn import _rollout, exceptions

    assert exceptions.PhysicsSolveError is _rollout.PhysicsSolveError
    assert "PhysicsSolveError" in exceptions.__all__
    assert issubclass(exceptions.PhysicsSolveError, FloatingPointError)
    assert "PhysicsSolveError" in exceptions.__doc__


def test_noisy_levels_below_zero_name_the_row_the_state_and_the_fix():
    # Low levels and 5% noise: a few measured levels fall below 0, where the
    # residual's square root is NaN.  The first few rows are all positive, so a
    # check of only the first rows would let the fit fail later, in a forward
    # solve, with no hint of the cause.
    from sklearn_piesn.exceptions import PhysicsSolveError

    d = make_four_tank(n_train=800, n_val=0, n_colloc=400, n_test=0, noise=0.05,
                       y0=(0.3, 0.3, 0.3, 0.3), input_high=1.0, random_state=0)
    negative = np.argwhere(d.Y_train < 0)
    assert len(negative) > 1 and negative[0, 0] > 8
    row, state = negative[0]
    est = PhysicsInformedESNRegressor(30, residual=unguarded_four_tank, random_state=0)
    with pytest.raises(PhysicsSolveError) as info:
        est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    msg = str(info.value)
    assert f"at row {row} of Y ({len(np.unique(negative[:, 0]))} of its 800 rows)" in msg
    assert f"state {state} = {d.Y_train[row, state]:.4g} is outside the residual's domain" in msg
    assert "torch.sqrt(torch.clamp(h, min=0))" in msg
    assert "state_range does not clamp" in msg
    assert not hasattr(est, "W_out_")


def test_forward_solve_that_leaves_the_domain_names_the_step_and_the_state():
    # dh/dt = u - sqrt(h) at dt = 1 from h = 0.05 with u = 0: the first Euler
    # step overshoots to 0.05 - sqrt(0.05) < 0, and the second starts there.
    from sklearn_piesn._rollout import solve_forward
    from sklearn_piesn.exceptions import PhysicsSolveError

    def tank(h_next, h, u):
        return h_next - h - (u - torch.sqrt(h))

    h1 = 0.05 - np.sqrt(0.05)
    with pytest.raises(PhysicsSolveError,
                       match=rf"NaN at step 1 of the forward solve: .* x = x_next = "
                             rf"\[{h1:.4g}\], u = \[0\]; state 0 = {h1:.4g} is outside"
                             r".*torch\.clamp\(h, min=0\)"):
        solve_forward(tank, np.array([0.05]), np.zeros((5, 1)), np.ones(1))
    # a batch of trajectories says which one
    x0 = np.array([[0.5], [0.4], [-0.2], [-0.3]])
    with pytest.raises(PhysicsSolveError,
                       match=r"step 0 of the forward solve, trajectory 2 of the 4 solved "
                             r"together \(2 of the 4 trajectories\).*state 0 = -0\.2 is "
                             r"outside the residual's domain \(at a typical value, 0\.45"):
        solve_forward(tank, x0, np.zeros((3, 4, 1)), np.ones(1))


def test_ragged_collocation_inputs_name_the_sequence_and_the_rows():
    U, X = cascade_data(400)
    est = PhysicsInformedESNRegressor(20, washout=20, residual=CASCADE.residual(DT))
    rows = U[:50].tolist()
    rows[4] = [0.1, 0.2]
    with pytest.raises(ValueError, match=r"^u_colloc\[1\] is ragged: u_colloc\[1\]\[0\] has "
                                         r"shape \(1,\) but u_colloc\[1\]\[4\] has shape "
                                         r"\(2,\)"):
        est.fit(U, X, u_colloc=[U[:50], rows])


def test_frames_of_outputs_and_collocation_inputs_are_checked_by_name():
    pd = pytest.importorskip("pandas")
    U, X = cascade_data(600)
    Ud = pd.DataFrame(U, columns=["u"])
    Xd = pd.DataFrame(X, columns=["x1", "x2"])
    swapped = Xd[["x2", "x1"]]
    est = PhysicsInformedESNRegressor(20, washout=20, residual=CASCADE.residual(DT),
                                      random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the trust decision's, not under test
        est.fit(Ud[:400], Xd[:400], u_colloc=[Ud[400:]])
    assert_array_equal(est.output_names_in_, ["x1", "x2"])
    for method in (est.predict_states, est.predict_physics):
        with pytest.raises(ValueError, match=r"^The columns of Y_past are not the output "
                                             r"columns of fit in their order: expected "
                                             r"\['x1', 'x2'\]"):
            method(Ud[400:450], U_past=Ud[:400], Y_past=swapped[:400])
    renamed = Ud.rename(columns={"u": "v"})
    with pytest.raises(ValueError, match=r"^The columns of u_colloc\[0\] are not the input "
                                         r"columns of fit"):
        clone(est).fit(Ud[:400], Xd[:400], u_colloc=[renamed[400:]])


def test_the_validation_of_several_sequences_sees_only_the_heads_estimate(tank, monkeypatch):
    """The held-out check's physics rows of every sequence come from the head's estimate.

    With parameters estimated, the estimate on the whole record has seen the
    held-out stretch; the candidates scored on it must not be taught by it,
    on the last sequence or on the others.
    """
    import sklearn_piesn._piesn_fit as fit_module

    d = tank
    U, Y = d.U_train, d.Y_train
    seqs_U, seqs_Y = [U[:400], U[400:]], [Y[:400], Y[400:]]
    colloc = [d.u_colloc[:300], d.u_colloc[300:600]]
    solves = []
    real = fit_module.solve_forward

    def spy(solver, x0, drive, scale):
        solves.append((solver, np.array(drive)))
        return real(solver, x0, drive, scale)

    monkeypatch.setattr(fit_module, "solve_forward", spy)
    wrong = FourTank(a1=0.9 * FourTank().a1, a2=1.1 * FourTank().a2)
    est = PhysicsInformedESNRegressor(**tank_kwargs(d, n_reservoir=40),
                                      residual=wrong.residual(d.dt, estimate=("a1", "a2")))
    est.fit(seqs_U, seqs_Y, u_colloc=colloc)
    # the first sequence's collocation segment starts after its last input
    first = [s for s, drive in solves if drive.shape[0] == 300
             and np.allclose(drive[0], seqs_U[0][-1])]
    assert len({id(s) for s in first}) == 2, "solved once by each estimate"
    assert est.physics_params_ and np.isfinite(est.W_out_).all()


def test_the_hybrid_names_the_user_line_too():
    # the same estimate, one call deeper than in the PI estimator
    from sklearn_piesn import HybridESNRegressor

    U, Y = first_order_data()
    est = HybridESNRegressor(n_reservoir=30, washout=20, random_state=0,
                             residual=ProductResidual())
    with pytest.warns(IdentifiabilityWarning) as rec:
        est.fit(U[:500], Y[:500])
    assert all(w.filename == __file__ for w in rec if w.category is IdentifiabilityWarning)


def test_windows_are_halved_where_the_starting_physics_runs_away(monkeypatch):
    # A stirred-tank reactor: with the cooling coefficient guessed at 1.0
    # (the truth 2.6) the user's equations ignite within the default 50-step
    # windows, and their explicit steps then leave the finite numbers.  Every
    # hybrid fit of such a reactor raised "The physics gives non-finite
    # values"; shorter windows give the guess no time to ignite, and the
    # estimate then finds the truth (the concentration hidden).
    import sklearn_piesn.physics._shooting as shooting
    from sklearn_piesn._estimation import MIN_WINDOW
    from sklearn_piesn._experiments._reactor import StirredTank

    windows = []
    init = shooting._Problem.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        windows.append(self.L)

    monkeypatch.setattr(shooting._Problem, "__init__", spy)
    U = aprbs(800, 290.0, 305.0, 20, 80, random_state=0)
    X = StirredTank(ua=2.6).simulate(U, y0=[0.9, 320.0], method="rk4")
    residual = StirredTank(ua=1.0).residual(0.05, scheme="rk4", estimate=("ua",))
    est = estimate_physics(residual, [(U, X[:, 1:])], [1], 2, np.array([1.0, 25.0]))
    assert windows[0] == 50 and MIN_WINDOW <= windows[-1] < 50
    assert est.parameters["ua"].value == pytest.approx(2.6, rel=1e-6)
    assert_allclose(est.states[0], X, atol=1e-6)


def test_physics_that_runs_away_over_the_shortest_windows_says_so():
    # x2' = c x2^2 - x2 + u with c = 0.5: blows up in a few steps from any
    # level the hidden state's first guess takes; no window is short enough
    U = aprbs(800, 0.5, 1.5, 20, 60, random_state=0)

    def runaway(c):
        def rhs(y, u):
            xp = namespace(y, u)
            return xp.stack([-y[..., 0] + y[..., 1], c * y[..., 1] ** 2 - y[..., 1] + u[..., 0]])
        return rhs

    X = ODEPlant(runaway(0.05), ("x1", "x2"), ("u",), default_dt=0.1).simulate(
        U, y0=[1.0, 1.0], method="rk4")
    user = ODEPlant(runaway(0.5), ("x1", "x2"), ("u",), default_dt=0.1)
    with pytest.raises(FloatingPointError, match=r"windows of 5 steps.*scheme='trapezoidal'"):
        estimate_physics(user.residual(0.1, scheme="rk4"), [(U, X[:, :1])], [0], 2,
                         np.array([1.0, 1.0]), estimate=False)


def test_physics_that_stays_finite_but_runs_away_over_the_shortest_windows_warns():
    # x2 settles on 1000 u within a few steps where the plant's settles on u:
    # the runs stay finite but end hundreds of spans off the data in every
    # window, so the estimate warns, goes on from there, and returns states
    U = aprbs(800, 0.5, 1.5, 20, 60, random_state=0)

    def first_order(gain):
        def rhs(y, u):
            xp = namespace(y, u)
            return xp.stack([-y[..., 0] + y[..., 1], 5.0 * (gain * u[..., 0] - y[..., 1])])
        return rhs

    X = ODEPlant(first_order(1.0), ("x1", "x2"), ("u",), default_dt=0.1).simulate(
        U, y0=[1.0, 1.0], method="rk4")
    user = ODEPlant(first_order(1e3), ("x1", "x2"), ("u",), default_dt=0.1)
    with pytest.warns(RuntimeWarning, match=r"runs away .* windows of 5 steps"):
        est = estimate_physics(user.residual(0.1), [(U, X[:, :1])], [0], 2,
                               np.ptp(X, axis=0), estimate=False)
    assert np.isfinite(est.states[0]).all()
