"""Scoring a free run that continues a measured history, with a stability probe.

One implementation serves :meth:`ESNRegressor.score
<sklearn_piesn.ESNRegressor.score>` and the scorers of
:func:`sklearn_piesn.model_selection.make_free_run_scorer`.

The first ``washout`` rows of the scored block are measured history (teacher
forcing); the rest is predicted in free run and compared with the
measurements.  A validation block of a few hundred steps cannot show a
feedback loop that diverges later, so the free run then *continues* for a
stability probe of ``probe_factor`` times the block's length (4,000 to
20,000 steps): first the
block's inputs replayed, forwards and backwards in turn (so the input is
continuous where the passes join), then steps to levels drawn across the
input range (the estimator's input scaling: ``input_range``, or the training
inputs' range), each input held as long as it typically is in the block.  Wherever the probe leaves the estimator's output
envelope (``output_range``, or the training range widened by a margin; see
:attr:`ESNRegressor.output_envelope_ <sklearn_piesn.ESNRegressor>`), the
step is charged as an error: the distance outside, in the outputs' units,
plus the block's variance (an output outside the plant's range is no better a
prediction than the block's mean):

.. math::

    \\mathrm{SSE}_{pen,j} = \\sum_{n \\in \\text{block}} (y_{nj} - \\hat y_{nj})^2
    + \\sum_{n \\in \\text{probe},\\, d_{nj} > 0} \\big(d_{nj}^2 + \\sigma_j^2\\big),
    \\qquad d(y) = \\max(lo - y,\\; y - hi,\\; 0)

with ``sigma_j^2`` the variance of output ``j`` over the block, and
``R^2 = 1 - SSE_pen / SST`` (``SST`` over the block), ``MSE = SSE_pen / n``;
``MAE`` likewise with absolute values and the mean absolute deviation.  A candidate whose free run
stays in the envelope scores exactly as without the probe; one that diverges
late scores worse the farther it goes.  Other metrics see the probe's rows
outside the envelope appended to the block, with the envelope-clipped value as
the "truth".
"""

from dataclasses import dataclass

import numpy as np
from sklearn.metrics import (
    mean_absolute_error,
    mean_squared_error,
    r2_score,
    root_mean_squared_error,
)
from sklearn.utils.validation import _check_sample_weight

__all__ = ["FreeRunEvaluation", "evaluate_free_run", "penalised_score", "predicted_rows_weights",
           "PROBE_FACTOR"]

#: Length of the stability probe, in multiples of the scored block's length.
PROBE_FACTOR = 10
#: Shortest and longest stability probe, in steps.
MIN_PROBE, MAX_PROBE = 4000, 20000
#: Up to this many inputs the probe first visits every corner of the input
#: box (2**n of them); beyond, the corners are too many and only random
#: levels remain.
MAX_CORNER_INPUTS = 4


@dataclass(frozen=True)
class FreeRunEvaluation:
    """A free run over a scored block, and its stability probe.

    Attributes
    ----------
    Y_true, Y_pred : ndarray of shape (n_steps, n_outputs)
        Measured and predicted outputs after the history rows.
    probe_outside : ndarray of shape (n_probe, n_outputs)
        Distance of the probe's outputs outside the output envelope, in the
        outputs' units (0 inside).
    probe_clipped, probe_pred : ndarray of shape (n_probe, n_outputs)
        The probe's outputs clipped to the envelope, and as predicted.
    """

    Y_true: np.ndarray
    Y_pred: np.ndarray
    probe_outside: np.ndarray
    probe_clipped: np.ndarray
    probe_pred: np.ndarray

    @property
    def unstable(self):
        """Whether the probe left the envelope at all."""
        return bool(np.any(self.probe_outside > 0))


def _hold_lengths(U):
    """How long each input column typically stays constant in ``U`` (at least 10 steps).

    Per column: inputs switched independently (two pumps) each hold longer
    than the time between any two switches.
    """
    holds = []
    for col in np.asarray(U).T:
        changes = np.flatnonzero(np.diff(col) != 0)
        runs = np.diff(np.concatenate([[-1], changes, [len(col) - 1]]))
        holds.append(int(max(10, np.median(runs))) if len(runs) else 10)
    return holds


def _corners(lo, hi):
    """The corners of the box ``[lo, hi]`` in Gray-code order (one input changes at a time)."""
    n = len(lo)
    if n > MAX_CORNER_INPUTS:
        return np.empty((0, n))
    codes = np.array([i ^ (i >> 1) for i in range(2 ** n)])
    bits = ((codes[:, None] >> np.arange(n)) & 1).astype(float)
    return np.asarray(lo, float) + (np.asarray(hi, float) - np.asarray(lo, float)) * bits


def _probe_inputs(U, n_probe, lo, hi, replay=True):
    """Stability-probe inputs: the block replayed, the box's corners, then random levels.

    The first half of ``n_probe`` replays the block's inputs forwards and
    backwards in turn (continuous where the passes join).  Then every corner
    of the input range ``[lo, hi]`` is held for the longest typical hold of
    the block's inputs (up to :data:`MAX_CORNER_INPUTS` inputs), and the other
    half holds levels drawn uniformly from the range, each input on its own,
    for that input's typical hold length in the block (a fixed seed, so
    scores are reproducible).  A feedback loop that is unstable only for some
    inputs, or only after a slow plant has settled at a high level, is probed
    across the whole actuator range; the corners come first because a
    network extrapolates worst where every input is at an extreme at once (an
    ESP readout that diverged only at full frequency and full choke opening
    got there after about 520 steps, and a 1,000-step random probe with
    500-step holds never drew that corner).  ``replay=False`` gives the
    corners and the random levels alone.  The probe is longer than
    ``n_probe`` by the corners' steps.
    """
    if n_probe <= 0 or len(U) == 0:
        return U[:0]
    half = n_probe // 2 if replay else 0
    passes = [U[::-1] if k % 2 == 0 else U for k in range(-(-half // len(U)))]
    replay = np.concatenate(passes, axis=0)[:half] if half else U[:0]
    holds = _hold_lengths(U)
    corners = np.repeat(_corners(lo, hi), max(holds), axis=0)
    return np.concatenate([replay, corners, _random_levels(n_probe - half, lo, hi, holds)],
                          axis=0)


def _random_levels(n_steps, lo, hi, holds):
    """``n_steps`` of levels drawn uniformly from ``[lo, hi]``, input ``j`` held
    ``holds[j]`` steps (a fixed seed, so scores are reproducible)."""
    rng = np.random.default_rng(0)
    columns = []
    for j, hold in enumerate(holds):
        levels = lo[j] + (hi[j] - lo[j]) * rng.uniform(size=-(-n_steps // hold))
        columns.append(np.repeat(levels, hold)[:n_steps])
    return np.column_stack(columns)


def _probe_segments(U, lo, hi, n_random=1000):
    """The probe's corners and random levels as separate segments, for restarts.

    Each segment is ``2 x`` the longest typical hold of the block's inputs
    long (a slow plant settles within it): one per corner of the input box
    ``[lo, hi]``, held, then the random levels of :func:`_probe_inputs`
    (``n_random`` steps) cut into segments of that length.  Started each from
    the same state, they tell *which* inputs a feedback loop cannot take,
    where one continuous probe stays diverged once it has left at the first
    bad corner.

    Returns
    -------
    segments : ndarray of shape (n_steps, n_segments, n_inputs)
    """
    holds = _hold_lengths(U)
    L = 2 * max(holds)
    segments = [np.tile(c, (L, 1)) for c in _corners(lo, hi)]
    levels = _random_levels(n_random, lo, hi, holds)
    segments += [levels[i:i + L] for i in range(0, len(levels) - L + 1, L)]
    if not segments:
        return np.empty((L, 0, len(lo)))
    return np.stack(segments, axis=1)


def evaluate_free_run(estimator, U, Y, *, probe_factor=PROBE_FACTOR):
    """Free-run an estimator over a block after its history rows, then probe.

    Parameters
    ----------
    estimator : ESNRegressor or PhysicsInformedESNRegressor
        Fitted.
    U : ndarray of shape (n_steps, n_inputs)
    Y : ndarray of shape (n_steps, n_outputs)
        Validated arrays of the same length, longer than ``washout``.
    probe_factor : float, default=PROBE_FACTOR
        Length of the stability probe in multiples of the predicted rows
        (between :data:`MIN_PROBE` and :data:`MAX_PROBE` steps); 0 skips it.

    Returns
    -------
    FreeRunEvaluation
    """
    w = int(estimator._score_history)
    history = (U[:w], Y[:w]) if w else (None, None)
    Y_pred = estimator._predict(U[w:], *history, validated=True)
    n_probe = (min(max(int(round(probe_factor * (len(U) - w))), MIN_PROBE), MAX_PROBE)
               if probe_factor > 0 else 0)
    env = estimator.output_envelope_
    if n_probe > 0:
        # Continuing the teacher-forced history with the free run's own
        # outputs reproduces the free run's state at the block's end.
        Y_cont = np.vstack([Y[:w], Y_pred]) if w else Y_pred
        sc = estimator.input_scaler_
        U_probe = _probe_inputs(U[w:], n_probe, sc.lo_, sc.hi_)
        probe = estimator._predict(U_probe, U, Y_cont, validated=True)
    else:
        probe = np.empty((0, Y.shape[1]))
    clipped = np.clip(probe, env.lo, env.hi)
    outside = env.excess_amount(probe)
    return FreeRunEvaluation(Y[w:], Y_pred, outside, clipped, probe)


def predicted_rows_weights(sample_weight, n_steps, n_predicted):
    """The weights of a scored block's predicted rows.

    Given for the predicted rows, they are returned as they are; given for
    every row of the block (``n_steps``, as a cross-validation that slices
    the weights by the fold's rows passes them), the history's are dropped.

    Parameters
    ----------
    sample_weight : array-like or None
    n_steps : int
        Rows of the scored block, its history included.
    n_predicted : int
        Rows predicted after the history.

    Returns
    -------
    array-like or None

    Examples
    --------
    >>> predicted_rows_weights([1.0, 1.0, 2.0, 3.0], 4, 2)
    [2.0, 3.0]
    """
    if sample_weight is None or np.ndim(sample_weight) != 1:
        return sample_weight  # None, or a scalar: scikit-learn's check takes them
    n = len(sample_weight)
    if n == n_steps and n != n_predicted:
        return sample_weight[n_steps - n_predicted:]
    if n != n_predicted:
        raise ValueError(
            f"sample_weight has {n} entries; pass one per predicted row ({n_predicted}) "
            f"or one per step of U ({n_steps}: the first {n_steps - n_predicted}, the "
            "history's, are then unused).")
    return sample_weight


_SQUARED = {r2_score, mean_squared_error, root_mean_squared_error}


def penalised_score(ev, score_func=r2_score, sample_weight=None, **kwargs):
    """Score a :class:`FreeRunEvaluation`, charging the probe's excursions.

    Parameters
    ----------
    ev : FreeRunEvaluation
    score_func : callable, default=r2_score
        ``score_func(y_true, y_pred, **kwargs)``; R^2, MSE, RMSE and MAE get
        the penalty of the module docstring, other metrics see the probe rows
        outside the envelope appended to the block.
    sample_weight : array-like of shape (n_steps,), optional
        Weights of the block's rows; the probe's rows then count with the
        mean weight.

    Returns
    -------
    float
        The metric's value (not negated).
    """
    Y_true, Y_pred = ev.Y_true, ev.Y_pred
    if sample_weight is not None:
        # checked here for both paths: the penalty's own arithmetic would take
        # NaN, negative or misshapen weights without a word
        sample_weight = _check_sample_weight(sample_weight, Y_true, ensure_non_negative=True)
    if not ev.unstable:
        return float(score_func(Y_true, Y_pred, sample_weight=sample_weight, **kwargs))
    w = np.ones(len(Y_true)) if sample_weight is None else sample_weight
    w_probe = float(np.mean(w)) if len(w) else 1.0
    if not kwargs and (score_func in _SQUARED or score_func is mean_absolute_error):
        power = 1 if score_func is mean_absolute_error else 2
        err = np.abs(Y_true - Y_pred) ** power
        spread = np.mean(np.abs(Y_true - np.average(Y_true, axis=0, weights=w)) ** power, axis=0)
        outside = ev.probe_outside > 0
        pen = np.sum(ev.probe_outside ** power + outside * spread, axis=0) * w_probe
        total = np.sum(err * w[:, None], axis=0) + pen
        if score_func is r2_score:
            mean = np.average(Y_true, axis=0, weights=w)
            sst = np.sum(w[:, None] * (Y_true - mean) ** 2, axis=0)
            sst = np.where(sst > 0, sst, np.finfo(float).tiny)
            return float(np.mean(1.0 - total / sst))
        per_output = total / np.sum(w)
        if score_func is root_mean_squared_error:
            per_output = np.sqrt(per_output)
        return float(np.mean(per_output))
    rows = np.any(ev.probe_outside > 0, axis=1)
    Y_t = np.vstack([Y_true, ev.probe_clipped[rows]])
    Y_p = np.vstack([Y_pred, ev.probe_pred[rows]])
    sw = None if sample_weight is None else np.concatenate([w, np.full(rows.sum(), w_probe)])
    return float(score_func(Y_t, Y_p, sample_weight=sw, **kwargs))
