"""The PI-ESN-a's segments: where the physics-solved rows come from, and their checks.

The dissertation's method (:func:`sklearn_piesn._piesn_fit.fit_physics_informed`)
solves the physics forward over the collocation inputs in segments, each
started from a state of the record (:class:`_Plan`), teacher-forces the
reservoir along them (:func:`_segment`) and judges a readout by its free run
over them: how far it leaves the envelope of the states
(:func:`_envelope_excess`) and, on the held-out end of the record, the
checks of :func:`_held_out_checks`.
"""

from dataclasses import dataclass

import numpy as np

from .._pretraining import stack_targets
from .._teacher_forcing import TeacherForcedSequence

__all__ = ["ENVELOPE_TOLERANCE"]

#: Largest excursion (in spans) outside the envelope that a chosen readout's
#: collocation free run may reach.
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
        # the held-out stretch, the collocation inputs after it (fitted), and
        # a stability probe across the input range (held out of the fit)
        after = [u_f for i, u_f in enumerate(colloc)
                 if (i if len(colloc) == len(U_seq) else last) == last]
        fitted = np.concatenate([U_seq[last][n_head:]] + after[:1])
        sc = est.input_scaler_
        probe = sc.inverse_transform(_probe(sc.transform(after[0] if after else fitted)))
        validation = _Plan(last, n_head - 1, U_seq[last][n_head - 1],
                           np.concatenate([fitted, probe]), n_fit=len(fitted))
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


def _held_out_checks(net, U_s, X_head_s, X_full_s, n_head, plans, est, lo_s, hi_s, reference):
    """Held-out checks of the physics candidates and of the plain ESN.

    The history is the head of the last sequence; the held-out stretch its
    end (measured outputs; unmeasured columns are not scored); the probe the
    collocation inputs that follow, forwards and backwards.
    """
    from .._refinement import HeldOutCheck

    from .._free_run import _probe_segments

    tail_U, tail_X = U_s[n_head:], X_full_s[n_head:]
    probe = est.input_scaler_.transform(plans.validation.U_phys[len(tail_U):])
    hist_U, hist_X = U_s[:n_head], X_head_s[:n_head]
    # restarted segments of the probe, from the state after the collocation inputs
    at = plans.validation.n_fit - len(tail_U)
    n = probe.shape[1]
    restarts = _probe_segments(probe[:at] if at > 0 else tail_U, np.zeros(n), np.ones(n))
    common = dict(U_restarts=restarts, restart_at=at)
    return (HeldOutCheck(net, hist_U, hist_X, tail_U, tail_X, probe, lo_s, hi_s, reference,
                         **common),
            HeldOutCheck(net, hist_U, hist_X, tail_U, tail_X, probe, lo_s, hi_s, **common))


def _probe(U_s):
    """Scaled inputs of a stability probe after a segment: every corner of the
    input range (scaled [0, 1]), then 1000 steps of random levels across it,
    each input held for its typical hold in the segment, as the second half
    of the scorers' probe (:func:`sklearn_piesn._free_run._probe_inputs`)."""
    from .._free_run import _probe_inputs

    n = U_s.shape[1]
    return _probe_inputs(U_s, 1000, np.zeros(n), np.ones(n), replay=False)


def _envelope_excess(net, segments, W_out, lo_s, hi_s):
    """Largest excursion (in spans) of the collocation free runs and their probes."""
    worst = 0.0
    for seg in segments:
        U = np.concatenate([seg.U_s, _probe(seg.U_s)])
        _, Y = net.free_run(U, seg.x0, seg.y0, W_out)
        with np.errstate(all="ignore"):
            e = np.maximum(np.maximum(lo_s - Y, Y - hi_s), 0.0) / (hi_s - lo_s)
        if not np.all(np.isfinite(e)):
            return np.inf
        worst = max(worst, float(e.max()))
    return worst


def _stays_in_envelope(net, segments, W_out, lo_s, hi_s):
    """Whether the collocation free runs and their probes stay within the tolerance."""
    return _envelope_excess(net, segments, W_out, lo_s, hi_s) <= ENVELOPE_TOLERANCE


def _best_by_physics(net, segments, candidates, trajectories, scaler, lo_s, hi_s):
    """Without held-out data: the candidate whose free run follows the physics best."""
    best, best_dev = None, np.inf
    for cand in candidates:
        if not _stays_in_envelope(net, segments, cand.W_out, lo_s, hi_s):
            continue
        dev = np.mean(np.concatenate([
            ((net.free_run(s.U_s, s.x0, s.y0, cand.W_out)[1] - scaler.transform(t)) ** 2).ravel()
            for s, t in zip(segments, trajectories)]))
        if dev < best_dev:
            best, best_dev = cand, dev
    return best
