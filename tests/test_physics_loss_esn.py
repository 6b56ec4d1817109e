"""The two physics-informed trainings as two estimators: parameters that act, one fit."""

import inspect
import re

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor, PhysicsLossESNRegressor
from sklearn_piesn._arguments import extend_parameters
from sklearn_piesn.datasets import make_van_der_pol
from sklearn_piesn.model_selection import ContiguousSplit
from sklearn_piesn.training._algorithm_1 import Algorithm1Settings


@pytest.fixture(scope="module")
def vdp():
    return make_van_der_pol(n_train=400, n_val=0, n_colloc=300, n_test=100, washout=20)


def _kw(d):
    return dict(n_reservoir=30, washout=20, input_range=d.input_range,
                output_range=d.output_range, residual=d.plant.residual(d.dt), random_state=0)


def _documented(cls):
    """The parameter names of the class docstring's Parameters section."""
    doc = cls.__doc__
    section = doc[doc.index("Parameters\n    ----------"):doc.index("Attributes\n    ----------")]
    names = set()
    for line in re.findall(r"^    (\w[\w, ]*) :", section, flags=re.M):
        names.update(n.strip() for n in line.split(","))
    return names


def test_the_default_estimator_has_fewer_than_25_parameters_all_documented():
    params = set(inspect.signature(PhysicsInformedESNRegressor).parameters)
    assert len(params) < 25
    assert params == _documented(PhysicsInformedESNRegressor)
    # the ESN's parameters first, then the physics: nothing of Algorithm 1
    esn = list(inspect.signature(ESNRegressor).parameters)
    assert list(inspect.signature(PhysicsInformedESNRegressor).parameters)[:len(esn)] == esn
    assert not params & {"max_iter", "optimizer", "loss_weighting", "pretraining"}


def test_the_algorithm_1_estimator_documents_every_parameter():
    params = set(inspect.signature(PhysicsLossESNRegressor).parameters)
    assert params == _documented(PhysicsLossESNRegressor)
    assert params > set(inspect.signature(PhysicsInformedESNRegressor).parameters)


def test_algorithm_1_from_the_physics_with_no_iterations_is_the_default_fit(vdp):
    d = vdp
    default = PhysicsInformedESNRegressor(**_kw(d)).fit(d.U_train, d.Y_train,
                                                       u_colloc=[d.u_colloc])
    none = PhysicsLossESNRegressor(**_kw(d), pretraining="physics", max_iter=0).fit(
        d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert_array_equal(none.W_out_, default.W_out_)
    assert none.physics_weight_ == default.physics_weight_ and none.history_ == {}


def test_algorithm_1_settings_are_flat_searchable_parameters(vdp):
    d = vdp
    est = PhysicsLossESNRegressor(**_kw(d), max_iter=1)
    assert clone(est).get_params()["max_iter"] == 1
    cv = ContiguousSplit(n_train=300, n_val=100, history=20)
    search = GridSearchCV(est, {"max_iter": [0, 2], "loss_weighting": ["fixed", "adaptive"]},
                          cv=cv).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    assert len(search.cv_results_["params"]) == 4
    assert np.all(np.isfinite(search.cv_results_["mean_test_score"]))
    # a setting the default estimator does not have is refused by name
    with pytest.raises(ValueError, match="max_iter"):
        PhysicsInformedESNRegressor().set_params(max_iter=3)


def test_the_default_estimator_reads_algorithm_1_defaults():
    s = Algorithm1Settings.of(PhysicsInformedESNRegressor())
    assert s == Algorithm1Settings()
    t = Algorithm1Settings.of(PhysicsLossESNRegressor(optimizer="adam", max_iter=4))
    assert (t.start, t.optimizer, t.iterations(physics_pretrained=True)) == ("ridge", "adam", 4)
    with pytest.raises(ValueError, match="s_init"):
        Algorithm1Settings.of(PhysicsLossESNRegressor(s_init=(1.0,)))


def test_extended_parameters_cannot_shadow_the_parent():
    with pytest.raises(TypeError, match="ridge"):
        extend_parameters(ESNRegressor, ridge=1.0)
    Cls = extend_parameters(ESNRegressor, extra=3)(type("Cls", (ESNRegressor,), {}))
    est = Cls(10, extra=4)
    assert est.get_params()["n_reservoir"] == 10 and est.get_params()["extra"] == 4
    with pytest.raises(TypeError):
        Cls(10, 0.5)   # the ESN's parameters after n_reservoir stay keyword-only


def _four_and_their_sum(residual):
    import torch

    def extra(x_next, x, u):   # k = 5 components for 4 states: not solvable forward
        r = residual(x_next, x, u)
        return torch.cat([r, r.sum(dim=1, keepdim=True)], dim=1)
    return extra


def test_a_residual_with_more_components_than_states_trains_by_algorithm_1():
    from sklearn_piesn.datasets import make_four_tank

    d = make_four_tank(n_train=500, n_val=0, n_colloc=300, n_test=100)
    kw = dict(n_reservoir=40, washout=30, input_range=d.input_range,
              output_range=d.output_range, random_state=0,
              residual=_four_and_their_sum(d.plant.residual(d.dt)))
    alg1 = PhysicsLossESNRegressor(**kw, max_iter=2).fit(d.U_train, d.Y_train,
                                                        u_colloc=[d.u_colloc])
    # no forward solve, so no physics check; the residual scale is the start's RMS
    assert alg1.physics_check_ is None and alg1.residual_scale_.shape == (5,)
    assert alg1.history_ and np.isfinite(alg1.W_out_).all()
    with pytest.warns(RuntimeWarning, match="PhysicsLossESNRegressor"):
        default = PhysicsInformedESNRegressor(**kw).fit(d.U_train, d.Y_train,
                                                        u_colloc=[d.u_colloc])
    assert default.history_ and default.physics_weight_ == 0.0
