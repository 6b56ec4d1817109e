"""The PI-ESN-a's segments: where the physics-solved rows come from, and their checks.

The dissertation's method (:func:`sklearn_piesn._piesn_fit.fit_physics_informed`)
solves the physics forward over the collocation inputs in segments, each
started from a state of the record (:class:`_Plan`), teacher-forces the
reservoir along them (:func:`_segment`) and judges a readout by its free run
over them: without a held-out stretch, how far it leaves the envelope of
the states (:func:`_envelope_excess`) and how closely it follows the
physics-solved trajectory (:func:`_best_by_physics`); with one, the rule of
:mod:`~sklearn_piesn.training._pi_rule` decides.
"""

from dataclasses import dataclass

import numpy as np

from .._pretraining import stack_targets
from .._teacher_forcing import TeacherForcedSequence

__all__ = ["ENVELOPE_TOLERANCE"]

#: Largest excursion (in spans) outside the envelope that the collocation free
#: run of a readout chosen without held-out data may reach.
ENVELOPE_TOLERANCE = 0.25


def _first_rows(rows, k):
    """The first ``k`` regression rows of a sequence (no washout: physics rows)."""
    return TeacherForcedSequence(rows.features[:k], rows.targets[:k], rows.states[k - 1],
                                 rows.targets[k - 1], rows.states[:k])


def _prefix(rows, n_head, washout, X_head_s):
    """The rows without the held-out end of the last sequence.

    The fed-back values of the kept steps are those of the full sequence, so
    their teacher-forced states are the full sequence's (causality): the
    prefix, with the targets of the head's states, on every sequence (the
    unmeasured states of the others too are the head estimate's, not those
    reconstructed with the held-out stretch's help).
    """
    last = rows[-1]
    k = n_head - washout
    head = TeacherForcedSequence(last.features[:k], X_head_s[-1][washout:n_head],
                                 last.states[n_head - 1], last.targets[k - 1],
                                 last.states[:n_head])
    others = [stack_targets(r, x[washout:]) for r, x in zip(rows[:-1], X_head_s)]
    return others + [head]


@dataclass(frozen=True)
class _Plan:
    """Where a physics segment starts (sequence, row) and its physical inputs.

    ``n_fit`` of them are fitted (all when None); the rest is held out as a
    test of extrapolation.
    """

    seq: int
    start_row: int
    u_before: object
    U_phys: np.ndarray
    n_fit: object = None

    @property
    def drive(self):
        first = self.u_before if self.u_before is not None else self.U_phys[0]
        return np.vstack([first[None, :], self.U_phys[:-1]])


@dataclass(frozen=True)
class _Plans:
    final: list
    validation: object

    def others(self, last, items=None):
        """The final plans, or ``items`` aligned with them, of every sequence but ``last``."""
        items = self.final if items is None else items
        return [x for p, x in zip(self.final, items) if p.seq != last]


def _segment_plans(est, U_seq, colloc, n_head):
    """The physics segments of the final fit and of the validation."""
    last = len(U_seq) - 1
    final = []
    for i, u_f in enumerate(colloc):
        j = i if len(colloc) == len(U_seq) else last
        final.append(_Plan(j, len(U_seq[j]) - 1, U_seq[j][-1], u_f))
    if est.collocate_training:
        w = est.washout
        for j, u in enumerate(U_seq):
            if w == 0:
                final.append(_Plan(j, 0, None, u))
            else:
                final.append(_Plan(j, w - 1, u[w - 1], u[w:]))
    validation = None
    if n_head is not None:
        # the held-out stretch and the collocation inputs after it, solved
        # from the head's last state: the physics rows of the candidates
        after = [u_f for i, u_f in enumerate(colloc)
                 if (i if len(colloc) == len(U_seq) else last) == last]
        fitted = np.concatenate([U_seq[last][n_head:]] + after[:1])
        validation = _Plan(last, n_head - 1, U_seq[last][n_head - 1], fitted,
                           n_fit=len(fitted))
    return _Plans(final, validation)


def _segment(plan, rows, X_s, est):
    """A :class:`Segment` of a plan: reservoir state and fed-back state at its start."""
    from .._physics import Segment

    x0 = rows[plan.seq].states[plan.start_row]
    y0 = X_s[plan.seq][plan.start_row]
    if plan.u_before is None:
        x0, y0 = np.zeros_like(x0), np.zeros_like(y0)
    return Segment(x0, y0, None, plan.u_before, est.input_scaler_.transform(plan.U_phys),
                   plan.U_phys)


def _probe(U_s, box_s):
    """Scaled inputs of a stability probe after a segment: every corner of the
    input box ``box_s = (lo, hi)`` (scaled), then 1000 steps of random levels
    across it, each input held for its typical hold in the segment, as the
    second half of the scorers' probe (:func:`sklearn_piesn._free_run._probe_inputs`)."""
    from .._free_run import _probe_inputs

    return _probe_inputs(U_s, 1000, box_s[0], box_s[1], replay=False)


def _envelope_excess(net, segments, W_out, lo_s, hi_s, box_s):
    """Largest excursion (in spans) of the collocation free runs and their probes."""
    worst = 0.0
    for seg in segments:
        U = np.concatenate([seg.U_s, _probe(seg.U_s, box_s)])
        _, Y = net.free_run(U, seg.x0, seg.y0, W_out)
        with np.errstate(all="ignore"):
            e = np.maximum(np.maximum(lo_s - Y, Y - hi_s), 0.0) / (hi_s - lo_s)
        if not np.all(np.isfinite(e)):
            return np.inf
        worst = max(worst, float(e.max()))
    return worst


def _best_by_physics(net, segments, candidates, trajectories, scaler, lo_s, hi_s, box_s):
    """Without held-out data: the candidate whose free run follows the physics best.

    Among those whose collocation free runs and their probes over the scaled
    input box ``box_s`` stay within :data:`ENVELOPE_TOLERANCE` of the envelope.
    """
    best, best_dev = None, np.inf
    for cand in candidates:
        if _envelope_excess(net, segments, cand.W_out, lo_s, hi_s, box_s) > ENVELOPE_TOLERANCE:
            continue
        dev = np.mean(np.concatenate([
            ((net.free_run(s.U_s, s.x0, s.y0, cand.W_out)[1] - scaler.transform(t)) ** 2).ravel()
            for s, t in zip(segments, trajectories)]))
        if dev < best_dev:
            best, best_dev = cand, dev
    return best
