"""The network in the loop: batched runs, torch and CasADi exports, do-mpc, the MPC loop."""

import sys

import warnings

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose
from sklearn.exceptions import NotFittedError

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor, PhysicsLossESNRegressor
from sklearn_piesn.control import (NetworkPredictor, PhysicsPredictor, TrackingMPC,
                                   closed_loop, network_state)
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.systems import FourTank, ODEPlant, namespace

DT = 0.1


def cascade(y, u):
    """Two first-order tanks in series; only the lower level x1 is measured."""
    xp = namespace(y, u)
    return xp.stack([-0.5 * y[..., 0] + 0.5 * y[..., 1], -0.3 * y[..., 1] + 0.3 * u[..., 0]])


CASCADE = ODEPlant(cascade, ("x1", "x2"), ("u",), default_dt=DT)


@pytest.fixture(scope="module")
def cascade_data():
    U = aprbs(1300, 0.0, 1.0, 40, 80, random_state=0)
    X = CASCADE.simulate(U, y0=[0.2, 0.4], dt=DT, method="euler")
    return U, X


@pytest.fixture(scope="module")
def esn(cascade_data):
    """An ESN with every readout feature and a leaky reservoir, both states measured."""
    U, X = cascade_data
    return ESNRegressor(n_reservoir=40, leak_rate=0.7, readout_input=True, fit_intercept=True,
                        washout=30, random_state=0).fit(U[:600], X[:600])


@pytest.fixture(scope="module")
def pi_hidden(cascade_data):
    """A PI-ESN that measures x1 only and predicts the hidden x2 too."""
    U, X = cascade_data
    est = PhysicsLossESNRegressor(n_reservoir=40, washout=30, random_state=0,
                                  residual=CASCADE.residual(DT), observed_states=[0],
                                  input_range=(0, 1), pretraining="physics", max_iter=2)
    return est.fit(U[:600], X[:600, :1], u_colloc=[U[600:900]])


def scenarios(n, T, n_inputs=1, seed=1):
    return np.random.default_rng(seed).uniform(0, 1, size=(n, T, n_inputs))


# ------------------------------------------------------- batched predictions
def test_batched_predict_states_equal_single_scenarios(pi_hidden, cascade_data):
    U, X = cascade_data
    scen = scenarios(4, 80)
    shared = pi_hidden.predict_states(scen, U_past=U[:600], Y_past=X[:600, :1])
    assert shared.shape == (4, 80, 2)
    hist_U = np.stack([U[50 * k:50 * k + 300] for k in range(4)])
    hist_Y = np.stack([X[50 * k:50 * k + 300, :1] for k in range(4)])
    own = pi_hidden.predict_states(list(scen), U_past=hist_U, Y_past=hist_Y)
    for k in range(4):
        single = pi_hidden.predict_states(scen[k], U_past=U[:600], Y_past=X[:600, :1])
        assert_allclose(shared[k], single, rtol=0, atol=1e-10)
        assert_allclose(own[k], pi_hidden.predict_states(scen[k], U_past=hist_U[k],
                                                         Y_past=hist_Y[k]), rtol=0, atol=1e-10)
    assert_allclose(pi_hidden.predict(scen, U_past=U[:600], Y_past=X[:600, :1]),
                    shared[..., [0]], rtol=0, atol=0)


# --------------------------------------------------------------- torch export
def test_to_torch_rollout_equals_predict(esn, pi_hidden, cascade_data):
    U, X = cascade_data
    scen = scenarios(3, 120)
    net = esn.to_torch()
    for args in [(), (U[:600], X[:600])]:
        kw = dict(zip(("U_past", "Y_past"), args))
        assert_allclose(net.rollout(torch.tensor(scen), *args).numpy(),
                        esn.predict(scen, **kw), rtol=0, atol=1e-8)
    # one sequence (2-D) and one history per scenario (3-D)
    assert_allclose(net.rollout(scen[0], U[:600], X[:600]).numpy(),
                    esn.predict(scen[0], U_past=U[:600], Y_past=X[:600]), rtol=0, atol=1e-8)
    hist = np.stack([U[100 * k:100 * k + 200] for k in range(3)])
    hist_Y = np.stack([X[100 * k:100 * k + 200] for k in range(3)])
    assert_allclose(net.rollout(scen, hist, hist_Y).numpy(),
                    esn.predict(scen, U_past=hist, Y_past=hist_Y), rtol=0, atol=1e-8)
    # the PI-ESN: measured outputs like predict, every state like predict_states
    pnet = pi_hidden.to_torch()
    assert (pnet.n_outputs, pnet.n_network_outputs) == (1, 2)
    hist = (U[:600], X[:600, :1])
    assert_allclose(pnet.rollout(scen, *hist).numpy(),
                    pi_hidden.predict(scen, U_past=hist[0], Y_past=hist[1]), rtol=0, atol=1e-8)
    assert_allclose(pnet.rollout_states(scen, *hist).numpy(),
                    pi_hidden.predict_states(scen, U_past=hist[0], Y_past=hist[1]),
                    rtol=0, atol=1e-8)
    # float32 keeps the same network to single precision
    f32 = pi_hidden.to_torch(dtype="float32")
    assert f32.W_T.dtype == torch.float32
    assert_allclose(f32.rollout(scen, *hist).numpy(),
                    pi_hidden.predict(scen, U_past=hist[0], Y_past=hist[1]), atol=1e-4)


def test_step_interface_continues_like_a_rollout(pi_hidden, cascade_data):
    U, X = cascade_data
    net = pi_hidden.to_torch()
    future = torch.tensor(scenarios(2, 40))
    state = net.initial_state(U[:600], X[:600, :1], batch_size=2)
    assert_allclose(np.concatenate([state.reservoir.numpy(), state.output.numpy()], axis=1),
                    np.tile(network_state(pi_hidden, U[:600], X[:600, :1]), (2, 1)), atol=1e-10)
    steps = []
    for n in range(40):
        y, state = net.step(future[:, n], state)
        steps.append(y)
    assert_allclose(torch.stack(steps, 1).numpy(),
                    net.rollout(future, U[:600], X[:600, :1]).numpy(), rtol=0, atol=1e-10)
    # a measurement fed back by step() or observe() is a history row
    y_meas = torch.tensor(X[600:601, :1])
    _, s1 = net.step(torch.tensor(U[600:601]), net.initial_state(U[:600], X[:600, :1]), y_meas)
    ref = net.initial_state(U[:601], X[:601, :1])
    assert_allclose(s1.reservoir.numpy(), ref.reservoir.numpy(), atol=1e-12)
    assert_allclose(s1.output.numpy(), ref.output.numpy(), atol=1e-12)



def test_step_refuses_a_batch_of_inputs_for_one_scenarios_state(esn, pi_hidden, cascade_data):
    U, X = cascade_data
    net = pi_hidden.to_torch()
    one = net.initial_state(U[:600], X[:600, :1])
    # broadcast, one scenario's state would run under five inputs
    with pytest.raises(ValueError, match=r"state holds 1 scenario\(s\) but u holds 5; build it "
                                         r"with initial_state\(U_past, Y_past, batch_size=5\)"):
        net.step(torch.tensor(U[600:605]), one)
    # one scenario's measurement of both states, read as a row, is that scenario's
    both = esn.to_torch()
    start = both.initial_state(U[:600], X[:600])
    u, y_meas = torch.tensor(U[600:601]), torch.tensor(X[600])
    _, as_row = both.step(u, start, y_meas)
    _, as_2d = both.step(u, start, y_meas[None])
    assert torch.equal(as_row.output, as_2d.output)

def test_to_torch_input_gradients_match_finite_differences(esn, pi_hidden, cascade_data):
    U, X = cascade_data
    for est, hist in [(esn, (U[:300], X[:300])), (pi_hidden, (U[:300], X[:300, :1]))]:
        net = est.to_torch()
        state = net.initial_state(*hist, batch_size=2)
        U_f = torch.tensor(scenarios(2, 15), requires_grad=True)
        assert torch.autograd.gradcheck(lambda v: net.rollout_states(v, state=state), (U_f,),
                                        eps=1e-6, atol=1e-6, rtol=1e-5)
    # a horizon cost's gradient against central differences of predict itself
    u0 = scenarios(1, 10)[0]
    cost = (lambda V: float(np.sum(esn.predict(V, U_past=U[:300], Y_past=X[:300]) ** 2)))
    V = torch.tensor(u0, requires_grad=True)
    (esn.to_torch().rollout(V, U[:300], X[:300]) ** 2).sum().backward()
    fd = np.zeros_like(u0)
    for i in np.ndindex(u0.shape):
        e = np.zeros_like(u0)
        e[i] = 1e-6
        fd[i] = (cost(u0 + e) - cost(u0 - e)) / 2e-6
    assert_allclose(V.grad.numpy(), fd, rtol=1e-5, atol=1e-8)


def test_to_torch_and_to_casadi_before_fit_raise_not_fitted():
    for est in (ESNRegressor(), PhysicsInformedESNRegressor()):
        with pytest.raises(NotFittedError):
            est.to_torch()
        with pytest.raises(NotFittedError):
            est.to_casadi()
        with pytest.raises(NotFittedError):
            network_state(est)


def test_to_torch_bad_input_names_the_parameter(esn):
    net = esn.to_torch()
    with pytest.raises(ValueError, match="n_inputs=1"):
        net.rollout(torch.zeros(2, 5, 3))
    with pytest.raises(ValueError, match="Y_past must have shape"):
        net.rollout(torch.zeros(2, 5, 1), np.zeros((10, 1)), np.zeros((9, 2)))
    with pytest.raises(ValueError, match="together"):
        net.initial_state(np.zeros((10, 1)))
    with pytest.raises(ValueError, match="dtype"):
        esn.to_torch(dtype="float16")


def test_network_state_names_u_past_in_its_errors(esn):
    from sklearn_piesn.control import network_state

    with pytest.raises(ValueError, match="U_past contains NaN"):
        network_state(esn, np.full((10, 1), np.nan), np.zeros((10, 2)))
    with pytest.raises(ValueError, match="Y_past must have shape"):
        network_state(esn, np.zeros((10, 1)), np.zeros((10, 3)))
    # no history is its documented zero state: no warning that names predict
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        network_state(esn)


# -------------------------------------------------------------- CasADi export
def test_to_casadi_equals_predict_over_200_steps(esn, pi_hidden, cascade_data):
    pytest.importorskip("casadi")
    U, X = cascade_data
    future = U[600:800]
    for est, Y_past in [(esn, X[:600]), (pi_hidden, X[:600, :1])]:
        step = est.to_casadi()
        state = network_state(est, U[:600], Y_past)
        assert step.size1_in(0) == est.n_reservoir + est._n_network_outputs == state.size
        ys = []
        for u in future:
            state, y = step(state, u)
            ys.append(np.asarray(y).ravel())
        ref = est.predict(future, U_past=U[:600], Y_past=Y_past)
        assert_allclose(np.array(ys).reshape(ref.shape), ref, rtol=0, atol=1e-8)
    # per-scenario histories give one state each
    hist = np.stack([U[:300], U[300:600]])
    assert network_state(esn, hist, np.stack([X[:300], X[300:600]])).shape == (2, 42)


def test_to_casadi_without_casadi_names_the_extra(esn, monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # makes `import casadi` fail
    with pytest.raises(ImportError, match=r'pip install "sklearn-piesn\[control\]"'):
        esn.to_casadi()


# do-mpc 5.1 applies numpy functions to CasADi objects (casadi 3.8 warns about that),
# and says at import that its optional ONNX and OPC UA parts are not installed
@pytest.mark.filterwarnings("ignore::FutureWarning:casadi",
                            "ignore:The ONNX feature:UserWarning",
                            "ignore:The opcua feature:UserWarning")
def test_do_mpc_uses_the_exported_network(esn, cascade_data):
    """do-mpc's MPC and simulator on the CasADi step: bounds kept, prediction exact."""
    do_mpc = pytest.importorskip("do_mpc")
    import casadi as ca

    U, X = cascade_data
    step = esn.to_casadi()
    model = do_mpc.model.Model("discrete", "MX")
    s = model.set_variable("_x", "s", shape=(step.size1_in(0), 1))
    u = model.set_variable("_u", "u", shape=(1, 1))
    next_state, y = step(s, u)
    model.set_expression("y", y)
    model.set_rhs("s", next_state)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = 8
    mpc.settings.t_step = DT
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
    target = 0.6
    err = model.aux["y"][0] - target
    # the terminal cost may not read u: the state's tail is the last output fed back
    terminal = model.x["s"][esn.n_reservoir] - target
    mpc.set_objective(lterm=err ** 2, mterm=terminal ** 2)
    mpc.set_rterm(u=0.1)
    mpc.bounds["lower", "_u", "u"] = 0.0
    mpc.bounds["upper", "_u", "u"] = 0.7
    mpc.setup()
    sim = do_mpc.simulator.Simulator(model)
    sim.set_param(t_step=DT)
    sim.setup()
    s0 = network_state(esn, U[:600], X[:600])[:, None]
    mpc.x0 = sim.x0 = s0
    mpc.set_initial_guess()
    applied, x = [], s0
    for _ in range(10):
        u_k = mpc.make_step(x)
        applied.append(float(u_k[0, 0]))
        x = sim.make_step(u_k)
    applied = np.array(applied)
    assert np.all((applied >= -1e-8) & (applied <= 0.7 + 1e-8))
    # the simulated network states are predict's free run under those inputs
    ref = esn.predict(applied[:, None], U_past=U[:600], Y_past=X[:600])
    y_sim = np.array(ca.DM(sim.data["_aux", "y"])).reshape(-1, 2)
    assert_allclose(y_sim, ref, atol=1e-8)


# ----------------------------------------------------------------- MPC loop
def test_physics_predictor_with_disturbance_holds_a_true_steady_state():
    """A wrong model plus its disturbance estimate keeps the plant's steady state."""
    plant, wrong = FourTank(), FourTank(a1=0.071 * 1.15, a2=0.071 * 0.85)
    u_ss = np.array([3.0, 2.0])
    y_ss = plant.steady_state(*u_ss)
    hist_U, hist_Y = np.tile(u_ss, (3, 1)), np.tile(y_ss, (3, 1))
    U_h = torch.tensor(np.tile(u_ss, (10, 1)))
    drifts = []
    for disturbance in (False, True):
        model = PhysicsPredictor(wrong, 1.0, disturbance=disturbance)
        model.reset(hist_U, hist_Y)
        drifts.append(np.abs(model.predict(U_h, y_ss).numpy() - y_ss).max())
    assert drifts[0] > 0.01 and drifts[1] < 1e-12


def test_mpc_keeps_inputs_inside_their_bounds(esn, cascade_data):
    U, X = cascade_data
    bounds = np.array([[0.1], [0.6]])
    mpc = TrackingMPC(NetworkPredictor(esn.to_torch()), bounds, horizon=8, controlled=(0,))
    # a target the bounded inputs cannot reach pushes them against the bounds
    targets = np.r_[np.full(30, 2.0), np.full(30, -1.0)][:, None]
    res = closed_loop(CASCADE, mpc, targets, U[:600], X[:600], dt=DT)
    assert res.input_violations() == 0
    assert np.all(res.U >= 0.1) and np.all(res.U <= 0.6)
    assert np.isclose(res.U.max(), 0.6) and np.isclose(res.U.min(), 0.1)
    assert res.iae().shape == (1,) and res.cpu_time.shape == (60,)


def test_mpc_with_true_physics_reaches_a_reachable_set_point():
    plant = FourTank()
    u_target = np.array([3.2, 2.4])  # the set point: its steady state, reachable by construction
    target = plant.steady_state(*u_target)[:2]
    # tolerance: how far 0.01 V on either pump moves the steady levels
    du = 0.01
    tol = np.max([np.abs(plant.steady_state(*(u_target + d))[:2] - target)
                  for d in ([du, 0], [0, du])], axis=0)
    U0 = np.full((5, 2), 2.0)
    Y0 = plant.simulate(U0, y0=plant.steady_state(2.0, 2.0), dt=1.0)
    mpc = TrackingMPC(PhysicsPredictor(plant, 1.0), plant.input_bounds, horizon=10,
                      controlled=(0, 1))
    res = closed_loop(plant, mpc, np.tile(target, (80, 1)), U0, Y0, dt=1.0)
    assert np.all(np.abs(res.Y[0, :2] - target) > 10 * tol)  # it starts far away
    assert np.all(np.abs(res.Y[-20:, :2] - target) < tol)  # and stays within tolerance
    assert_allclose(res.U[-1], u_target, atol=5 * du)  # on its way to the holding input
    assert res.input_violations() == 0 and res.output_violations() == 0


def test_mpc_bad_settings_name_the_parameter(esn):
    model = NetworkPredictor(esn.to_torch())
    U, Y = np.zeros((5, 1)), np.zeros((5, 2))
    for kw, match in [(dict(input_bounds=[[0.0], [-1.0]]), "input_bounds"),
                      (dict(input_bounds=[[0.0], [1.0]], horizon=0), "horizon"),
                      (dict(input_bounds=[[0.0], [1.0]], controlled=(2,)), "controlled"),
                      (dict(input_bounds=[[0.0], [1.0]], move_weight=-1.0), "move_weight")]:
        with pytest.raises(ValueError, match=match):
            TrackingMPC(model, **kw).reset(U, Y)


# ------------------------------------------------------- the reproduce experiment
def test_reproduce_mpc_tiny_run_reports_what_its_loops_did(tmp_path):
    from sklearn_piesn._experiments import Context, run_experiment

    pytest.importorskip("matplotlib").use("Agg")
    result = run_experiment("mpc", Context(profile="tiny", seed=0, progress=False))
    files = {f.rsplit("/", 1)[-1] for f in result.save(str(tmp_path))}
    assert {"summary.csv", "runs.csv", "results.json", "mpc_tracking.png",
            "mpc_leak_tracking.png"} <= files
    models = {r["model"] for r in result.records}
    assert {"true physics", "ESN", "PI-ESN-a"} <= models
    leak = {r["model"] for r in result.records if "leak" in r["table"]}
    assert leak == {"true physics", "estimated physics (a1, a2)", "ESN", "PI-ESN-a", "hybrid"}
    # the IAE rows are the stored closed loops' own |h - r| (two paths agree)
    for rec in result.records:
        loop = result.extra["closed_loops"][f"{rec['table']}: {rec['condition']}"][rec["model"]]
        err = np.abs(loop["Y"][1:, :2] - loop["set_points"][1:])
        assert_allclose([rec["iae_h1"], rec["iae_h2"]], err.sum(axis=0))
        assert rec["violations"] == 0
        assert np.all((loop["U"] >= 0) & (loop["U"] <= 5))
    assert result.targets and all(t.endswith("met") or "MISSED" in t for t in result.targets)
    assert result.verdict[0].startswith("verdict:") and "targets met" in result.verdict[0]


def test_to_torch_names_a_device_this_torch_cannot_use(esn):
    with pytest.raises(ValueError, match=r"device must be a torch device .* got 'gpu0'"):
        esn.to_torch(device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"device='cuda', but torch sees no CUDA device"):
            esn.to_torch(device="cuda")
    with pytest.raises(ValueError, match=r"dtype must be 'float64' or 'float32'"):
        esn.to_torch(dtype="float16")


def test_a_history_with_the_wrong_columns_is_named_not_miscounted(esn, cascade_data):
    U, X = cascade_data
    model = NetworkPredictor(esn.to_torch())       # 1 input, 2 outputs
    with pytest.raises(ValueError, match=r"Y_past has 3 columns but the model has 2 measured "
                                         r"outputs"):
        model.reset(U[:100], np.hstack([X[:100], X[:100, :1]]))


def test_set_points_of_a_plant_without_a_steady_state_say_what_to_write():
    from sklearn_piesn.control import steady_staircase

    assert not hasattr(CASCADE, "steady_state")     # an ODEPlant of the user's rhs
    with pytest.raises(TypeError, match=r"has no steady_state\(\*u\) method"):
        steady_staircase(CASCADE, [(0.5,)], 10, controlled=(0,))
