"""The hybrid in the loop: torch and CasADi exports that carry the physics step."""

import copy
import hashlib
import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._experiments._mismatch_setup import FourTankWithLeaks
from sklearn_piesn.control import HybridModule, NetworkModule
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.systems import FourTank, namespace

from casadi_steps import casadi_run

#: 300 free-run steps, as the issue's target asks
DATA = dict(n_train=600, n_val=0, n_colloc=0, n_test=300)


def _leaky(observed=None):
    return make_four_tank(plant=FourTankWithLeaks(leak=0.006), observed=observed, **DATA)


_FITTED = {}


def _fit(d, hidden=False, **kw):
    # the tests of the torch, CasADi and predictor paths fit the same models:
    # each is fitted once per process, and every test gets a copy of its own
    simple = all(isinstance(v, (str, int, float)) for v in kw.values())
    data = (d.U_train.tobytes(), d.Y_train.tobytes(), np.asarray(d.input_range).tobytes())
    key = (hashlib.sha1(b"".join(data)).hexdigest(), d.U_train.shape, d.Y_train.shape, d.dt,
           hidden, tuple(sorted(kw.items()))) if simple else None
    if key not in _FITTED:
        kw = dict(dict(n_reservoir=60, feedback_scaling=0.2, washout=30,
                       input_range=d.input_range,
                       residual=FourTank().residual(d.dt, estimate=("a1", "a2")),
                       random_state=0), **kw)
        if hidden:
            kw["observed_states"] = [0, 1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelChoiceWarning)
            est = HybridESNRegressor(**kw).fit(d.U_train, d.Y_train)
        if key is None:
            return est
        _FITTED[key] = est
    return copy.deepcopy(_FITTED[key])


@pytest.fixture(scope="module")
def leaky():
    return _leaky()


@pytest.fixture(scope="module")
def leaky_hidden():
    return _leaky(observed=("h1", "h2"))


# every variant forced (nothing held out), and the rule's own choice
CASES = [("output", False), ("full", False), ("input", False), ("parallel", False),
         ("output", True), ("parallel", True), ("auto", True)]


@pytest.mark.parametrize("hybrid, hidden", CASES)
def test_torch_rollout_equals_predict_over_300_steps(hybrid, hidden, leaky, leaky_hidden):
    d = leaky_hidden if hidden else leaky
    est = _fit(d, hidden, hybrid=hybrid,
               **({} if hybrid == "auto" else dict(validation_fraction=0)))
    net = est.to_torch()
    assert isinstance(net, HybridModule) and net.kind == est.model_choice_.winner.kind
    Y = net.rollout(torch.tensor(d.U_test)[None], d.U_train, d.Y_train)[0].numpy()
    expected = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    # the same float64 operations in another order: round-off of the 300 steps
    assert_allclose(Y, expected, rtol=0, atol=1e-8)
    S = net.rollout_states(torch.tensor(d.U_test), d.U_train, d.Y_train).numpy()
    assert_allclose(S, est.predict_states(d.U_test, U_past=d.U_train, Y_past=d.Y_train),
                    rtol=0, atol=1e-8)


@pytest.mark.parametrize("hybrid, hidden", [("output", False), ("full", True),
                                            ("parallel", True)])
def test_torch_input_gradients_match_finite_differences(hybrid, hidden, leaky, leaky_hidden):
    d = leaky_hidden if hidden else leaky
    est = _fit(d, hidden, hybrid=hybrid, validation_fraction=0)
    net = est.to_torch()
    U = torch.tensor(d.U_test[:120], requires_grad=True)
    loss = (net.rollout(U, d.U_train, d.Y_train) ** 2).sum()
    loss.backward()
    rng = np.random.default_rng(1)
    for n, j in zip(rng.integers(0, 100, 4), rng.integers(0, 2, 4)):
        h = 1e-5
        Up, Um = d.U_test[:120].copy(), d.U_test[:120].copy()
        Up[n, j] += h
        Um[n, j] -= h
        f = [float((est.predict(V, U_past=d.U_train, Y_past=d.Y_train) ** 2).sum())
             for V in (Up, Um)]
        fd = (f[0] - f[1]) / (2 * h)
        # central differences: error ~h^2 f''' plus the sum's round-off / h
        assert abs(U.grad[n, j].item() - fd) <= 1e-5 * abs(fd) + 1e-6


def test_torch_batches_and_steps_agree(leaky):
    est = _fit(leaky, hybrid="full", validation_fraction=0)
    net = est.to_torch()
    d = leaky
    U2 = np.stack([d.U_test[:50], d.U_test[50:100]])
    H_U = np.stack([d.U_train[-200:], d.U_train[-300:-100]])
    H_Y = np.stack([d.Y_train[-200:], d.Y_train[-300:-100]])
    Y = net.rollout(torch.tensor(U2), H_U, H_Y).numpy()
    assert_allclose(Y, est.predict(U2, U_past=H_U, Y_past=H_Y), rtol=0, atol=1e-8)
    # stepping with the measurements fed back is teacher forcing: it reaches
    # the state that a longer history gives
    state = net.initial_state(d.U_train[:-50], d.Y_train[:-50])
    for u, y in zip(d.U_train[-50:], d.Y_train[-50:]):
        _, state = net.step(torch.tensor(u[None]), state, torch.tensor(y[None]))
    longer = net.initial_state(d.U_train, d.Y_train)
    for a, b in zip(state, longer):
        assert_allclose(a.numpy(), b.numpy(), rtol=0, atol=1e-10)


def test_torch_module_is_a_copy_and_float32_is_close(leaky):
    d = leaky
    est = _fit(d, hybrid="output", validation_fraction=0)
    net = est.to_torch()
    before = net.rollout(torch.tensor(d.U_test[:40]), d.U_train, d.Y_train)
    f32 = est.to_torch(dtype="float32")
    after32 = f32.rollout(torch.tensor(d.U_test[:40], dtype=torch.float32), d.U_train,
                          d.Y_train)
    assert after32.dtype == torch.float32
    assert_allclose(after32.numpy(), before.numpy(), rtol=1e-3, atol=1e-3)
    est.set_params(random_state=5, n_reservoir=30).fit(d.U_train, d.Y_train)
    assert_allclose(net.rollout(torch.tensor(d.U_test[:40]), d.U_train, d.Y_train).numpy(),
                    before.numpy(), rtol=0, atol=0)


def test_torch_export_of_an_implicit_scheme_differentiates_the_solved_step():
    # backward Euler of the four-tank: every step is a chord-Newton solve
    d = make_four_tank(**dict(DATA, n_test=80))
    est = _fit(d, hybrid="output", validation_fraction=0,
               residual=FourTank().residual(d.dt, scheme="trapezoidal"))
    net = est.to_torch()
    assert not net._physics.explicit
    U = torch.tensor(d.U_test, requires_grad=True)
    Y = net.rollout(U, d.U_train, d.Y_train)
    assert_allclose(Y.detach().numpy(), est.predict(d.U_test, U_past=d.U_train,
                                                    Y_past=d.Y_train), rtol=0, atol=1e-7)
    Y[:, 1].sum().backward()
    h = 1e-5
    Up, Um = d.U_test.copy(), d.U_test.copy()
    Up[30, 0] += h
    Um[30, 0] -= h
    fd = sum(est.predict(V, U_past=d.U_train, Y_past=d.Y_train)[:, 1].sum() * s
             for V, s in ((Up, 1), (Um, -1))) / (2 * h)
    assert abs(U.grad[30, 0].item() - fd) <= 1e-5 * abs(fd)


@pytest.mark.parametrize("hybrid", ["output", "full"])
def test_torch_export_of_an_implicit_scheme_solves_each_row_as_predict_does(hybrid):
    # a batch, the tanks 2 and 4 hidden: rows converge after different numbers
    # of chord steps, and some need the full solve; each row as predict has it
    d = make_four_tank(**dict(DATA, n_test=100), observed=("h1", "h3"))
    est = _fit(d, hybrid=hybrid, validation_fraction=0, observed_states=[0, 2],
               residual=FourTank().residual(d.dt, scheme="trapezoidal"))
    B = np.stack([d.U_test[:50], d.U_test[50:]])
    net = est.to_torch()
    U = torch.tensor(B, requires_grad=True)
    Y = net.rollout(U, d.U_train, d.Y_train)
    assert_allclose(Y.detach().numpy(), est.predict(B, U_past=d.U_train, Y_past=d.Y_train),
                    rtol=0, atol=1e-10)
    Y.sum().backward()
    assert torch.isfinite(U.grad).all() and U.grad.abs().sum() > 0


def test_torch_export_of_the_esn_winner_is_the_network_module():
    d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=20)
    est = HybridESNRegressor(20, random_state=0).fit(d.U_train, d.Y_train)
    assert isinstance(est.to_torch(), NetworkModule)


def test_torch_export_of_a_residual_without_tensor_support_says_how_to_fix(leaky):
    est = _fit(leaky, hybrid="output", validation_fraction=0,
               residual=FourTank().residual(leaky.dt))

    def numpy_only(x_next, x, u):
        return FourTank().residual(leaky.dt)(*(np.asarray(a) for a in (x_next, x, u)))

    net = est.hybrid_network_
    est.hybrid_network_ = replace(net, physics=replace(net.physics, residual=numpy_only))
    with pytest.raises(TypeError, match="namespace"):
        est.to_torch().rollout(torch.tensor(leaky.U_test[:3]), leaky.U_train, leaky.Y_train)


def test_a_custom_plant_written_with_namespace_exports(leaky):
    class Leaky(FourTank):
        def rhs(self, y, u):
            xp = namespace(y, u)
            return super().rhs(y, u) - 0.001 * xp.stack([y[..., 0], 0 * y[..., 1],
                                                         0 * y[..., 2], 0 * y[..., 3]])

    est = _fit(leaky, hybrid="output", validation_fraction=0,
               residual=Leaky().residual(leaky.dt))
    Y = est.to_torch().rollout(torch.tensor(leaky.U_test[:60]), leaky.U_train, leaky.Y_train)
    assert_allclose(Y.numpy(), est.predict(leaky.U_test[:60], U_past=leaky.U_train,
                                           Y_past=leaky.Y_train), rtol=0, atol=1e-8)


# ------------------------------------------------------------ CasADi
def _casadi_run(est, d, n_steps):
    return casadi_run(est, d.U_train, d.Y_train, d.U_test[:n_steps])


@pytest.mark.parametrize("hybrid, hidden", CASES)
def test_casadi_step_equals_predict_over_300_steps(hybrid, hidden, leaky, leaky_hidden):
    d = leaky_hidden if hidden else leaky
    est = _fit(d, hidden, hybrid=hybrid,
               **({} if hybrid == "auto" else dict(validation_fraction=0)))
    Y = _casadi_run(est, d, 300)
    expected = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(Y, expected, rtol=0, atol=1e-8)


def test_casadi_implicit_scheme_uses_the_rootfinder():
    d = make_four_tank(**dict(DATA, n_test=60))
    est = _fit(d, hybrid="output", validation_fraction=0,
               residual=FourTank().residual(d.dt, scheme="trapezoidal"))
    assert not est.hybrid_network_.physics.explicit
    Y = _casadi_run(est, d, 60)
    # predict's chord solve stops at 1e-9 of each state; Newton goes to 1e-13
    assert_allclose(Y, est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train),
                    rtol=0, atol=1e-7)


def test_casadi_export_of_a_plain_residual_function(leaky):
    plant = FourTank()

    def residual(x_next, x, u):  # written with namespace: numpy, torch and CasADi
        return x_next - x - leaky.dt * plant.rhs(x, u)

    est = _fit(leaky, hybrid="full", validation_fraction=0, residual=residual)
    Y = _casadi_run(est, leaky, 100)
    assert_allclose(Y, est.predict(leaky.U_test[:100], U_past=leaky.U_train,
                                   Y_past=leaky.Y_train), rtol=0, atol=1e-8)


def test_casadi_export_of_a_torch_only_residual_says_how_to_fix(leaky):
    plant = FourTank()

    def residual(x_next, x, u):
        return x_next - x - leaky.dt * torch.as_tensor(plant.rhs(x, u))

    est = _fit(leaky, hybrid="output", validation_fraction=0, residual=residual)
    with pytest.raises(TypeError, match="sklearn_piesn.systems.namespace"):
        est.to_casadi()


def test_network_state_of_a_hybrid_holds_reservoir_states_and_input(leaky_hidden):
    from sklearn_piesn.control import network_state

    d = leaky_hidden
    est = _fit(d, True, hybrid="output", validation_fraction=0)
    s = network_state(est, d.U_train, d.Y_train)
    start = est.to_torch().initial_state(d.U_train, d.Y_train)
    assert_allclose(s, np.concatenate([t[0].numpy() for t in start]), rtol=0, atol=0)
    assert_allclose(s[60:62], d.Y_train[-1])       # the measured h1, h2
    assert_allclose(s[-2:], d.U_train[-1])         # the input held
    batch = network_state(est, np.stack([d.U_train] * 2), np.stack([d.Y_train] * 2))
    assert batch.shape == (2, len(s))


# ------------------------------------------------------------ the MPC's predictor
def _torch_horizon(net, state, V, y_now, offset):
    """The predictor's horizon written with the module's torch steps (the reference)."""
    state, _ = net._advance(V[:1], state)
    if net.feedback:
        state = state._replace(states=state.states.index_copy(-1, net.observed, y_now))
    out = []
    for u in torch.cat([V[1:], V[-1:]]).unbind(0):
        state, s = net._advance(u[None], state)
        if offset is not None:
            s = s.index_add(-1, net.observed, offset)
            if net.feedback:
                state = state._replace(states=s)
        out.append(s[0, net.observed])
    return torch.stack(out)


@pytest.mark.parametrize("hybrid, hidden", [("output", False), ("full", True), ("input", False),
                                            ("parallel", True)])
def test_predictor_horizon_and_adjoint_equal_torch(hybrid, hidden, leaky, leaky_hidden):
    from sklearn_piesn.control import HybridPredictor

    d = leaky_hidden if hidden else leaky
    net = _fit(d, hidden, hybrid=hybrid, validation_fraction=0).to_torch()
    pred = HybridPredictor(net, disturbance=True)
    pred.reset(d.U_train[:-1], d.Y_train[:-1])
    V = torch.tensor(d.U_test[:20], requires_grad=True)
    Y = pred.predict(V, d.Y_train[-1])
    (Y ** 2).sum().backward()
    # the reference: the same horizon in torch, autograd through the physics
    state = pred._state if net.feedback else net.initial_state(
        np.array(pred._recent[0]), np.array(pred._recent[1]))
    y_now = torch.tensor(d.Y_train[-1:])
    with torch.no_grad():
        held = net._advance(state.input, state)[1][:, net.observed]
    V_ref = torch.tensor(d.U_test[:20], requires_grad=True)
    Y_ref = _torch_horizon(net, state, V_ref, y_now, y_now - held)
    (Y_ref ** 2).sum().backward()
    assert_allclose(Y.detach().numpy(), Y_ref.detach().numpy(), rtol=0, atol=1e-10)
    # the adjoint's physics Jacobians are central differences (step 1e-6 of scale)
    scale = V_ref.grad.abs().max().item()
    assert_allclose(V.grad.numpy(), V_ref.grad.numpy(), rtol=0, atol=1e-7 * scale)


def test_predictor_of_the_physics_alone_is_the_physics_predictor():
    # Euler data from FourTank itself: the rule keeps the physics alone, and the
    # hybrid's predictor then predicts exactly as PhysicsPredictor of the plant
    from sklearn_piesn.control import HybridPredictor, PhysicsPredictor

    d = make_four_tank(**dict(DATA, n_test=40))
    est = _fit(d, residual=FourTank().residual(d.dt))
    assert est.model_choice_.winner.kind == "physics"
    ours, theirs = HybridPredictor(est.to_torch(), disturbance=True), PhysicsPredictor(
        FourTank(), d.dt, disturbance=True)
    for p in (ours, theirs):
        p.reset(d.U_train[:-1], d.Y_train[:-1])
    V = torch.tensor(d.U_test[:15], requires_grad=True)
    W = torch.tensor(d.U_test[:15], requires_grad=True)
    a, b = ours.predict(V, d.Y_train[-1]), theirs.predict(W, d.Y_train[-1])
    assert_allclose(a.detach().numpy(), b.detach().numpy(), rtol=0, atol=1e-10)
    a[:, 0].sum().backward()
    b[:, 0].sum().backward()
    assert_allclose(V.grad.numpy(), W.grad.numpy(), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("hybrid, start", [("output", "smoothed"), ("output", "simulated"),
                                           ("output", "smoothed-simulated"),
                                           ("parallel", "smoothed")])
def test_exports_start_from_the_chosen_start_as_predict_does(hybrid, start):
    # 2% noise: the smoothed and the simulated starts differ from the last
    # measurement, and torch, CasADi and predict must all start from the one
    # chosen (the parallel hybrid's simulated starts are its measured and
    # smoothed ones: it is simulated over its warm-up anyway)
    from dataclasses import replace

    d = make_four_tank(plant=FourTankWithLeaks(leak=0.006), noise=0.02, **DATA)
    est = _fit(d, hybrid=hybrid, validation_fraction=0)
    assert est.model_choice_.start == "measured"  # nothing held out: nothing chosen
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    measured = est.predict(d.U_test, **hist)
    est.model_choice_ = replace(est.model_choice_, start=start)
    expected = est.predict(d.U_test, **hist)
    assert np.abs(expected - measured).max() > 1e-3
    Y = est.to_torch().rollout(torch.tensor(d.U_test)[None], d.U_train, d.Y_train)[0]
    assert_allclose(Y.numpy(), expected, rtol=0, atol=1e-8)
    assert_allclose(_casadi_run(est, d, 100), expected[:100], rtol=0, atol=1e-8)


@pytest.mark.parametrize("start", ["smoothed", "smoothed-simulated"])
def test_parallel_predictor_keeps_the_rows_a_smoothed_start_needs(start, leaky):
    # the parallel hybrid's predictor warms up again on the newest rows it
    # keeps; with a smoothed start it must keep the reconstruction's rows, so
    # that it starts where the estimator's predict does from the whole history
    from dataclasses import replace

    from sklearn_piesn.control import HybridPredictor

    d = make_four_tank(plant=FourTankWithLeaks(leak=0.006), noise=0.02, **DATA)
    est = _fit(d, hybrid="parallel", validation_fraction=0)
    est.model_choice_ = replace(est.model_choice_, start=start)
    net = est.to_torch()
    pred = HybridPredictor(net)
    pred.reset(d.U_train, d.Y_train)
    ours = net.initial_state(np.array(pred._recent[0]), np.array(pred._recent[1]))
    whole = net.initial_state(d.U_train, d.Y_train)
    for a, b in zip(ours, whole):
        assert_allclose(a.numpy(), b.numpy(), rtol=0, atol=1e-9)


def test_the_torch_module_names_what_is_wrong_with_its_arguments(leaky):
    est = _fit(leaky, hybrid="output", validation_fraction=0)
    net = est.to_torch()
    U, Y, U_t = leaky.U_train, leaky.Y_train, torch.as_tensor(leaky.U_test)
    s0 = net.initial_state(U, Y)
    with pytest.raises(ValueError, match=r"u must have shape \(B, 2\)"):
        net.step(torch.tensor([[2.0]], dtype=torch.float64), s0)
    with pytest.raises(ValueError, match=r"y_measured must hold the 4 measured outputs"):
        net.step(U_t[:1], s0, y_measured=torch.zeros(1, 3))
    with pytest.raises(ValueError, match="U_past has no steps"):
        net.rollout(U_t, U[:0], Y[:0])
    with pytest.raises(ValueError, match="U has no steps"):
        net.rollout(U_t[:0], U, Y)
    with pytest.raises(ValueError, match=r"state holds 2 scenario\(s\) but U holds 3"):
        net.rollout(torch.stack([U_t] * 3), state=net.initial_state(U, Y, batch_size=2))
    # the network module too: one column is not broadcast to both pumps
    from sklearn_piesn import ESNRegressor
    esn = ESNRegressor(30, washout=20, random_state=0).fit(U, Y).to_torch()
    with pytest.raises(ValueError, match=r"u must have shape \(B, 2\)"):
        esn.step(torch.tensor([[2.0]], dtype=torch.float64), esn.initial_state(U, Y))


def test_a_torch_implicit_step_at_rest_still_has_its_derivative():
    from sklearn_piesn.control._hybrid_torch import _TorchPhysics
    from sklearn_piesn.physics._step import PhysicsStep

    def backward_euler(x_next, x, u):       # rest where x**3 = u
        return x_next - x - 0.5 * (-x_next ** 3 + u)

    step = PhysicsStep.of(backward_euler, np.full((1, 1), 0.5), np.full((1, 1), 0.125),
                          np.ones(1))
    x = torch.tensor([[0.5], [0.2]], dtype=torch.float64, requires_grad=True)
    u = torch.tensor([[0.125], [0.0]], dtype=torch.float64, requires_grad=True)
    nxt = _TorchPhysics(step, torch.float64, "cpu")(x, u)
    nxt.sum().backward()
    # the implicit function's derivative, dx'/du = 0.5 / (1 + 1.5 x'^2), for the
    # row at rest (converged at its first check) as for the other
    x_next = nxt.detach().numpy().ravel()
    assert_allclose(u.grad.numpy().ravel(), 0.5 / (1 + 1.5 * x_next ** 2), rtol=1e-6)
    assert_allclose(x.grad.numpy().ravel(), 1.0 / (1 + 1.5 * x_next ** 2), rtol=1e-6)


def test_a_float32_export_of_an_implicit_scheme_needs_no_full_solves(monkeypatch):
    from sklearn_piesn.physics._step import PhysicsStep
    d = make_four_tank(**dict(DATA, n_test=40))
    est = _fit(d, hybrid="output", validation_fraction=0,
               residual=FourTank().residual(d.dt, scheme="trapezoidal"))
    net = est.to_torch(dtype="float32")
    state = net.initial_state(d.U_train, d.Y_train, batch_size=5)

    def refuse(*args):
        raise AssertionError("a full solve: the chord iteration asked for float64 rounding")

    monkeypatch.setattr(PhysicsStep, "_solve_rows", refuse)
    Y = net.rollout(torch.as_tensor(np.stack([d.U_test] * 5), dtype=torch.float32),
                    state=state)
    P = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    assert_allclose(Y.detach().numpy()[0], P, rtol=0, atol=1e-3 * np.abs(P).max())


def test_an_implicit_step_of_a_tank_that_runs_empty_is_projected_everywhere():
    # trapezoidal: from 0.01 cm with the pump off, the root of the residual lies
    # below empty (the drain at the start overshoots); the plant's projection
    # stops it at 0 in predict's solve, the torch module and the CasADi step
    from sklearn_piesn.control._hybrid_casadi import _physics_function
    from sklearn_piesn.control._hybrid_torch import _TorchPhysics
    from sklearn_piesn.physics._step import PhysicsStep
    from sklearn_piesn.systems import Plant

    class Tank(Plant):
        state_names, state_units = ("h",), ("cm",)
        input_names, input_units = ("pump",), ("V",)
        state_bounds, input_bounds = np.array([[0.0], [20.0]]), np.array([[0.0], [5.0]])
        default_dt = 2.0

        def rhs(self, y, u):
            xp = namespace(y, u)
            h = xp.relu(y[..., 0])
            return xp.stack([(3.0 * u[..., 0] - 0.07 * xp.sqrt(1962.0 * h + 1e-9)) / 30.0])

        def project(self, y):
            return namespace(y).relu(y)

    residual = Tank().residual(2.0, scheme="trapezoidal")
    x, u = np.array([[0.01]]), np.array([[0.0]])
    step = PhysicsStep.of(residual, np.array([5.0]), np.array([1.0]), np.array([20.0]))
    root = step._solved_rows(x, u)
    assert root[0, 0] < -1e-4 and abs(residual(root, x, u)).max() < 1e-9 * 20.0  # solved
    assert step(x, u)[0, 0] == 0.0
    t = _TorchPhysics(step, torch.float64, "cpu")(torch.tensor(x), torch.tensor(u))
    assert t.item() == 0.0
    import casadi

    c = _physics_function(step, 1, 1, casadi)(x[0], u[0])
    assert float(c) == 0.0


def test_a_trapezoidal_step_into_an_empty_tank_is_solved_where_the_chord_iteration_fails():
    # pump 1 off and tank 4 empty: the drain's square root is steep at the root,
    # the chord iteration and the forward solve's refreshes do not reach the
    # tolerance, and Newton's method with fresh Jacobians does (in 3 iterations)
    from sklearn_piesn.physics._step import PhysicsStep

    d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=300, random_state=1)
    residual = FourTank().residual(d.dt, scheme="trapezoidal")
    scale = np.ptp(d.Y_train, axis=0)
    step = PhysicsStep.of(residual, d.Y_train[0], d.U_train[0], scale)
    x, u = d.Y_train[292:293], d.U_train[292:293]
    assert x[0, 3] == 0.0 and u[0, 0] < 1e-3
    nxt = step(x, u)
    assert np.all(np.isfinite(nxt))
    assert np.all(np.abs(residual(nxt, x, u)) <= 1e-9 * (np.abs(nxt) + scale))
    # and so a hybrid on this record fits, its exports stepping as predict does
    est = _fit(d, hybrid="output", validation_fraction=0, residual=residual)
    Y = _casadi_run(est, d, 100)
    assert_allclose(Y, est.predict(d.U_test[:100], U_past=d.U_train, Y_past=d.Y_train),
                    rtol=0, atol=1e-6)
