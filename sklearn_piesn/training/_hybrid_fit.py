"""The stages of a hybrid fit, each taking and returning plain data.

1. :func:`split_record`: the held-out end of each training sequence;
2. :func:`reconstruct`: the physics' parameters and every state along the
   record (multiple shooting, :mod:`sklearn_piesn._estimation`), on the head
   for the candidates and on the whole record for the refit;
3. :func:`score_candidates`: where the free runs start (:func:`choose_start`),
   then every candidate fitted without each fold's blocks and scored on them,
   the held-out ends and the blocks before them
   (:mod:`~sklearn_piesn.training._folds`, :mod:`~sklearn_piesn.training._rule`);
4. :func:`~sklearn_piesn.training._hybrid_readout.fit_readout`: the winner's
   readout on the whole record (the regression's rows:
   :mod:`~sklearn_piesn.training._hybrid_readout`).

:class:`HybridSettings` holds what the estimator's parameters say; nothing
here reads the estimator.
"""

from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from .._estimation import NOISE_FLOOR, estimate_physics, noise_level
from .._free_run import _hold_lengths, _probe_segments
from .._network import Network
from .._readout import ridge_penalty, solve_ridge
from .._reservoir import teacher_forced_states
from ..physics._step import PhysicsStep
from ._folds import blocked_folds
from ._hybrid_network import RunState
from ._hybrid_readout import (RecordRows, candidate_readouts, collocation_rows, fit_readout,
                              measured_rows)
from ._hybrid_start import STARTS, history_states, measured_columns, simulated_tail
from ._rule import (LINEAR_ERROR, MIN_HELD_OUT, CandidateScore, ModelChoice, choose,
                    penalised_error)

__all__ = ["HybridSettings", "HybridData", "PhysicsFit", "Split", "split_record",
           "reconstruct", "score_candidates", "fit_readout", "esn_network",
           "esn_readout", "make_step", "steps_of", "unvalidated_choice", "choose_start",
           "head_starts", "RecordRows", "collocation_rows", "measured_rows", "saturated_steps"]

#: Ridge factors of the readouts the rule tries (``correction_ridge="auto"``):
#: the best ridge of a correction spans 10^4 between clean and noisy data, and
#: where the equations are right the strongest ridges (a correction near zero,
#: the physics alone) must be on offer: ten decades.
RIDGE_GRID = tuple(10.0 ** k for k in range(-6, 5))
#: Random-level steps of the stability probe (besides every corner held).
PROBE_RANDOM_STEPS = 1000


@dataclass(frozen=True)
class HybridSettings:
    """What the estimator's parameters ask of a hybrid fit.

    Attributes
    ----------
    variants : tuple of str
        Hybrid variants to try (one when the user names one).
    ridges : tuple of float
        Ridge factors of the correction readouts to try.
    esn_ridge : float
        The plain ESN's ridge (the user's ``ridge``).
    washout : int
    feedback_noise : float
    readout_input, fit_intercept : bool
    estimate : bool
        Whether the residual's trainable parameters are estimated.
    collocation_weight : float
        Weight of a collocation step in the correction's regression
        (:func:`collocation_rows`); 0 leaves the collocation inputs to the
        stability probe.
    """

    variants: tuple
    ridges: tuple
    esn_ridge: float
    washout: int
    feedback_noise: float
    readout_input: bool
    fit_intercept: bool
    estimate: bool
    collocation_weight: float = 0.0


@dataclass(frozen=True)
class Split:
    """The head of each training sequence; the rest is held out.

    Attributes
    ----------
    head : list of int
        Steps of each sequence in the head (its length where nothing of it is
        held out).
    validated : bool
        Whether anything is held out.
    """

    head: list
    validated: bool

    def of(self, sequences):
        """Each sequence cut to its head (``sequences[i][:head[i]]``).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.training._hybrid_fit import Split
        >>> [len(a) for a in Split([3, 5], True).of([np.zeros(4), np.zeros(8)])]
        [3, 5]
        """
        return [s[:h] for s, h in zip(sequences, self.head)]


@dataclass(frozen=True)
class PhysicsFit:
    """The physics as estimated from some stretch of the record.

    Attributes
    ----------
    residual : callable
        With the estimated parameters (the residual passed when none).
    parameters : dict of str to ParameterEstimate
    states : list of ndarray of shape (n_steps, n_states)
        Every state along each sequence: measured where measured,
        reconstructed elsewhere.
    estimate : PhysicsEstimate or None
        The multiple-shooting result (None when nothing was estimated), a
        start for another estimate.
    """

    residual: object
    parameters: dict
    states: list
    estimate: object = None


def split_record(lengths, fraction, washout):
    """Hold out the last ``fraction`` of every sequence long enough for it.

    A sequence is held out from when the held-out part has at least
    :data:`MIN_HELD_OUT` steps and the head keeps that many beyond the
    washout.

    Examples
    --------
    >>> from sklearn_piesn.training._hybrid_fit import split_record
    >>> split_record([500, 60], 0.2, washout=20)
    Split(head=[400, 60], validated=True)
    """
    head = []
    for n in lengths:
        held = int(round(fraction * n))
        ok = held >= MIN_HELD_OUT and n - held > washout + MIN_HELD_OUT
        head.append(n - held if ok else n)
    return Split(head, any(h < n for h, n in zip(head, lengths)))


def _with_measured(states, Y_seq, observed, sensor=None):
    """The reconstructed states with the measurements put back (a saturated one consistently)."""
    out = []
    for X, Y in zip(states, Y_seq):
        X = np.array(X[:len(Y)], dtype=float, copy=True)
        X[:, observed] = Y if sensor is None else sensor.put_back(X[:, observed], Y)
        out.append(X)
    return out


def saturated_steps(Y_seq, sensor):
    """Per sequence, the steps with a saturated reading (bool), or None without a sensor range."""
    if sensor is None:
        return None
    return [sensor.saturated(np.asarray(Y)).any(axis=1) for Y in Y_seq]


def reconstruct(residual, U_seq, Y_seq, observed, n_states, scale, *, estimate, start=None,
                sensor=None):
    """The physics' parameters and every state along the sequences.

    Nothing to estimate (no trainable parameter, every state measured, no
    saturated reading): the states are the measurements.  Otherwise multiple
    shooting, from ``start`` (a PhysicsFit) where given; a reading saturated
    at a bound of ``sensor`` (:class:`~sklearn_piesn._sensor.SensorRange`)
    is matched one-sided, and the state there is the reconstruction's, at or
    beyond the bound.

    Returns
    -------
    PhysicsFit
    """
    hidden = len(observed) < n_states
    saturated = saturated_steps(Y_seq, sensor)
    if not estimate and not hidden and not (saturated and any(s.any() for s in saturated)):
        states = [np.asarray(Y, dtype=float)[:, np.argsort(observed)] for Y in Y_seq]
        return PhysicsFit(residual, {}, states)
    fit = estimate_physics(residual, list(zip(U_seq, Y_seq)), observed, n_states, scale,
                           estimate=estimate, start=None if start is None else start.estimate,
                           sensor=sensor)
    return PhysicsFit(fit.residual, fit.parameters,
                      _with_measured(fit.states, Y_seq, observed, sensor), fit)


# ---------------------------------------------------------------- the network
def esn_network(reservoir, settings, s_scaler, u_scaler, observed):
    """The plain ESN on the reservoir, as :class:`~sklearn_piesn._network.Network`."""
    m = len(observed)
    return Network(reservoir, settings.readout_input, settings.fit_intercept,
                   len(u_scaler[0]), np.ones(m, dtype=bool), u_scaler[0], u_scaler[1],
                   s_scaler[0][observed], s_scaler[1][observed])


def esn_readout(net, settings, U_seq, Y_seq, rng):
    """The plain ESN's ridge readout over teacher-forced sequences (eq. 22-23)."""
    gram = cross = 0.0
    w = settings.washout
    for U, Y in zip(U_seq, Y_seq):
        U_s, Y_s = net.to_scaled_inputs(U), net.to_scaled_outputs(Y)
        noise = (rng.normal(0.0, settings.feedback_noise, size=Y_s.shape)
                 if settings.feedback_noise else None)
        X = teacher_forced_states(U_s, Y_s, net.reservoir, np.zeros(net.n_units),
                                  np.zeros(Y_s.shape[1]), noise)
        F = net.features(X[w:], U_s[w:])
        gram = gram + F.T @ F
        cross = cross + F.T @ Y_s[w:]
    return solve_ridge(gram, cross, ridge_penalty(len(gram), settings.esn_ridge,
                                                  settings.fit_intercept))


# ---------------------------------------------------------------- free runs
def _probe(U_held, u_lo, u_hi, u_colloc):
    """The probe's input segments, time first: (L, n_segments, n_inputs) each.

    Every corner of the input box held and random levels (restarted each from
    the end of the held-out run), then the collocation inputs, if any.
    """
    segments = [_probe_segments(U_held, u_lo, u_hi, PROBE_RANDOM_STEPS)]
    if u_colloc is not None:
        segments.append(u_colloc[:, None, :])
    return [seg for seg in segments if seg.shape[1]]


def _flat(runs):
    """Probe runs (L, n_segments, m) of one candidate as rows (L * n_segments, m)."""
    return np.concatenate([r.reshape(-1, r.shape[-1]) for r in runs]) if runs else None


@dataclass(frozen=True)
class _Family:
    """Candidates of one model structure, run on one held-out stretch.

    ``held`` (n_candidates, n_rows, m) are their held-out outputs;
    ``probe(rows)`` runs the stability probes of the candidates ``rows`` (a
    list of indices) from where their held-out runs ended, all at once, and
    returns each one's outputs (n_probe_rows, m).
    """

    candidates: list
    held: np.ndarray
    probe: object


def _esn_family(net, W, U_head, Y_head, U_held, probe_inputs, settings):
    U_s, Y_s = net.to_scaled_inputs(U_head), net.to_scaled_outputs(Y_head)
    x, y = net.warm_up(U_s, Y_s, W)
    X, Yp = net.free_run(net.to_scaled_inputs(U_held), x, y, W)

    def probe(rows):
        return [_flat([net.to_physical_outputs(net.free_run(
            net.to_scaled_inputs(seg), np.tile(X[-1], (seg.shape[1], 1)),
            np.tile(Yp[-1], (seg.shape[1], 1)), W)[1]) for seg in probe_inputs])]

    c = CandidateScore("ESN", "esn", None, settings.esn_ridge, np.nan, np.nan)
    return _Family([c], net.to_physical_outputs(Yp)[None], probe)


def _held_out_physics(step, S_head, U_head, U_held):
    """The physics alone over a held-out stretch from the head's last state: (T, 1, n_states)."""
    drive = np.vstack([U_head[-1:], U_held[:-1]])[:, None, :]
    return step.run(S_head[-1:], drive)


def _physics_family(name, which, step, S_head, U_head, U_held, probe_inputs, observed):
    X = _held_out_physics(step, S_head, U_head, U_held)

    def probe(rows):
        runs = []
        for seg in probe_inputs:
            k = seg.shape[1]
            d = np.concatenate([np.broadcast_to(U_held[-1], (1, k, U_held.shape[1])), seg[:-1]])
            runs.append(step.run(np.tile(X[-1], (k, 1)), d)[..., observed])
        return [_flat(runs)]

    c = CandidateScore(name, "physics", which, None, np.nan, np.nan)
    return _Family([c], X[:, 0, observed][None], probe)


def _hybrid_family(hybrid, W_batch, ridges, U_head, S_head, U_held, probe_inputs):
    k = len(W_batch)
    start = hybrid.warm_up(U_head, S_head).repeat(k)
    U = np.broadcast_to(U_held[:, None, :], (len(U_held), k, U_held.shape[1]))
    S, _, end = hybrid.run(W_batch, start, U)
    obs = hybrid.observed

    def probe(rows):
        # every requested readout at once: one physics step per time step
        n = len(rows)
        start = RunState(end.x[rows], end.s[rows], end.u[rows])
        out = []
        for seg in probe_inputs:
            k = seg.shape[1]
            S_p = hybrid.run(np.repeat(W_batch[rows], k, axis=0), start.repeat(k),
                             np.tile(seg, (1, n, 1)))[0][..., obs]
            out.append(S_p.reshape(len(seg), n, k, len(obs)).transpose(1, 0, 2, 3))
        return [_flat(list(runs)) for runs in zip(*out)] if out else [None] * n

    cands = [CandidateScore(f"{hybrid.variant} hybrid", "hybrid", hybrid.variant, r,
                            np.nan, np.nan) for r in ridges]
    return _Family(cands, S[..., obs].transpose(1, 0, 2), probe)


def _read(sensor, Y):
    """Outputs as the sensors read them (``Y`` itself without a sensor range)."""
    return Y if sensor is None else sensor.read(Y)


def _family_outputs(parts, sensor):
    """A family's held-out outputs over all its blocks, as the model reports them.

    The physics' states are read through the sensors (``sensor``); the ESN
    learnt the readings themselves.
    """
    Y = np.concatenate([part.held for part in parts], axis=1)
    return Y if parts[0].candidates[0].kind == "esn" else _read(sensor, Y)


def _step_errors(Y_pred, Y, lo, hi):
    """Normalised squared error per step (mean over the outputs); non-finite is inf."""
    with np.errstate(all="ignore"):
        steps = np.mean((Y_pred - Y) ** 2 / (hi - lo) ** 2, axis=-1)
    return np.where(np.isfinite(steps), steps, np.inf)


def head_starts(held_out, data, warm_up_steps):
    """The heads' states as each start sees them, once per residual and start.

    Returns ``starts(residual, start)``: each held-out block's history
    states, as a prediction from that history sees them
    (:class:`~sklearn_piesn.training._hybrid_start.HistoryStart`).
    ``start="smoothed"`` reconstructed by that residual's physics
    (:func:`~sklearn_piesn.training._hybrid_start.history_states`);
    ``"measured"`` the measurements with the unmeasured states from the same
    reconstruction over the head alone (the record's own reconstruction, in
    ``held_out``, has seen the block and what follows it, which no prediction
    has); ``"simulated"`` and ``"smoothed-simulated"`` those of the measured
    and smoothed start with the last ``warm_up_steps`` steps simulated by the
    physics (:func:`~sklearn_piesn.training._hybrid_start.simulated_tail`).
    Each is computed on the first call for a residual and kept for the next.
    With a sensor that saturated in a head, its saturated states are
    reconstructed from the head's readings alone, as for the unmeasured
    ones (the record's reconstruction has seen what follows).
    """
    kept = {}
    tails = {}
    obs = data.observed
    hidden = data.n_states > len(obs)
    # the readings as the sensor gave them: put-back states read through it
    readings = [_read(data.sensor, S[:, obs]) for _, S, _, _ in held_out]
    saturated = data.sensor is not None and any(data.sensor.saturated(Y).any()
                                                for Y in readings)

    def starts(residual, start):
        if start.endswith("simulated"):
            if (id(residual), start) not in tails:
                step = data.step_of(residual)
                base = "smoothed" if start.startswith("smoothed") else "measured"
                tails[id(residual), start] = [
                    simulated_tail(step, U, S, warm_up_steps)
                    for (U, _, _, _), S in zip(held_out, starts(residual, base))]
            return tails[id(residual), start]
        if start == "measured" and not hidden and not saturated:
            return [S for _, S, _, _ in held_out]
        if id(residual) not in kept:
            kept[id(residual)] = [
                history_states(residual, U, Y, obs, data.n_states, data.scale,
                               smoothed=True, sensor=data.sensor)
                for (U, _, _, _), Y in zip(held_out, readings)]
        smoothed = kept[id(residual)]
        if start == "smoothed":
            return smoothed
        return [measured_columns(S_s, Y, obs, data.sensor)
                for S_s, Y in zip(smoothed, readings)]

    return starts


def choose_start(data, folds, envelope):
    """Where free runs start after a measured history, chosen on every fold.

    Where the measurements show no noise above :func:`noise_level`'s floor
    (the physics' own discretisation error on noise-free data), there is
    nothing to smooth, and a wrong model could only bias the start: the start
    is the last measurement, untested.  Otherwise the physics alone (each
    fold's backbone residual) free-runs over every held-out block from each of
    :data:`~sklearn_piesn.training._hybrid_start.STARTS`: the last measured
    state before it, its own smoothed reconstruction of it
    (:func:`~sklearn_piesn.training._hybrid_start.history_states`), and its
    own simulation over the last steps from either
    (:func:`~sklearn_piesn.training._hybrid_start.simulated_tail`).  The
    lowest held-out error over all the blocks decides (a tie keeps the
    earlier start).  The starts are estimates of one state for one model,
    none more complex than the others, so the one-standard-error rule's
    preference for the simpler model has nothing to prefer here: on a noisy
    Van der Pol record with exact physics the smoothed start was the better
    one over the test in six of six records (1e-5 against 1e-3), but within
    one standard error of the measured start on the short held-out stretch
    in four.  The physics alone decides because it has no correction to hide
    a bad start: with 5% noise a correction at the strongest ridge learned to
    cancel the transient from the noisy start and won the held-out stretch,
    then drifted over the test.  Every fold counts, not the end alone: on a
    four-tank with two of its four states hidden and 2% noise, the measured
    start tied with the smoothed one over the end, and on the block before it
    put the exact physics 1.6 x above a parallel hybrid (whose simulated
    physics starts a warm-up back and so forgets the noisy state), which then
    won the rule and ended at 1.6e-4 cm^2 over the test, where the physics
    alone is exact.  The simulated start is the parallel hybrid's own, offered
    to every model: on a forced Van der Pol with its parameters estimated and
    1% noise, the physics alone from the smoothed start scored 3.4e-4 over
    the end, where the parallel hybrid at its strongest ridge (its correction
    under 0.3% of the range) scored 7.5e-5 from its physics simulated from
    the smoothed state a warm-up back.  It won the rule, and its correction,
    fitted to the noise, doubled the estimated physics' error over the test
    (1.8e-4 against 8.2e-5).  (A warm-up is the estimator's ``washout``; for
    the parallel hybrid the simulated starts are its measured and smoothed
    ones.)  The physics of the later folds is the whole record's estimate,
    as for the candidates (:func:`score_candidates`).

    Parameters
    ----------
    data : HybridData
    folds : list of (held_out, residual, starts)
        Per fold: its blocks ``(U_head, S_head, U_held, Y_held)``, the
        physics residual it is scored with and its :func:`head_starts`.
    envelope : OutputEnvelope

    Returns
    -------
    start : str
        One of :data:`~sklearn_piesn.training._hybrid_start.STARTS`.
    scores : tuple of CandidateScore
        The runs' scores, one per start (empty when untested).
    """
    obs = data.observed
    span = data.scale[obs]
    measured = np.vstack([S[:, obs] for held_out, _, _ in folds for _, S, _, _ in held_out])
    # saturated readings are flat, and no measure of the noise
    at_bound = None if data.sensor is None else data.sensor.saturated(measured)
    if np.all(noise_level(measured, span, at_bound) <= NOISE_FLOOR * span):
        return "measured", ()
    Y = np.concatenate([Yh for held_out, _, _ in folds for *_, Yh in held_out])
    steps = [data.step_of(residual) for _, residual, _ in folds]
    runs = []
    for name in STARTS:
        runs.append(np.concatenate([
            _held_out_physics(step, S, U, Uh)[:, 0, obs]
            for (held_out, residual, starts), step in zip(folds, steps)
            for (U, _, Uh, _), S in zip(held_out, starts(residual, name))]))
    held, _ = penalised_error(Y, _read(data.sensor, np.stack(runs)),
                              np.empty((len(STARTS), 0, len(obs))),
                              envelope.lo, envelope.hi)
    cands = [CandidateScore(f"physics from the {name} state", "physics", "start", None,
                            float(h), 0.0) for name, h in zip(STARTS, held)]
    # argmin keeps the first of equal errors: the earlier start
    return STARTS[int(np.argmin(np.where(np.isfinite(held), held, np.inf)))], tuple(cands)


def _probe_envelope(families, lo, hi):
    """The envelope the probes are charged against, and the physics' probe runs.

    It takes in where the physics itself goes on the probe: held at a corner
    of the input box, the plant may leave the range that the record and
    ``output_range`` know (the ESP does), and a model that follows its
    equations there must not lose to one that stays in by being wrong.  The
    physics with a linear error term is a correction of the equations, and
    does not widen it: a coefficient that makes it run away is charged.
    """
    probe_lo, probe_hi = lo.copy(), hi.copy()
    physics_probes = {}
    for f, fam in enumerate(families):
        first = fam[0].candidates[0]
        if first.kind != "physics" or first.variant == LINEAR_ERROR:
            continue
        physics_probes[f] = [part.probe([0]) for part in fam]
        runs = [r for parts in physics_probes[f] for r in parts if r is not None]
        if runs:
            out = np.concatenate(runs)
            with np.errstate(invalid="ignore"):
                out = np.where(np.isfinite(out), out, np.nan)
                probe_lo = np.fmin(probe_lo, np.nanmin(out, axis=0, initial=np.inf))
                probe_hi = np.fmax(probe_hi, np.nanmax(out, axis=0, initial=-np.inf))
    return probe_lo, probe_hi, physics_probes


def _fold_families(settings, data, physics, backbone, hybrids, readouts, W_esn, held_out,
                   probes, starts):
    """Every candidate of one fold, run over its blocks.

    ``hybrids`` and ``readouts`` give each variant's network (on the
    ``backbone`` residual) and readouts (at every ridge) as fitted without the
    fold's blocks; ``W_esn`` the ESN's.
    Returns one list per family (the ESN, each physics, each hybrid variant)
    of :class:`_Family`, one per held-out block.
    """
    obs = data.observed
    families = [[_esn_family(data.esn, W_esn, U, S[:, obs], Uh, p, settings)
                 for (U, S, Uh, _), p in zip(held_out, probes)]]
    for which, residual in physics:
        step = data.step_of(residual)
        families.append([_physics_family(f"physics ({which})", which, step, S, U, Uh, p, obs)
                         for (U, _, Uh, _), S, p in zip(held_out, starts(residual), probes)])
    S_backbone = starts(backbone)
    for variant in settings.variants:
        families.append([_hybrid_family(hybrids[variant], readouts[variant], settings.ridges,
                                        U, S, Uh, p)
                         for (U, _, Uh, _), S, p in zip(held_out, S_backbone, probes)])
    return families


def _physics_candidates(user, fit, estimated, error_fits, fold):
    """``(variant, residual)`` of each physics alone of a fold: the user's, the fit's, with its error term.

    The first fold's error term is the heads' estimate, as its ``fit`` is.
    """
    out = [("user", user)] + ([("estimated", fit.residual)] if estimated else [])
    if error_fits is not None:
        out.append((LINEAR_ERROR, (error_fits.head if fold == 0 else error_fits.full).residual))
    return out


def score_candidates(build, settings, data, physics_head, physics_full, physics_user,
                     envelope, rng, error_fits=None):
    """Fit every candidate without each fold's blocks and score it on them.

    The folds (:func:`~sklearn_piesn.training._folds.blocked_folds`) are the
    held-out ends of the sequences and the blocks of their length before
    them.  The first fold takes the physics estimated on the heads, the
    later ones the whole record's (a few parameters that have seen their
    blocks).  In each fold every candidate is fitted without the blocks (the
    hybrids' readouts from :class:`RecordRows` in the later folds) and
    free-runs over each block from the measured history before it; a
    candidate's held-out error is over all the blocks.  The held-out runs of
    all candidates come first; the probes, from the end of the first fold's
    runs, then run in order of held-out error, and stop once the next
    held-out error alone is no lower than the best score so far (a probe only
    adds to a score), so the winner is the rule's without probing every
    candidate.  The probe's charge is per step of the first fold, as it was
    when that fold was all that was held out.

    Parameters
    ----------
    build : callable
        ``build(variant, residual)`` returns the ``HybridNetwork`` of a
        variant with a residual (the estimator's fixed reservoir and
        scalings).
    settings : HybridSettings
    data : HybridData
    physics_head : PhysicsFit
        The physics estimated on the head.
    physics_full : PhysicsFit
        The physics estimated on the whole record, for the later folds.
    physics_user : callable
        The residual as passed.
    envelope : OutputEnvelope
        Of the measured outputs.
    rng : numpy.random.RandomState
        Draws the feedback noise.
    error_fits : ErrorTermFits, optional
        The physics with its linear error term
        (:mod:`~sklearn_piesn.training._hybrid_error_term`), one more
        candidate (on the heads in the first fold, the whole record's in the
        others, as the estimated physics).

    Returns
    -------
    ModelChoice
    """
    obs = data.observed
    lengths = [len(U) for U in data.U_seq]
    folds = blocked_folds(data.split.head, lengths, settings.washout)
    # the first fold (the held-out ends) is scored with the physics estimated
    # on the heads; the others with the whole record's, whose few parameters
    # have seen their blocks (estimated per fold, without them, they chose the
    # same model in ten noisy Van der Pol records, with each fit's multiple
    # shootings once more per fold)
    fits = [physics_head] + [physics_full] * (len(folds) - 1)
    per_fold = [fold.held_out(data.U_seq, data.Y_seq, fit.states)
                for fold, fit in zip(folds, fits)]
    fold_starts = [head_starts(entries, data, settings.washout) for entries in per_fold]
    start, start_scores = choose_start(
        data, [(e, fit.residual, s) for e, fit, s in zip(per_fold, fits, fold_starts)], envelope)
    record = None
    families = None
    for k, (fold, fit, entries) in enumerate(zip(folds, fits, per_fold)):
        # the probes start from the end of the record only (the first fold)
        probes = [_probe(Uh, data.u_lo, data.u_hi, data.u_colloc) if k == 0 else []
                  for _, _, Uh, _ in entries]
        physics = _physics_candidates(physics_user, fit, settings.estimate, error_fits, k)
        hybrids = {v: build(v, fit.residual) for v in settings.variants}
        U_tr, Y_tr = fold.training(lengths, data.U_seq, data.Y_seq)
        W_esn = esn_readout(data.esn, settings, U_tr, Y_tr, rng)
        if k == 0:
            S_tr = data.split.of(fit.states)
            solve = {v: partial(fit_readout, h, settings, U_tr, S_tr, settings.ridges, rng,
                                data.u_colloc, data.saturated_heads()) for v, h in hybrids.items()}
        else:
            if record is None:
                record = {v: RecordRows.of(h, settings, data.U_seq, fit.states, rng,
                                           data.u_colloc, data.saturated)
                          for v, h in hybrids.items()}
            solve = {v: partial(record[v].readouts, fold, settings.ridges,
                                settings.fit_intercept) for v in hybrids}
        readouts = {v: candidate_readouts(h, settings, solve[v]) for v, h in hybrids.items()}

        def starts(residual, of=fold_starts[k]):
            # each held-out run's history, as the chosen start sees it
            return of(residual, start)

        fold_families = _fold_families(settings, data, physics, fit.residual, hybrids,
                                       readouts, W_esn, entries, probes, starts)
        families = fold_families if families is None else [
            f + g for f, g in zip(families, fold_families)]
    held_out = [e for entries in per_fold for e in entries]
    Y_held = np.concatenate([Yh for *_, Yh in held_out])
    n_end = sum(len(Yh) for *_, Yh in per_fold[0])
    lo, hi = envelope.lo, envelope.hi
    index = [(f, j) for f, fam in enumerate(families) for j in range(len(fam[0].candidates))]
    held_pred = np.concatenate([_family_outputs(fam, data.sensor) for fam in families])
    held, _ = penalised_error(Y_held, held_pred, np.empty((len(index), 0, len(obs))), lo, hi)
    probe_lo, probe_hi, physics_probes = _probe_envelope(families, lo, hi)
    cache = {}

    def penalty(i):
        # a family's probes run together (one physics step per time step for
        # all of them), for the candidates of it that the rule may ask for
        # next: held-out errors within a factor 4 of this one's (the others
        # run when asked; which run together changes no score)
        if i not in cache:
            f = index[i][0]
            members = [k for k, (g, _) in enumerate(index)
                       if g == f and k not in cache and (held[k] <= 4.0 * held[i] or k == i)]
            rows = [index[k][1] for k in members]
            parts = physics_probes.get(f) or [part.probe(rows) for part in families[f]]
            for n, k in enumerate(members):
                runs = [p[n] for p in parts if p[n] is not None]
                probe = np.concatenate(runs)[None] if runs else np.empty((1, 0, len(obs)))
                # charged per step of the first fold, whose end the probes start from
                cache[k] = float(penalised_error(Y_held[:n_end], held_pred[k:k + 1, :n_end],
                                                 probe, lo, hi, probe_lo, probe_hi)[1][0])
        return cache[i]

    candidates = [replace(families[f][0].candidates[j], held_out_error=float(h))
                  for (f, j), h in zip(index, held)]
    hold = max(_hold_lengths(np.concatenate([Uh for _, _, Uh, _ in held_out])))
    choice = choose(candidates, penalty, _step_errors(held_pred, Y_held, lo, hi), hold)
    return replace(choice, start=start, start_scores=start_scores)


@dataclass(frozen=True)
class HybridData:
    """The validated training record and what the stages share.

    Attributes
    ----------
    U_seq, Y_seq : list of ndarray
        Inputs and measured outputs of each sequence (physical units).
    observed : ndarray of int
    n_states : int
    split : Split
    u_lo, u_hi : ndarray
        The input box (probe levels).
    u_colloc : ndarray or None
        Collocation inputs, run as a probe after the held-out stretch, and
        the rows of the physics loss where ``collocation_weight`` asks.
    esn : Network
        The plain ESN on the model's reservoir (no readout).
    step_of : callable
        ``step_of(residual)`` gives the :class:`PhysicsStep` of a residual.
    scale : ndarray of shape (n_states,)
        Typical magnitude of each state (the physics estimates' tolerances).
    sensor : SensorRange or None
        Where the sensors saturate: every candidate's held-out outputs are
        scored as the sensors read them.
    saturated : list of ndarray of bool or None
        Per sequence, the steps with a saturated reading
        (:func:`saturated_steps`).
    """

    U_seq: list
    Y_seq: list
    observed: np.ndarray
    n_states: int
    split: Split
    u_lo: np.ndarray
    u_hi: np.ndarray
    u_colloc: object
    esn: Network
    step_of: object
    scale: np.ndarray
    sensor: object = None
    saturated: object = None

    def saturated_heads(self):
        """:attr:`saturated` over each sequence's head (the first fold's training rows)."""
        if self.saturated is None:
            return None
        return self.split.of(self.saturated)


def unvalidated_choice(settings):
    """The model used when nothing is held out: the one variant at the one ridge."""
    c = CandidateScore(f"{settings.variants[0]} hybrid", "hybrid", settings.variants[0],
                       settings.ridges[0], np.nan, np.nan)
    return ModelChoice(c, (), False)


def make_step(residual, U_seq, S_seq, scale):
    """The :class:`PhysicsStep` of a residual, linearised at the record's first row."""
    return PhysicsStep.of(residual, S_seq[0][0], U_seq[0][0], scale)


def steps_of(U_seq, S_seq, scale):
    """``step_of(residual)``: :func:`make_step`, once per residual for a whole fit.

    The rule's folds, their probes and the winner's refit step the same few
    residuals; one step each is linearised once and compiled once
    (:mod:`~sklearn_piesn.physics._compiled`), where a new step per network
    paid its numpy warm-up and its compilation again (24 steps of 5
    residuals in the four-tank speed benchmark's fit, a seventh of it).
    A step is linearised at the residual's parameters when first asked for:
    the fit changes no residual in place once it has asked for its step.
    """
    steps = {}

    def step_of(residual):
        # the residual is kept with its step, so that its id is not reused
        if id(residual) not in steps:
            steps[id(residual)] = residual, make_step(residual, U_seq, S_seq, scale)
        return steps[id(residual)][1]

    return step_of
