"""Splitters, time-order checks, grid search and Optuna search."""

import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from sklearn_piesn.exceptions import UnstableRefitWarning
from numpy.testing import assert_allclose
from sklearn.base import clone
from sklearn.metrics import mean_squared_error, r2_score
from sklearn.model_selection import (
    GridSearchCV,
    KFold,
    ParameterGrid,
    PredefinedSplit,
    ShuffleSplit,
    TimeSeriesSplit,
    cross_validate,
)

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor, PhysicsLossESNRegressor
from sklearn_piesn.datasets import make_van_der_pol
from sklearn_piesn.model_selection import (
    ContiguousSplit,
    ForwardChainingSplit,
    check_time_cv,
    dissertation_grid,
    grid_search,
    make_free_run_scorer,
    recommended_grid,
    recommended_space,
)

from sklearn_piesn.model_selection._common import check_param_names
from sklearn_piesn.model_selection._grid import check_param_grid

from conftest import first_order_plant

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
W = 20  # washout of the small test networks


def small_esn(**kw):
    return ESNRegressor(n_reservoir=30, washout=W, random_state=0, **kw)


def small_pi(vdp, max_iter):
    return PhysicsLossESNRegressor(n_reservoir=20, washout=W, pretraining="physics",
                                   max_iter=max_iter, residual=vdp.plant.residual(vdp.dt),
                                   random_state=0)


@pytest.fixture(scope="module")
def seq():
    return first_order_plant(800)


@pytest.fixture(scope="module")
def vdp():
    return make_van_der_pol(n_train=200, n_val=100, n_colloc=300, n_test=10,
                            washout=W, min_hold=30, max_hold=60)


# ----------------------------------------------------------------- splitters
def test_contiguous_split_indices():
    cv = ContiguousSplit(n_train=500, n_val=300, history=50)
    (train, test), = cv.split(np.zeros((800, 1)))
    assert_allclose(train, np.arange(500))
    assert_allclose(test, np.arange(450, 800))
    assert cv.get_n_splits() == 1


@pytest.mark.parametrize(
    "kw, n, train_end, val_end",
    [
        ({}, 800, 500, 800),                      # the dissertation's 3/8
        ({"n_val": 0.25}, 800, 600, 800),
        ({"n_train": 0.5}, 800, 400, 800),
        ({"n_val": 100}, 800, 700, 800),
        ({"n_train": 500, "n_val": 100}, 800, 500, 600),  # rows after are unused
    ],
)
def test_contiguous_split_sizes(kw, n, train_end, val_end):
    (train, test), = ContiguousSplit(**kw, history=10).split(np.zeros((n, 1)))
    assert train[-1] + 1 == train_end and train[0] == 0
    assert test[0] == train_end - 10 and test[-1] + 1 == val_end


@pytest.mark.parametrize(
    "cv, match",
    [
        (ContiguousSplit(n_train=30, n_val=10, history=50), "history=50 rows are needed"),
        (ContiguousSplit(n_train=500, n_val=400), "needs at least one training"),
        (ContiguousSplit(n_val=1.5), "fraction"),
        (ContiguousSplit(n_val=0), ">= 1 row"),
        (ContiguousSplit(history=-1), "history must be"),
        (ForwardChainingSplit(n_splits=0), "n_splits"),
        (ForwardChainingSplit(n_splits=4, val_size=200), "does not fit"),
        (ForwardChainingSplit(max_train_size=0), "max_train_size"),
    ],
)
def test_splitter_bad_parameters(cv, match):
    with pytest.raises(ValueError, match=match):
        list(cv.split(np.zeros((800, 1))))


def test_forward_chaining_folds():
    cv = ForwardChainingSplit(n_splits=3, val_size=100, history=20)
    folds = list(cv.split(np.zeros((500, 1))))
    assert cv.get_n_splits() == 3 and len(folds) == 3
    for k, (train, test) in enumerate(folds):
        v0 = 200 + 100 * k
        assert_allclose(train, np.arange(v0))
        assert_allclose(test, np.arange(v0 - 20, v0 + 100))
    sliding = ForwardChainingSplit(n_splits=3, val_size=100, max_train_size=150, history=20)
    assert [tr[0] for tr, _ in sliding.split(np.zeros((500, 1)))] == [50, 150, 250]
    default = list(ForwardChainingSplit(n_splits=3, history=0).split(np.zeros((400, 1))))
    assert [len(te) for _, te in default] == [100, 100, 100]


def test_contiguous_split_scores_the_validation_free_run(seq):
    """The CV score equals a manual free run continuing from the history."""
    U, Y = seq
    cv = ContiguousSplit(n_train=500, n_val=300, history=W)
    res = cross_validate(small_esn(), U, Y, cv=cv, return_estimator=True)
    manual = small_esn().fit(U[:500], Y[:500])
    Y_hat = manual.predict(U[500:], U_past=U[500 - W:500], Y_past=Y[500 - W:500])
    assert_allclose(res["test_score"][0], r2_score(Y[500:], Y_hat), rtol=1e-12)
    # The history rows are the end of the measured training data:
    assert_allclose(res["estimator"][0].W_out_, manual.W_out_)


def test_forward_chaining_scores_match_manual(seq):
    U, Y = seq
    cv = ForwardChainingSplit(n_splits=3, val_size=150, history=W)
    scores = cross_validate(small_esn(), U, Y, cv=cv)["test_score"]
    for k, v0 in enumerate([350, 500, 650]):
        est = small_esn().fit(U[:v0], Y[:v0])
        Y_hat = est.predict(U[v0:v0 + 150], U_past=U[v0 - W:v0], Y_past=Y[v0 - W:v0])
        assert_allclose(scores[k], r2_score(Y[v0:v0 + 150], Y_hat), rtol=1e-12)


# ------------------------------------------------------------ check_time_cv
def test_check_time_cv_accepts_time_ordered_splitters(seq):
    est = small_esn()
    for cv in [ContiguousSplit(history=W), ForwardChainingSplit(history=W),
               TimeSeriesSplit(3), TimeSeriesSplit(3, gap=10)]:
        assert check_time_cv(cv, 800, estimator=est) is cv
    pairs = [(np.arange(500), np.arange(500 - W, 800))]
    wrapped = check_time_cv(iter(pairs), 800, estimator=est)
    assert len(list(wrapped.split(np.zeros((800, 1))))) == 1  # reusable


@pytest.mark.parametrize(
    "cv, match",
    [
        (5, "KFold"),
        (None, "KFold"),
        (KFold(5), r"training rows 160\.\.799 lie after validation rows 0\.\.159"),
        (KFold(5, shuffle=True, random_state=0), "shuffles"),
        (ShuffleSplit(1, random_state=0), "non-adjacent"),
        (PredefinedSplit(np.r_[-np.ones(300), np.zeros(200), -np.ones(300)]), "non-adjacent"),
        ([(np.arange(500), np.r_[500:600, 700:800])], "not one increasing contiguous"),
        ([(np.arange(800), np.arange(500, 800))], "cover the whole"),
        ([(np.arange(600), np.arange(500, 800))], "include 80 rows it was trained on"),
        ([(np.arange(300), np.arange(400, 900))], "outside"),
        ([], "no folds"),
    ],
)
def test_check_time_cv_refuses_time_breaking_cv(cv, match):
    with pytest.raises(ValueError, match=match):
        check_time_cv(cv, 800, estimator=small_esn())


def test_check_time_cv_warns_on_short_history():
    with pytest.warns(UserWarning, match="history=20"):
        check_time_cv(ContiguousSplit(history=5), 800, estimator=small_esn())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_time_cv(ContiguousSplit(history=5), 800)  # no estimator: no opinion


# -------------------------------------------------------------- grid search
def test_dissertation_grid():
    grid = dissertation_grid()
    assert_allclose(grid["input_scaling"], np.arange(1, 20) * 0.05)
    assert grid["input_scaling"] == grid["feedback_scaling"]
    assert_allclose(grid["ridge"], [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
    assert len(ParameterGrid(grid)) == 2166
    grid["ridge"].append(1.0)
    assert len(dissertation_grid()["ridge"]) == 6  # a fresh dict each call


SMALL_GRID = {"input_scaling": [0.1, 0.5], "ridge": [1e-6, 1e-3]}


def test_gridsearchcv_pi_estimator_n_jobs_matches_explicit_loop(vdp):
    """GridSearchCV(n_jobs=2) with u_colloc=[U_f] equals a loop over the grid."""
    U, Y = vdp.U[:300], vdp.Y[:300]
    U_f = vdp.u_colloc
    est = small_pi(vdp, max_iter=3)
    cv = ContiguousSplit(n_train=200, n_val=100, history=W)
    search = GridSearchCV(est, SMALL_GRID, cv=cv, n_jobs=2).fit(U, Y, u_colloc=[U_f])
    loop = []
    for params in search.cv_results_["params"]:
        fitted = clone(est).set_params(**params).fit(U[:200], Y[:200], u_colloc=[U_f])
        assert fitted.validation_scores_  # the physics candidates were checked
        loop.append(fitted.score(U[200 - W:], Y[200 - W:]))  # free run after history
    assert_allclose(search.cv_results_["mean_test_score"], loop, rtol=1e-10)
    assert search.best_params_ == search.cv_results_["params"][int(np.argmax(loop))]
    # The helper gives the same search and refits on all 300 rows.
    helped = grid_search(est, U, Y, param_grid=SMALL_GRID, cv=cv, n_jobs=2,
                         fit_params={"u_colloc": [U_f]})
    assert_allclose(helped.cv_results_["mean_test_score"], loop, rtol=1e-10)
    refit = clone(est).set_params(**helped.best_params_).fit(U, Y, u_colloc=[U_f])
    assert_allclose(helped.best_estimator_.W_out_, refit.W_out_)


def test_u_colloc_as_array_is_refused_through_search(vdp):
    U, Y = vdp.U[:300], vdp.Y[:300]
    est = small_pi(vdp, max_iter=1)
    with pytest.raises(ValueError, match="list of arrays"):
        grid_search(est, U, Y, param_grid={"ridge": [1e-5]}, error_score="raise",
                    cv=ContiguousSplit(200, 100, history=W), fit_params={"u_colloc": vdp.U[:300]})


def test_grid_search_scoring_names_are_free_runs(seq):
    U, Y = seq
    cv = ContiguousSplit(500, 300, history=W)
    search = grid_search(small_esn(), U, Y, param_grid={"ridge": [1e-5]}, cv=cv,
                         scoring="neg_mean_squared_error", refit=False)
    est = small_esn().fit(U[:500], Y[:500])
    Y_hat = est.predict(U[500:], U_past=U[500 - W:500], Y_past=Y[500 - W:500])
    assert_allclose(search.best_score_, -mean_squared_error(Y[500:], Y_hat), rtol=1e-12)
    r2 = make_free_run_scorer(r2_score)
    assert_allclose(r2(est, U[500 - W:], Y[500 - W:]), est.score(U[500 - W:], Y[500 - W:]))


@pytest.mark.parametrize(
    "grid, match",
    [
        ({"ridg": [1e-5]}, r"'ridg' \(did you mean 'ridge'\?\), which ESNRegressor does not have"),
        ({}, "non-empty dict"),
        ([], "non-empty dict or list"),
        ({"ridge": []}, r"param_grid\['ridge'\]"),
        ([{"ridge": [1e-5]}, {}], "non-empty dict"),
    ],
)
def test_grid_search_bad_grid(seq, grid, match):
    U, Y = seq
    with pytest.raises(ValueError, match=match):
        grid_search(small_esn(), U, Y, param_grid=grid)


@pytest.mark.parametrize("cv", [5, KFold(4), ContiguousSplit(history=40)])
def test_grid_search_refuses_time_breaking_cv(seq, cv):
    U, Y = seq
    with pytest.raises(ValueError, match="cv"):
        grid_search(small_esn(), U, Y, param_grid={"ridge": [1e-5]}, cv=cv)


def test_a_searched_washout_is_checked_against_the_folds_value_by_value(seq):
    # one split's history serves one washout: a candidate with a smaller one
    # would score rows it was trained on
    from sklearn_piesn.model_selection._common import searched_washouts
    U, Y = seq
    cv = ContiguousSplit(500, 200, history=W)
    with pytest.raises(ValueError, match=r"tries washout=5, .* 15 rows it was trained on"):
        grid_search(small_esn(), U, Y, param_grid={"washout": [5, W]}, cv=cv)
    with pytest.raises(ValueError, match="tries washout=5"):
        optuna_search(small_esn(), U, Y, param_space={"washout": CategoricalDistribution(
            [5, W])}, cv=cv, n_trials=1)
    assert searched_washouts([{"washout": [30, 5]}, {"ridge": [1.0]}, {"washout": 5}]) == [
        ("washout", 5), ("washout", 30)]
    from optuna.distributions import IntDistribution
    assert searched_washouts({"washout": IntDistribution(10, 40)}) == [
        ("washout", 10), ("washout", 40)]
    # an estimator inside a pipeline: the same check, under the step's name
    from sklearn.pipeline import Pipeline
    pipe = Pipeline([("esn", small_esn())])
    with pytest.raises(ValueError, match=r"tries esn__washout=5, .* 15 rows it was trained on"):
        grid_search(pipe, U, Y, param_grid={"esn__washout": [5, W]}, cv=cv)


@pytest.mark.parametrize("shape", ["list", "3-D"])
def test_the_search_helpers_refuse_several_sequences_by_name(seq, shape):
    U, Y = seq
    U2 = [U[:400], U[400:]] if shape == "list" else np.stack([U[:400], U[400:]])
    Y2 = [Y[:400], Y[400:]] if shape == "list" else np.stack([Y[:400], Y[400:]])
    for cv in (None, ContiguousSplit(300, 100, history=W)):
        with pytest.raises(ValueError, match="U holds several sequences"):
            grid_search(small_esn(), U2, Y2, param_grid={"ridge": [1e-5]}, cv=cv)


def test_a_search_on_frames_raises_no_feature_name_warning(seq):
    # the probed refit scores the last block as a frame, as it was fitted
    pd = pytest.importorskip("pandas")
    U, Y = seq
    U_df = pd.DataFrame(U, columns=["u"])
    Y_df = pd.DataFrame(np.asarray(Y).reshape(len(U), -1), columns=["y"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", category=UnstableRefitWarning)
        search = grid_search(small_esn(), U_df, Y_df, param_grid={"ridge": [1e-6, 1e-4]},
                             cv=ContiguousSplit(500, 200, history=W))
    assert list(search.best_estimator_.feature_names_in_) == ["u"]


def test_grid_search_default_cv_is_contiguous(seq):
    U, Y = seq
    search = grid_search(small_esn(), U, Y, param_grid={"ridge": [1e-6, 1e-4]})
    assert isinstance(search.cv, ContiguousSplit) and search.cv.history == W
    assert search.best_estimator_.n_features_in_ == 1


# ---------------------------------------------------------- recommended grid
def test_recommended_grid_size_and_published_point():
    grid = recommended_grid()
    assert 100 <= len(ParameterGrid(grid)) <= 1000  # usable, unlike 2166 x 12
    assert len(ParameterGrid(grid)) == 576
    for values in grid.values():
        assert values == sorted(set(values))
    # The dissertation's four-tank setting and its plain fit (leak 1, no noise)
    # are candidates, so the search can only improve on them in validation.
    published = {"input_scaling": 0.1, "feedback_scaling": 0.2, "ridge": 1e-5,
                 "leak_rate": 1.0, "feedback_noise": 0.0}
    assert published in list(ParameterGrid(grid))
    assert grid["feedback_noise"][0] == 0.0 and 0 < grid["feedback_noise"][1] <= 0.05
    grid["ridge"].append(1.0)
    assert len(recommended_grid()["ridge"]) == 3  # a fresh dict each call


def test_recommended_grid_and_space_name_both_estimators(vdp):
    for est in (small_esn(), small_pi(vdp, max_iter=1)):
        # Each raises naming a parameter the estimator lacks.
        check_param_grid(est, recommended_grid())
        check_param_names(est, list(recommended_space()), "recommended_space")


def test_recommended_grid_search_runs(seq):
    U, Y = seq
    grid = {k: v[:2] for k, v in recommended_grid().items()}
    search = grid_search(small_esn(), U, Y, param_grid=grid, cv=ContiguousSplit(history=W))
    assert len(search.cv_results_["params"]) == 32
    noisy = small_esn(**search.best_params_).set_params(feedback_noise=0.01).fit(U, Y)
    assert not np.allclose(noisy.W_out_, small_esn(**search.best_params_)
                           .set_params(feedback_noise=0.0).fit(U, Y).W_out_)


# ------------------------------------------------------------------- optuna
optuna = pytest.importorskip("optuna")
from optuna.distributions import CategoricalDistribution, FloatDistribution  # noqa: E402
from optuna_integration import OptunaSearchCV  # noqa: E402

from sklearn_piesn.model_selection import dissertation_space, optuna_search  # noqa: E402
from sklearn_piesn.model_selection import open_storage  # noqa: E402

RIDGE = {"ridge": FloatDistribution(1e-7, 1e-2, log=True)}
COMPLETE = optuna.trial.TrialState.COMPLETE
FAIL = optuna.trial.TrialState.FAIL


@pytest.fixture(autouse=True)
def _optuna_quiet():
    old = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    yield
    optuna.logging.set_verbosity(old)


def n_complete(search):
    return sum(t.state == COMPLETE for t in search.trials_)


@pytest.mark.filterwarnings("ignore:OptunaSearchCV is experimental")
@pytest.mark.filterwarnings("ignore:Failed to report cross validation scores")  # one split
@pytest.mark.filterwarnings("ignore:`optuna.terminator` module has been deprecated")
def test_optunasearchcv_with_estimators(seq, vdp):
    U, Y = seq
    cv = ContiguousSplit(500, 300, history=W)
    search = OptunaSearchCV(small_esn(), RIDGE, cv=cv, n_trials=4, random_state=0)
    search.fit(U, Y)
    manual = small_esn(**search.best_params_).fit(U[:500], Y[:500])
    assert_allclose(search.best_score_, manual.score(U[500 - W:], Y[500 - W:]), rtol=1e-12)
    assert search.best_estimator_.predict(U[:10]).shape == (10,)
    # The physics-informed estimator, with u_colloc passed through untouched.
    Uv, Yv = vdp.U[:300], vdp.Y[:300]
    pi = small_pi(vdp, max_iter=2)
    search = OptunaSearchCV(pi, {"input_scaling": FloatDistribution(0.05, 0.95)}, n_trials=3,
                            cv=ContiguousSplit(200, 100, history=W), random_state=0,
                            error_score="raise")
    search.fit(Uv, Yv, u_colloc=[vdp.u_colloc])
    assert search.best_estimator_.validation_scores_  # the physics candidates were checked


def test_optuna_search_returns_a_fitted_optunasearchcv(seq):
    U, Y = seq
    cv = ContiguousSplit(500, 300, history=W)
    search = optuna_search(small_esn(), U, Y, param_space=RIDGE, n_trials=6, cv=cv,
                           random_state=0)
    assert isinstance(search, OptunaSearchCV)
    assert search.n_trials_ == 6 == n_complete(search) and search.cv is cv
    assert set(search.best_params_) == {"ridge"}
    manual = small_esn(**search.best_params_).fit(U[:500], Y[:500])
    assert_allclose(search.best_score_, manual.score(U[500 - W:], Y[500 - W:]), rtol=1e-12)
    assert search.best_score_ == max(t.value for t in search.trials_)
    refit = small_esn(**search.best_params_).fit(U, Y)
    assert_allclose(search.best_estimator_.W_out_, refit.W_out_)
    assert_allclose(search.predict(U[:50]), refit.predict(U[:50]))
    assert isinstance(search.study_.sampler, optuna.samplers.TPESampler)


def test_optuna_search_default_space_and_reproducible(seq):
    U, Y = seq
    a = optuna_search(small_esn(), U, Y, n_trials=3, random_state=1, refit=False)
    b = optuna_search(small_esn(), U, Y, n_trials=3, random_state=1, refit=False)
    assert set(a.best_params_) == set(dissertation_space())
    assert a.best_params_ == b.best_params_ and not hasattr(a, "best_estimator_")
    assert dissertation_space()["ridge"].log


def test_optuna_search_folds_are_free_runs(seq):
    """Every trial's value is the mean of the folds' free-run R^2, computed by hand."""
    U, Y = seq
    cv = ForwardChainingSplit(n_splits=3, val_size=150, history=W)
    search = optuna_search(small_esn(), U, Y, param_space=RIDGE, n_trials=3, cv=cv,
                           random_state=0, refit=False)
    trial = search.trials_[1]
    manual = []
    for k, v0 in enumerate([350, 500, 650]):
        est = small_esn(**trial.params).fit(U[:v0], Y[:v0])
        Y_hat = est.predict(U[v0:v0 + 150], U_past=U[v0 - W:v0], Y_past=Y[v0 - W:v0])
        manual.append(r2_score(Y[v0:v0 + 150], Y_hat))
        assert_allclose(trial.user_attrs[f"split{k}_test_score"], manual[-1], rtol=1e-12)
    assert_allclose(trial.value, np.mean(manual), rtol=1e-12)


def test_optuna_search_failed_trials(seq):
    U, Y = seq
    space = {"washout": CategoricalDistribution([W, 900])}  # 900 leaves no training rows
    search = optuna_search(small_esn(), U, Y, param_space=space, n_trials=6, random_state=0,
                           cv=ContiguousSplit(history=W), refit=False)
    states = {t.params["washout"]: t.state for t in search.trials_}
    assert states == {W: COMPLETE, 900: FAIL} and search.best_params_ == {"washout": W}
    with pytest.raises(RuntimeError, match="No trial of study .* completed"):
        optuna_search(small_esn(), U, Y, param_space={"washout": [900]}, n_trials=2,
                      cv=ContiguousSplit(history=W))


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"param_space": {"leak": FloatDistribution(0.1, 1)}},
         r"'leak' \(did you mean 'leak_rate'"),
        ({"param_space": {}}, "non-empty dict"),
        ({"param_space": {"ridge": []}}, "empty list"),
        ({"param_space": {"ridge": (1e-7, 1e-2)}}, None),  # a tuple is a list of choices
        ({"param_space": {"ridge": 1e-5}}, "Optuna distribution"),
        ({"cv": KFold(3)}, "lie after validation"),
        ({"cv": 3}, "KFold"),
        ({"storage": "study.txt"}, "cannot tell which storage"),
        ({"storage": "/nonexistent-dir/x.db"}, "does not exist"),
        ({"storage": "sqlite:////nonexistent-dir/x.db"}, "storage=.* cannot be opened"),
        ({"storage": "postgresql://me:secret@127.0.0.1:1/db"},
         r"storage='postgresql://me:\*\*\*@127.0.0.1:1/db' cannot be opened"),
        ({"storage": 3}, "storage must be"),
        ({"storage": optuna.storages.InMemoryStorage(), "n_jobs": 2, "n_trials": 2},
         "in-memory storage"),
        ({"sampler": "tpe"}, "sampler must be"),
        ({"n_trials": 0}, "n_trials"),
        ({"n_jobs": 0}, "n_jobs"),
        ({"error_score": "raise"}, "error_score must be a number"),
    ],
)
def test_optuna_search_bad_input(seq, kw, match):
    U, Y = seq
    kw = {"param_space": RIDGE, "n_trials": 1, **kw}
    if match is None:
        assert optuna_search(small_esn(), U, Y, refit=False, **kw).n_trials_ == 1
        return
    with pytest.raises(ValueError, match=match) as info:
        optuna_search(small_esn(), U, Y, **kw)
    assert "secret" not in str(info.value)
    assert "secret" not in str(info.value.__cause__)  # a traceback shows the cause too


def test_storage_error_hides_url_encoded_password():
    with pytest.raises(ValueError) as info:
        open_storage("postgresql://me:p%40ss@127.0.0.1:1/db")
    assert "p%40ss" not in str(info.value) and "p@ss" not in str(info.value)
    assert "***" in str(info.value) and info.value.__cause__ is None


def test_optuna_search_sqlite_study_continues(seq, tmp_path):
    U, Y = seq
    db = str(tmp_path / "search.db")
    kw = dict(param_space=RIDGE, storage=db, study_name="esn", refit=False)
    optuna_search(small_esn(), U, Y, n_trials=2, random_state=0, **kw)
    search = optuna_search(small_esn(), U, Y, n_trials=3, random_state=1, **kw)
    assert search.n_trials_ == 5
    assert len(optuna.load_study(study_name="esn", storage="sqlite:///" + db).trials) == 5


def test_continued_study_with_foreign_parameters_is_refused(seq, tmp_path):
    """OptunaSearchCV alone would log its refit error and refit the defaults."""
    U, Y = seq
    storage = str(tmp_path / "search.journal")
    study = optuna.create_study(study_name="old", storage=open_storage(storage),
                                direction="maximize")
    study.add_trial(optuna.trial.create_trial(
        params={"ridg": 1e-5}, distributions={"ridg": FloatDistribution(1e-7, 1e-2)}, value=1.0))
    with pytest.raises(ValueError, match=r"study 'old' in the storage names 'ridg' \(did you"):
        optuna_search(small_esn(), U, Y, param_space=RIDGE, n_trials=1, storage=storage,
                      study_name="old")


def test_optuna_search_n_jobs_grid_equals_sequential(seq):
    """Two processes share one study through a journal file: a seeded grid gives the
    same trials, each grid point once, and the same best as one process."""
    U, Y = seq
    grid = {"ridge": [1e-7, 1e-5, 1e-3], "input_scaling": [0.1, 0.5]}
    kw = dict(param_space={k: CategoricalDistribution(v) for k, v in grid.items()},
              n_trials=6, cv=ContiguousSplit(history=W))
    serial = optuna_search(small_esn(), U, Y, sampler=optuna.samplers.GridSampler(grid, seed=0),
                           **kw)
    parallel = optuna_search(small_esn(), U, Y, n_jobs=2,
                             sampler=optuna.samplers.GridSampler(grid, seed=0), **kw)
    assert sorted(t.number for t in parallel.trials_) == list(range(6))  # none lost or twice
    points = sorted(tuple(sorted(t.params.items())) for t in parallel.trials_)
    assert points == sorted(tuple(sorted(p.items())) for p in ParameterGrid(grid))
    by_number = {t.number: (t.params, t.value) for t in serial.trials_}
    for t in parallel.trials_:
        assert by_number[t.number][0] == t.params
        assert_allclose(by_number[t.number][1], t.value, rtol=1e-12)
    assert parallel.best_params_ == serial.best_params_
    assert_allclose(parallel.best_estimator_.W_out_, serial.best_estimator_.W_out_)
    assert isinstance(parallel.study_._storage, optuna.storages.InMemoryStorage)
    assert parallel.n_trials == 0  # the trials ran in the workers


def test_recommended_space():
    space = recommended_space()
    published = dissertation_space()
    for name in ("ridge", "input_scaling", "feedback_scaling", "spectral_radius"):
        assert space[name].low <= published[name].low and space[name].high >= published[name].high
    grid = recommended_grid()
    for name in ("input_scaling", "feedback_scaling", "ridge", "leak_rate"):
        assert space[name].low <= min(grid[name]) and max(grid[name]) <= space[name].high
    assert space["ridge"].log and space["leak_rate"].log
    noise = space["feedback_noise"].choices
    assert noise[0] == 0.0 and list(noise) == sorted(noise) and max(noise) <= 0.05


def test_recommended_space_search_runs(seq):
    U, Y = seq
    search = optuna_search(small_esn(), U, Y, param_space=recommended_space(), n_trials=4,
                           random_state=0, cv=ContiguousSplit(history=W))
    assert n_complete(search) >= 1
    assert search.best_params_["feedback_noise"] in recommended_space()["feedback_noise"].choices


WORKER = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {repo!r})
    sys.path.insert(0, {tests!r})
    import optuna
    from optuna.distributions import FloatDistribution
    from sklearn_piesn import ESNRegressor
    from sklearn_piesn.model_selection import ContiguousSplit, optuna_search
    from conftest import first_order_plant

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    U, Y = first_order_plant(800)
    optuna_search(ESNRegressor(n_reservoir=30, washout={w}, random_state=0), U, Y,
                  param_space={{"ridge": FloatDistribution(1e-7, 1e-2, log=True),
                                "input_scaling": FloatDistribution(0.05, 0.95)}},
                  n_trials=int(sys.argv[3]), cv=ContiguousSplit(history={w}),
                  storage=sys.argv[1], study_name="shared", random_state=int(sys.argv[2]),
                  refit=False)
    """
)


@pytest.mark.parametrize(
    "filename", ["study.journal", pytest.param("study.db", marks=pytest.mark.slow)]
)
def test_one_study_from_two_worker_processes(tmp_path, filename):
    script = tmp_path / "worker.py"
    script.write_text(WORKER.format(repo=REPO, tests=os.path.join(REPO, "tests"), w=W))
    storage = str(tmp_path / filename)
    if filename.endswith(".db"):
        # SQLite: create the tables and the study once, then start the workers.
        optuna.create_study(study_name="shared", storage="sqlite:///" + storage,
                            direction="maximize")
    n = {0: 5, 1: 4}
    procs = [
        subprocess.Popen([sys.executable, str(script), storage, str(seed), str(n[seed])],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for seed in n
    ]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    trials = optuna.load_study(study_name="shared", storage=open_storage(storage)).trials
    assert len(trials) == sum(n.values())  # both workers' trials are in the one study
    assert sorted(t.number for t in trials) == list(range(sum(n.values())))  # no duplicate
    assert all(t.state == COMPLETE for t in trials)


@pytest.mark.parametrize("module", ["_split", "_spaces", "_storage", "_grid", "_optuna",
                                    "_scoring"])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    mod = importlib.import_module(f"sklearn_piesn.model_selection.{module}")
    result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_an_unstable_refit_gives_way_to_the_next_candidate():
    # Scored on its 500-row fold, ridge 1e-5 wins; refit on all 800 rows its
    # free run leaves the output range (noisy four-tank, two levels
    # measured), so the search keeps the next candidate and says which it
    # passed over.
    from sklearn_piesn.datasets import make_four_tank

    d = make_four_tank(observed=("h1", "h2"), noise=0.02, random_state=0)
    U, Y = d.U[:800], d.Y[:800]
    base = ESNRegressor(n_reservoir=400, washout=50, input_range=d.input_range,
                        output_range=d.output_range, random_state=0, input_scaling=0.0696,
                        feedback_scaling=0.357, spectral_radius=0.224, leak_rate=0.157,
                        feedback_noise=0.02)
    cv = ContiguousSplit(500, 300, history=50)
    with pytest.warns(UnstableRefitWarning, match="keeps the next stable one") as rec:
        search = grid_search(base, U, Y, param_grid={"ridge": [1e-5, 1e-3]}, cv=cv)
    assert rec[0].filename == __file__           # at the user's call, not in the package
    scores = search.cv_results_["mean_test_score"]
    assert scores[0] > scores[1]                       # the fold prefers the weak ridge
    assert search.best_params_ == {"ridge": 1e-3}      # its refit diverges
    assert search.rejected_refits_ == [{"ridge": 1e-5}]
    assert search.best_index_ == 1 and search.best_score_ == scores[1]
    unstable = clone(base).set_params(ridge=1e-5).fit(U, Y)
    assert unstable._evaluate_free_run(U[450:], Y[450:]).unstable
    P = search.best_estimator_.predict(d.U[800:], U_past=U, Y_past=Y)
    assert not search.best_estimator_.output_excursion(P).far
    # the same estimator as a Pipeline's last step, with the default split: its
    # history is the step's washout, and its refit is probed as well
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer
    pipe = Pipeline([("identity", FunctionTransformer()), ("esn", base)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        piped = grid_search(pipe, U, Y, param_grid={"esn__ridge": [1e-5, 1e-3]})
    assert piped.cv.history == 50
    assert not [w for w in caught if "history" in str(w.message)]
    assert [w.category for w in caught].count(UnstableRefitWarning) == 1
    assert_allclose(piped.cv_results_["mean_test_score"], scores, rtol=1e-12)
    assert piped.best_params_ == {"esn__ridge": 1e-3}
    assert piped.rejected_refits_ == [{"esn__ridge": 1e-5}]
    # with one try only, no stable refit is found: the unstable best is returned, and said
    import sklearn_piesn.model_selection._common as common
    try:
        common.REFIT_TRIES, tries = 1, common.REFIT_TRIES
        with pytest.warns(UnstableRefitWarning, match="unstable there"):
            search = grid_search(base, U, Y, param_grid={"ridge": [1e-5, 1e-3]}, cv=cv)
    finally:
        common.REFIT_TRIES = tries
    assert search.best_params_ == {"ridge": 1e-5} and search.rejected_refits_ == [{"ridge": 1e-5}]


def test_physics_scorer_rewards_following_the_physics():
    # Exact Euler physics of dy/dt = -y + u: a PI-ESN that uses it follows
    # the physics over the scored block better than the same network with
    # the plain ESN readout, and the score is minus that deviation.
    from sklearn_piesn.model_selection import make_physics_scorer
    from test_piesn import first_order_data, first_order_residual

    U, Y = first_order_data(1500, seed=2)
    pi = PhysicsInformedESNRegressor(n_reservoir=40, washout=20, random_state=0,
                                     input_range=(0, 1), output_range=(0, 1),
                                     residual=first_order_residual)
    pi.fit(U[:400], Y[:400], u_colloc=[U[400:1000]])
    assert pi.physics_weight_ > 0
    scorer = make_physics_scorer()
    block_U, block_Y = U[1000:1300], Y[1000:1300]
    good = scorer(pi, block_U, block_Y)
    esn_like = clone(pi)
    esn_like.__dict__.update(pi.__dict__)
    esn_like.W_out_ = pi.W_out_ridge_.copy()
    assert scorer(esn_like, block_U, block_Y) < good <= 0
    # the measured outputs after the history are not used
    assert scorer(pi, block_U, block_Y + np.r_[np.zeros(20), np.ones(280)][:, None]) == good
    with pytest.raises(TypeError, match="make_physics_scorer"):
        scorer(ESNRegressor(n_reservoir=10, washout=5).fit(U[:200], Y[:200]), block_U, block_Y)
