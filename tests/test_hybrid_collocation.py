"""The hybrid's opt-in physics loss over the collocation inputs (``collocation_weight``)."""

import inspect
import warnings
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.utils._param_validation import InvalidParameterError

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._experiments._mismatch_setup import FourTankWithLeaks
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.systems import FourTank
from sklearn_piesn.training._folds import blocked_folds
from sklearn_piesn.training._hybrid_fit import RecordRows, collocation_rows

WASHOUT = 30


@pytest.fixture(scope="module")
def leaky():
    """A four-tank whose plant has leaks that FourTank's equations lack."""
    return make_four_tank(plant=FourTankWithLeaks(leak=0.006), random_state=0, n_train=600,
                          n_val=0, n_colloc=400, n_test=0)


@pytest.fixture(scope="module")
def leaky_hidden():
    """The same plant with the upper tanks unmeasured."""
    return make_four_tank(plant=FourTankWithLeaks(leak=0.006), random_state=0, n_train=600,
                          n_val=0, n_colloc=400, n_test=0, observed=("h1", "h2"))


def _fit(d, weight, colloc=True, variant="full", validation_fraction=0.0, **kw):
    est = HybridESNRegressor(80, feedback_scaling=0.2, washout=WASHOUT, **kw,
                             input_range=d.input_range, output_range=d.output_range,
                             residual=FourTank().residual(d.dt), hybrid=variant,
                             correction_ridge=1e-2, validation_fraction=validation_fraction,
                             collocation_weight=weight, random_state=0,
                             observed_states=list(d.observed_states))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelChoiceWarning)
        return est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc] if colloc else None)


def _rows(est, d):
    record = est.hybrid_network_.teacher_forced_rows(d.U_train, est.reconstructed_states_[0],
                                                     WASHOUT)
    colloc = collocation_rows(est.hybrid_network_, d.u_colloc,
                              est.reconstructed_states_[0][-1], d.U_train[-1], WASHOUT)
    return record, colloc


@pytest.mark.parametrize("variant, hidden", [("output", False), ("full", False),
                                             ("parallel", False), ("input", False),
                                             ("full", True), ("parallel", True)])
def test_weighted_collocation_is_the_ridge_regression_on_the_stacked_rows(
        leaky, leaky_hidden, variant, hidden):
    w = 0.5
    d = leaky_hidden if hidden else leaky
    est = _fit(d, w, variant=variant)
    record, colloc = _rows(est, d)
    assert colloc.targets.shape[1] == d.Y_train.shape[1] == (2 if hidden else 4)
    if variant == "input":
        # no backbone: the targets are the physics' own measured states, which
        # its one-step prediction along its own run reproduces
        assert_allclose(colloc.targets, colloc.physics, rtol=0, atol=1e-12)
        assert np.abs(colloc.targets).max() > 0.1
        # on the record they are the measured states, which the physics misses
        assert np.abs(record.targets - record.physics).max() > 1e-3
    else:
        # along the physics' own run the correction it needs is zero, to the
        # rounding of two evaluations of one step (the run's, and the one-step
        # prediction's, which may be the numpy or the compiled step: scaled units)
        assert_allclose(colloc.targets, 0.0, rtol=0, atol=1e-12)
        assert np.abs(record.targets).max() > 1e-3   # the record's are not
    assert len(colloc.features) == len(d.u_colloc) - WASHOUT
    # the other path: least squares on the record's rows, the collocation rows
    # scaled by sqrt(w) and the ridge as rows of its own (no intercept here)
    assert not est.fit_intercept
    F = np.vstack([record.features, np.sqrt(w) * colloc.features])
    T = np.vstack([record.targets, np.sqrt(w) * colloc.targets])
    A = np.vstack([F, np.sqrt(1e-2) * np.eye(F.shape[1])])
    b = np.vstack([T, np.zeros((F.shape[1], T.shape[1]))])
    W = np.linalg.lstsq(A, b, rcond=None)[0].T
    # compared on the fitted values: two solves of one well-posed problem
    assert_allclose(F @ est.W_correction_.T, F @ W.T, atol=1e-8 * np.abs(F @ W.T).max())


def test_a_heavier_collocation_weight_pulls_the_correction_to_the_physics(leaky):
    plain = _fit(leaky, 0.0, colloc=False)
    sizes, record_errors = [], []
    for w in (0.0, 0.1, 10.0, 1000.0):
        est = _fit(leaky, w)
        if w == 0.0:
            # weight 0: the collocation inputs change nothing without the rule
            assert_array_equal(est.W_correction_, plain.W_correction_)
        record, colloc = _rows(est, leaky)
        sizes.append(np.sqrt(np.mean((colloc.features @ est.W_correction_.T) ** 2)))
        record_errors.append(np.mean((record.features @ est.W_correction_.T
                                      - record.targets) ** 2))
    # a weighted least-squares trade-off: the collocation rows' residual can
    # only fall as their weight grows, and the record's only rise
    assert all(b <= a * (1 + 1e-9) for a, b in zip(sizes, sizes[1:]))
    assert all(b >= a * (1 - 1e-9) for a, b in zip(record_errors, record_errors[1:]))
    assert sizes[-1] < 0.05 * sizes[0]
    assert record_errors[-1] > 2 * record_errors[0]


def test_the_rule_scores_readouts_fitted_with_the_collocation_rows(leaky):
    # with the rule on, every fold's readouts and the refit take the rows:
    # the winner's correction along the collocation run shrinks as above
    sizes, held = [], []
    for w in (0.0, 10.0):
        est = _fit(leaky, w, validation_fraction=0.2, error_term=None)
        assert est.model_choice_.winner.kind == "hybrid"
        sizes.append(np.sqrt(np.mean((_rows(est, leaky)[1].features
                                      @ est.W_correction_.T) ** 2)))
        held.append({c.label: c.held_out_error for c in est.model_choice_.candidates})
    assert sizes[1] < 0.2 * sizes[0]
    # the folds' hybrid readouts take the rows (its held-out error moves:
    # with the rows, it fits the record less closely); the ESN and the
    # physics alone, which have no correction, score as without them
    for label, err in held[0].items():
        if label.startswith(("ESN", "physics")):
            assert held[1][label] == err, label
        else:
            assert held[1][label] > 10 * err, label


def test_a_collocation_weight_without_collocation_inputs_warns(leaky):
    with pytest.warns(UserWarning, match="collocation_weight=0.5 has no effect"):
        _fit(leaky, 0.5, colloc=False)


def test_the_later_folds_take_the_collocation_rows_that_no_fold_holds_out(leaky):
    est = _fit(leaky, 0.0)
    net, S = est.hybrid_network_, est.reconstructed_states_
    rows = collocation_rows(net, leaky.u_colloc, S[0][-1], leaky.U_train[-1], WASHOUT)
    fold = blocked_folds([480], [600], WASHOUT)[1]
    grams, readouts = [], []
    for w in (0.0, 2.0):
        settings = replace(est._settings(est._residual_spec(leaky.Y_train), True),
                           collocation_weight=w)
        rec = RecordRows.of(net, settings, [leaky.U_train], S, np.random.default_rng(0),
                            leaky.u_colloc)
        grams.append(rec.gram)
        readouts.append(rec.readouts(fold, [1e-2], False)[0])
    assert_allclose(grams[1] - grams[0], 2.0 * rows.features.T @ rows.features,
                    rtol=1e-10, atol=1e-10 * np.abs(grams[0]).max())
    # and a fold's readout then shrinks the correction along the collocation run
    size = [np.sqrt(np.mean((rows.features @ W.T) ** 2)) for W in readouts]
    assert size[1] < size[0]


def test_a_negative_collocation_weight_is_refused_by_name(leaky):
    with pytest.raises(InvalidParameterError, match="collocation_weight"):
        _fit(leaky, -1.0)


def test_every_readout_of_the_fit_takes_the_collocation_inputs(leaky, monkeypatch):
    # wiring: the first fold's readouts and the refit go through fit_readout,
    # the later folds' through RecordRows.of; each must be handed u_colloc
    import sklearn_piesn._hybrid as hybrid_module
    import sklearn_piesn.training._hybrid_fit as fit_module
    seen = []

    def spy(name, original, skip=0):
        signature = inspect.signature(original)

        def wrapped(*args, **kwargs):
            bound = signature.bind(*args[skip:], **kwargs)
            seen.append((name, bound.arguments.get("u_colloc")))
            return original(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(fit_module, "fit_readout", spy("fit_readout", fit_module.fit_readout))
    monkeypatch.setattr(hybrid_module, "fit_readout",
                        spy("fit_readout", hybrid_module.fit_readout))
    of = fit_module.RecordRows.of.__func__
    monkeypatch.setattr(fit_module.RecordRows, "of",
                        classmethod(spy("RecordRows.of", of)))
    _fit(leaky, 1.0, validation_fraction=0.2)
    names = {name for name, _ in seen}
    assert names == {"fit_readout", "RecordRows.of"}
    for name, u_colloc in seen:
        assert u_colloc is not None and len(u_colloc) == len(leaky.u_colloc), name
