"""The physics with a linear error term: the plant, its estimate, the rule's candidate, the exports."""

import pickle
import warnings

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose
from sklearn.base import clone

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.systems import FourTank, Plant, linear_error_names, namespace, with_linear_error
from sklearn_piesn.training._rule import LINEAR_ERROR, CandidateScore, simplicity
from casadi_steps import casadi_run
from tank_plant import DT, Tank


def _record(plant, n=1000, seed=0):
    """Euler steps of ``plant``: exact for an Euler residual with the same equations."""
    U = aprbs(n, 0.5, 5.0, 15, 60, random_state=seed).reshape(-1, 1)
    return U, plant.simulate(U, y0=[5.0], dt=DT, method="euler")


def _fit(U, Y, **kw):
    kw = dict(dict(n_reservoir=40, washout=40, random_state=0, input_range=(0.5, 5.0),
                   output_range=(0.0, 40.0), residual=Tank().residual(DT)), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        return HybridESNRegressor(**kw).fit(U, Y)


@pytest.fixture(scope="module")
def leak():
    """A record of the tank with a leak its user's equations lack, the outlet estimated."""
    U, H = _record(Tank(leak=0.05), n=1000)
    nt = 700
    est = _fit(U[:nt], H[:nt], residual=Tank(a=0.08).residual(DT, estimate=("a",)))
    return est, U, H, nt


def test_zero_coefficients_are_the_plant_itself_and_the_two_paths_agree():
    plant = FourTank(a1=0.08)
    aug = with_linear_error(plant, [[0.0] * 4, [20.0] * 4], [[0.0, 0.0], [5.0, 5.0]])
    rng = np.random.default_rng(0)
    y, u = rng.uniform(0, 20, (6, 4)), rng.uniform(0, 5, (6, 2))
    assert_allclose(aug.rhs(y, u), plant.rhs(y, u), rtol=0, atol=0)
    names = linear_error_names(aug)
    assert len(names) == 4 * 7 and names[0] == "error_h1_h1" and names[6] == "error_h1_1"
    aug.set_params(**{n: float(v) for n, v in zip(names, rng.normal(size=28))})
    # numpy's one product and torch's term by term (the estimate's path)
    by_terms = aug.rhs(torch.tensor(y), torch.tensor(u)).numpy()
    assert_allclose(aug.rhs(y, u), by_terms, rtol=1e-12, atol=1e-12)
    # the term itself, by hand: row h2, at the top of every range
    top_y, top_u = np.full((1, 4), 20.0), np.full((1, 2), 5.0)
    term = aug.rhs(top_y, top_u) - plant.rhs(top_y, top_u)
    E = np.array([getattr(aug, n) for n in names]).reshape(4, 7)
    assert_allclose(term[0], 20.0 * E.sum(axis=1), rtol=1e-12)


def test_the_plant_pickles_clones_and_refuses_a_second_term():
    aug = with_linear_error(Tank(a=0.08), [[0.0], [20.0]], [[0.5], [5.0]])
    aug.set_params(error_h_h=-0.1)
    for other in (pickle.loads(pickle.dumps(aug)), clone(aug)):
        assert type(other) is type(aug) and other.a == 0.08 and other.error_h_h == -0.1
        assert_allclose(other.error_state_range, aug.error_state_range)
    assert isinstance(aug, Tank) and type(aug).__name__ == "TankWithLinearError"
    with pytest.raises(ValueError, match="linear error term already"):
        with_linear_error(aug, [[0.0], [20.0]], [[0.5], [5.0]])
    with pytest.raises(ValueError, match=r"state_range must be a finite array of shape \(2, 1\)"):
        with_linear_error(Tank(), [0.0, 20.0, 1.0], [[0.5], [5.0]])


def test_a_missing_leak_is_found_as_its_closed_form_coefficients(leak):
    est, U, H, nt = leak
    assert est.model_choice_.winner.label == "physics (linear error term)"
    # leak h = leak (c + r z): the coefficients of z and of 1, over the span 2 r
    lo, hi = est.error_term_residual_.plant.error_state_range[:, 0]
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    p = est.error_term_params_
    assert_allclose(p["error_h_h"].value, -0.05 * half / (hi - lo) / 30.0, rtol=1e-5)
    assert_allclose(p["error_h_1"].value, -0.05 * centre / (hi - lo) / 30.0, rtol=1e-5)
    assert_allclose(est.error_term_params_["error_h_pump"].value, 0.0, atol=1e-7)
    # and the outlet, which the physics alone had bent to absorb the leak
    assert_allclose(est.error_term_residual_.parameter_values()["a"], 0.07, rtol=1e-5)
    assert abs(est.physics_params_["a"].value - 0.07) > 1e-3
    hist = dict(U_past=U[:nt], Y_past=H[:nt])
    P = est.predict(U[nt:], **hist)
    alone = est.predict_physics(U[nt:], **hist)
    assert_allclose(P, est.predict_physics(U[nt:], **hist, error_term=True), rtol=0, atol=0)
    assert np.mean((P - H[nt:]) ** 2) < 1e-8 * np.mean((alone - H[nt:]) ** 2)


def test_the_exports_and_a_pickle_step_the_error_term(leak):
    est, U, H, nt = leak
    hist = dict(U_past=U[:nt], Y_past=H[:nt])
    expected = est.predict(U[nt:], **hist)
    assert_allclose(pickle.loads(pickle.dumps(est)).predict(U[nt:], **hist), expected,
                    rtol=0, atol=0)
    Y_t = est.to_torch().rollout(torch.tensor(U[nt:]), U[:nt], H[:nt]).numpy()
    assert_allclose(Y_t, expected, rtol=0, atol=1e-9)
    assert_allclose(casadi_run(est, U[:nt], H[:nt], U[nt:]), expected, rtol=0, atol=1e-9)


def test_error_term_none_and_a_plain_residual_offer_no_such_candidate():
    U, H = _record(Tank(leak=0.05), n=700)

    def residual(y_next, y, u):  # the user's equations as a plain function
        return y_next - y - DT * Tank().rhs(y, u)

    for kw in (dict(error_term=None), dict(residual=residual)):
        est = _fit(U, H, **kw)
        assert est.error_term_residual_ is None and est.error_term_params_ == {}
        assert est.model_choice_.best("physics", LINEAR_ERROR) is None
        with pytest.raises(ValueError, match="no physics with a linear error term"):
            est.predict_physics(U[-50:], U_past=U[:-50], Y_past=H[:-50], error_term=True)


def test_the_rule_orders_it_after_the_equations_and_before_every_hybrid():
    def c(kind, variant, ridge=None):
        return CandidateScore("x", kind, variant, ridge, 0.0, 0.0)

    order = [c("physics", "estimated"), c("physics", "user"), c("physics", LINEAR_ERROR),
             c("hybrid", "output", 1e4), c("hybrid", "parallel", 1e-6), c("esn", None, 1e-5)]
    assert sorted(order, key=simplicity) == order


def test_its_probe_is_charged_where_the_physics_as_written_widens_the_envelope():
    from sklearn_piesn.training._hybrid_fit import _Family, _probe_envelope

    def family(variant, top):
        cand = CandidateScore(f"physics ({variant})", "physics", variant, None, 0.0, 0.0)
        run = np.array([[0.5], [top]])
        return [_Family([cand], run[None], lambda rows, run=run: [run])]

    lo, hi = np.array([0.0]), np.array([1.0])
    # the user's equations going to 3 widen the envelope to 3; the same
    # equations with an error term going to 50 do not: that excursion is charged
    p_lo, p_hi, probes = _probe_envelope([family("estimated", 3.0),
                                          family(LINEAR_ERROR, 50.0)], lo, hi)
    assert p_lo[0] == 0.0 and p_hi[0] == 3.0 and set(probes) == {0}


def test_the_plant_simulates_with_scipys_solvers_and_names_that_would_collide_fall_back():
    aug = with_linear_error(Tank(), [[0.0], [20.0]], [[0.5], [5.0]])
    aug.set_params(error_h_h=-0.01, error_h_1=0.002)
    U = aprbs(300, 0.5, 5.0, 15, 60, random_state=0).reshape(-1, 1)
    # solve_ivp calls rhs with the states of many instants and one input
    stiff = aug.simulate(U, y0=[5.0], dt=DT, method="BDF")
    assert_allclose(stiff, aug.simulate(U, y0=[5.0], dt=DT, method="RK45"), rtol=1e-3,
                    atol=1e-3)

    class Odd(Plant):
        state_names, state_units = ("a", "a_b"), ("-", "-")
        input_names, input_units = ("b_c", "c"), ("-", "-")

        def rhs(self, y, u):
            return namespace(y, u).stack([-y[..., 0], -y[..., 1]])

    names = linear_error_names(Odd())
    assert len(set(names)) == len(names) == 2 * 5 and names[:2] == ["error_s0_s0", "error_s0_s1"]


def test_a_frozen_parameter_stays_frozen_and_a_constant_state_gets_no_row():
    from sklearn_piesn.training._hybrid_error_term import _extended

    residual = Tank(a=0.08).residual(DT, estimate=("a", "k"))
    residual.unconstrained["k"].requires_grad_(False)
    ranges = (np.array([[2.0], [9.0]]), np.array([[0.5], [5.0]]))
    extended, names = _extended(residual, *ranges, True, [0])
    assert "k" not in extended.estimate and "a" in extended.estimate
    assert names == ("error_h_h", "error_h_pump", "error_h_1")
    # held at one level over the head: its row cannot be told apart from zero
    _, names = _extended(residual, np.array([[3.0], [3.0]]), ranges[1], True, [0])
    assert names == ()


def test_a_hybrid_pickled_before_the_error_term_loads_without_one(leak):
    est = clone(leak[0])
    U, H, nt = leak[1], leak[2], leak[3]
    est.fit(U[:nt], H[:nt])
    for name in ("error_term", "error_term_residual_", "error_term_params_"):
        del est.__dict__[name]           # as a pickle of the release before has it
    old = pickle.loads(pickle.dumps(est))
    assert old.error_term is None and old.error_term_residual_ is None
    assert old.get_params()["error_term"] is None and old.error_term_params_ == {}
