"""The rule's blocked folds: which rows each fold holds out, and its readouts."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sklearn_piesn import HybridESNRegressor
from sklearn_piesn._experiments._mismatch_setup import FourTankWithLeaks
from sklearn_piesn._readout import ridge_penalty, solve_ridge
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.systems import FourTank
from sklearn_piesn.training._folds import blocked_folds
from sklearn_piesn.training._hybrid_fit import HybridSettings, RecordRows
from sklearn_piesn.training._hybrid_network import VARIANTS
from sklearn_piesn.training._rule import MIN_HELD_OUT


def test_folds_hold_out_the_ends_then_equal_blocks_before_them():
    # two sequences: the long one gives four blocks, the short one three, the
    # fourth leaving fewer than washout + MIN_HELD_OUT = 50 rows before it
    head, lengths, washout = [400, 100], [500, 125], 30
    folds = blocked_folds(head, lengths, washout)
    assert [f.blocks for f in folds] == [
        ((0, 400, 500), (1, 100, 125)),
        ((0, 300, 400), (1, 75, 100)),
        ((0, 200, 300), (1, 50, 75)),
        ((0, 100, 200),),
    ]
    for fold in folds:
        for i, a, b in fold.blocks:
            assert a >= washout + MIN_HELD_OUT
        parts = fold.pieces(lengths)
        # the parts and the blocks tile each sequence without overlap, except
        # for a part after a block too short to train on, which is left out
        for i, n in enumerate(lengths):
            rows = np.zeros(n, int)
            for j, a, b in parts:
                if j == i:
                    rows[a:b] += 1
            for j, a, b in fold.blocks:
                if j == i:
                    rows[a:b] += 1
            assert rows.max() == 1
            assert (rows == 0).sum() <= washout + MIN_HELD_OUT


def test_nothing_held_out_gives_no_fold():
    assert blocked_folds([500], [500], washout=30) == []


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_folds_readout_is_the_ridge_fit_on_the_records_rows_without_its_block(variant):
    # the normal equations of the record less the block's, against a direct
    # ridge solve on the stacked rows outside the block
    # a plant with leaks the equations lack, so that every correction is far from 0
    d = make_four_tank(plant=FourTankWithLeaks(leak=0.006), n_train=400, n_val=0, n_colloc=0,
                       n_test=10, random_state=1)
    est = HybridESNRegressor(60, washout=30, residual=FourTank().residual(d.dt), hybrid=variant,
                             correction_ridge=1e-3, validation_fraction=0.0, random_state=0,
                             input_range=d.input_range, output_range=d.output_range)
    est.fit(d.U_train, d.Y_train)
    net, S = est.hybrid_network_, est.reconstructed_states_[0]
    settings = HybridSettings((variant,), (1e-3,), 1e-5, 30, 0.0, False, False, False)
    U_seq, S_seq = [d.U_train[:250], d.U_train[250:]], [S[:250], S[250:]]
    record = RecordRows.of(net, settings, U_seq, S_seq, np.random.RandomState(0))
    fold = blocked_folds([200, 110], [250, 150], washout=30)[1]   # rows 150:200 and 70:110
    W = record.readouts(fold, [1e-2, 1.0], fit_intercept=False)
    skip = record.skip
    keep = [np.r_[0:150 - skip, 200 - skip:250 - skip], np.r_[0:70 - skip, 110 - skip:150 - skip]]
    F = np.vstack([r.features[k] for r, k in zip(record.rows, keep)])
    T = np.vstack([r.targets[k] for r, k in zip(record.rows, keep)])
    for W_r, ridge in zip(W, [1e-2, 1.0]):
        direct = solve_ridge(F.T @ F, F.T @ T, ridge_penalty(F.shape[1], ridge, False))
        assert np.abs(direct).max() > 1e-3
        assert_allclose(W_r, direct, rtol=1e-7, atol=1e-9 * np.abs(direct).max())
