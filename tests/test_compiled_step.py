"""The physics step compiled by CasADi: the numpy step's numbers, faster."""

import copy
import pickle
import threading
import time
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._experiments._mismatch_setup import FourTankWithLeaks
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.physics import _compiled, _step
from sklearn_piesn.physics._compiled import CompiledStep, compiled_step
from sklearn_piesn.physics._step import PhysicsStep
from sklearn_piesn.systems import ElectricSubmersiblePump, FourTank, VanDerPol

pytest.importorskip("casadi")

PLANTS = {
    "four-tank": (FourTank(), 1.0, [10.0, 8.0, 3.0, 2.0], [3.0, 2.0], [10.0, 10.0, 3.0, 3.0]),
    "van der pol": (VanDerPol(mu=2.0), 0.05, [1.0, -0.5], [0.3], [2.0, 3.0]),
    "esp": (ElectricSubmersiblePump(), 0.01, [70e5, 20e5, 0.01], [50.0, 0.5],
            [1e6, 1e6, 0.005]),
}


def _rows(name, n, seed=0):
    plant, dt, x, u, scale = PLANTS[name]
    rng = np.random.default_rng(seed)
    X = np.asarray(x) + np.asarray(scale) * rng.uniform(-0.5, 0.5, (n, len(x)))
    U = np.asarray(u) * rng.uniform(0.5, 1.5, (n, len(u)))
    return X, U


@pytest.mark.parametrize("scheme", ["euler", "rk4"])
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_the_compiled_step_is_the_plants_own_step(name, scheme, monkeypatch):
    plant, dt, x, u, scale = PLANTS[name]
    step = PhysicsStep.of(plant.residual(dt, scheme=scheme), x, u, scale)
    compiled = step._compiled
    assert isinstance(compiled, CompiledStep)
    X, U = _rows(name, _compiled._MAX_ROWS)
    want = plant.advance(X, U, dt, scheme)
    calls = []
    monkeypatch.setattr(compiled, "fallback", lambda *a: calls.append(a))
    # the same IEEE operations: rounding apart (libm may differ in a last bit)
    assert_allclose(compiled(X, U), want, rtol=1e-13, atol=0)
    # one row and a mapped batch of rows are the same function
    singles = np.vstack([compiled(X[i:i + 1], U[i:i + 1]) for i in range(len(X))])
    assert_array_equal(singles, compiled(X, U))
    assert not calls                      # none of it went to numpy
    # more rows than that, and none, are numpy's
    X2, U2 = _rows(name, _compiled._MAX_ROWS + 1)
    assert compiled(X2, U2) is None and compiled(X2[:0], U2[:0]) is None
    assert [len(a[0]) for a in calls] == [len(X2), 0]


def test_a_step_compiles_once_it_has_taken_enough_steps_in_numpy():
    # tracing and checking cost some hundred numpy steps: a short run, as a
    # prediction of the physics alone from its own fresh step, stays in numpy
    plant, dt, x, u, scale = PLANTS["four-tank"]
    step = PhysicsStep.of(plant.residual(dt), x, u, scale)
    X, U = _rows("four-tank", 3)
    for _ in range(_step.COMPILE_AFTER):
        step.rows(X, U)
    assert "_compiled" not in step.__dict__
    step.rows(X, U)
    assert isinstance(step.__dict__["_compiled"], CompiledStep)


def test_a_non_finite_row_steps_as_numpy_steps_it():
    # C's fmax(NaN, 0) is 0: without the numpy fallback the four-tank's clip
    # at an empty tank would turn a diverged level into a finite 0
    plant = FourTank()
    step = PhysicsStep.of(plant.residual(1.0), PLANTS["four-tank"][2], [3.0, 2.0],
                          np.full(4, 10.0))
    compiled = step._compiled
    X = np.array([[np.nan, 8.0, 3.0, 2.0], [10.0, 8.0, 3.0, 2.0], [12.0, 7.0, 2.0, 1.0]])
    U = np.array([[3.0, 2.0], [3.0, np.inf], [2.0, 2.5]])
    with np.errstate(all="ignore"):
        want = plant.advance(X, U, 1.0)
        got = compiled(X, U)
    assert np.isnan(want[0, 0]) and np.isnan(got[0, 0])
    assert_array_equal(np.isfinite(got), np.isfinite(want))
    assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-13)
    # only the non-finite rows go to numpy: the finite one is the compiled row
    assert_array_equal(got[2], compiled(X[2:], U[2:])[0])


def test_a_clip_keeps_the_nan_of_equations_outside_their_domain_compiled_too():
    # sqrt of a negative level is NaN in both; the clip of the projection keeps
    # it in numpy (np.maximum) and, written (x + |x|) / 2, in C too (fmax would
    # make it 0 and an empty tank of a state outside the domain), so the
    # compiled step agrees with numpy, NaN for NaN, and is used
    from sklearn_piesn.systems import namespace

    def residual(x_next, x, u):
        xp = namespace(x_next, x, u)
        return x_next - xp.relu(x - 0.1 * xp.sqrt(x) + u)

    one = np.ones(1)
    rows = lambda x, u: x - residual(x, x, u)      # noqa: E731
    compiled = compiled_step(residual, rows, one, one, one)
    assert compiled is not None
    x, u = np.array([[-0.5], [0.3], [4.0]]), np.array([[1.0], [-1.0], [0.5]])
    with np.errstate(invalid="ignore"):
        expected = rows(x, u)
    assert np.isnan(expected[0, 0]) and expected[1, 0] == 0.0
    assert_allclose(compiled(x, u), expected, rtol=1e-12, atol=0)   # NaN where numpy's


def test_equations_that_do_not_trace_or_disagree_stay_in_numpy():
    def clipped(x_next, x, u):           # np.clip has no CasADi spelling
        return x_next - np.clip(x, 0.0, 1.0) - u

    def two_faced(x_next, x, u):         # traces, but not to the numpy step
        symbolic = isinstance(x, np.ndarray) and x.dtype == object
        return x_next - (2.0 if symbolic else 1.0) * x - u

    one = np.ones(1)
    for residual in (clipped, two_faced):
        assert compiled_step(residual, lambda x, u, r=residual: x - r(x, x, u), one, one,
                             one) is None
        step = PhysicsStep.of(residual, one, one, one)
        assert step._compiled is None
        assert_allclose(step(np.array([[0.5]]), np.array([[1.0]])), [[1.5]])

    def euler(x_next, x, u):             # a plain explicit residual does compile
        return x_next - x - 0.1 * (-x + u)

    step = PhysicsStep.of(euler, one, one, one)
    assert isinstance(step._compiled, CompiledStep)
    assert_allclose(step._compiled(np.array([[0.0], [1.0]]), np.ones((2, 1))),
                    [[0.1], [1.0]])


def test_without_casadi_the_numpy_step_gives_the_same_numbers(monkeypatch):
    plant, dt, x, u, scale = PLANTS["four-tank"]
    X, U = _rows("four-tank", 20)
    fast = PhysicsStep.of(plant.residual(dt), x, u, scale)(X, U)
    monkeypatch.setattr(_compiled, "_import_casadi", lambda: None)
    step = PhysicsStep.of(plant.residual(dt), x, u, scale)
    assert step._compiled is None
    assert_allclose(step(X, U), fast, rtol=1e-13, atol=0)


def test_a_used_step_pickles_and_copies_without_its_compiled_form(monkeypatch):
    plant, dt, x, u, scale = PLANTS["esp"]
    step = PhysicsStep.of(plant.residual(dt), x, u, scale)
    X, U = _rows("esp", 8)
    want = step._compiled(X, U)
    for clone in (pickle.loads(pickle.dumps(step)), copy.deepcopy(step)):
        # rebuilt, and checked again, where it is loaded
        assert "_compiled" not in clone.__dict__
        assert_array_equal(clone._compiled(X, U), want)
    # loaded where casadi is missing: numpy steps, and nothing fails
    blob = pickle.dumps(step)
    compiled_blob = pickle.dumps(step._compiled)
    monkeypatch.setattr(_compiled, "_import_casadi", lambda: None)
    loaded = pickle.loads(blob)
    assert loaded._compiled is None
    assert_allclose(loaded(X, U), want, rtol=1e-13, atol=0)
    bare = pickle.loads(compiled_blob)
    assert_allclose(bare(X, U), want, rtol=1e-13, atol=0)


def test_each_thread_binds_its_own_buffers():
    plant, dt, x, u, scale = PLANTS["esp"]
    compiled = PhysicsStep.of(plant.residual(dt), x, u, scale)._compiled
    # concurrent calls of the same size with different rows: buffers shared
    # between threads would hand one thread another's rows
    results, errors = {}, []
    start = threading.Barrier(4)

    def work(k):
        try:
            Xk, Uk = _rows("esp", 3, seed=k)
            start.wait()
            results[k] = [compiled(Xk, Uk) for _ in range(300)], plant.advance(Xk, Uk, dt)
        except Exception as err:  # noqa: BLE001 - reported below
            errors.append(err)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for runs, ref in results.values():
        for r in runs:
            assert_allclose(r, ref, rtol=1e-13, atol=0)


def test_the_compiled_step_is_several_times_faster_on_one_row():
    plant, dt, x, u, scale = PLANTS["four-tank"]
    step = PhysicsStep.of(plant.residual(dt), x, u, scale)
    X, U = _rows("four-tank", 1)

    def best(f, n=300):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                f(X, U)
            times.append(time.perf_counter() - t0)
        return min(times)

    # measured about 8 us against 66-90 us on a 2-core machine
    assert best(step._numpy_rows) > 3.0 * best(step._compiled)


def test_a_hybrid_predicts_the_same_with_and_without_the_compiled_step(monkeypatch):
    d = make_four_tank(plant=FourTankWithLeaks(leak=0.006), random_state=0, n_train=500,
                       n_val=0, n_colloc=0, n_test=200)
    kw = dict(n_reservoir=60, feedback_scaling=0.2, washout=30, input_range=d.input_range,
              output_range=d.output_range, residual=FourTank().residual(d.dt),
              random_state=0, error_term=None)  # a hybrid wins: its step is compiled
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    preds = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(_step, "compiled_step", lambda *args: None)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelChoiceWarning)
            model = HybridESNRegressor(**kw).fit(d.U_train, d.Y_train)
        preds.append((model.model_choice_.winner.label, model.predict(d.U_test, **hist),
                      model.predict_physics(d.U_test, **hist)))
        # the prediction's 200 steps compiled the winner's step after 100
        used = model.hybrid_network_.physics.__dict__.get("_compiled")
        assert isinstance(used, CompiledStep) if compiled else used is None
    assert preds[0][0] == preds[1][0]
    for a, b in zip(preds[0][1:], preds[1][1:]):
        assert_allclose(a, b, rtol=1e-10, atol=1e-10)
