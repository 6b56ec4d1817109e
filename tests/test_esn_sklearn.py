"""scikit-learn conformance of ESNRegressor."""

from sklearn.utils.estimator_checks import parametrize_with_checks

from sklearn_piesn import ESNRegressor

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


def _expected_failed_checks(estimator):
    return SEQUENCE_XFAILS


@parametrize_with_checks(
    [ESNRegressor(n_reservoir=30, washout=0, random_state=0)],
    expected_failed_checks=_expected_failed_checks,
    xfail_strict=True,
)
def test_sklearn_compatible(estimator, check):
    check(estimator)
