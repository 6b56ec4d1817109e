"""The stages of a physics-informed fit, in order (see PhysicsInformedESNRegressor).

:func:`fit_physics_informed` runs them on the estimator's validated data:

1. estimation (:mod:`~sklearn_piesn._estimation`) and the physics check
   (:mod:`~sklearn_piesn._physics_check`);
2. the physics solved forward over the collocation inputs
   (:mod:`~sklearn_piesn._rollout`), the scaling of every state and the
   envelope;
3. the reservoir and the teacher-forced rows, measured and physics-solved
   (:mod:`~sklearn_piesn._pretraining`);
4. the trust decision on the held-out end of the record
   (:mod:`~sklearn_piesn._selection`), and the refit of the chosen readout;
5. Algorithm 1's refinement (:mod:`~sklearn_piesn._refinement`).

Each stage receives data and returns data; the estimator only reads its
parameters here and receives its fitted attributes at the end.
"""

import warnings
from dataclasses import dataclass

import numpy as np

from . import _sequences
from ._estimation import estimate_physics, noise_level
from ._physics_check import check_physics, warn_if_mismatch
from ._pretraining import candidate_readouts, physics_rows, refit, stack_targets
from ._readout import ridge_readout
from ._reservoir import teacher_forced_states
from ._rollout import PhysicsSolveError, for_solving, solve_forward
from ._scaling import check_range, check_state_range
from ._selection import select
from ._sensor import warn_if_unreadable
from ._teacher_forcing import TeacherForcedSequence
from ._warn import user_stacklevel
from .exceptions import PhysicsNotUsedWarning
from .training._rule import MIN_HELD_OUT
from .training._algorithm_1 import (Refined, _residual_scale,
                                   ignored_settings, refinement_stage)
from .training._state_scaling import (_embed, _fit_state_scalers, _rescale_hidden, _span,
                                      _state_envelope, _state_scale, _with_measured)
from .training._pi_segments import (ENVELOPE_TOLERANCE, _best_by_physics, _envelope_excess,
                                    _first_rows, _held_out_checks, _prefix, _segment,
                                    _segment_plans)

__all__ = ["fit_physics_informed", "PhysicsNotUsedWarning"]



#: What a user whose physics cannot be solved forward can do instead.
_FALLBACK_ADVICE = ("PhysicsLossESNRegressor(pretraining='ridge') runs Algorithm 1 as "
                    "published, with its settings in reach, and does not warn.")


@dataclass(frozen=True)
class _Held:
    """The held-out end of the last sequence: whether there is one, and where it starts."""

    validate: bool
    n_head: int
    n_last: int


@dataclass(frozen=True)
class _Physics:
    """Stage 1: the physics estimated (or as given) and checked against the record."""

    residual: object
    params: dict
    states_full: list
    noise: np.ndarray
    states_head: list
    residual_head: object
    scale: np.ndarray
    obs_range: object
    state_range: object
    obs_span: np.ndarray
    check: object


@dataclass(frozen=True)
class _Collocation:
    """Stage 2: the physics solved forward over the collocation segments."""

    solvable: bool
    plans: object
    traj_final: object
    traj_val: object
    #: the final plans of the other sequences solved from the head's estimate
    #: (its parameters and states), when it has one of its own
    traj_val_others: object = None


@dataclass(frozen=True)
class _Rows:
    """Stage 3: the reservoir's teacher-forced rows, scaled, and the ESN readout."""

    rng: object
    net: object
    U_s: list
    X_full_s: list
    X_head_s: list
    pi_rows: list
    W_esn: np.ndarray
    lo_s: np.ndarray
    hi_s: np.ndarray


@dataclass(frozen=True)
class _Trust:
    """Stage 4: the trust decision and the readout it chose (None: the ESN's)."""

    selection: object
    chosen: object
    W_start: np.ndarray
    segs_final: list
    phys_final: list
    #: the chosen readout as fitted without the held-out stretch (None: the ESN's)
    W_start_head: object = None


def _held_out(est, settings, lengths):
    """The held-out end of the last sequence, or None when it is too short to decide."""
    n_last = lengths[-1]
    n_held = int(round(est.validation_fraction * n_last))
    validate = est.validation_fraction > 0
    if validate and (n_held < MIN_HELD_OUT or n_last - n_held <= est.washout + MIN_HELD_OUT):
        validate = False
        if settings.start != "ridge":
            _warn_too_short(est, n_last, n_held)
            return None
        n_held = 0  # Algorithm 1 runs without its held-out acceptance test
    return _Held(validate, n_last - n_held if validate else n_last, n_last)


def fit_physics_informed(est, settings, U, Y, u_colloc):
    """Fit ``est`` (a PhysicsInformedESNRegressor) with its physics; sets attributes.

    ``settings`` are Algorithm 1's (an ``Algorithm1Settings``), read from the
    estimator once by its ``fit``.

    The stages run in order, each passing a dataclass to the next; the
    scalers, the state envelope and the feedback matrix are set on ``est``
    where later stages read them through its network.
    """
    U_cat, Y_cat, lengths = est._validate_training_data(U, Y)
    spec = est._residual_spec(Y_cat)
    n_components = est._check_residual_output(spec, U_cat, Y_cat)
    colloc = est._validate_colloc(u_colloc, lengths)
    if not colloc and not est.collocate_training:
        raise ValueError(
            "residual is set but u_colloc is missing: pass the collocation "
            "inputs with fit(U, Y, u_colloc=[U_f]), set collocate_training=True to "
            "apply the physics on the training inputs, or set residual=None for "
            "a plain ESN."
        )
    # after every check that refuses the fit: a warning, then an error, misleads
    warn_if_unreadable(Y_cat, lengths, type(est).__name__, getattr(est, "output_names_in_", None))
    U_seq = _sequences.split(U_cat, lengths)
    Y_seq = _sequences.split(Y_cat, lengths)
    held = _held_out(est, settings, lengths)
    if held is None:
        return _assign_plain(est, settings, U_cat, Y_cat, lengths, spec, n_components)
    phys = _physics_stage(est, spec, U_seq, Y_seq, Y_cat, held, n_components)
    coll = _collocation_stage(est, settings, spec, n_components, U_cat, Y_cat, U_seq, colloc,
                              held, phys)
    rows = _rows_stage(est, spec, U_cat, Y_cat, U_seq, Y_seq, held, phys, coll)
    trust = _trust_stage(est, U_seq, held, phys, coll, rows)
    physics_network = (trust.chosen is not None or settings.start == "ridge"
                       or not coll.solvable)
    residual_scale = _residual_scale(settings, est, n_components)
    max_iter = settings.iterations(physics_pretrained=coll.solvable)
    runs = max_iter > 0 and physics_network
    _warn_ignored(est, runs)
    refined = (refinement_stage(settings, est, held, phys, coll, rows, trust, residual_scale,
                                 max_iter) if runs else
               Refined(trust.W_start, {}, 0, None, residual_scale))
    _assign(est, phys, rows, trust, refined)


def _warn_ignored(est, runs):
    ignored = ignored_settings(est, runs)
    if ignored:
        by_reason = {}
        for setting, why in ignored:
            by_reason.setdefault(why, []).append(setting)
        said = "; ".join(f"{', '.join(v)}: {why}" for why, v in by_reason.items())
        warnings.warn(f"Settings that have no effect in this fit were ignored: {said}.",
                      UserWarning, stacklevel=user_stacklevel())


def _physics_stage(est, spec, U_seq, Y_seq, Y_cat, held, n_components):
    """1. Estimation (where asked, or to reconstruct hidden states) and the physics check."""
    n_obs, n = Y_cat.shape[1], spec.n_states
    obs, hid = spec.observed, spec.hidden
    n_head = held.n_head
    obs_range = check_range(est.output_range, n_obs, "output_range", est.scaling)
    state_range = check_state_range(est.state_range, n, est.scaling, Y_cat, obs,
                                    "and it sets the state envelope and the scaling of "
                                    "the unmeasured states")
    obs_span = (_span(*obs_range) if obs_range is not None
                else _span(Y_cat.min(axis=0), Y_cat.max(axis=0)))
    scale, hidden_known = _state_scale(est, spec, obs_span, state_range)
    residual = est.residual
    params = {}
    if spec.estimate or not spec.fully_observed:
        seqs = list(zip(U_seq, Y_seq))
        full = estimate_physics(residual, seqs, obs, n, scale, estimate=spec.estimate)
        if not hidden_known:
            scale = _rescale_hidden(scale, hid, full.states)
            full = estimate_physics(residual, seqs, obs, n, scale, estimate=spec.estimate,
                                    start=full)
        residual, params, states_full, noise = full.residual, full.parameters, full.states, full.noise_std
        if held.validate:
            head_seqs = seqs[:-1] + [(U_seq[-1][:n_head], Y_seq[-1][:n_head])]
            with warnings.catch_warnings():
                # the head is part of the record, whose estimate above has
                # said what there is to say (a repeat would name the same
                # parameters on less data)
                warnings.simplefilter("ignore")
                head = estimate_physics(est.residual, head_seqs, obs, n, scale,
                                        estimate=spec.estimate, start=full)
            states_head = head.states
            residual_head = head.residual
        else:
            states_head, residual_head = states_full, residual
    else:
        states_full = [_embed(Y, obs, n) for Y in Y_seq]
        noise = noise_level(Y_cat, obs_span)
        states_head = states_full[:-1] + [states_full[-1][:n_head]]
        residual_head = residual
    # the check solves the physics forward: it needs one residual component per state
    check = (check_physics(for_solving(residual), list(zip(U_seq, Y_seq)), states_full, obs,
                           obs_span, scale, noise) if n_components == n else None)
    if check is not None:
        warn_if_mismatch(check, None)
    return _Physics(residual, params, states_full, noise, states_head, residual_head, scale,
                    obs_range, state_range, obs_span, check)


def _collocation_stage(est, settings, spec, n_components, U_cat, Y_cat, U_seq, colloc, held,
                       phys):
    """2. The physics solved forward over the collocation inputs (Algorithm 1's targets)."""
    n = spec.n_states
    validate = held.validate
    solvable = settings.start == "physics" and n_components == n
    if settings.start == "physics" and not solvable:
        warnings.warn(
            f"The physics teacher forcing fell back to Algorithm 1 from the ridge readout: "
            f"the residual has {n_components} components for {n} states, and solving it "
            f"forward needs one per state. {_FALLBACK_ADVICE}", RuntimeWarning,
            stacklevel=user_stacklevel())
    est._fit_scalers(U_cat, Y_cat)  # the input scaling places the probes' inputs
    plans = _segment_plans(est, U_seq, colloc, held.n_head if validate else None)
    # solving forward needs no gradients: a plant residual's numpy view is faster
    solver, solver_head = for_solving(phys.residual), for_solving(phys.residual_head)
    traj_final, traj_val, traj_others = None, None, None
    if solvable:
        try:
            traj_final = [solve_forward(solver, phys.states_full[p.seq][p.start_row], p.drive,
                                        phys.scale) for p in plans.final]
            if validate:
                p = plans.validation
                traj_val = solve_forward(solver_head, phys.states_head[p.seq][p.start_row],
                                         p.drive, phys.scale)
                # the validation must not see the physics estimated on the held-out
                # stretch, on any sequence: with an estimate of its own, the head's
                # parameters and states solve the other sequences' segments too
                if phys.residual_head is not phys.residual:
                    traj_others = [
                        solve_forward(solver_head, phys.states_head[p.seq][p.start_row],
                                      p.drive, phys.scale)
                        for p in plans.others(len(U_seq) - 1)]
        except (PhysicsSolveError, ValueError) as exc:
            warnings.warn(f"The physics teacher forcing fell back to Algorithm 1 from the "
                          f"ridge readout: {exc}. {_FALLBACK_ADVICE}", RuntimeWarning,
                          stacklevel=user_stacklevel())
            solvable, traj_final, traj_val, traj_others = False, None, None, None
    return _Collocation(solvable, plans, traj_final, traj_val, traj_others)


def _rows_stage(est, spec, U_cat, Y_cat, U_seq, Y_seq, held, phys, coll):
    """3. Scaling of every state, the envelope, the reservoir and its teacher-forced rows."""
    n, obs = spec.n_states, spec.observed
    extra = [t for t in (coll.traj_final or [])] + (
        [coll.traj_val] if coll.traj_val is not None else [])
    _fit_state_scalers(est, U_cat, Y_cat, spec, phys.obs_range, phys.state_range,
                       phys.states_full, extra)
    est.n_states_ = n
    est.observed_states_ = obs.copy()
    est.state_envelope_ = _state_envelope(est, spec, Y_cat, phys.obs_range, phys.state_range,
                                          phys.states_full, extra)
    lo_s = est.output_scaler_.transform(est.state_envelope_.lo)
    hi_s = est.output_scaler_.transform(est.state_envelope_.hi)
    rng = est._init_reservoir()
    sc = est.output_scaler_
    U_s = [est.input_scaler_.transform(u) for u in U_seq]
    X_full_s = [sc.transform(x) for x in _with_measured(phys.states_full, Y_seq, obs)]
    X_head_s = [sc.transform(x) for x in
                _with_measured(phys.states_head, Y_seq[:-1] + [Y_seq[-1][:held.n_head]], obs)]
    # Only measured outputs are fed back (the columns of W_fb of unmeasured
    # states are zero): the reservoir is an observer of the measured history
    # and the unmeasured states are read out of it, so neither teacher forcing
    # nor a warm-up over a history needs values of them.  The rows are the
    # plain ESN's, drawn exactly as ESNRegressor draws them.
    esn_rows = [_teacher_force(est, est._reservoir, u, x[:, obs], rng)
                for u, x in zip(U_s, X_full_s)]
    W_fb = np.zeros((est.n_reservoir, n))
    W_fb[:, obs] = est.W_fb_
    est.W_fb_ = W_fb
    pi_rows = [stack_targets(r, x[est.washout:]) for r, x in zip(esn_rows, X_full_s)]
    W_esn = ridge_readout(pi_rows, est.ridge, est.fit_intercept)
    return _Rows(rng, est._network(), U_s, X_full_s, X_head_s, pi_rows, W_esn,
                 lo_s, hi_s)


def _trust_stage(est, U_seq, held, phys, coll, rows):
    """4. Trust on held-out measurements, and the refit of the chosen readout."""
    net, rng, sc = rows.net, rows.rng, est.output_scaler_
    obs = est.observed_states_
    pi_rows, X_full_s = rows.pi_rows, rows.X_full_s
    lo_s, hi_s, W_esn, w = rows.lo_s, rows.hi_s, rows.W_esn, est.washout
    plans, check = coll.plans, phys.check
    segs_final = [_segment(p, pi_rows, X_full_s, est) for p in plans.final]
    phys_final = ([physics_rows(net, s, sc.transform(t), est._feedback_noise(rng, t.shape))
                   for s, t in zip(segs_final, coll.traj_final)] if coll.solvable else [])
    selection, chosen, W_start, head = None, None, W_esn, None
    # the physics earns trust by explaining the record within 1% of the range
    # beyond the noise, or at least as well as the ESN's own free run does
    esn_error = _record_error(net, W_esn, rows.U_s, X_full_s, obs,
                              phys.obs_span / sc.scale_[obs], w)
    trusted = check is not None and (check.consistent
                                     or np.max(check.excess_error) <= np.max(esn_error))
    if coll.solvable and not trusted:
        warnings.warn(
            "The physics is not accurate enough to trust: solved forward over the "
            "training inputs it misses the measurements by up to "
            f"{np.max(check.excess_error):.1%} of the range beyond the measurement noise "
            f"(physics_check_), more than 1% and more than the ESN's own free run "
            f"({np.max(esn_error):.1%}). The fit keeps the plain ESN readout "
            "(physics_weight_ = 0); estimate the residual's uncertain parameters "
            "(e.g. plant.residual(dt, estimate=(...))) to let the physics in.",
            PhysicsNotUsedWarning, stacklevel=user_stacklevel())
    elif coll.solvable:
        if held.validate:
            selection, chosen, head = _held_out_selection(est, U_seq, held, phys, coll, rows,
                                                    segs_final, phys_final)
        else:
            cands = candidate_readouts(pi_rows, phys_final, est.ridge, est.fit_intercept)
            chosen = _best_by_physics(net, segs_final, cands, coll.traj_final, sc, lo_s, hi_s)
        if chosen is None:
            reason = (selection.explain() if selection is not None else
                      "no candidate kept the collocation free run near the physics")
            warnings.warn(
                f"The fit keeps the plain ESN readout (physics_weight_ = 0): {reason}. "
                "trust_decision_ and validation_scores_ hold the numbers; "
                "validation_fraction=0 trusts the physics without this check, and "
                "HybridESNRegressor keeps the physics as the backbone instead.",
                PhysicsNotUsedWarning, stacklevel=user_stacklevel())
        else:
            W_start = chosen.W_out
    return _Trust(selection, chosen, W_start, segs_final, phys_final,
                  head.W_out if head is not None else None)


def _held_out_selection(est, U_seq, held, phys, coll, rows, segs_final, phys_final):
    """The candidates scored on the held-out stretch; the first that passes every check."""
    net, rng, sc = rows.net, rows.rng, est.output_scaler_
    obs = est.observed_states_
    pi_rows, X_full_s, X_head_s = rows.pi_rows, rows.X_full_s, rows.X_head_s
    lo_s, hi_s, W_esn, w = rows.lo_s, rows.hi_s, rows.W_esn, est.washout
    plans, n_head, n_last = coll.plans, held.n_head, held.n_last
    last = len(U_seq) - 1
    pi_head = _prefix(pi_rows, n_head, w, X_head_s)
    W_esn_head = ridge_readout(pi_head, est.ridge, est.fit_intercept)
    seg_val = _segment(plans.validation, pi_head, X_head_s, est)
    traj_val_s = sc.transform(coll.traj_val)
    rows_val = physics_rows(net, seg_val, traj_val_s,
                            est._feedback_noise(rng, coll.traj_val.shape))
    # the probe's physics-solved rows are held out of the fit: they
    # test how each candidate extrapolates across the input range
    n_tail = n_last - n_head
    cut = plans.validation.n_fit
    phys_val = [_first_rows(rows_val, cut)]
    if coll.traj_val_others is None:   # no estimate of the head's own
        phys_val += plans.others(last, phys_final)
    else:
        others = plans.others(last)
        phys_val += [physics_rows(net, _segment(p, pi_head, X_head_s, est), sc.transform(t),
                                  est._feedback_noise(rng, t.shape))
                     for p, t in zip(others, coll.traj_val_others)]
    cands = candidate_readouts(pi_head, phys_val, est.ridge, est.fit_intercept)
    pi_check, esn_check = _held_out_checks(net, rows.U_s[-1], X_head_s[-1], X_full_s[-1],
                                           n_head, plans, est, lo_s, hi_s,
                                           sc.transform(coll.traj_val))
    # the physics alone over the held-out stretch, from the state before it
    m = net.measured
    phys_err = float(np.mean((traj_val_s[:n_tail, m] - X_full_s[-1][n_head:, m]) ** 2))
    noise_floor = float(np.mean((phys.noise / sc.scale_[obs]) ** 2))
    selection = select(cands, W_esn_head, esn_check, pi_check, phys_err, noise_floor)
    # the final readout may leave the envelope no more than the ESN does
    tolerance = max(ENVELOPE_TOLERANCE, _envelope_excess(net, segs_final, W_esn, lo_s, hi_s))
    # In ranking order: the continuous probe, then the restarted probe
    # segments: a candidate must stay in the envelope wherever the
    # ESN does (see Selection.stable_where_the_esn_is).
    for cand in selection.ranking:
        run = selection.runs.get(cand.label) or pi_check.run(cand.W_out)
        selection.scores[cand.label + " (probed)"] = run.error
        if not selection.accepts(run):
            continue
        restarts = pi_check.restart_excess(cand.W_out, run)
        selection.scores[cand.label + " (restarts)"] = float(np.max(restarts, initial=0.0))
        if not selection.stable_where_the_esn_is(restarts, ENVELOPE_TOLERANCE):
            continue
        final = refit(cand, pi_rows, phys_final, est.ridge, est.fit_intercept)
        if _envelope_excess(net, segs_final, final.W_out, lo_s, hi_s) <= tolerance:
            return selection, final, cand
    return selection, None, None


def _assign(est, phys, rows, trust, refined):
    """The fitted attributes."""
    W_start, history, n_iter = refined.W_out, refined.history, refined.n_iter
    est.held_out_errors_ = refined.held_out_errors
    s_pair, residual_scale = refined.s_pair, refined.residual_scale
    selection, chosen, check = trust.selection, trust.chosen, phys.check
    est.W_out_ridge_ = rows.W_esn
    est.W_out_ = W_start
    est.residual_ = phys.residual
    est.nominal_residual_ = est.residual
    states_full = phys.states_full
    est.reconstructed_states_ = states_full[0] if len(states_full) == 1 else states_full
    est.physics_params_ = phys.params
    est.physics_check_ = check
    est.physics_weight_ = float(chosen.weight) if chosen is not None else 0.0
    est.validation_scores_ = ({} if selection is None else
                              {"ESN": selection.esn_score, **selection.scores})
    est.trust_decision_ = ({} if selection is None else
                           dict(selection.decision(), trusted=chosen is not None,
                                reason=None if chosen is not None else selection.explain()))
    est.residual_scale_ = residual_scale
    est.n_iter_ = 1 + n_iter
    if history and check is not None:
        n_rows = len(history["iteration"])
        history["physics_one_step_error"] = [float(np.max(check.one_step_error))] * n_rows
        history["physics_simulation_error"] = [float(np.max(check.simulation_error))] * n_rows
    est.history_ = {k: np.asarray(v) for k, v in history.items()}
    if s_pair is not None:
        est.s_d_, est.s_f_ = float(s_pair[0]), float(s_pair[1])


# ------------------------------------------------------------------ helpers
def _record_error(net, W_out, U_s, X_s, observed, span_s, washout):
    """Normalised RMS error of a readout's free run over the training record.

    Per measured output, over every sequence after its washout (warmed up by
    teacher forcing over the washout), as a fraction of the output's span.
    """
    sq, n = 0.0, 0
    for u, x in zip(U_s, X_s):
        h = max(washout, 1)
        x0, y0 = net.warm_up(u[:h], x[:h], W_out)
        _, Y = net.free_run(u[h:], x0, y0, W_out)
        with np.errstate(all="ignore"):
            sq = sq + np.sum((Y[:, observed] - x[h:, observed]) ** 2, axis=0)
        n += len(u) - h
    err = np.sqrt(sq / max(n, 1)) / span_s
    return np.where(np.isfinite(err), err, np.inf)


def _warn_too_short(est, n_last, n_held):
    warnings.warn(
        f"Too little data to check the physics on held-out measurements (the last "
        f"training sequence has {n_last} steps; validation_fraction="
        f"{est.validation_fraction} holds out {n_held}, and at least {MIN_HELD_OUT} "
        f"held-out steps after washout + {MIN_HELD_OUT} are needed). Keeping the plain "
        "ESN readout; pass more data, or validation_fraction=0 to trust the physics "
        "without a check.", PhysicsNotUsedWarning, stacklevel=user_stacklevel())


def _teacher_force(est, reservoir, U_s, X_s, rng, x0=None, y0=None, skip=None):
    """Teacher-force scaled rows on ``reservoir`` with the estimator's feedback noise."""
    x0 = np.zeros(est.n_reservoir) if x0 is None else x0
    y0 = np.zeros(X_s.shape[1]) if y0 is None else y0
    skip = est.washout if skip is None else skip
    X = teacher_forced_states(U_s, X_s, reservoir, x0, y0, est._feedback_noise(rng, X_s.shape))
    return TeacherForcedSequence(est._features(X[skip:], U_s[skip:]), X_s[skip:], X[-1],
                                 X_s[-1], X)


def _assign_plain(est, settings, U_cat, Y_cat, lengths, spec, k):
    """Attributes of a fit that keeps the plain ESN (no trust decision possible)."""
    if not spec.fully_observed:
        raise ValueError(
            "observed_states leaves states unmeasured, but the training data are too "
            "short to fit their physics (see the warning); pass longer sequences."
        )
    est._fit_scalers(U_cat, Y_cat)
    U_s = _sequences.split(est.input_scaler_.transform(U_cat), lengths)
    Y_s = _sequences.split(est.output_scaler_.transform(Y_cat), lengths)
    rng = est._init_reservoir()
    est.W_out_ = est._ridge_readout([est._teacher_force(u, y, rng) for u, y in zip(U_s, Y_s)])
    est._finish_plain()
    est.residual_scale_ = _residual_scale(settings, est, k) if k is not None else None
