"""The PI-ESN-a's readouts chosen by the one rule of :mod:`._rule`.

The physics teacher forcing (:mod:`sklearn_piesn._pretraining`) gives a grid
of readouts, one per weight ``w`` of the physics-solved rows and ridge
factor.  Each of them and the plain ESN readout on the same reservoir, all
fitted without the held-out end of the last training sequence, free-runs over
that end from the measured history before it, and on over the stability
probe of the hybrid's rule (every corner of the input box held, random
levels, then the collocation inputs after the sequence, each started where the
held-out run ended).  Their scores are the rule's ``E``
(:func:`~sklearn_piesn.training._rule.penalised_error`) and the rule picks
the simplest readout within one standard error of the best
(:func:`~sklearn_piesn.training._rule.choose`).  A physics-taught readout is
the ESN's ridge regression with the physics-solved rows added at a weight
``w``, an assumption beyond the measured data: the plain ESN (``w = 0``) is
the simplest, a lighter weight simpler than a heavier one, so the physics
replaces the ESN only where it predicts the held-out end significantly
better.  The probe's envelope is widened to where the physics alone goes on
the probe, as in the hybrid's rule: a readout that follows the equations
beyond the record's range is not charged for it.
"""

from dataclasses import dataclass, replace

import numpy as np

from .._free_run import _hold_lengths
from ._hybrid_fit import _probe, _step_errors, physics_run
from ._rule import CandidateScore, choose, penalised_error

__all__ = ["Readout", "HeldOutEnd", "readout_candidates", "choose_readout"]


@dataclass(frozen=True)
class Readout:
    """A readout of the network and its place among the rule's candidates.

    Attributes
    ----------
    score : CandidateScore
        Its name, kind (``"esn"`` or ``"pi"``), weight and ridge; the scores
        are NaN until :func:`choose_readout` fills them in.
    W_out : ndarray of shape (n_network_outputs, n_features)
    """

    score: CandidateScore
    W_out: np.ndarray


@dataclass(frozen=True)
class HeldOutEnd:
    """The held-out end of a sequence, its history and the probe after it.

    Attributes
    ----------
    U_history : ndarray of shape (n_history, n_inputs)
        Inputs of the history (physical units).
    X_history_s : ndarray of shape (n_history, n_network_outputs)
        Its states, scaled as the network's outputs (unmeasured ones: their
        reconstruction, unused by the warm-up).
    U_held : ndarray of shape (n_held, n_inputs)
    Y_held : ndarray of shape (n_held, n_measured)
        The held-out measurements (physical units).
    lo, hi : ndarray of shape (n_measured,)
        The measured outputs' envelope; its spans normalise the errors.
    u_lo, u_hi : ndarray of shape (n_inputs,)
        The input box the probe's corners and levels take.
    u_colloc : ndarray of shape (n_colloc, n_inputs) or None
        Collocation inputs run after the held-out stretch.
    physics_step : callable or None
        ``step(s, u)`` of the physics alone on (n_rows, n_states) states.
    physics_end : ndarray of shape (n_states,) or None
        The physics alone's state at the end of the held-out stretch, where
        its probe starts (with ``physics_step``: the probe's envelope).
    """

    U_history: np.ndarray
    X_history_s: np.ndarray
    U_held: np.ndarray
    Y_held: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    u_colloc: object = None
    physics_step: object = None
    physics_end: object = None


def readout_candidates(W_esn, candidates, esn_ridge):
    """The rule's candidates: the plain ESN readout and each physics-taught one.

    Parameters
    ----------
    W_esn : ndarray
        The plain ESN's readout.
    candidates : list of Candidate
        The grid of :func:`~sklearn_piesn._pretraining.candidate_readouts`.
    esn_ridge : float
        The user's ridge (a candidate's is its factor times this).

    Returns
    -------
    list of Readout

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._pretraining import Candidate
    >>> from sklearn_piesn.training._pi_rule import readout_candidates
    >>> c = Candidate("physics w=1, ridge x10", 1.0, 10.0, np.zeros((1, 3)))
    >>> [r.score.label for r in readout_candidates(np.zeros((1, 3)), [c], 1e-6)]
    ['ESN (ridge 1e-06)', 'PI-ESN-a w=1 (ridge 1e-05)']
    """
    out = [Readout(CandidateScore("ESN", "esn", None, float(esn_ridge), np.nan, np.nan),
                   W_esn)]
    out += [Readout(CandidateScore(f"PI-ESN-a w={c.weight:g}", "pi", float(c.weight),
                                   float(c.ridge_factor * esn_ridge), np.nan, np.nan), c.W_out)
            for c in candidates]
    return out


def _physics_probe(end, probe_inputs):
    """The physics alone over the probe, measured outputs as rows, or None."""
    if end.physics_step is None or end.physics_end is None:
        return None
    runs = []
    for seg in probe_inputs:
        k = seg.shape[1]
        # the physics' step n takes the input of step n - 1, as on the record
        drive = np.concatenate([np.broadcast_to(end.U_held[-1], (1, k, seg.shape[2])),
                                seg[:-1]])
        runs.append(physics_run(end.physics_step, np.tile(end.physics_end, (k, 1)), drive))
    return runs


def _widened(lo, hi, physics_runs, observed):
    """The probe's envelope: ``[lo, hi]`` and wherever the physics alone goes there."""
    if not physics_runs:
        return lo, hi
    out = np.concatenate([r[..., observed].reshape(-1, len(observed)) for r in physics_runs])
    with np.errstate(invalid="ignore"):
        out = np.where(np.isfinite(out), out, np.nan)
        return (np.fmin(lo, np.nanmin(out, axis=0, initial=np.inf)),
                np.fmax(hi, np.nanmax(out, axis=0, initial=-np.inf)))


def choose_readout(net, readouts, end, observed):
    """Score every readout on the held-out end and apply the rule.

    Parameters
    ----------
    net : Network
        The reservoir and scalings the readouts belong to.
    readouts : list of Readout
    end : HeldOutEnd
    observed : ndarray of int
        The state of each measured output (columns of the network's outputs).

    Returns
    -------
    ModelChoice
        ``winner`` is one of the readouts' scores; ``candidates`` holds all.
    """
    m = len(observed)
    U_hist_s = net.to_scaled_inputs(end.U_history)
    U_held_s = net.to_scaled_inputs(end.U_held)
    ends, preds = [], []
    # with every output measured the warm-up is teacher forcing, the same for
    # every readout: run once
    shared = (net.warm_up(U_hist_s, end.X_history_s, readouts[0].W_out)
              if net.all_measured else None)
    for r in readouts:
        x, y = shared or net.warm_up(U_hist_s, end.X_history_s, r.W_out)
        with np.errstate(all="ignore"):
            X, Y = net.free_run(U_held_s, x, y, r.W_out)
        ends.append((X[-1], Y[-1]))
        preds.append(net.to_physical_outputs(Y)[:, observed])
    pred = np.stack(preds)
    held, _ = penalised_error(end.Y_held, pred, np.empty((len(readouts), 0, m)),
                              end.lo, end.hi)
    probe_inputs = _probe(end.U_held, end.u_lo, end.u_hi, end.u_colloc)
    probe_lo, probe_hi = _widened(end.lo, end.hi, _physics_probe(end, probe_inputs), observed)

    def penalty(i):
        x_end, y_end = ends[i]
        runs = []
        for seg in probe_inputs:
            k = seg.shape[1]
            with np.errstate(all="ignore"):
                _, Y = net.free_run(net.to_scaled_inputs(seg), np.tile(x_end, (k, 1)),
                                    np.tile(y_end, (k, 1)), readouts[i].W_out)
            runs.append(net.to_physical_outputs(Y)[..., observed].reshape(-1, m))
        probe = np.concatenate(runs)[None] if runs else np.empty((1, 0, m))
        return float(penalised_error(end.Y_held, pred[i:i + 1], probe, end.lo, end.hi,
                                     probe_lo, probe_hi)[1][0])

    scores = [replace(r.score, held_out_error=float(h)) for r, h in zip(readouts, held)]
    hold = max(_hold_lengths(end.U_held))
    return choose(scores, penalty, _step_errors(pred, end.Y_held, end.lo, end.hi), hold)
