"""Tests of sklearn_piesn.systems: plants, simulation and the one-step residual."""

import copy
import doctest
import pickle
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch
from sklearn.base import BaseEstimator, clone

from sklearn_piesn import _backend
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.systems import (
    SCHEMES,
    ElectricSubmersiblePump,
    FourTank,
    ODEPlant,
    Plant,
    PlantResidual,
    StepResidual,
    VanDerPol,
    _base,
    _esp,
    _four_tank,
    _trainable,
    _van_der_pol,
    namespace,
)

ESP_REF = np.array([8.311e6, 2.990e6, 9.950e-3])  # plants.md, f = 50 Hz, z = 0.5


def vdp_rhs(y, u):
    """Module-level (hence picklable) user rhs: forced Van der Pol, mu = 1."""
    xp = namespace(y, u)
    h1, h2 = y[..., 0], y[..., 1]
    return xp.stack([h2, (1 - h1**2) * h2 - h1 + u[..., 0]])


def make_plants():
    return [VanDerPol(), FourTank(), ElectricSubmersiblePump(), ODEPlant(vdp_rhs, 2, 1)]


PLANT_IDS = ["vdp", "four_tank", "esp", "ode_plant"]


def span(plant):
    lo, hi = plant.state_bounds
    return np.where(np.isfinite(hi - lo), hi - lo, 1.0)


def aprbs_input(plant, n, min_hold, max_hold, seed=0):
    lo, hi = plant.input_bounds
    if not np.isfinite([lo, hi]).all():
        lo, hi = [0.0], [2.0]
    return aprbs(n, lo, hi, min_hold, max_hold, random_state=seed)


def typical_y0(plant):
    return {
        "VanDerPol": [2.0, 2.0],
        "FourTank": [2.0, 2.0, 2.0, 2.0],
        "ElectricSubmersiblePump": [70e5, 20e5, 0.01],
        "ODEPlant": [2.0, 2.0],
    }[type(plant).__name__]


def random_states(plant, n, rng, beyond=0.5):
    """States and inputs in (and somewhat beyond) the plant's bounds."""
    def draw(bounds, size):
        lo, hi = np.where(np.isfinite(bounds), bounds, np.array([[-3.0], [3.0]]))
        w = hi - lo
        return rng.uniform(lo - beyond * w, hi + beyond * w, size=(*size, len(lo)))

    return draw(plant.state_bounds, n), draw(plant.input_bounds, n)


# ----------------------------------------------------------------- interface


def test_public_names():
    assert SCHEMES == ("euler", "trapezoidal", "rk4")
    for plant in make_plants():
        assert isinstance(plant, Plant)
        assert plant.n_states == len(plant.state_names) == len(plant.state_units)
        assert plant.n_inputs == len(plant.input_names) == len(plant.input_units)
        # the estimators' (lo, hi) convention: row 0 the lows, row 1 the highs
        assert plant.state_bounds.shape == (2, plant.n_states)
        assert plant.input_bounds.shape == (2, plant.n_inputs)
        lo, hi = plant.input_bounds
        assert np.all(lo <= hi) and np.all(plant.state_bounds[0] <= plant.state_bounds[1])
        assert all(isinstance(s, str) for s in plant.state_names + plant.input_names)
    esp = ElectricSubmersiblePump()
    assert esp.state_names == ("p_bh", "p_wh", "q") and esp.input_names == ("f", "z")
    assert esp.state_units == ("Pa", "Pa", "m^3/s")
    assert FourTank().state_units == ("cm",) * 4 and FourTank().input_units == ("V", "V")
    assert VanDerPol().default_method == "euler" and FourTank().default_method == "euler"
    assert esp.default_method in ("LSODA", "Radau", "BDF")


# Simulating a plant and building a data set must not import torch (a
# second or more of import time for numpy-only users); a residual with
# trainable parameters does (the second line printed: the check can fail).
_SIMULATE = (
    "import sys; import numpy as np; import sklearn_piesn.systems as s; import sklearn_piesn.datasets as d; "
    "s.FourTank().simulate(np.ones((50, 2)), [2.0] * 4); s.FourTank().residual(1.0); "
    "d.make_four_tank(n_train=60, n_val=0, n_colloc=10, n_test=10); "
    "print(sorted(k for k in sys.modules if k == 'torch' or k.startswith('torch.'))); "
    "s.FourTank().residual(1.0, estimate='a1'); print('torch' in sys.modules)"
)
# The top-level package registered as a bare namespace (its __init__ not
# run): what systems and datasets import themselves, whatever __init__ does.
_BARE_PARENT = (
    "import importlib.util, sys, types; spec = importlib.util.find_spec('sklearn_piesn'); "
    "parent = types.ModuleType('sklearn_piesn'); parent.__path__ = list(spec.submodule_search_locations); "
    "sys.modules['sklearn_piesn'] = parent; "
)


def _run(script):
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_systems_and_datasets_do_not_import_torch():
    assert _run(_BARE_PARENT + _SIMULATE) == ["[]", "True"]


def test_public_import_of_systems_does_not_import_torch():
    # the top-level package imports no torch either (it did once, via the estimators)
    assert _run("import sys, sklearn_piesn; print('torch' in sys.modules); " + _SIMULATE) == [
        "False", "[]", "True"]


@pytest.mark.parametrize("module", [_backend, _base, _van_der_pol, _four_tank, _esp, _trainable])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_params_repr_and_johansson():
    plant = FourTank.johansson()
    assert plant.a2 == plant.a4 == 0.057 and plant.a1 == plant.a3 == 0.071
    assert repr(plant) == "FourTank(a2=0.057, a4=0.057)"
    assert repr(VanDerPol()) == "VanDerPol()"
    assert VanDerPol(mu=2.0).get_params() == {"mu": 2.0}
    esp = ElectricSubmersiblePump(L2=1.2)
    assert esp.get_params()["L2"] == 1.2 and "L2=1.2" in repr(esp)
    assert esp.set_params(L2=1200.0) is esp and repr(esp) == "ElectricSubmersiblePump()"
    with pytest.raises(ValueError, match="Invalid parameter"):
        esp.set_params(L3=1.0)
    assert set(ElectricSubmersiblePump().get_params()) >= {
        "g", "C_c", "A1", "A2", "D1", "D2", "h1", "h2", "L1", "L2", "V1", "V2",
        "beta1", "beta2", "M", "rho", "p_r", "PI", "mu", "p_m", "f0",
    }
    assert ElectricSubmersiblePump().PI == 2.32e-9 and ElectricSubmersiblePump().L2 == 1200.0
    plant = ODEPlant(vdp_rhs, ("h1", "h2"), 1)
    assert "func=<function vdp_rhs" in repr(plant) and plant.state_names == ("h1", "h2")
    assert plant.input_names == ("u0",) and plant.state_units == ("-", "-")


def test_plants_are_scikit_learn_estimators():
    # get_params, set_params, repr and clone come from BaseEstimator, which
    # needs every constructor argument stored unchanged under its own name
    for plant in make_plants():
        assert isinstance(plant, BaseEstimator)
        for name in ("get_params", "set_params", "__repr__"):
            assert getattr(type(plant), name) is getattr(BaseEstimator, name), name
    names, units, bounds = ["h1", "h2"], {"h1": "m", "u": "V"}, {"u": (0.0, 2.0)}
    plant = ODEPlant(vdp_rhs, names, ("u",), units=units, bounds=bounds, default_dt=0.03)
    params = plant.get_params()
    assert params["states"] is names and params["units"] is units and params["bounds"] is bounds
    assert params["func"] is vdp_rhs and params["default_dt"] == 0.03
    # the resolved metadata live under other names than the parameters
    assert plant.state_names == ("h1", "h2") and plant.n_states == 2 and plant.n_inputs == 1
    assert plant.state_units == ("m", "-") and plant.input_units == ("V",)
    np.testing.assert_array_equal(plant.input_bounds, [[0.0], [2.0]])
    np.testing.assert_array_equal(plant.state_bounds, [[-np.inf, -np.inf], [np.inf, np.inf]])
    c = clone(plant)  # sklearn checks that every parameter round-trips unchanged
    assert c.get_params().keys() == params.keys() and c.state_units == plant.state_units
    assert plant.set_params(states=3, units=None).state_names == ("y0", "y1", "y2")
    assert plant.state_units == ("-",) * 3
    tank = clone(FourTank(a2=0.057))
    assert repr(tank) == "FourTank(a2=0.057)" and tank.state_bounds[1, 1] > FourTank().state_bounds[1, 1]


def test_bounds_in_the_wrong_layout_are_rejected():
    class OldLayout(VanDerPol):
        # (n, 2), the layout before the estimators' (lo, hi) convention
        state_bounds = np.array([[-3.0, 3.0], [-4.0, 4.0]])

    with pytest.raises(ValueError, match=r"OldLayout.state_bounds must be an array of shape \(2, 2\)"):
        OldLayout().simulate(np.zeros(10), [2.0, 2.0])


@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_pickle_clone_round_trip(plant):
    rng = np.random.default_rng(0)
    y, u = random_states(plant, (6,), rng, beyond=0.0)
    for obj in (plant, plant.residual(0.1, "rk4")):
        for copy_ in (pickle.loads(pickle.dumps(obj)), copy.deepcopy(obj)):
            assert type(copy_) is type(obj) and repr(copy_) == repr(obj)
    p2 = pickle.loads(pickle.dumps(plant))
    np.testing.assert_array_equal(p2.rhs(y, u), plant.rhs(y, u))
    r, r2 = plant.residual(0.1, "rk4"), pickle.loads(pickle.dumps(plant.residual(0.1, "rk4")))
    assert r2 == r and r2.dt == 0.1 and r2.scheme == "rk4"
    np.testing.assert_array_equal(r2(y, y, u), r(y, y, u))
    c = clone(plant)
    assert c is not plant and c.get_params().keys() == plant.get_params().keys()
    np.testing.assert_array_equal(c.rhs(y, u), plant.rhs(y, u))


def test_residual_attributes_and_validation():
    r = FourTank().residual(2.0, "trapezoidal")
    assert isinstance(r, StepResidual)
    assert (r.dt, r.scheme, r.n_states, r.n_inputs) == (2.0, "trapezoidal", 4, 2)
    assert repr(r) == "StepResidual(FourTank(), dt=2.0, scheme='trapezoidal')"
    for dt in (0, -1.0, np.nan, np.inf, "0.1", None, True):
        with pytest.raises(ValueError, match="dt"):
            StepResidual(VanDerPol(), dt)
    with pytest.raises(ValueError, match="scheme"):
        VanDerPol().residual(0.1, "midpoint")
    with pytest.raises(TypeError, match="Plant"):
        StepResidual(vdp_rhs, 0.1)
    with pytest.raises(ValueError, match="columns"):
        r(np.zeros((3, 4)), np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="u must have 2 columns"):
        r(np.zeros((3, 4)), np.zeros((3, 4)), np.zeros((3, 1)))


# ------------------------------------------------------------ reference values


def test_esp_steady_state_matches_reference():
    esp = ElectricSubmersiblePump()
    y = esp.steady_state(50.0, 0.5)
    np.testing.assert_allclose(y, ESP_REF, rtol=1e-3)
    alg = esp.algebraic(y, np.array([50.0, 0.5]))
    assert abs(float(alg.H) - 592.0) < 1.0
    np.testing.assert_allclose([alg.q_r, alg.q_c], [y[2], y[2]], rtol=1e-9)
    # rhs vanishes there, relative to each state's rate scale
    assert np.all(np.abs(esp.rhs(y, np.array([50.0, 0.5]))) < 1e-9 * span(esp))


@pytest.mark.parametrize("method", ["LSODA", "Radau", "euler"])
def test_esp_long_constant_simulation_converges(method):
    esp = ElectricSubmersiblePump()
    Y = esp.simulate(np.tile([50.0, 0.5], (6000, 1)), [70e5, 20e5, 0.01], 0.01, method=method)
    np.testing.assert_allclose(Y[-1], ESP_REF, rtol=1e-3)
    np.testing.assert_allclose(Y[-1], esp.steady_state(50.0, 0.5), rtol=1e-6)


def test_esp_steady_states_span_reference_box():
    esp = ElectricSubmersiblePump()
    Y = np.array([esp.steady_state(f, z) for f in np.linspace(35, 65, 7) for z in np.linspace(0.1, 1, 7)])
    np.testing.assert_allclose([Y[:, 2].min(), Y[:, 2].max()], [3.3e-3, 1.49e-2], rtol=0.02)
    np.testing.assert_allclose([Y[:, 0].min(), Y[:, 0].max()], [62e5, 112e5], rtol=0.02)
    np.testing.assert_allclose([Y[:, 1].min(), Y[:, 1].max()], [21e5, 106e5], rtol=0.03)
    lo, hi = esp.state_bounds
    assert np.all((Y >= lo) & (Y <= hi))


def four_tank_closed_form(p, V1, V2):
    """Steady levels from flow balances: each outflow equals its tank's inflow."""
    c = np.sqrt(2 * p.g)
    h3 = ((1 - p.gamma2) * p.k2 * V2 / (p.a3 * c)) ** 2
    h4 = ((1 - p.gamma1) * p.k1 * V1 / (p.a4 * c)) ** 2
    h1 = ((p.gamma1 * p.k1 * V1 + p.a3 * c * np.sqrt(h3)) / (p.a1 * c)) ** 2
    h2 = ((p.gamma2 * p.k2 * V2 + p.a4 * c * np.sqrt(h4)) / (p.a2 * c)) ** 2
    return np.array([h1, h2, h3, h4])


@pytest.mark.parametrize("plant", [FourTank(), FourTank.johansson()], ids=["default", "johansson"])
def test_four_tank_steady_state_closed_form(plant):
    for V in [(3.0, 3.0), (1.0, 4.5), (5.0, 0.5)]:
        h = four_tank_closed_form(plant, *V)
        np.testing.assert_allclose(plant.steady_state(*V), h, rtol=1e-12)
        assert np.all(np.abs(plant.rhs(h, np.array(V))) < 1e-10)
    Y = plant.simulate(np.full((4000, 2), 3.0), [2.0, 2.0, 2.0, 2.0], 1.0)
    np.testing.assert_allclose(Y[-1], four_tank_closed_form(plant, 3.0, 3.0), rtol=1e-4)


def test_four_tank_levels_with_5V():
    # plants.md: with 5 V inputs h1, h2 reach about 34-36 cm (Johansson's outlets)
    h = FourTank.johansson().steady_state(5.0, 5.0)
    assert 33 < h[0] < 37 and 33 < h[1] < 37
    assert 33 < FourTank().steady_state(5.0, 5.0)[0] < 35


@pytest.mark.parametrize("method", ["euler", "rk4", "LSODA", "Radau"])
def test_four_tank_levels_never_negative(method):
    plant = FourTank()
    # pumps off: every tank drains; explicit Euler would overshoot below 0
    Y = plant.simulate(np.zeros((1500, 2)), [2.0, 1.0, 0.5, 0.01], 1.0, method=method)
    assert Y.min() >= 0.0
    assert Y[-1].max() < 1e-3
    U = aprbs(3000, 0.0, 5.0, 100, 200, n_inputs=2, random_state=1)
    assert plant.simulate(U, [2.0, 2.0, 2.0, 2.0], 1.0, method=method).min() >= 0.0


@pytest.mark.parametrize("components", [
    [np.arange(6.0).reshape(2, 3), -np.arange(6.0).reshape(2, 3)],   # same shapes
    [np.arange(6.0).reshape(2, 3), np.arange(3.0), 2.5],             # broadcast
    [np.arange(3), np.arange(3.0) / 3],                               # int and float
    [np.float64(1.5), 2.0],                                           # scalars
])
def test_numpy_stack_is_np_stack_of_the_broadcast_components(components):
    # the namespace fills the stacked array column by column, not with
    # np.stack: same values and dtype, to the bit
    expected = np.stack(np.broadcast_arrays(*map(np.asarray, components)), axis=-1)
    got = namespace(np.zeros(1)).stack(components)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    assert np.array_equal(got, expected)


def test_namespace_of_float_arrays_is_numpy_and_of_a_tensor_is_torch():
    # the float-array shortcut must not hide a tensor or an object array
    # among the arguments
    x = np.zeros((2, 2))
    assert namespace(x, x).name == "numpy"
    assert namespace(x, torch.zeros(2)).name == "torch"
    assert namespace(np.arange(3), x).name == "numpy"


def test_casadi_functions_on_a_bare_casadi_value_raise_no_numpy_warning():
    # a one-state plant's y[..., 0] is a bare CasADi value, which numpy's
    # ufunc machinery hands to casadi's __array_ufunc__ (a FutureWarning in
    # casadi 3.8); the namespace calls the CasADi function on it directly
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    y = np.array([x, x + 1.0], dtype=object)
    xp = namespace(y)
    assert xp.name == "casadi"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("sqrt", "exp", "log", "sin", "cos", "tanh", "abs", "relu"):
            f = getattr(xp, name)
            bare, each = f(x), f(y)
            fn = ca.Function("f", [x], [bare, each[1]])
            assert float(fn(0.3)[0]) == pytest.approx(float(ca.Function(
                "g", [x], [getattr(ca, {"abs": "fabs"}.get(name, name))(x)
                           if name != "relu" else ca.fmax(x, 0.0)])(0.3)))
            assert float(fn(0.3)[1]) == pytest.approx(float(fn(1.3)[0]))


def test_four_tank_guard_shared_by_simulation_and_residual():
    plant = FourTank()
    # negative levels: no outflow, exactly as an empty tank
    y = np.array([[-1.0, -1e-9, 0.0, -30.0]])
    u = np.array([[2.0, 3.0]])
    np.testing.assert_array_equal(plant.rhs(y, u), plant.rhs(np.zeros_like(y), u))
    # the residual uses the same rhs as the simulator: at steps where the
    # level was not clipped the Euler residual is 0, at clipped steps it is
    # exactly the clipped amount (the negative overshoot of the Euler step)
    U = np.zeros((300, 2))
    U[:, 1] = 0.02
    Y = plant.simulate(U, [2.0, 2.0, 0.3, 0.3], 1.0, method="euler")
    r = plant.residual(1.0)(Y[1:], Y[:-1], U[:-1])
    unclipped = Y[:-1] + 1.0 * plant.rhs(Y[:-1], U[:-1])
    clipped = unclipped < 0
    assert clipped.any()
    np.testing.assert_array_equal(r[~clipped], 0.0)
    np.testing.assert_allclose(r[clipped], -unclipped[clipped], rtol=1e-12)


def test_every_forward_solve_of_the_physics_reproduces_the_simulator_where_a_tank_empties():
    # The simulator clips an emptying tank at 0 (FourTank.project).  The
    # forward solves of the physics (the physics alone, the hybrid's physics
    # step) take the same projected step (Plant.advance), so the "exact"
    # physics reproduces its own simulator's data exactly; before, they
    # solved the unprojected residual and drifted by the clipped amount.
    from sklearn_piesn._rollout import solve_forward
    from sklearn_piesn.physics._step import PhysicsStep

    plant = FourTank()
    U = np.zeros((300, 2))
    U[:, 1] = 0.02
    scale = np.ones(4)
    for scheme in ("euler", "rk4"):
        Y = plant.simulate(U, [2.0, 2.0, 0.3, 0.3], 1.0, method=scheme)
        unclipped = Y[:-1] + plant.rhs(Y[:-1], U[:-1])
        assert scheme == "rk4" or (unclipped < 0).any()
        assert (Y == 0).any()
        for residual in (plant.residual(1.0, scheme),
                         plant.residual(1.0, scheme, estimate=("a1",))):
            # (the trainable residual's a1 passes through its logistic map)
            X = solve_forward(residual, Y[0], U[:-1], scale)
            np.testing.assert_allclose(X, Y[1:], rtol=1e-12, atol=1e-14)
            step = PhysicsStep.of(residual, Y[0], U[0], scale)
            np.testing.assert_allclose(step(Y[:-1], U[:-1]), Y[1:], rtol=1e-12, atol=1e-14)
    # the same projection on torch tensors and CasADi symbols, for the exports
    import casadi as ca

    from sklearn_piesn._backend import symbolic

    y = np.array([0.05, 0.0, 3.0, 0.01])
    u = np.zeros(2)
    ref = plant.advance(y, u, 5.0)
    assert ref.min() == 0.0 and plant.step(y, u, 5.0).min() < 0
    t = plant.advance(torch.as_tensor(y), torch.as_tensor(u), 5.0)
    np.testing.assert_allclose(t.numpy(), ref, rtol=1e-12, atol=1e-15)
    s = ca.SX.sym("s", 4)
    sym = np.asarray(plant.advance(symbolic(s), np.zeros(2), 5.0)).reshape(-1).tolist()
    f = ca.Function("f", [s], [ca.vertcat(*sym)])
    np.testing.assert_allclose(np.asarray(f(y)).ravel(), ref, rtol=1e-12, atol=1e-15)


def test_van_der_pol_limit_cycle_amplitude():
    plant = VanDerPol()
    U = np.zeros(4000)
    Y = plant.simulate(U, [2.0, 2.0], 0.05, method="euler")
    assert 1.95 < np.abs(Y[2000:, 0]).max() < 2.15  # Euler at dt = 0.05 inflates it slightly
    Y = plant.simulate(U, [2.0, 2.0], 0.05, method="LSODA")
    np.testing.assert_allclose(np.abs(Y[2000:, 0]).max(), 2.0086, atol=5e-3)


@pytest.mark.parametrize("u", [1.2, 1.5, 2.0])
@pytest.mark.parametrize("method", ["euler", "LSODA"])
def test_van_der_pol_constant_input_decays_to_equilibrium(u, method):
    plant = VanDerPol()
    Y = plant.simulate(np.full(6000, u), [2.0, 2.0], 0.03, method=method)
    np.testing.assert_allclose(Y[-1], [u, 0.0], atol=1e-4)
    np.testing.assert_array_equal(plant.steady_state(u), [u, 0.0])


# ------------------------------------------------------ simulate conventions


@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_simulate_time_convention(plant):
    U = aprbs_input(plant, 50, 5, 10)
    y0 = np.asarray(typical_y0(plant), float)
    dt = plant.default_dt or 0.03
    Y = plant.simulate(U, y0, dt, method="euler")
    assert Y.shape == (50, plant.n_states)
    np.testing.assert_array_equal(Y[0], y0)
    np.testing.assert_allclose(Y[1], y0 + dt * plant.rhs(y0, U[0]), rtol=1e-15)
    # the last input row never acts
    U2 = U.copy()
    U2[-1] = U2[0] + 0.1
    for method in ("euler", "rk4", "LSODA"):
        np.testing.assert_array_equal(plant.simulate(U2, y0, dt, method), plant.simulate(U, y0, dt, method))
    assert plant.simulate(U[:1], y0, dt, method="Radau").shape == (1, plant.n_states)


def test_scipy_methods_agree_on_piecewise_input():
    esp = ElectricSubmersiblePump()
    U = aprbs(2000, [35.0, 0.1], [65.0, 1.0], 200, 400, random_state=3)
    y0 = [70e5, 20e5, 0.01]
    Y = {m: esp.simulate(U, y0, 0.01, method=m) for m in ("Radau", "BDF", "LSODA", "rk4")}
    for m, tol in (("BDF", 1e-6), ("LSODA", 1e-6), ("rk4", 1e-5)):
        assert np.max(np.abs(Y[m] - Y["Radau"]) / span(esp)) < tol, m
    # Euler at dt = 0.01 is first order: close, but visibly less accurate
    assert np.max(np.abs(esp.simulate(U, y0, 0.01, "euler") - Y["Radau"]) / span(esp)) < 2e-2
    # default method is the accurate one
    np.testing.assert_array_equal(esp.simulate(U, y0), Y[esp.default_method])


def test_simulate_accepts_1d_input_and_default_dt():
    plant = VanDerPol()
    Y1 = plant.simulate(np.ones(20), [2, 2])
    Y2 = plant.simulate(np.ones((20, 1)), np.array([[2.0, 2.0]]), dt=plant.default_dt, method="euler")
    np.testing.assert_array_equal(Y1, Y2)


# ---------------------------------------------------------------- residuals


@pytest.mark.parametrize("scheme", ["euler", "rk4"])
@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_residual_of_own_scheme_simulation_is_zero(plant, scheme):
    U = aprbs_input(plant, 600, 50, 100, seed=2)
    dt = plant.default_dt or 0.03
    Y = plant.simulate(U, typical_y0(plant), dt, method=scheme)
    if isinstance(plant, FourTank):
        assert Y.min() > 0  # no level clipped in this trajectory (see the guard test)
    for to in (np.asarray, torch.from_numpy):
        r = plant.residual(dt, scheme)(to(Y[1:]), to(Y[:-1]), to(U[:-1]))
        r = np.asarray(r)
        assert r.shape == (599, plant.n_states)
        # rounding of the update y + dt * f: a few ulps of the state
        assert np.all(np.abs(r) <= 1e-13 * np.maximum(np.abs(Y[1:]), span(plant))), scheme


def order_case(plant):
    """A smooth constant-input segment (away from guards and kinks), coarse dt."""
    name = type(plant).__name__
    if name == "ElectricSubmersiblePump":
        return plant.steady_state(45.0, 0.4), [55.0, 0.6], 0.05
    if name == "FourTank":
        return [2.0, 2.0, 2.0, 2.0], [3.0, 3.0], 1.0
    return [2.0, 2.0], [0.5], 0.025


@pytest.mark.parametrize("scheme, order", [("euler", 1), ("trapezoidal", 2), ("rk4", 4)])
@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_residual_converges_at_scheme_order(plant, scheme, order):
    y0, u, dt = order_case(plant)
    n = 40
    U = np.tile(u, (4 * n + 1, 1))
    Y = plant.simulate(U, y0, dt, method="DOP853", rtol=1e-13)
    defects = []
    for k in (4, 2, 1):  # step 4 dt, 2 dt, dt over the same time window
        Yk, Uk = Y[::k], U[::k]
        r = plant.residual(k * dt, scheme)(Yk[1:], Yk[:-1], Uk[:-1])
        # residual / dt is the scheme's defect, O(dt^order)
        defects.append(np.sqrt(np.mean((r / span(plant)) ** 2)) / (k * dt))
    observed = np.log2(np.array(defects[:-1]) / np.array(defects[1:]))
    np.testing.assert_allclose(observed, order, atol=0.15)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_residual_rows_independent_and_torch_dtype(plant, scheme):
    rng = np.random.default_rng(1)
    y, u = random_states(plant, (8,), rng, beyond=0.0)
    y_next = y * (1 + 1e-3 * rng.standard_normal(y.shape))
    res = plant.residual(0.1, scheme)
    r0 = res(y_next, y, u)
    y_next2, y2, u2 = y_next.copy(), y.copy(), u.copy()
    y_next2[3] *= 1.01
    y2[3] *= 0.99
    u2[3] *= 1.02
    r1 = res(y_next2, y2, u2)
    changed = np.any(r1 != r0, axis=1)
    assert changed[3] and not changed[np.arange(8) != 3].any()
    rt = res(torch.tensor(y_next), torch.tensor(y), torch.tensor(u))
    assert isinstance(rt, torch.Tensor) and rt.dtype == torch.float64
    np.testing.assert_allclose(rt.numpy(), r0, rtol=1e-10, atol=1e-12 * span(plant).max())
    r32 = res(torch.tensor(y_next, dtype=torch.float32), torch.tensor(y, dtype=torch.float32), u)
    assert r32.dtype == torch.float32


# -------------------------------------------------------- numpy/torch, grads


@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_numpy_and_torch_rhs_agree(plant):
    rng = np.random.default_rng(2)
    y, u = random_states(plant, (5, 7), rng)
    f_np = plant.rhs(y, u)
    f_t = plant.rhs(torch.tensor(y), torch.tensor(u))
    assert isinstance(f_np, np.ndarray) and f_np.shape == (5, 7, plant.n_states)
    assert isinstance(f_t, torch.Tensor) and f_t.dtype == torch.float64
    scale = np.max(np.abs(f_np), axis=(0, 1)) + 1e-300
    np.testing.assert_allclose(f_t.numpy() / scale, f_np / scale, rtol=0, atol=1e-13)
    # a single state with a batch of inputs broadcasts
    assert plant.rhs(y[0, 0], u[0]).shape == (7, plant.n_states)


def test_esp_algebraic_numpy_torch_agree():
    esp = ElectricSubmersiblePump()
    rng = np.random.default_rng(3)
    y, u = random_states(esp, (10,), rng)
    a_np = esp.algebraic(y, u)
    a_t = esp.algebraic(torch.tensor(y), torch.tensor(u))
    assert set(a_np) == {"q_r", "q_c", "F1", "F2", "H"}
    for key in a_np:
        np.testing.assert_allclose(a_t[key].numpy(), a_np[key], rtol=1e-12, atol=1e-300)


def edge_states(plant):
    """States at and beyond every guard: negative and zero levels, p_wh = p_m, q <= 0, f = 0."""
    name = type(plant).__name__
    if name == "FourTank":
        y = [[0.0, -1.0, 1e-30, -1e-30], [-40.0, 0.0, 0.0, 5.0], [35.0, 20.0, 4.0, 2.0]]
        u = [[0.0, 0.0], [-1.0, 5.0], [5.0, 5.0]]
    elif name == "ElectricSubmersiblePump":
        y = [[8e6, 2e6, 0.0], [8e6, 1e6, -0.01], [2e7, 1e5, 1e-30], [-1e6, 3e7, 0.05], [8.3e6, 3e6, 0.01]]
        u = [[0.0, 0.0], [50.0, 0.5], [-10.0, -1.0], [65.0, 1.0], [35.0, 0.1]]
    else:
        y = [[0.0, 0.0], [-5.0, 5.0], [2.0, 2.0]]
        u = [[0.0], [3.0], [-2.0]]
    return np.array(y, float), np.array(u, float)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_gradients_finite_for_any_finite_input(plant, dtype):
    rng = np.random.default_rng(4)
    y, u = random_states(plant, (64,), rng, beyond=1.0)
    ye, ue = edge_states(plant)
    y, u = np.vstack([y, ye]), np.vstack([u, ue])
    yt = torch.tensor(y, dtype=dtype, requires_grad=True)
    ut = torch.tensor(u, dtype=dtype, requires_grad=True)
    f = plant.rhs(yt, ut)
    assert torch.isfinite(f).all()
    (f / torch.tensor(span(plant), dtype=dtype)).sum().backward()
    assert torch.isfinite(yt.grad).all() and torch.isfinite(ut.grad).all()
    for scheme in SCHEMES:
        y_next = yt.detach().clone().requires_grad_(True)
        y_prev = yt.detach().clone().requires_grad_(True)
        r = plant.residual(0.5 * (plant.default_dt or 0.03), scheme)(y_next, y_prev, ut.detach())
        (r / torch.tensor(span(plant), dtype=dtype)).pow(2).mean().backward()
        assert torch.isfinite(y_next.grad).all() and torch.isfinite(y_prev.grad).all(), scheme


def test_guards_are_accurate_away_from_the_singularity():
    ft = FourTank()
    h = np.array([[1e-3, 0.5, 4.0, 30.0]])
    c = np.sqrt(2 * ft.g)
    exact_out = np.array([ft.a1, ft.a2, ft.a3, ft.a4]) * c * np.sqrt(h[0])
    f = ft.rhs(h, np.zeros((1, 2)))[0]
    expected = np.array([
        (-exact_out[0] + exact_out[2]) / ft.A1, (-exact_out[1] + exact_out[3]) / ft.A2,
        -exact_out[2] / ft.A3, -exact_out[3] / ft.A4,
    ])
    # relative error of the guard is (1e-6 cm / h)^2 / 4: 2.5e-7 at 10 micrometres
    np.testing.assert_allclose(f, expected, rtol=1e-6)
    np.testing.assert_allclose(f[1:], expected[1:], rtol=1e-12)
    esp = ElectricSubmersiblePump()
    y, u = np.array([9e6, 3e6, 0.01]), np.array([50.0, 0.5])
    a = esp.algebraic(y, u)
    np.testing.assert_allclose(a.q_c, esp.C_c * 0.5 * np.sqrt(3e6 - esp.p_m), rtol=1e-12)
    F1 = 0.158 * esp.rho * esp.L1 * 0.01**2 / (esp.D1 * esp.A1**2) * (esp.mu / (esp.rho * esp.D1 * 0.01)) ** 0.25
    np.testing.assert_allclose(a.F1, F1, rtol=1e-12)
    q0 = 0.01 / (2.7944 * 0.025**4 - 6.8104 * 0.025**3 + 6.0032 * 0.025**2 - 2.6266 * 0.025 + 1) * (60 / 50)
    H = (1 - 0.03 * 0.025) * (959.70 + 7495.9 * q0 - 1.2454e6 * q0**2) * (50 / 60) ** 2
    np.testing.assert_allclose(a.H, H, rtol=1e-12)
    # reverse flow: friction opposes it, backflow through the choke below p_m
    a = esp.algebraic(np.array([9e6, 1.5e6, -0.01]), u)
    assert a.F1 < 0 and a.F2 < 0 and a.q_c < 0


# --------------------------------------------------------------- bad input


@pytest.mark.parametrize("plant", make_plants(), ids=PLANT_IDS)
def test_simulate_rejects_bad_input(plant):
    y0 = typical_y0(plant)
    U = aprbs_input(plant, 20, 5, 10)
    with pytest.raises(ValueError, match="U must be a 2-D array"):
        plant.simulate(np.zeros((20, plant.n_inputs + 1)), y0, 0.1)
    with pytest.raises(ValueError, match="U must be a 2-D array"):
        plant.simulate(np.zeros((20, plant.n_inputs, 1)), y0, 0.1)
    if plant.n_inputs > 1:
        with pytest.raises(ValueError, match="U must be a 2-D array"):
            plant.simulate(np.zeros(20), y0, 0.1)
    with pytest.raises(ValueError, match="at least one row"):
        plant.simulate(np.zeros((0, plant.n_inputs)), y0, 0.1)
    bad_U = U.copy()
    bad_U[7, 0] = np.nan
    with pytest.raises(ValueError, match="U must be finite; row 7"):
        plant.simulate(bad_U, y0, 0.1)
    for dt in (0.0, -0.1, np.nan, np.inf, "0.1", [0.1]):
        with pytest.raises(ValueError, match="dt"):
            plant.simulate(U, y0, dt)
    with pytest.raises(ValueError, match="y0 must have"):
        plant.simulate(U, list(y0) + [1.0], 0.1)
    with pytest.raises(ValueError, match="y0 must be finite"):
        plant.simulate(U, [np.nan] + list(y0[1:]), 0.1)
    with pytest.raises(ValueError, match="method must be one of"):
        plant.simulate(U, y0, 0.1, method="heun")


def test_divergence_raises_with_step():
    with pytest.raises(RuntimeError, match=r"left the valid domain at step \d+.*smaller dt"):
        VanDerPol().simulate(np.zeros(200), [50.0, 50.0], 0.05, method="euler")
    # explicit Euler far beyond its stability limit (time constants ~1 s)
    with pytest.raises(RuntimeError, match="left the valid domain at step"):
        ElectricSubmersiblePump().simulate(np.tile([50.0, 0.5], (300, 1)), [70e5, 20e5, 0.01], 5.0, method="euler")


@pytest.mark.parametrize(
    "kwargs, attribute, match",
    [
        (dict(states=-1), "state_names", "states must be a non-negative count"),
        (dict(states=("a", "a")), "state_names", "states must hold distinct names"),
        (dict(inputs=[1.0]), "input_names", "inputs must hold non-empty strings"),
        (dict(inputs=None), "input_names", "inputs must be a count or a sequence"),
        (dict(units=("cm", "cm")), "state_units", "units must be a dict"),
        (dict(units={"h": "cm"}), "state_units", r"units has unknown names \['h'\]"),
        (dict(states=("u0", "y1"), bounds={"u0": (0, 1)}), "state_bounds", "distinct names"),
        (dict(bounds={"y0": 1.0}), "state_bounds", r"bounds\['y0'\] must be a pair"),
        (dict(bounds={"u0": (2.0, 1.0)}), "input_bounds", "low <= high"),
    ],
)
def test_ode_plant_validation(kwargs, attribute, match):
    plant = ODEPlant(**{"func": vdp_rhs, "states": 2, "inputs": 1, **kwargs})  # stored as given
    with pytest.raises(ValueError, match=match):
        getattr(plant, attribute)  # checked when used


def test_ode_plant_names():
    plant = ODEPlant(vdp_rhs, "x", ["u0", "v"])
    assert plant.state_names == ("x",) and plant.n_states == 1 and plant.n_inputs == 2
    # names may repeat across states and inputs as long as nothing is keyed by name
    plant = ODEPlant(vdp_rhs, ("u0", "y1"), 1)
    assert plant.state_names == ("u0", "y1") and plant.input_names == ("u0",)
    assert plant.input_bounds.shape == (2, 1)


def test_ode_plant_simulates_like_the_built_in_plant():
    plant = ODEPlant(vdp_rhs, 2, 1, default_dt=0.03)
    U = aprbs(300, 0, 2, 50, 80, random_state=0)
    np.testing.assert_allclose(plant.simulate(U, [2, 2]), VanDerPol().simulate(U, [2, 2], 0.03), rtol=1e-14)


def test_steady_state_validation():
    with pytest.raises(ValueError, match="f > 0 and z > 0"):
        ElectricSubmersiblePump().steady_state(0.0, 0.5)
    with pytest.raises(ValueError, match="non-negative"):
        FourTank().steady_state(-1.0, 2.0)


# ------------------------------------------------- trainable physical parameters

BUILT_IN = [VanDerPol(), FourTank(), ElectricSubmersiblePump()]
BUILT_IN_IDS = ["vdp", "four_tank", "esp"]
# every parameter of every built-in plant is estimated; the valve splits,
# fractions in (0, 1), through the bounded transform
SPLIT_BOUNDS = {"gamma1": (0.0, 1.0), "gamma2": (0.0, 1.0)}


def estimated_residual(plant, scheme="rk4", dt=None):
    names = tuple(plant.get_params())
    bounds = {k: v for k, v in SPLIT_BOUNDS.items() if k in names}
    return plant.residual(dt or 0.5 * plant.default_dt, scheme, estimate=names, bounds=bounds)


def transition_data(plant, n=32, seed=5):
    rng = np.random.default_rng(seed)
    y, u = random_states(plant, (n,), rng, beyond=0.0)
    y_next = y + 1e-3 * span(plant) * rng.standard_normal(y.shape)
    return y_next, y, u


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("plant", BUILT_IN, ids=BUILT_IN_IDS)
def test_trainable_residual_at_initial_values_is_the_step_residual(plant, scheme):
    res = estimated_residual(plant, scheme)
    assert isinstance(res, PlantResidual) and isinstance(res, torch.nn.Module)
    assert res.estimate == tuple(plant.get_params()) and len(list(res.parameters())) == len(res.estimate)
    assert (res.plant, res.dt, res.scheme, res.n_states, res.n_inputs) == (
        plant, 0.5 * plant.default_dt, scheme, plant.n_states, plant.n_inputs)
    y_next, y, u = transition_data(plant)
    expected = plant.residual(res.dt, scheme)(y_next, y, u)
    got = res(*(torch.tensor(a) for a in (y_next, y, u)))
    assert got.dtype == torch.float64 and got.requires_grad
    np.testing.assert_allclose(got.detach().numpy() / span(plant), expected / span(plant), rtol=0, atol=1e-12)
    # numpy inputs are converted to the parameters' dtype
    np.testing.assert_array_equal(res(y_next, y, u).detach().numpy(), got.detach().numpy())
    # the plant given is left with its float parameters
    assert all(type(v) is float for v in plant.get_params().values())


@pytest.mark.parametrize("plant", BUILT_IN, ids=BUILT_IN_IDS)
def test_trainable_residual_gradients_match_finite_differences(plant):
    res = estimated_residual(plant, "rk4")
    y_next, y, u = (torch.tensor(a) for a in transition_data(plant, n=16))
    weights = torch.tensor(np.random.default_rng(6).standard_normal((16, plant.n_states)) / span(plant))

    def loss():
        return (res(y_next, y, u) * weights).sum()

    loss().backward()
    h = 1e-6
    for name, z in res.unconstrained.items():
        with torch.no_grad():
            z += h
            up = float(loss())
            z -= 2 * h
            down = float(loss())
            z += h
        fd = (up - down) / (2 * h)
        scale = max(abs(fd), 1e-6 * max(abs(up), 1e-300))
        assert abs(float(z.grad) - fd) <= 1e-5 * scale, (name, float(z.grad), fd)
    assert any(float(z.grad) != 0 for z in res.unconstrained.values())


@pytest.mark.parametrize("plant", BUILT_IN, ids=BUILT_IN_IDS)
def test_trainable_residual_to_plant_uses_the_estimated_physics(plant):
    res = estimated_residual(plant, "euler")
    back = res.to_plant()
    assert type(back) is type(plant) and back is not plant
    for name, value in plant.get_params().items():
        assert back.get_params()[name] == pytest.approx(value, rel=1e-14), name
    # move every parameter; the numpy residual of to_plant() is the module's
    with torch.no_grad():
        for z in res.unconstrained.values():
            z += 0.1
    moved = res.to_plant()
    assert all(abs(moved.get_params()[k] / v - 1) > 1e-3 for k, v in plant.get_params().items())
    assert moved.get_params() == pytest.approx(res.parameter_values(), rel=0)
    y_next, y, u = transition_data(plant)
    np.testing.assert_allclose(
        res(y_next, y, u).detach().numpy() / span(plant),
        moved.residual(res.dt)(y_next, y, u) / span(plant), rtol=0, atol=1e-12,
    )
    physical = res.physical_parameters()
    assert set(physical) == set(res.estimate) and all(t.ndim == 0 and t.requires_grad for t in physical.values())


def test_trainable_parameters_stay_within_bounds():
    res = FourTank().residual(1.0, estimate=("a1", "gamma1", "gamma2", "k1"),
                              bounds={"gamma1": (0.0, 1.0), "gamma2": (0.5, 0.9), "k1": (-np.inf, np.inf)})
    assert res.bounds == {"a1": (0.0, np.inf), "gamma1": (0.0, 1.0), "gamma2": (0.5, 0.9), "k1": (-np.inf, np.inf)}
    assert res.parameter_values() == pytest.approx({"a1": 0.071, "gamma1": 0.7, "gamma2": 0.6, "k1": 3.33}, rel=1e-14)
    for raw in (-1e3, -30.0, -1.0, 0.0, 2.5, 30.0, 1e3):
        with torch.no_grad():
            for z in res.unconstrained.values():
                z.fill_(raw)
        v = res.parameter_values()
        assert 0.0 <= v["gamma1"] <= 1.0 and 0.5 <= v["gamma2"] <= 0.9
        # the shooting's float map of the same coordinates: the same plant
        at = res.plant_at({n: raw for n in res.estimate})
        assert {n: getattr(at, n) for n in v} == pytest.approx(v, rel=1e-14, abs=1e-300)
        assert v["k1"] == raw  # unconstrained: the coordinate is the value
        if abs(raw) <= 30:
            assert v["a1"] > 0 and 0.0 < v["gamma1"] < 1.0
    # half-bounded: lo + exp(z) and hi - exp(z)
    res = VanDerPol(mu=-0.5).residual(0.03, estimate="mu", bounds={"mu": (-1.0, np.inf)})
    with torch.no_grad():
        res.unconstrained["mu"].fill_(-5.0)
    assert -1.0 < res.parameter_values()["mu"] < -0.99
    res = VanDerPol(mu=-0.5).residual(0.03, estimate="mu", bounds={"mu": (-np.inf, 0.0)})
    assert res.parameter_values()["mu"] == pytest.approx(-0.5, rel=1e-15)


@pytest.mark.parametrize(
    "plant, kwargs, match",
    [
        (FourTank(), dict(estimate=("a5",)),
         r"'a5' is not a parameter of FourTank; its real-valued parameters are \['A1', "),
        # ODEPlant's equations are a function: say how to give them a parameter
        (ODEPlant(vdp_rhs, 2, 1), dict(estimate=("mu",)), r"subclass sklearn_piesn.systems.Plant"),
        (FourTank(), dict(estimate=("a1", "a1")), "each parameter once"),
        (FourTank(), dict(estimate=(1,)), "1 is not a parameter"),
        (ODEPlant(vdp_rhs, 2, 1), dict(estimate=("func",)), "parameter 'func' of ODEPlant is not a real number"),
        (ODEPlant(vdp_rhs, 2, 1), dict(estimate=("default_method",)), "'default_method' .* not a real number"),
        (VanDerPol(mu=0.0), dict(estimate=("mu",)), r"'mu' = 0.0 is not positive.*bounds=\{'mu'"),
        (VanDerPol(mu=np.nan), dict(estimate=("mu",)), "'mu' must be finite"),
        (FourTank(), dict(estimate=("gamma1",), bounds={"gamma1": (0.8, 1.0)}), r"bounds\['gamma1'\].*initial value"),
        (FourTank(), dict(estimate=("gamma1",), bounds={"gamma1": (0.0, 0.7)}), "strictly inside"),
        (FourTank(), dict(estimate=("gamma1",), bounds={"gamma1": (1.0, 0.0)}), "lo < hi"),
        (FourTank(), dict(estimate=("gamma1",), bounds={"gamma1": 0.5}), "must be a pair"),
        (FourTank(), dict(estimate=("a1",), bounds={"gamma1": (0.0, 1.0)}), r"not estimated: \['gamma1'\]"),
        (FourTank(), dict(estimate=(), bounds={"gamma1": (0.0, 1.0)}), "estimate names no parameter"),
        (FourTank(), dict(estimate=("a1",), scheme="midpoint"), "scheme"),
    ],
)
def test_trainable_residual_rejects_bad_requests(plant, kwargs, match):
    with pytest.raises(ValueError, match=match):
        plant.residual(1.0, **kwargs)


def test_residual_without_estimate_is_the_plain_step_residual():
    for estimate in (None, (), []):
        r = FourTank().residual(1.0, estimate=estimate)
        assert type(r) is StepResidual
    with pytest.raises(TypeError, match="Plant"):
        PlantResidual(vdp_rhs, 0.1, estimate=("mu",))


def test_trainable_residual_copies_pickles_and_freezes():
    res = FourTank().residual(1.0, "trapezoidal", estimate=("a2", "a4", "gamma1"), bounds={"gamma1": (0, 1)})
    with torch.no_grad():
        res.unconstrained["a2"] += 0.2
    y_next, y, u = (torch.tensor(a) for a in transition_data(FourTank()))
    expected = res(y_next, y, u).detach()
    for other in (copy.deepcopy(res), pickle.loads(pickle.dumps(res))):
        assert type(other) is PlantResidual and other.estimate == res.estimate and other.bounds == res.bounds
        assert other.parameter_values() == res.parameter_values()
        torch.testing.assert_close(other(y_next, y, u), expected, rtol=0, atol=0)
        with torch.no_grad():
            other.unconstrained["a4"] += 1.0
        assert other.parameter_values()["a4"] != res.parameter_values()["a4"]
    assert "estimated: a2=0.0867" in repr(res) and repr(res).startswith("PlantResidual(\n  FourTank(), dt=1.0")
    # a frozen parameter gets no gradient and keeps its value through an optimizer step
    res.unconstrained["a4"].requires_grad_(False)
    opt = torch.optim.SGD([p for p in res.parameters() if p.requires_grad], lr=1e-3)
    before = res.parameter_values()
    res(y_next, y, u).pow(2).sum().backward()
    opt.step()
    after = res.parameter_values()
    assert res.unconstrained["a4"].grad is None and after["a4"] == before["a4"]
    assert after["a2"] != before["a2"] and after["gamma1"] != before["gamma1"]


def test_trainable_residual_float32_and_devices():
    plant = ElectricSubmersiblePump()
    res = plant.residual(0.01, estimate=("PI", "mu", "c2"))
    y_next, y, u = transition_data(plant)
    r64 = res(y_next, y, u).detach().numpy()
    res32 = copy.deepcopy(res).to(torch.float32)
    assert all(p.dtype == torch.float32 for p in res32.parameters())
    r32 = res32(*(torch.tensor(a, dtype=torch.float32) for a in (y_next, y, u)))
    assert r32.dtype == torch.float32
    # float32 evaluation of y_next - (y + dt f): rounding of the states' size
    assert np.all(np.abs(r32.detach().numpy() - r64) <= 1e-6 * np.abs(y).max(axis=0))
    # float32 data with float64 parameters stay float32 (0-d parameters do not promote)
    assert res(*(torch.tensor(a, dtype=torch.float32) for a in (y_next, y, u))).dtype == torch.float32
    devices = ["meta"] + (["cuda"] if torch.cuda.is_available() else [])
    for device in devices:
        moved = copy.deepcopy(res).to(device)
        assert all(p.device.type == device for p in moved.parameters())
        out = moved(*(torch.tensor(a, device=device) for a in (y_next, y, u)))
        assert out.device.type == device and out.shape == (32, 3)
        if device != "meta":
            np.testing.assert_allclose(out.detach().cpu().numpy(), r64, rtol=1e-12, atol=1e-12 * span(plant))


def test_trainable_residual_for_a_user_subclass():
    class Pendulum(Plant):
        state_names, input_names = ("theta", "omega"), ("torque",)
        state_bounds = np.array([[-np.pi, -10.0], [np.pi, 10.0]])
        input_bounds = np.array([[-1.0], [1.0]])

        def __init__(self, damping=0.1, length=1.0):
            self.damping = damping
            self.length = length

        def rhs(self, y, u):
            xp = namespace(y, u)
            return xp.stack([y[..., 1], -9.81 / self.length * xp.sin(y[..., 0]) - self.damping * y[..., 1] + u[..., 0]])

    truth = Pendulum(damping=0.3, length=0.5)
    U = aprbs(400, -1.0, 1.0, 20, 40, random_state=0)
    Y = truth.simulate(U, [0.5, 0.0], 0.01, method="rk4")
    res = Pendulum().residual(0.01, "rk4", estimate=("damping", "length"))
    data = [torch.tensor(a) for a in (Y[1:], Y[:-1], U[:-1])]
    opt = torch.optim.LBFGS(res.parameters(), max_iter=100, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = res(*data).pow(2).sum() / 1e-8
        loss.backward()
        return loss

    opt.step(closure)
    assert res.parameter_values() == pytest.approx({"damping": 0.3, "length": 0.5}, rel=1e-6)


def test_a_subclass_with_its_own_constructor_keeps_the_parents_parameters():
    from sklearn.base import clone

    from sklearn_piesn.systems import FourTank

    class LeakyTank(FourTank):
        def __init__(self, leak=0.003, a1=0.071):
            super().__init__(a1=a1)
            self.leak = leak

    plant = LeakyTank(leak=0.01, a1=0.05)
    assert plant.leak == 0.01 and plant.a1 == 0.05 and plant.A1 == 28.0
    assert clone(plant).get_params() == {"leak": 0.01, "a1": 0.05}


def _one_term_too_few(y, u):
    xp = namespace(y, u)
    return xp.stack([u[..., 0] - y[..., 0]])  # the second state's derivative left out


@pytest.mark.parametrize("method", ["euler", "rk4", "RK45"])
def test_an_rhs_with_too_few_components_is_refused_not_broadcast(method):
    # broadcast, the one derivative would drive both states
    plant = ODEPlant(_one_term_too_few, ("level", "temperature"), ("pump",))
    U = np.ones((5, 1))
    with pytest.raises(ValueError, match=r"rhs returned 1 component per row for 2 states "
                                         r"\(level, temperature\)"):
        plant.simulate(U, y0=[1.0, 2.0], dt=0.1, method=method)


@pytest.mark.parametrize("scheme", ["euler", "rk4", "trapezoidal"])
def test_a_residual_with_too_few_components_is_refused_numpy_and_torch(scheme):
    residual = ODEPlant(_one_term_too_few, 2, 1).residual(0.1, scheme=scheme)
    y, u = np.zeros((3, 2)), np.ones((3, 1))
    for cast in (np.asarray, torch.as_tensor):
        with pytest.raises(ValueError, match="one derivative per state"):
            residual(cast(y), cast(y), cast(u))


def test_namespace_stack_takes_the_numpy_habit_axis_minus_one_and_refuses_others():
    for y in (np.ones((3, 2)), torch.ones(3, 2)):
        xp = namespace(y, y)
        assert tuple(xp.stack([y[..., 0], 2 * y[..., 1]], axis=-1).shape) == (3, 2)
        with pytest.raises(ValueError, match=r"along the last axis.*got axis=0"):
            xp.stack([y[..., 0], y[..., 1]], axis=0)
