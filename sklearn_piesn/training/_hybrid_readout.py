"""The correction's ridge regression: a hybrid's teacher-forced rows, solved per ridge.

The rows of the record (:meth:`HybridNetwork.teacher_forced_rows
<sklearn_piesn.training._hybrid_network.HybridNetwork.teacher_forced_rows>`),
less those whose target is a saturated reading (:func:`measured_rows`),
plus the physics loss over the collocation inputs where it is weighted
(:func:`collocation_rows`), enter one set of normal equations; each ridge of
the grid is one solve of them (:func:`fit_readout`), and the rule's later
folds take theirs from the record's less their blocks' (:class:`RecordRows`).
"""

from dataclasses import dataclass

import numpy as np

from .._readout import ridge_penalty, solve_ridge
from ._hybrid_network import TrainingRows

__all__ = ["fit_readout", "RecordRows", "collocation_rows", "measured_rows",
           "candidate_readouts", "correction_share"]

def _feedback_noise(hybrid, settings, n_steps, rng):
    """Scaled noise on a sequence's fed-back states (``feedback_noise``), or None."""
    if not (settings.feedback_noise and hybrid.feedback):
        return None
    return rng.normal(0.0, settings.feedback_noise, size=(n_steps, len(hybrid.observed)))


def collocation_rows(hybrid, u_colloc, last_state, last_input, washout):
    r"""The physics loss over the collocation inputs, as regression rows.

    The physics alone continues the record over ``u_colloc``: it steps the
    record's last state with its last input to the first collocation step,
    :math:`s_c[0] = \Phi(s[N-1], u[N-1])`, as the stability probe does, and
    runs on, :math:`s_c[n+1] = \Phi(s_c[n], u_c[n])`.  Along that run the
    physics' residual is zero, and so is the correction it needs.  The hybrid is teacher-forced
    along it, and its rows (targets: a zero correction for the variants with
    the physics as backbone, the physics' own states for the input hybrid)
    join the record's with the weight :math:`w` of ``collocation_weight``:

    .. math::

        \min_W \sum_{n \in \text{record}} \lVert t_n - W f_n \rVert^2
        + w \sum_{n \in \text{colloc}} \lVert t_{c,n} - W f_{c,n} \rVert^2
        + \beta \lVert W \rVert^2

    This is the physics loss :math:`J_{phy}` of the dissertation's PI-ESN
    (the residual of the equations on the network's free run over the
    collocation inputs), taken along the trajectory on which it vanishes, as
    its first stage does, so that it stays one ridge solve.  The weight is
    per row, so the collocation loss weighs ``w n_colloc / n_record`` against
    the record's.  The reservoir starts the collocation run from rest, and
    its first ``washout`` rows are left out, as for a measured sequence.
    Steps where the physics leaves its domain (non-finite) give no row.

    Parameters
    ----------
    hybrid : HybridNetwork
    u_colloc : ndarray of shape (n_colloc, n_inputs)
        Several collocation sequences come concatenated: one physics run.
    last_state : ndarray of shape (n_states,)
        The last state of the rows the readout is fitted on (the record's in
        the refit and the later folds, the head's in the first fold).
    last_input : ndarray of shape (n_inputs,)
        The input that moves it to the first collocation step.
    washout : int

    Returns
    -------
    TrainingRows

    Examples
    --------
    Along the physics' own run a backbone variant's targets are zero:

    >>> import numpy as np
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.training._hybrid_fit import collocation_rows
    >>> d = make_four_tank(n_train=300, n_val=0, n_colloc=100, n_test=0, random_state=0)
    >>> est = HybridESNRegressor(50, washout=20, hybrid="full", correction_ridge=1.0,
    ...                          validation_fraction=0, random_state=0,
    ...                          residual=FourTank().residual(d.dt))
    >>> est = est.fit(d.U_train, d.Y_train)
    >>> rows = collocation_rows(est.hybrid_network_, d.u_colloc, d.Y_train[-1],
    ...                         d.U_train[-1], 20)
    >>> rows.features.shape[0], float(np.abs(rows.targets).max())
    (80, 0.0)
    """
    s = np.asarray(last_state, dtype=float)
    drive = np.vstack([np.asarray(last_input, dtype=float)[None], u_colloc[:-1]])
    S_c = hybrid.physics.run(s[None], drive[:, None, :])[:, 0]
    rows = hybrid.teacher_forced_rows(u_colloc, S_c, washout)
    ok = (np.all(np.isfinite(rows.features), axis=1)
          & np.all(np.isfinite(rows.targets), axis=1))
    return TrainingRows(rows.features[ok], rows.targets[ok], rows.physics[ok])


def _collocation_terms(hybrid, settings, u_colloc, U_seq, S_seq):
    """``w F_c^T F_c`` and ``w F_c^T T_c`` of :func:`collocation_rows` (0 without).

    The physics continues the last of the sequences ``U_seq, S_seq``.
    """
    if not settings.collocation_weight or u_colloc is None or len(u_colloc) < 2:
        return 0.0, 0.0
    rows = collocation_rows(hybrid, u_colloc, S_seq[-1][-1], U_seq[-1][-1], settings.washout)
    w = settings.collocation_weight
    return w * (rows.features.T @ rows.features), w * (rows.features.T @ rows.targets)


def measured_rows(rows, saturated, washout):
    """``rows`` with those whose target is a saturated reading zeroed (no weight in the fit).

    A saturated reading says only that the state is beyond the sensor's
    bound, so it is no target for the correction; zeroed rather than dropped,
    the rows keep their steps (the blocked folds index them).

    Parameters
    ----------
    rows : TrainingRows
    saturated : ndarray of bool of shape (n_steps,) or None
        The sequence's steps with a saturated reading
        (:func:`saturated_steps`).
    washout : int
        As in :meth:`HybridNetwork.teacher_forced_rows`.
    """
    if saturated is None:
        return rows
    skip = max(int(washout), 1)
    drop = np.asarray(saturated)[skip:skip + len(rows.targets)]
    if not drop.any():
        return rows
    return TrainingRows(np.where(drop[:, None], 0.0, rows.features),
                        np.where(drop[:, None], 0.0, rows.targets), rows.physics)


def _sequence_rows(hybrid, settings, U_seq, S_seq, rng, saturated):
    """Each sequence's teacher-forced rows, the saturated targets' zeroed."""
    saturated = [None] * len(U_seq) if saturated is None else saturated
    return [measured_rows(hybrid.teacher_forced_rows(
                U, S, settings.washout, _feedback_noise(hybrid, settings, len(U), rng)),
                sat, settings.washout)
            for U, S, sat in zip(U_seq, S_seq, saturated)]


def _normal_equations(hybrid, settings, U_seq, S_seq, rng, u_colloc=None, saturated=None):
    gram = np.zeros((hybrid.n_features, hybrid.n_features))
    cross = np.zeros((hybrid.n_features, len(hybrid.observed)))
    for rows in _sequence_rows(hybrid, settings, U_seq, S_seq, rng, saturated):
        # rows that ran away overflow here; _check_rows refuses what is not finite
        with np.errstate(over="ignore", invalid="ignore"):
            gram += rows.features.T @ rows.features
            cross += rows.features.T @ rows.targets
    g, c = _collocation_terms(hybrid, settings, u_colloc, U_seq, S_seq)
    return gram + g, cross + c


class _RowsNotFinite(FloatingPointError):
    """A hybrid's readout rows over the record are not finite: its physics ran away there."""


_ROWS_NOT_FINITE = (
    "The {what} rows over the training record are not finite: its physics ran away there "
    "(the parallel hybrid runs it alone over the record). Check the residual's parameters "
    "and scheme (a shorter dt, or scheme='trapezoidal' for stiff equations), or choose "
    "another hybrid variant.")


def _check_rows(gram, cross, what):
    if not (np.isfinite(gram).all() and np.isfinite(cross).all()):
        raise _RowsNotFinite(_ROWS_NOT_FINITE.format(what=what))


def fit_readout(hybrid, settings, U_seq, S_seq, ridges, rng, u_colloc=None, saturated=None):
    """Correction readouts of ``hybrid`` for each ridge, from one set of rows.

    With ``u_colloc`` and a ``settings.collocation_weight``, the rows of
    :func:`collocation_rows` (continuing the last of the sequences) join them.
    ``saturated`` (per sequence, :func:`saturated_steps`) leaves out the rows
    whose target is a saturated reading (:func:`measured_rows`).

    Returns
    -------
    W_out : ndarray of shape (n_ridges, n_observed, n_features)
    """
    gram, cross = _normal_equations(hybrid, settings, U_seq, S_seq, rng, u_colloc, saturated)
    _check_rows(gram, cross, f"{hybrid.variant} hybrid's")
    return np.stack([solve_ridge(gram, cross, ridge_penalty(len(gram), r,
                                                             settings.fit_intercept))
                     for r in ridges])


@dataclass(frozen=True)
class RecordRows:
    """A hybrid's teacher-forced rows over the whole record, for blocked folds.

    A fold's readout is the ridge regression on the record's rows without
    those of its blocks: the normal equations of the whole record less the
    blocks' (the rows after a block keep the reservoir state that ran
    through it, as they do in the record; no block's targets enter).

    Attributes
    ----------
    rows : list of TrainingRows
        One per sequence.
    skip : int
        Leading steps of each sequence without a row.
    gram, cross : ndarray
        ``F^T F`` and ``F^T T`` over every row.
    """

    rows: list
    skip: int
    gram: np.ndarray
    cross: np.ndarray

    @classmethod
    def of(cls, hybrid, settings, U_seq, S_seq, rng, u_colloc=None, saturated=None):
        """The rows of every sequence, with ``settings.feedback_noise`` drawn from ``rng``.

        The collocation rows (:func:`collocation_rows`), where weighted, are
        in ``gram`` and ``cross``: no fold holds them out.  Rows whose target
        is a saturated reading are zeroed (:func:`measured_rows`).
        """
        rows = _sequence_rows(hybrid, settings, U_seq, S_seq, rng, saturated)
        g, c = _collocation_terms(hybrid, settings, u_colloc, U_seq, S_seq)
        with np.errstate(over="ignore", invalid="ignore"):  # as in fit_readout's rows
            gram = sum(r.features.T @ r.features for r in rows) + g
            cross = sum(r.features.T @ r.targets for r in rows) + c
        return cls(rows, max(int(settings.washout), 1), gram, cross)

    def readouts(self, fold, ridges, fit_intercept):
        """The fold's readouts at each ridge: (n_ridges, n_observed, n_features)."""
        gram, cross = self.gram.copy(), self.cross.copy()
        with np.errstate(over="ignore", invalid="ignore"):
            for i, a, b in fold.blocks:
                lo, hi = max(a - self.skip, 0), max(b - self.skip, 0)
                F, T = self.rows[i].features[lo:hi], self.rows[i].targets[lo:hi]
                gram -= F.T @ F
                cross -= F.T @ T
        _check_rows(gram, cross, "hybrid's")
        return np.stack([solve_ridge(gram, cross, ridge_penalty(len(gram), r, fit_intercept))
                         for r in ridges])


def candidate_readouts(hybrid, settings, solve):
    """``solve()``, the readouts of a variant at every ridge, or NaN where they are not finite.

    Rows that are not finite (a parallel hybrid's physics, run alone over the
    record, ran away where the plant did not) give no readout: the variant's
    held-out runs then score infinite, and the rule passes it over.  (Checked
    before the solve: a least-squares fallback on such rows can take minutes.)
    """
    try:
        return solve()
    except _RowsNotFinite:
        return np.full((len(settings.ridges), len(hybrid.observed), hybrid.n_features), np.nan)


def correction_share(hybrid, W_out, U_seq, S_seq, washout):
    r"""RMS of the correction over RMS of the output's variation, along the record.

    Per measured output, over the teacher-forced rows of every sequence:

    .. math::

        \frac{\sqrt{\overline{c^2}}}{\sqrt{\overline{(y - \bar y)^2}}},
        \qquad c = W^{out} \phi - [\text{input hybrid}]\, C z(p)

    in scaled units (the correction of a backbone variant is its readout's
    output; the input hybrid's is what it adds to the physics' prediction):
    0 is the physics alone (``HybridESNRegressor.correction_share_``).

    Parameters
    ----------
    hybrid : HybridNetwork
    W_out : ndarray of shape (n_observed, n_features)
    U_seq, S_seq : list of ndarray
        The training sequences' inputs and every state along them.
    washout : int

    Returns
    -------
    ndarray of shape (n_observed,)

    Examples
    --------
    A zero readout corrects nothing:

    >>> import numpy as np
    >>> from sklearn_piesn import HybridESNRegressor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> from sklearn_piesn.training._hybrid_readout import correction_share
    >>> d = make_four_tank(n_train=300, n_val=0, n_colloc=0, n_test=10)
    >>> est = HybridESNRegressor(20, residual=d.plant.residual(d.dt), hybrid="output",
    ...                          validation_fraction=0, random_state=0).fit(d.U_train, d.Y_train)
    >>> W = np.zeros_like(est.W_correction_)
    >>> correction_share(est.hybrid_network_, W, [d.U_train], est.reconstructed_states_, 50)
    array([0., 0., 0., 0.])
    """
    corr, total = [], []
    for U, S in zip(U_seq, S_seq):
        rows = hybrid.teacher_forced_rows(U, S, washout)
        c = rows.features @ W_out.T
        corr.append(c if hybrid.backbone else c - rows.physics)
        total.append((rows.targets + rows.physics) if hybrid.backbone else rows.targets)
    corr, total = np.vstack(corr), np.vstack(total)
    spread = np.sqrt(np.mean((total - total.mean(axis=0)) ** 2, axis=0))
    return np.sqrt(np.mean(corr ** 2, axis=0)) / np.where(spread > 0, spread, 1.0)
