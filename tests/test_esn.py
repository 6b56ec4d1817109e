"""Behaviour of ESNRegressor: equations, time convention, continuation, errors."""

import pickle
import re
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit, cross_validate
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer

from sklearn_piesn import ESNRegressor
from sklearn_piesn.exceptions import ShortHistoryWarning

from conftest import first_order_plant, nonlinear_plant


def _hand_written_states(est, U, Y):
    """Eq. 26 written out step by step, with the estimator's own scaling."""
    Us = est.input_scaler_.transform(U)
    Ys = est.output_scaler_.transform(Y.reshape(len(Y), -1))
    a = est.leak_rate
    x = np.zeros(est.n_reservoir)
    y_prev = np.zeros(Ys.shape[1])
    states = []
    for n in range(len(Us)):
        pre = est.W_in_ @ Us[n] + est.W_ @ x + est.W_fb_ @ y_prev + est.W_b_
        x = (1 - a) * x + a * np.tanh(pre)
        states.append(x)
        y_prev = Ys[n]
    return np.array(states), Ys


def test_teacher_forcing_matches_hand_written_loop(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=20, leak_rate=0.6, bias_scaling=0.2, washout=10,
                       ridge=1e-6, random_state=1).fit(U[:300], Y[:300])
    X, Ys = _hand_written_states(est, U[:300], Y[:300])
    w = est.washout
    expected = np.linalg.solve(X[w:].T @ X[w:] + 1e-6 * np.eye(20), X[w:].T @ Ys[w:]).T
    assert_allclose(est.W_out_, expected, rtol=1e-8, atol=1e-10)


def test_free_run_matches_hand_written_loop(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=15, leak_rate=0.7, washout=5, readout_input=True,
                       fit_intercept=True, random_state=2).fit(U[:200], Y[:200])
    Us = est.input_scaler_.transform(U[200:260])
    x, y = np.zeros(15), np.zeros(2)
    out = []
    for n in range(len(Us)):
        pre = est.W_in_ @ Us[n] + est.W_ @ x + est.W_fb_ @ y + est.W_b_
        x = 0.3 * x + 0.7 * np.tanh(pre)
        y = est.W_out_ @ np.concatenate([x, Us[n], [1.0]])
        out.append(y)
    expected = est.output_scaler_.inverse_transform(np.array(out))
    assert_allclose(est.predict(U[200:260]), expected, rtol=1e-10, atol=1e-12)


def test_time_convention_state_n_sees_u_n_and_y_n_minus_1(mimo_data):
    """Perturbing Y[k] first changes the state at k+1; perturbing U[k] at k."""
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=10, washout=0, random_state=0).fit(U[:100], Y[:100])
    X0, _ = _hand_written_states(est, U[:50], Y[:50])
    from sklearn_piesn._reservoir import teacher_forced_states
    Us = est.input_scaler_.transform(U[:50])
    Ys = est.output_scaler_.transform(Y[:50])
    zero = np.zeros(10), np.zeros(2)
    base = teacher_forced_states(Us, Ys, est._reservoir, *zero)
    assert_allclose(base, X0, atol=1e-12)
    k = 20
    Yp = Ys.copy(); Yp[k] += 0.5
    moved = np.abs(teacher_forced_states(Us, Yp, est._reservoir, *zero) - base).max(axis=1)
    assert np.all(moved[: k + 1] == 0) and moved[k + 1] > 0
    Up = Us.copy(); Up[k] += 0.5
    moved = np.abs(teacher_forced_states(Up, Ys, est._reservoir, *zero) - base).max(axis=1)
    assert np.all(moved[:k] == 0) and moved[k] > 0


def test_continuation_equals_one_longer_run(mimo_data):
    """predict(U_b, U_past=U_a, Y_past=Y_a) is the tail of one run over U_a+U_b
    teacher-forced on U_a and free-running on U_b."""
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=40, leak_rate=0.5, washout=20, random_state=3)
    est.fit(U[:400], Y[:400])
    Y_hat = est.predict(U[400:600], U_past=U[:400], Y_past=Y[:400])
    # Split the history differently: drive 300 steps, then 100 more by teacher
    # forcing inside a longer history; the free-run tail must not change.
    Y_hat2 = est.predict(U[400:600], U_past=U[100:400], Y_past=Y[100:400])
    # Different history lengths only differ through the fading initial state.
    assert np.abs(Y_hat - Y_hat2).max() < 1e-3
    # And exactly: continuation from the full history equals a single run of
    # the hand-written loop.
    Us = est.input_scaler_.transform(U[:600])
    Ys = est.output_scaler_.transform(Y[:600])
    x, y = np.zeros(40), np.zeros(2)
    out = []
    for n in range(600):
        pre = est.W_in_ @ Us[n] + est.W_ @ x + est.W_fb_ @ y + est.W_b_
        x = 0.5 * x + 0.5 * np.tanh(pre)
        y_hat = est.W_out_ @ x
        out.append(y_hat)
        y = Ys[n] if n < 400 else y_hat
    expected = est.output_scaler_.inverse_transform(np.array(out[400:]))
    assert_allclose(Y_hat, expected, rtol=1e-10, atol=1e-12)


def test_first_order_linear_plant_free_run_nrmse_below_one_percent():
    U, Y = first_order_plant(3000, seed=4)
    est = ESNRegressor(n_reservoir=100, ridge=1e-7, random_state=0).fit(U[:1000], Y[:1000])
    Y_hat = est.predict(U[1000:], U_past=U[:1000], Y_past=Y[:1000])
    nrmse = np.sqrt(np.mean((Y_hat - Y[1000:]) ** 2)) / (Y.max() - Y.min())
    assert nrmse < 0.01


def test_multiple_sequences_equal_stacked_design_matrices(mimo_data):
    U, Y = mimo_data
    parts = [(U[:300], Y[:300]), (U[500:700], Y[500:700]), (U[900:1300], Y[900:1300])]
    est = ESNRegressor(n_reservoir=25, washout=15, ridge=1e-4, random_state=5)
    est.fit([p[0] for p in parts], [p[1] for p in parts])
    Xs, Ts = [], []
    for u, y in parts:
        X, Ys = _hand_written_states(est, u, y)
        Xs.append(X[15:]); Ts.append(Ys[15:])
    X, T = np.vstack(Xs), np.vstack(Ts)
    expected = np.linalg.solve(X.T @ X + 1e-4 * np.eye(25), X.T @ T).T
    assert_allclose(est.W_out_, expected, rtol=1e-8, atol=1e-10)
    # The scalers are fitted on all sequences together.
    assert_allclose(est.input_scaler_.offset_, np.vstack([p[0] for p in parts]).min(0))


def test_determinism_and_idempotence(mimo_data):
    U, Y = mimo_data
    a = ESNRegressor(n_reservoir=30, random_state=7).fit(U[:400], Y[:400])
    b = ESNRegressor(n_reservoir=30, random_state=7).fit(U[:400], Y[:400])
    c = ESNRegressor(n_reservoir=30, random_state=8).fit(U[:400], Y[:400])
    assert_array_equal(a.W_out_, b.W_out_)
    assert not np.allclose(a.W_, c.W_)
    W_first = a.W_out_.copy()
    a.fit(U[:400], Y[:400])
    assert_array_equal(a.W_out_, W_first)


def test_weights_follow_section_4_3():
    U, Y = nonlinear_plant(300)
    est = ESNRegressor(n_reservoir=300, spectral_radius=0.7, input_scaling=0.3,
                       feedback_scaling=0.2, bias_scaling=0.4, washout=0,
                       random_state=0).fit(U, Y)
    assert_allclose(np.abs(np.linalg.eigvals(est.W_)).max(), 0.7, rtol=1e-8)
    assert set(np.unique(est.W_in_)) <= {-0.3, 0.0, 0.3}
    assert abs(np.mean(est.W_in_ == 0) - 0.5) < 0.05
    assert abs(np.mean(est.W_in_ == 0.3) - 0.25) < 0.05
    assert np.abs(est.W_fb_).max() <= 0.2 and np.abs(est.W_fb_).max() > 0.19
    assert np.abs(est.W_b_).max() <= 0.4 and np.abs(est.W_b_).max() > 0.39
    sparse = ESNRegressor(n_reservoir=200, reservoir_connectivity=0.1, washout=0,
                          random_state=0).fit(U, Y)
    assert abs(np.mean(sparse.W_ != 0) - 0.1) < 0.02
    assert_allclose(np.abs(np.linalg.eigvals(sparse.W_)).max(), 0.8, rtol=1e-6)


def test_scaling_is_internal_predictions_in_user_units():
    U, Y = first_order_plant(1500, seed=1)
    est = ESNRegressor(n_reservoir=60, random_state=0).fit(U[:1000], Y[:1000])
    big = clone(est).fit(1e4 * U[:1000] + 3, 1e6 * Y[:1000] - 7)
    assert_allclose(big.predict(1e4 * U[1000:] + 3), 1e6 * est.predict(U[1000:]) - 7,
                    rtol=1e-6, atol=1e-3)


def test_pickle_round_trip(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=30, random_state=0).fit(U[:500], Y[:500])
    again = pickle.loads(pickle.dumps(est))
    assert_array_equal(again.predict(U[500:700]), est.predict(U[500:700]))


def test_score_uses_washout_rows_as_history(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=50, washout=30, random_state=0).fit(U[:600], Y[:600])
    from sklearn.metrics import r2_score
    Y_hat = est.predict(U[630:900], U_past=U[600:630], Y_past=Y[600:630])
    assert est.score(U[600:900], Y[600:900]) == pytest.approx(r2_score(Y[630:900], Y_hat))


def test_free_run_outputs_obey_the_bound_of_a_tanh_reservoir():
    # Whatever the feedback does, a state of tanh units lies in [-1, 1]^N (a
    # convex combination for leak rates below 1), so each scaled output is
    # bounded by the absolute row sum of W_out: a state update that leaks
    # outside the hypercube (a wrong leak formula, a missing tanh) breaks it.
    U, Y = first_order_plant(600)
    est = ESNRegressor(n_reservoir=40, feedback_scaling=5.0, spectral_radius=1.5,
                       leak_rate=0.7, ridge=0.0, washout=0, random_state=0).fit(U[:300], Y[:300])
    X, Y_s = est._free_run_scaled(est.input_scaler_.transform(U[300:]),
                                  np.zeros(40), np.zeros(1))
    assert np.abs(X).max() <= 1.0
    bound = np.abs(est.W_out_).sum(axis=1)
    assert np.all(np.abs(Y_s) <= bound + 1e-12)
    # the strong feedback drives units into saturation: the bound is tested
    # where it binds
    assert np.abs(X).max() > 0.99


def test_pipeline_cross_validate_and_clone(mimo_data):
    U, Y = mimo_data
    pipe = Pipeline([("id", FunctionTransformer()),
                     ("esn", ESNRegressor(n_reservoir=40, washout=20, random_state=0))])
    res = cross_validate(pipe, U[:900], Y[:900], cv=TimeSeriesSplit(3))
    assert np.all(np.isfinite(res["test_score"]))
    assert res["test_score"].mean() > 0.5
    assert clone(pipe).get_params()["esn__n_reservoir"] == 40


def test_grid_search_beats_a_bad_default(mimo_data):
    U, Y = mimo_data
    bad = ESNRegressor(n_reservoir=50, input_scaling=3.0, feedback_scaling=3.0,
                       spectral_radius=1.4, leak_rate=0.05, ridge=1e-1,
                       washout=30, random_state=0)
    grid = {"input_scaling": [0.1, 3.0], "feedback_scaling": [0.1, 3.0],
            "ridge": [1e-6, 1e-1], "spectral_radius": [0.8, 1.4], "leak_rate": [0.05, 1.0]}
    search = GridSearchCV(bad, grid, cv=TimeSeriesSplit(3)).fit(U[:1000], Y[:1000])
    test_U, test_Y = U[1000:], Y[1000:]
    best_r2 = search.best_estimator_.score(test_U, test_Y)
    bad_r2 = bad.fit(U[:1000], Y[:1000]).score(test_U, test_Y)
    # Unexplained variance on unseen data at least halves.
    assert (1 - best_r2) < 0.6 * (1 - bad_r2)
    assert search.best_params_["leak_rate"] == 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"spectral_radius": -0.1}, "spectral_radius"),
        ({"leak_rate": 0.0}, "leak_rate"),
        ({"leak_rate": 1.5}, "leak_rate"),
        ({"n_reservoir": 0}, "n_reservoir"),
        ({"input_connectivity": 2.0}, "input_connectivity"),
    ],
)
def test_bad_parameters(kwargs, match, linear_data):
    U, Y = linear_data
    with pytest.raises(ValueError, match=match):
        ESNRegressor(**kwargs).fit(U, Y)


def test_bad_inputs(linear_data, mimo_data):
    U, Y = linear_data
    Ub = U.copy(); Ub[5, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ESNRegressor().fit(Ub, Y)
    Yb = Y.copy(); Yb[7] = np.inf
    with pytest.raises(ValueError, match="infinity"):
        ESNRegressor().fit(U, Yb)
    with pytest.raises(ValueError, match="washout"):
        ESNRegressor(washout=2000).fit(U, Y)
    with pytest.raises(ValueError, match="U has no steps"):
        ESNRegressor().fit(U[:0], Y[:0])
    with pytest.raises(ValueError, match="empty sequence"):
        ESNRegressor().fit([U[:100], U[:0]], [Y[:100], Y[:0]])
    with pytest.raises(ValueError, match="same number of sequences"):
        ESNRegressor(washout=5).fit([U[:100], U[100:200]], [Y[:100]])
    # a 3-D U with a 2-D Y: the message says which is which
    with pytest.raises(ValueError, match="U holds a collection of sequences .* but Y is a "
                                         "single sequence"):
        ESNRegressor(washout=5).fit(U[None, :100], Y[:100])
    est = ESNRegressor(n_reservoir=20, random_state=0).fit(U[:500], Y[:500])
    with pytest.raises(ValueError, match="expecting 1 features"):
        est.predict(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="U_past has 100 steps but Y_past has 99"):
        est.predict(U[500:], U_past=U[400:500], Y_past=Y[401:500])
    with pytest.raises(ValueError, match="without U_past"):
        est.predict(U[500:], Y_past=Y[:500])
    with pytest.raises(ValueError, match="together"):
        est.predict(U[500:], U_past=U[:500])
    Yp = Y[:500].copy(); Yp[3] = np.nan
    with pytest.raises(ValueError, match="Y_past contains NaN"):
        est.predict(U[500:], U_past=U[:500], Y_past=Yp)


def test_errors_name_the_argument_passed(linear_data, mimo_data):
    # scikit-learn's own messages say X and y; the caller passed U, Y or U_past
    import scipy.sparse as sp

    U, Y = mimo_data
    Ub = U.copy(); Ub[5, 1] = np.nan
    Yb = Y.copy(); Yb[7, 0] = np.inf
    with pytest.raises(ValueError, match=r"^Input U contains NaN"):
        ESNRegressor().fit(Ub, Y)
    with pytest.raises(ValueError, match=r"^Input Y contains NaN or infinity"):
        ESNRegressor().fit(U, Yb)
    with pytest.raises(ValueError, match=r"^Input Y\[1\] contains NaN"):
        ESNRegressor(washout=5).fit([U[:100], U[100:200]], [Y[:100], Yb[:100]])
    with pytest.raises(TypeError, match=r"^U is a sparse matrix"):
        ESNRegressor().fit(sp.csr_matrix(U), Y)
    with pytest.raises(ValueError, match="U has 1500 steps but Y has 1499"):
        ESNRegressor().fit(U, Y[:-1])
    est = ESNRegressor(n_reservoir=20, washout=20, random_state=0).fit(U[:500], Y[:500])
    with pytest.raises(ValueError, match=r"^Input U contains NaN"):
        est.predict(Ub)
    with pytest.raises(ValueError, match=r"^Input U contains NaN"):
        est.score(Ub[:100], Y[:100])
    with pytest.raises(TypeError, match=r"^U is a sparse matrix"):
        est.predict(sp.csr_matrix(U))
    with pytest.raises(ValueError, match=r"^Input U_past contains NaN"):
        est.predict(U[500:], U_past=Ub[:500], Y_past=Y[:500])
    with pytest.raises(ValueError, match=r"^U_past has 1 input columns"):
        est.predict(U[500:], U_past=U[:500, :1], Y_past=Y[:500])
    with pytest.raises(ValueError, match=r"^Input U_past\[1\] contains NaN"):
        est.predict(np.stack([U[:10]] * 2), U_past=[U[:50], Ub[:50]], Y_past=[Y[:50]] * 2)
    # scikit-learn's messages for these say "samples" and print the array
    with pytest.raises(ValueError, match=r"^U must be 2-D.*U.reshape\(-1, 1\)"):
        ESNRegressor().fit(U[:, 0], Y[:, 0])
    with pytest.raises(ValueError, match=r"^U has no steps \(shape \(0, 2\)\)"):
        ESNRegressor().fit(U[:0], Y[:0])
    with pytest.raises(ValueError, match=r"^U must be 2-D"):
        est.predict(U[:10, 0])
    with pytest.raises(ValueError, match=r"^U_past must be 2-D"):
        est.predict(U[500:], U_past=U[:500, 0], Y_past=Y[:500])

def test_known_ranges_fix_the_minmax_scaling():
    rng = np.random.default_rng(0)
    U = np.repeat(rng.uniform(1.0, 2.0, (12, 2)), 25, axis=0)
    Y = np.cumsum(U, axis=0)[:, :1] * 0.01
    est = ESNRegressor(n_reservoir=30, random_state=0, input_range=(0.0, (5.0, 4.0)),
                       output_range=(-1.0, 10.0)).fit(U, Y)
    np.testing.assert_allclose(est.input_scaler_.transform(np.array([[0.0, 0.0], [5.0, 4.0]])),
                               [[0.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(est.output_scaler_.offset_, [-1.0])
    np.testing.assert_allclose(est.output_scaler_.scale_, [11.0])
    # Ranges equal to the data's min and max reproduce the default fit exactly.
    same = ESNRegressor(n_reservoir=30, random_state=0, input_range=(U.min(0), U.max(0)),
                        output_range=(Y.min(0), Y.max(0))).fit(U, Y)
    plain = ESNRegressor(n_reservoir=30, random_state=0).fit(U, Y)
    np.testing.assert_allclose(same.W_out_, plain.W_out_, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(same.predict(U[:50]), plain.predict(U[:50]), rtol=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(input_range=(2.0, 1.0)), "input_range needs finite bounds with hi > lo"),
    (dict(input_range=((0, 0, 0), (1, 1, 1))), "input_range must be a pair"),
    (dict(output_range=(0.0, np.inf)), "output_range needs finite"),
    (dict(output_range=(0.0,)), "output_range must be a pair"),
    (dict(input_range=((0, 0), (5, 5, 5))), "input_range must be a pair"),   # ragged
    (dict(input_range=(0, (5, -1))), "input_range must be a pair"),   # ragged
    (dict(input_range=(0.0, 1.0), scaling="standard"), "needs scaling='minmax'"),
])
def test_bad_ranges_name_the_parameter(kwargs, match):
    U = np.linspace(0, 1, 200)[:, None]
    with pytest.raises(ValueError, match=match):
        ESNRegressor(n_reservoir=10, washout=5, **kwargs).fit(U, U[:, 0])


def test_a_transposed_range_is_named_as_such():
    U = np.linspace(0, 1, 200)[:, None]
    Y3 = np.c_[U, 2 * U, 3 * U]
    rows = np.array([[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]])   # one (lo, hi) row per column
    with pytest.raises(ValueError, match=r"has shape \(3, 2\): transposed\? Pass it as "
                                         r"\(lo, hi\), shape \(2, 3\)"):
        ESNRegressor(n_reservoir=10, washout=5, output_range=rows).fit(U, Y3)
    Y2 = Y3[:, :2]
    with pytest.raises(ValueError, match=r"row 0 the lows; a range given as one \(lo, hi\) "
                                         r"row per column is transposed"):
        ESNRegressor(n_reservoir=10, washout=5, output_range=[[0.0, 1.0], [0.5, 0.2]]).fit(U, Y2)
    ESNRegressor(n_reservoir=10, washout=5, output_range=rows.T).fit(U, Y3)


@pytest.mark.parametrize("random_state", [0, 3])
def test_large_reservoir_has_the_requested_spectral_radius(random_state):
    # Seeds 0 and 3 are ones where an ARPACK dominant-eigenvalue search stopped
    # at a smaller eigenvalue on the crowded rim of the spectrum (rho 0.813
    # and 0.804 instead of 0.8).
    U = np.random.default_rng(0).uniform(size=(60, 1))
    est = ESNRegressor(n_reservoir=800, spectral_radius=0.8, washout=5,
                       random_state=random_state).fit(U, U[:, 0])
    assert abs(np.abs(np.linalg.eigvals(est.W_)).max() - 0.8) < 1e-9


def test_fits_in_threads_equal_sequential_fits_and_leave_blas_alone():
    # The estimators set no process-wide state: four fits running at once in
    # threads give exactly the sequential results, and BLAS keeps its threads.
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_info

    def blas_threads():
        return {i["filepath"]: i["num_threads"] for i in threadpool_info()
                if i["user_api"] == "blas"}

    U, Y = nonlinear_plant(3000)
    before = blas_threads()

    def fit_predict(seed):
        est = ESNRegressor(n_reservoir=300, washout=20, feedback_noise=0.01,
                           random_state=seed).fit(U[:2500], Y[:2500])
        seen = blas_threads()
        return est.predict(U[2500:], U_past=U[:2500], Y_past=Y[:2500]), seen

    sequential = [fit_predict(seed)[0] for seed in range(4)]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(fit_predict, range(4)))
    for seq, (thr, seen) in zip(sequential, threaded):
        assert_array_equal(seq, thr)
        assert seen == before
    assert blas_threads() == before


# A plain ESN is numpy and scikit-learn only: torch (a second or more of import
# time) is loaded where physics runs.  The script's last line fits a PI-ESN with
# a residual, which must import torch: the probe sees an import when there is one.
_PLAIN_ESN_RUN = """
import sys
import numpy as np
from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor, PhysicsLossESNRegressor
rng = np.random.default_rng(0)
U = np.repeat(rng.uniform(0, 1, 30), 20)[:, None]
Y = np.convolve(U[:, 0], np.full(10, 0.1))[:len(U)]
est = ESNRegressor(n_reservoir=30, washout=10, random_state=0).fit(U[:400], Y[:400])
est.predict(U[400:])
P = est.predict(U[400:], U_past=U[:400], Y_past=Y[:400])
est.predict(np.stack([U[400:]] * 3), U_past=U[:400], Y_past=Y[:400])
est.score(U[400:], Y[400:])
est.output_excursion(P)
PhysicsInformedESNRegressor(n_reservoir=30, washout=10).fit(U[:400], Y[:400]).predict(U[400:])
print(sorted(m for m in sys.modules if m == "torch" or m.startswith("torch.")))
PhysicsLossESNRegressor(n_reservoir=30, washout=10, pretraining="physics", max_iter=1,
                        residual=lambda y_next, y, u: y_next - y).fit(
    U[:400], Y[:400], u_colloc=[U[400:]])
print("torch" in sys.modules)
"""


def test_plain_esn_fit_and_predict_do_not_import_torch():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _PLAIN_ESN_RUN], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["[]", "True"]


# ------------------------------------------------- feedback noise (issue 15)
def test_zero_feedback_noise_is_the_plain_ridge_fit():
    # Without feedback noise the readout solves the ridge normal equations of
    # the teacher-forced states driven by the measured outputs (eq. 22-23),
    # rebuilt here from the fitted matrices.  A Cholesky solve is backward
    # stable, so the equations hold to a few ulps of ||A|| ||W|| on any CPU
    # and BLAS, however ill-conditioned A is; a readout fitted with noise, or
    # on differently driven states, misses them by orders of magnitude more.
    U, Y = nonlinear_plant(1500)
    kw = dict(n_reservoir=60, leak_rate=0.7, washout=20, readout_input=True,
              fit_intercept=True, random_state=3)
    est = ESNRegressor(**kw).fit(U[:1000], Y[:1000])
    Us, Ys = est.input_scaler_.transform(U[:1000]), est.output_scaler_.transform(Y[:1000])
    x, states = np.zeros(60), []
    fed = np.vstack([np.zeros(2), Ys[:-1]])
    for n in range(1000):
        pre = np.tanh(est.W_in_ @ Us[n] + est.W_ @ x + est.W_fb_ @ fed[n] + est.W_b_)
        x = 0.3 * x + 0.7 * pre
        states.append(x)
    Phi = np.hstack([np.array(states), Us, np.ones((1000, 1))])[20:]
    penalty = np.full(Phi.shape[1], est.ridge)
    penalty[-1] = 0.0                          # the intercept is not penalised
    A = Phi.T @ Phi + np.diag(penalty)
    C = Phi.T @ Ys[20:]

    def backward_error(W_out):
        return np.linalg.norm(A @ W_out.T - C) / (np.linalg.norm(A) * np.linalg.norm(W_out))

    assert backward_error(est.W_out_) < 1e-12
    noisy = ESNRegressor(**kw, feedback_noise=1e-3).fit(U[:1000], Y[:1000])
    assert_array_equal(noisy.W_, est.W_)
    assert backward_error(noisy.W_out_) > 1e-9


def test_feedback_noise_is_seeded_and_changes_the_fit():
    U, Y = nonlinear_plant(1500)
    kw = dict(n_reservoir=60, washout=20, feedback_noise=0.02)
    a = ESNRegressor(**kw, random_state=5).fit(U[:1000], Y[:1000])
    b = ESNRegressor(**kw, random_state=5).fit(U[:1000], Y[:1000])
    c = ESNRegressor(**kw, random_state=6).fit(U[:1000], Y[:1000])
    plain = ESNRegressor(n_reservoir=60, washout=20, random_state=5).fit(U[:1000], Y[:1000])
    assert_array_equal(a.W_out_, b.W_out_)
    assert not np.allclose(a.W_out_, c.W_out_)
    # Same reservoir, different readout: the noise acts only on the readout.
    assert_array_equal(a.W_, plain.W_)
    assert np.abs(a.W_out_ - plain.W_out_).max() > 1e-3


def test_feedback_noise_is_the_teacher_forcing_of_noisy_feedback():
    # The readout equals the ridge solution over states driven by the
    # measured outputs plus Gaussian noise of the stated std, drawn after the
    # reservoir from the same generator.
    U, Y = nonlinear_plant(400)
    est = ESNRegressor(n_reservoir=25, washout=10, ridge=1e-6, feedback_noise=0.05,
                       random_state=0).fit(U, Y)
    rng = np.random.RandomState(0)
    rng.uniform(-1, 1, size=(25, 25))          # W
    rng.uniform(size=(25, 2))                  # W_in's draw
    rng.uniform(-0.1, 0.1, size=(25, 2))       # W_fb
    rng.uniform(-0.0, 0.0, size=25)            # W_b
    noise = rng.normal(0.0, 0.05, size=(400, 2))
    Us, Ys = est.input_scaler_.transform(U), est.output_scaler_.transform(Y)
    x, states = np.zeros(25), []
    fed = np.vstack([np.zeros(2), Ys[:-1]]) + noise
    for n in range(400):
        x = np.tanh(est.W_in_ @ Us[n] + est.W_ @ x + est.W_fb_ @ fed[n])
        states.append(x)
    X = np.array(states)[10:]
    expected = np.linalg.solve(X.T @ X + 1e-6 * np.eye(25), X.T @ Ys[10:]).T
    assert_allclose(est.W_out_, expected, rtol=1e-7, atol=1e-10)


# ------------------------------------------------ range and stability checks
def _late_divergence():
    """Two ESNs on noisy data: one whose free run diverges only after ~700 steps.

    With ridge 1e-9 and strong feedback the free run over a 100-step block
    looks fine (it even scores better there) but leaves the output range
    later; feedback noise during training keeps the same reservoir stable,
    also at the corners of the input box that the stability probe visits
    (0.05 was enough inside the box, not with both inputs at 1).
    """
    U, Y = nonlinear_plant(4000)
    Yn = Y + np.random.default_rng(0).normal(0, 0.03, Y.shape)
    kw = dict(n_reservoir=100, washout=20, ridge=1e-9, feedback_scaling=2.0,
              spectral_radius=0.9, random_state=10,
              output_range=(Y.min(0) - 0.05, Y.max(0) + 0.05))
    late = ESNRegressor(**kw).fit(U[:800], Yn[:800])
    stable = ESNRegressor(**kw, feedback_noise=0.3).fit(U[:800], Yn[:800])
    return U, Yn, late, stable


def test_range_warning_fires_on_an_unstable_readout_only():
    import pandas as pd

    from sklearn_piesn import OutputRangeWarning

    U, Y, late, stable = _late_divergence()
    with warnings.catch_warnings():
        warnings.simplefilter("error", OutputRangeWarning)
        P_stable = stable.predict(U[820:3820], U_past=U[800:820], Y_past=Y[800:820])
    with pytest.warns(OutputRangeWarning, match="ridge.*feedback_scaling.*feedback_noise") as rec:
        P = late.predict(U[820:3820], U_past=U[800:820], Y_past=Y[800:820])
    assert rec[0].filename == __file__
    assert late.output_excursion(P).far
    assert late.output_excursion(P).first_far_step > 100
    assert not stable.output_excursion(P_stable).far
    # the range was given: the advice is to check it, not to pass one
    assert "check that output_range is in Y's units" in str(rec[0].message)
    assert "pass output_range" not in str(rec[0].message)
    assert re.search(r"by far: output \d reaches", str(rec[0].message))
    # fitted on a frame, the warning names the output by its column
    names = [f"y{j}" for j in range(Y.shape[1])]
    named = clone(late).fit(U[:800], pd.DataFrame(Y[:800], columns=names))
    with pytest.warns(OutputRangeWarning, match=r"by far: y\d reaches"):
        named.predict(U[820:3820], U_past=U[800:820],
                      Y_past=pd.DataFrame(Y[800:820], columns=names))


def test_scorer_ranks_a_late_divergence_below_a_stable_run():
    from sklearn.metrics import mean_squared_error, r2_score

    from sklearn_piesn.model_selection import make_free_run_scorer

    U, Y, late, stable = _late_divergence()
    block_U, block_Y = U[800:900], Y[800:900]
    # Over the block alone the late-diverging network looks better...
    plain = {e: r2_score(block_Y[20:], e.predict(block_U[20:], U_past=block_U[:20],
                                                  Y_past=block_Y[:20]))
             for e in (late, stable)}
    assert plain[late] > plain[stable]
    # ...but the stability probe sees it leave the range, and it ranks below.
    assert stable.score(block_U, block_Y) > late.score(block_U, block_Y)
    scorer = make_free_run_scorer(mean_squared_error, greater_is_better=False)
    assert scorer(stable, block_U, block_Y) > scorer(late, block_U, block_Y)
    # A run that stays in range scores exactly its plain free-run metric.
    assert stable.score(block_U, block_Y) == pytest.approx(plain[stable], rel=1e-12)


def test_output_excursion_in_spans_of_the_envelope():
    U, Y = first_order_plant(300)
    est = ESNRegressor(n_reservoir=20, washout=10, output_range=(0.0, 2.0),
                       random_state=0).fit(U, Y)
    exc = est.output_excursion(np.array([1.0, -1.0, 2.5, 7.0]))
    assert_allclose(exc.max_excess, [2.5])          # (7 - 2) / 2
    assert exc.fraction_outside[0] == pytest.approx(0.75)
    assert exc.first_far_step == 3                   # 0.25 at step 2 is not far
    free = ESNRegressor(n_reservoir=20, washout=10, random_state=0).fit(U, Y)
    env = free.output_envelope_
    span = Y.max() - Y.min()
    assert env.source == "training range"
    assert_allclose([env.lo[0], env.hi[0]], [Y.min() - 0.25 * span, Y.max() + 0.25 * span])


# ------------------------------------------------------- batched prediction
def test_batched_prediction_equals_single_scenarios(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=50, washout=20, leak_rate=0.6, readout_input=True,
                       fit_intercept=True, random_state=0).fit(U[:1000], Y[:1000])
    rng = np.random.default_rng(1)
    scen = rng.uniform(0, 1, size=(5, 120, 2))
    shared = est.predict(scen, U_past=U[:1000], Y_past=Y[:1000])
    assert shared.shape == (5, 120, 2)
    for k in range(5):
        single = est.predict(scen[k], U_past=U[:1000], Y_past=Y[:1000])
        assert_allclose(shared[k], single, rtol=0, atol=1e-10)
    # One history per scenario (3-D) and a list of 2-D scenarios.
    hist_U = np.stack([U[100 * k:100 * k + 300] for k in range(5)])
    hist_Y = np.stack([Y[100 * k:100 * k + 300] for k in range(5)])
    own = est.predict(list(scen), U_past=hist_U, Y_past=hist_Y)
    for k in range(5):
        assert_allclose(own[k], est.predict(scen[k], U_past=hist_U[k], Y_past=hist_Y[k]),
                        rtol=0, atol=1e-10)


def test_batched_prediction_errors(mimo_data):
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=20, washout=20, random_state=0).fit(U[:500], Y[:500])
    with pytest.raises(ValueError, match="different numbers of steps"):
        est.predict([U[:10], U[:12]])
    with pytest.raises(ValueError, match="3 scenario histories but U holds 2"):
        est.predict(np.stack([U[:10], U[10:20]]), U_past=np.stack([U[:50]] * 3),
                    Y_past=np.stack([Y[:50]] * 3))
    with pytest.raises(ValueError, match="X has 3 features, but ESNRegressor is expecting 2"):
        est.predict(np.zeros((2, 10, 3)))


def test_stability_probe_visits_every_corner_of_the_input_box():
    from sklearn_piesn._free_run import _probe_inputs

    U = np.repeat(np.random.default_rng(0).uniform(0.2, 0.8, (40, 2)), 30, axis=0)
    probe = _probe_inputs(U, 200, np.zeros(2), np.ones(2), replay=False)
    corners = {tuple(r) for r in probe if set(r) <= {0.0, 1.0}}
    assert corners == {(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)}
    # each corner is held for the typical hold of the block's inputs, one input
    # switching at a time (Gray code), before the random levels
    assert_allclose(probe[:120:30], [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert len(probe) == 4 * 30 + 200


@pytest.mark.parametrize("scaling", ["minmax", "standard", None])
def test_the_probe_box_is_the_training_inputs_range_whatever_the_scaling(
        mimo_data, scaling, monkeypatch):
    # with standard scaling the offset and scale are the mean and the standard
    # deviation, not the box: the probe's corners must still be the range
    from sklearn_piesn import _free_run

    seen = []
    real = _free_run._probe_inputs
    monkeypatch.setattr(_free_run, "_probe_inputs",
                        lambda U, n, lo, hi, **kw: seen.append((lo, hi)) or real(U, n, lo, hi, **kw))
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=20, washout=20, scaling=scaling, random_state=0)
    est.fit(U[:400], Y[:400])
    est.score(U[400:600], Y[400:600])   # a free run charged along the probe
    lo, hi = seen[-1]
    assert_allclose(lo, U[:400].min(axis=0))
    assert_allclose(hi, U[:400].max(axis=0))


@pytest.mark.parametrize("batch", [None, 7])
def test_free_run_in_time_blocks_continues_exactly(mimo_data, batch):
    # predict keeps only the outputs, block by block: a block must continue
    # from the last state and fed-back output of the one before
    U, Y = mimo_data
    est = ESNRegressor(n_reservoir=30, washout=20, leak_rate=0.7, readout_input=True,
                       fit_intercept=True, random_state=0).fit(U[:600], Y[:600])
    net = est._network()
    rng = np.random.default_rng(0)
    shape = (250,) if batch is None else (250, batch)
    U_s = rng.uniform(size=shape + (U.shape[1],))
    x0 = rng.uniform(-0.5, 0.5, shape[1:] + (30,))
    y0 = rng.uniform(size=shape[1:] + (Y.shape[1],))
    whole = net.free_run(U_s, x0, y0, est.W_out_)[1]
    blocks = net.free_run_outputs(U_s, x0, y0, est.W_out_, block_floats=30 * (batch or 1) * 17)
    assert_allclose(blocks, whole, rtol=0, atol=1e-12)


def test_ragged_or_mismatched_sequences_name_the_argument_and_the_shapes(mimo_data):
    # numpy's own messages ("setting an array element with a sequence", "all the
    # input array dimensions except for the concatenation axis must match
    # exactly") name neither the argument nor the sequence
    U, Y = mimo_data
    rows = U[:200].tolist()
    rows[7] = rows[7][:1]
    with pytest.raises(ValueError, match=r"^U is ragged: U\[0\] has shape \(2,\) but U\[7\] "
                                         r"has shape \(1,\)\. Every row"):
        ESNRegressor(washout=5).fit(rows, Y[:200])
    with pytest.raises(ValueError, match=r"^U\[1\] is ragged: U\[1\]\[0\] has shape \(2,\) "
                                         r"but U\[1\]\[7\] has shape \(1,\)"):
        ESNRegressor(washout=5).fit([U[:100], rows], [Y[:100], Y[:200]])
    wide = np.hstack([U[100:200], U[100:200, :1]])
    with pytest.raises(ValueError, match=r"^The sequences of U have different numbers of "
                                         r"columns: U\[0\] has shape \(100, 2\) but U\[1\] "
                                         r"has shape \(100, 3\)"):
        ESNRegressor(washout=5).fit([U[:100], wide], [Y[:100], Y[100:200]])
    with pytest.raises(ValueError, match=r"^The sequences of Y have different numbers of "
                                         r"columns: Y\[0\] has shape \(100, 2\) but Y\[1\] "
                                         r"has shape \(100, 1\)"):
        ESNRegressor(washout=5).fit([U[:100], U[100:200]], [Y[:100], Y[100:200, :1]])
    est = ESNRegressor(n_reservoir=20, washout=5, random_state=0).fit(U[:300], Y[:300])
    with pytest.raises(ValueError, match=r"^U\[1\] has 3 input columns but the estimator "
                                         r"was fitted with 2"):
        est.predict([U[:10], wide[:10]])
    with pytest.raises(ValueError, match=r"^U is ragged: U\[0\] has shape \(2,\) but U\[7\]"):
        est.predict(rows)
    past = Y[:50].tolist()
    past[3] = past[3][:1]
    with pytest.raises(ValueError, match=r"^Y_past is ragged: Y_past\[0\] has shape \(2,\) "
                                         r"but Y_past\[3\] has shape \(1,\)"):
        est.predict(U[300:310], U_past=U[:50], Y_past=past)
    with pytest.raises(ValueError, match=r"^Y_past is ragged: Y_past\[0\] has shape \(50, 2\) "
                                         r"but Y_past\[1\] has shape \(40, 2\)\. Every "
                                         r"sequence of a batch needs the same shape"):
        est.predict(np.stack([U[300:310]] * 2), U_past=np.stack([U[:50]] * 2),
                    Y_past=[Y[:50], Y[:40]])
    with pytest.raises(ValueError, match=r"^y is ragged: y\[0\] has shape \(2,\) but "
                                         r"y\[3\] has shape \(1,\)"):
        est.score(U[:50], past)


def test_output_names_are_stored_and_checked_wherever_outputs_come_in(mimo_data):
    # a Y_past frame with its columns swapped was read in the order of fit
    # without a word: a prediction far off, and no error
    pd = pytest.importorskip("pandas")
    U, Y = mimo_data
    Ud = pd.DataFrame(U, columns=["V1", "V2"])
    Yd = pd.DataFrame(Y, columns=["h1", "h2"])
    est = ESNRegressor(n_reservoir=30, washout=20, random_state=0).fit(Ud[:600], Yd[:600])
    assert_array_equal(est.output_names_in_, ["h1", "h2"])
    assert est.output_names_in_.dtype == object
    ref = clone(est).fit(U[:600], Y[:600]).predict(U[600:700], U_past=U[:600], Y_past=Y[:600])
    assert_array_equal(est.predict(Ud[600:700], U_past=Ud[:600], Y_past=Yd[:600]), ref)
    swapped = Yd[["h2", "h1"]]
    with pytest.raises(ValueError, match=r"^The columns of Y_past are not the output columns "
                                         r"of fit in their order: expected \['h1', 'h2'\] "
                                         r"\(output_names_in_\), got \['h2', 'h1'\]; reorder"):
        est.predict(Ud[600:700], U_past=Ud[:600], Y_past=swapped[:600])
    with pytest.raises(ValueError, match=r"^The columns of y are not the output columns"):
        est.score(Ud[600:700], swapped[600:700])
    with pytest.raises(ValueError, match=r"unseen at fit: \['x'\], missing: \['h1'\]"):
        est.score(Ud[600:700], Yd[600:700].rename(columns={"h1": "x"}))
    with pytest.raises(ValueError, match=r"^The columns of Y_past\[1\] are not the output"):
        est.predict([Ud[600:700]] * 2, U_past=[Ud[:50], Ud[50:100]],
                    Y_past=[Yd[:50], swapped[50:100]])
    with pytest.raises(ValueError, match=r"^Y\[1\] has columns \['h2', 'h1'\] but Y\[0\] has "
                                         r"columns \['h1', 'h2'\]"):
        ESNRegressor(washout=20).fit([U[:300], U[300:600]], [Yd[:300], swapped[300:600]])
    # arrays carry no names: taken in the order of fit, as before
    assert_array_equal(est.predict(Ud[600:700], U_past=Ud[:600], Y_past=Y[:600]), ref)
    # every fit resets it; without names there is nothing to check
    est.fit(U[:600], Y[:600])
    assert not hasattr(est, "output_names_in_")
    assert_array_equal(est.predict(U[600:700], U_past=U[:600], Y_past=Yd[:600]), ref)


def test_a_list_of_frames_keeps_and_checks_its_column_names(mimo_data):
    # stacking the frames of a list as arrays dropped their names: a shuffled
    # frame went in unchecked, and scikit-learn warned that frames with names
    # had none
    pd = pytest.importorskip("pandas")
    U, Y = mimo_data
    Ud = pd.DataFrame(U, columns=["V1", "V2"])
    Yd = pd.DataFrame(Y, columns=["h1", "h2"])
    est = ESNRegressor(n_reservoir=30, washout=20, random_state=0).fit(
        [Ud[:300], Ud[300:600]], [Yd[:300], Yd[300:600]])
    assert_array_equal(est.feature_names_in_, ["V1", "V2"])
    assert_array_equal(est.output_names_in_, ["h1", "h2"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # no history on purpose: this checks the names' warnings
        warnings.simplefilter("ignore", ShortHistoryWarning)
        batch = est.predict([Ud[600:700], Ud[700:800]])
    assert_allclose(batch[1], est.predict(Ud[700:800]), rtol=0, atol=1e-12)
    shuffled = Ud[["V2", "V1"]]
    with pytest.raises(ValueError, match=r"^The columns of U\[1\] are not the input columns of "
                                         r"fit in their order: expected \['V1', 'V2'\].*\n"
                                         r"Feature names must be in the same order"):
        est.predict([Ud[600:700], shuffled[700:800]])
    with pytest.raises(ValueError, match=r"^The columns of U_past are not the input columns"):
        est.predict(Ud[600:700], U_past=shuffled[:600], Y_past=Yd[:600])
    with pytest.raises(ValueError, match=r"^U\[1\] has columns \['V2', 'V1'\] but U\[0\] has "
                                         r"columns \['V1', 'V2'\]: every sequence of U needs"):
        ESNRegressor(washout=20).fit([Ud[:300], shuffled[300:600]], [Y[:300], Y[300:600]])
    with pytest.raises(ValueError, match=r"^U\[1\] has no column names but U\[0\] has"):
        ESNRegressor(washout=20).fit([Ud[:300], U[300:600]], [Y[:300], Y[300:600]])


def test_a_history_shorter_than_washout_warns_at_the_users_line(linear_data):
    # a 5-step history was accepted silently although the state after it still
    # remembers the zero start that fit discards for washout steps
    from sklearn.metrics import r2_score

    from sklearn_piesn import PhysicsInformedESNRegressor
    from sklearn_piesn.control import network_state
    from sklearn_piesn.exceptions import ShortHistoryWarning
    from sklearn_piesn.model_selection import make_free_run_scorer

    U, Y = linear_data
    est = ESNRegressor(n_reservoir=30, washout=50, random_state=0).fit(U[:600], Y[:600])
    pi = PhysicsInformedESNRegressor(n_reservoir=30, washout=50, random_state=0).fit(
        U[:600], Y[:600])
    short = dict(U_past=U[595:600], Y_past=Y[595:600])
    calls = [
        lambda: est.predict(U[600:700], **short),
        lambda: est.predict(np.stack([U[600:700]] * 2), U_past=np.stack([U[595:600]] * 2),
                            Y_past=np.stack([Y[595:600]] * 2)),
        lambda: pi.predict_states(U[600:700], **short),
        lambda: network_state(est, **short),
    ]
    for call in calls:
        with pytest.warns(ShortHistoryWarning, match=r"^U_past has 5 steps, fewer than "
                                                     r"washout=50: .* at least 50 steps") as rec:
            call()
        assert len(rec) == 1 and rec[0].filename == __file__
    # a full washout of history, the scorers' own histories and washout=0 are quiet
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortHistoryWarning)
        est.predict(U[600:700], U_past=U[550:600], Y_past=Y[550:600])
        est.score(U[600:900], Y[600:900])
        make_free_run_scorer(r2_score)(est, U[600:900], Y[600:900])
        ESNRegressor(n_reservoir=30, washout=0, random_state=0).fit(U[:600], Y[:600]).predict(
            U[600:700], U_past=U[599:600], Y_past=Y[599:600])


def test_a_prediction_without_history_warns_that_it_starts_from_zero(linear_data):
    from sklearn_piesn.exceptions import ShortHistoryWarning

    U, Y = linear_data
    est = ESNRegressor(n_reservoir=30, washout=50, random_state=0).fit(U[:600], Y[:600])
    with pytest.warns(ShortHistoryWarning, match=r"^predict was given no measured history "
                                                 r"\(U_past, Y_past\).*washout=50") as rec:
        est.predict(U[600:700])
    assert len(rec) == 1 and rec[0].filename == __file__
    # with washout=0 the zero start is what fit trained from
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortHistoryWarning)
        ESNRegressor(n_reservoir=30, washout=0, random_state=0).fit(U[:600], Y[:600]).predict(
            U[600:700])


def test_readings_no_sensor_could_give_are_said_at_fit():
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=800, n_val=0, n_colloc=0, n_test=0, random_state=0)
    kw = dict(n_reservoir=30, washout=20, input_range=d.input_range, random_state=0)
    Y = d.Y_train[:, :2].copy()
    Y[:, 0] = np.minimum(Y[:, 0], 8.0)      # a level sensor that reads at most 8 cm
    assert np.mean(Y[:, 0] == 8.0) > 0.2
    with pytest.warns(UserWarning, match=r"^Y looks clipped: output 0 reads exactly 8, its "
                                         r"maximum.*sensor_range") as rec:
        ESNRegressor(**kw).fit(d.U_train, Y)
    assert rec[0].filename == __file__
    Y[:, 1] = 25.0                             # a dead sensor
    with pytest.warns(UserWarning, match=r"output 1 is constant \(25\) over the whole record"):
        ESNRegressor(**kw).fit(d.U_train, Y)
    # a noise-free plant held at a steady state drifts in its last bits: constant, not clipped
    from sklearn_piesn.systems import FourTank
    plant = FourTank()
    steady = plant.simulate(np.full((300, 2), 2.5), plant.steady_state(2.5, 2.5), d.dt)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ESNRegressor(**kw).fit(np.full((300, 2), 2.5), steady)
    said = [str(w.message) for w in caught]
    assert sum("is constant" in m for m in said) == 4 and not [m for m in said if "clipped" in m]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        ESNRegressor(**kw).fit(d.U_train, d.Y_train)


def test_an_input_constant_over_the_training_data_is_not_judged_at_predict(linear_data):
    # a column without span (an unforced input) has no range to be outside of
    U, Y = linear_data
    U2 = np.c_[U, np.zeros(len(U))]
    est = ESNRegressor(n_reservoir=30, washout=20, random_state=0).fit(U2[:600], Y[:600])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.predict(U2[600:700], U_past=U2[:600], Y_past=Y[:600])
        est.predict(U2[600:700] + [0, 1.0], U_past=U2[:600], Y_past=Y[:600])
    said = [str(w.message) for w in caught]
    assert not [w for w in caught if w.category is RuntimeWarning], said   # 0 / 0 was one
    assert not [m for m in said if "spans outside" in m], said


@pytest.mark.parametrize("change", [dict(leak_rate=0.5), dict(readout_input=True),
                                    dict(fit_intercept=True), dict(n_reservoir=30),
                                    dict(washout=60)])
def test_set_params_without_a_refit_changes_no_fitted_model(change):
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=100, random_state=0)
    est = ESNRegressor(40, washout=20, random_state=0).fit(d.U_train, d.Y_train)
    hist = dict(U_past=d.U_train, Y_past=d.Y_train)
    P, score = est.predict(d.U_test, **hist), est.score(d.U_test, d.Y_test)
    P_rest = est.predict(d.U_test)          # from rest: no history
    net = est.to_torch()
    est.set_params(**change)
    assert_array_equal(est.predict(d.U_test, **hist), P)
    assert_array_equal(est.predict(d.U_test), P_rest)
    assert est.score(d.U_test, d.Y_test) == score
    # an export after set_params is still the fitted network
    import torch
    out = est.to_torch().rollout(torch.as_tensor(d.U_test[None]), torch.as_tensor(d.U_train),
                                 torch.as_tensor(d.Y_train))
    ref = net.rollout(torch.as_tensor(d.U_test[None]), torch.as_tensor(d.U_train),
                      torch.as_tensor(d.Y_train))
    assert torch.equal(out, ref)
    # and a refit takes the new settings
    refit = est.fit(d.U_train, d.Y_train).predict(d.U_test, **hist)
    assert not np.array_equal(refit, P) or change == dict(washout=60)


def test_score_checks_its_sample_weight_on_every_path():
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=100, random_state=0)
    est = ESNRegressor(40, washout=20, random_state=0).fit(d.U_train, d.Y_train)
    n = len(d.U_test) - 20
    assert est.score(d.U_test, d.Y_test, sample_weight=np.ones(n)) == pytest.approx(
        est.score(d.U_test, d.Y_test), rel=1e-12)
    # the probe's path too: an evaluation whose probe left the envelope
    from dataclasses import replace

    from sklearn_piesn._free_run import evaluate_free_run, penalised_score
    ev = evaluate_free_run(est, d.U_test, d.Y_test)
    ev = replace(ev, probe_outside=np.ones((3, ev.Y_true.shape[1])))
    assert ev.unstable
    for w, match in ((np.full(n, np.nan), "NaN"), (-np.ones(n), "Negative values"),
                     (np.zeros(n), "at least one non-zero")):
        with pytest.raises(ValueError, match=match):
            est.score(d.U_test, d.Y_test, sample_weight=w)
        with pytest.raises(ValueError, match=match):
            penalised_score(ev, sample_weight=w)
    with pytest.raises(ValueError, match=r"sample_weight\.shape"):
        penalised_score(ev, sample_weight=np.ones(n + 20))
    # weights of every row of U, as cross-validation slices them by the fold's
    # rows: the history's 20 are unused
    w = np.random.default_rng(0).uniform(0.5, 2.0, n + 20)
    assert est.score(d.U_test, d.Y_test, sample_weight=w) == est.score(
        d.U_test, d.Y_test, sample_weight=w[20:])
    assert est.score(d.U_test, d.Y_test, sample_weight=w) != est.score(d.U_test, d.Y_test)
    with pytest.raises(ValueError, match=r"sample_weight has 85 entries; pass one per "
                                         r"predicted row \(80\) or one per step of U \(100"):
        est.score(d.U_test, d.Y_test, sample_weight=np.ones(n + 5))


def test_data_far_outside_a_declared_range_warn_naming_the_range():
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=0, random_state=0)
    top = d.Y_train.max()
    # levels in cm against a range given in m: 100 x off
    with pytest.warns(UserWarning, match=r"Y reaches .* spans outside output_range \(0, 0\.4\)"):
        ESNRegressor(30, washout=20, output_range=(0.0, 0.4), random_state=0).fit(
            d.U_train, d.Y_train)
    with pytest.warns(UserWarning, match=r"U reaches .* outside input_range"):
        ESNRegressor(30, washout=20, input_range=(0.0, 0.05), random_state=0).fit(
            d.U_train, d.Y_train)
    # data a little beyond the range (a transient past the envelope) is no mistake
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        ESNRegressor(30, washout=20, output_range=(0.0, 0.8 * top), random_state=0).fit(
            d.U_train, d.Y_train)


def test_prediction_data_far_outside_the_range_of_fit_warn_naming_the_argument():
    from sklearn_piesn import OutputRangeWarning
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=100, random_state=0)
    U, Y = d.U_train, d.Y_train[:, :2]      # two levels for two pumps: a swap fits the shapes
    lo, hi = d.output_range
    est = ESNRegressor(30, washout=20, input_range=d.input_range,
                       output_range=(lo[:2], hi[:2]), random_state=0).fit(U, Y)
    # future inputs in millivolts against a fit in volts
    with pytest.warns(UserWarning, match=r"^U reaches .* spans outside input_range "
                                         r"\(0, 5\).*units and column order of fit"):
        est.predict(d.U_test * 1000, U_past=U, Y_past=Y)
    # levels passed as the inputs' history: swapped arguments
    with pytest.warns(UserWarning, match=r"U_past reaches .*not swapped"):
        est.predict(d.U_test, U_past=Y, Y_past=U)
    # no declared range: the training data's own range
    free = ESNRegressor(30, washout=20, random_state=0).fit(U, Y)
    with pytest.warns(UserWarning, match=r"Y_past reaches .*the training data's range .*"
                                         r"pass output_range to fit"):
        free.predict(d.U_test, U_past=U, Y_past=Y * 100)
    # a short record's range is narrow: a plant driven past it is no mistake
    # (the four-tank's test inputs reach 3.2 spans past its 300 training steps')
    short = ESNRegressor(30, washout=20, random_state=0).fit(U[:300], Y[:300])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.simplefilter("ignore", OutputRangeWarning)
        short.predict(d.U_test, U_past=U, Y_past=Y)
    # the inputs and history of fit itself are no mistake
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.simplefilter("ignore", OutputRangeWarning)
        est.predict(d.U_test, U_past=U, Y_past=Y)
        free.predict(d.U_test, U_past=U, Y_past=Y)


def test_output_excursion_refuses_outputs_of_another_shape():
    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=0, random_state=0)
    lo, hi = d.output_range
    est = ESNRegressor(30, washout=20, output_range=(lo[:2], hi[:2]),
                       random_state=0).fit(d.U_train, d.Y_train[:, :2])
    Y = np.c_[np.full(10, 30.0), np.full(10, 5.0)]
    assert_array_equal(est.output_excursion(Y).max_excess, [0.0, 0.0])
    # a transposed (2, 10) array used to be read as 10 rows of the wrong columns
    for bad in (Y.T, d.Y_train, d.Y_train[:, :1], Y[:, 0]):
        with pytest.raises(ValueError, match=r"Y has shape .* 2 measured output"):
            est.output_excursion(bad)
    assert est.output_excursion(np.stack([Y, Y])).max_excess.shape == (2,)
    # a model of a 1-D Y predicts (n_steps,) or, batched, (n_scenarios, n_steps)
    one = ESNRegressor(30, washout=20, output_range=(lo[0], hi[0]),
                       random_state=0).fit(d.U_train, d.Y_train[:, 0])
    batch = one.predict(np.stack([d.U_train[:50], d.U_train[50:100]]),
                        U_past=d.U_train[:30], Y_past=d.Y_train[:30, 0])
    assert batch.shape == (2, 50)
    assert_allclose(one.output_excursion(batch).max_excess,
                    one.output_excursion(batch.ravel()).max_excess)


def test_a_model_pickled_before_fit_kept_its_settings_still_predicts():
    import pickle

    from sklearn_piesn.datasets import make_four_tank
    d = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=50, random_state=0)
    est = ESNRegressor(30, washout=20, random_state=0).fit(d.U_train, d.Y_train)
    P = est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
    # what an earlier 0.1.0 pickle holds: no frozen settings
    del est.__dict__["_structure"]
    old = pickle.loads(pickle.dumps(est))
    assert_array_equal(old.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train), P)
