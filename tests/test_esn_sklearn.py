"""scikit-learn conformance of the estimators (``parametrize_with_checks``)."""

import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklearn_piesn import (ESNRegressor, HybridESNRegressor, PhysicsInformedESNRegressor,
                          PhysicsLossESNRegressor)

#: Row order is time for a sequence model: permuting or subsetting rows changes
#: the input sequence the reservoir sees, so these two checks cannot hold.
SEQUENCE_XFAILS = {
    "check_methods_sample_order_invariance": (
        "rows are time steps: reordering them changes the input sequence and "
        "therefore every reservoir state"
    ),
    "check_methods_subset_invariance": (
        "rows are time steps: a free run over a subset of rows starts from a "
        "different state than the same rows inside the full sequence"
    ),
}

class DecayResidual:
    """Euler residual of dy/dt = -y at dt = 0.1: defined for any output count.

    A class rather than a function so that its repr, and with it the test ids
    that ``parametrize_with_checks`` builds from the estimators' reprs, holds
    no memory address: pytest-xdist's workers must collect the same ids.
    """

    def __call__(self, y_next, y, u):
        return y_next - 0.9 * y

    def __repr__(self):
        return "decay_residual"


decay_residual = DecayResidual()


def _expected_failed_checks(estimator):
    # The residual-holding instance passes check_regressors_train as well, so
    # every instance declares the same two sequence-order failures only.
    return SEQUENCE_XFAILS


@parametrize_with_checks(
    [
        ESNRegressor(n_reservoir=30, washout=0, random_state=0),
        PhysicsInformedESNRegressor(n_reservoir=30, washout=0, random_state=0),
        PhysicsInformedESNRegressor(n_reservoir=30, washout=0, random_state=0,
                                    residual=decay_residual, collocate_training=True),
        PhysicsLossESNRegressor(
            n_reservoir=30, washout=0, random_state=0, residual=decay_residual,
            collocate_training=True, pretraining="physics", max_iter=2,
        ),
        # A hybrid with a residual steps the physics from a measured history,
        # which the checks' predict(X) does not pass (it raises, naming
        # U_past); without one it is the plain ESN and must conform.
        HybridESNRegressor(n_reservoir=30, washout=0, random_state=0),
    ],
    expected_failed_checks=_expected_failed_checks,
    xfail_strict=True,
)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize("Estimator", [ESNRegressor, PhysicsInformedESNRegressor,
                                       PhysicsLossESNRegressor, HybridESNRegressor])
def test_metadata_routing_sees_u_as_the_data_and_the_rest_as_metadata(Estimator):
    # U is scikit-learn's X under another name: a router must not offer it as
    # metadata to request (set_fit_request(U=True) used to be accepted)
    routing = Estimator(n_reservoir=10).get_metadata_routing()
    requests = {method: set(getattr(routing, method).requests)
                for method in ("fit", "predict", "score")}
    assert "U" not in set().union(*requests.values())
    assert requests["predict"] == {"U_past", "Y_past"}
    assert requests["score"] == {"sample_weight"}
    assert requests["fit"] == (set() if Estimator is ESNRegressor else {"u_colloc"})
