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
from ._envelope import OutputEnvelope, TRAINING_MARGIN
from ._estimation import estimate_physics, noise_level
from ._physics_check import check_physics, warn_if_mismatch
from ._pretraining import candidate_readouts, physics_rows, refit, stack_targets
from ._readout import ridge_penalty, solve_ridge
from ._reservoir import teacher_forced_states
from ._rollout import PhysicsSolveError, for_solving, solve_forward
from ._scaling import AffineScaler, check_range
from ._selection import select
from ._teacher_forcing import TeacherForcedSequence, normal_equations
from ._warn import user_stacklevel
from .exceptions import PhysicsNotUsedWarning

__all__ = ["fit_physics_informed", "PhysicsNotUsedWarning"]

#: Fewest held-out steps for a trust decision, and fewest steps before them.
MIN_HELD_OUT = 20
#: Largest excursion (in spans) outside the envelope that a chosen readout's
#: collocation free run may reach.
ENVELOPE_TOLERANCE = 0.25


def _span(lo, hi):
    return np.where(hi > lo, hi - lo, np.maximum(np.abs(hi), 1.0))


def fit_physics_informed(est, U, Y, u_colloc):
    """Fit ``est`` (a PhysicsInformedESNRegressor) with its physics; sets attributes."""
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
    U_seq = _sequences.split(U_cat, lengths)
    Y_seq = _sequences.split(Y_cat, lengths)
    n_obs, n = Y_cat.shape[1], spec.n_states
    obs, hid = spec.observed, spec.hidden

    # ---- held-out end of the last sequence
    n_last = lengths[-1]
    n_held = int(round(est.validation_fraction * n_last))
    validate = est.validation_fraction > 0
    if validate and (n_held < MIN_HELD_OUT or n_last - n_held <= est.washout + MIN_HELD_OUT):
        validate = False
        if est.pretraining == "ridge":
            n_held = 0  # Algorithm 1 runs without its held-out acceptance test
        else:
            _warn_too_short(est, n_last, n_held)
            return _assign_plain(est, U_cat, Y_cat, lengths, spec, n_components)
    n_head = n_last - n_held if validate else n_last


    # ---- 1. estimation and the physics check
    obs_range = check_range(est.output_range, n_obs, "output_range", est.scaling)
    state_range = check_range(est.state_range, n, "state_range", est.scaling)
    obs_span = (_span(*obs_range) if obs_range is not None
                else _span(Y_cat.min(axis=0), Y_cat.max(axis=0)))
    scale, hidden_known = _state_scale(est, spec, obs_span, state_range)
    residual = est.residual
    estimate = spec.estimate or not spec.fully_observed
    params = {}
    if estimate:
        seqs = list(zip(U_seq, Y_seq))
        full = estimate_physics(residual, seqs, obs, n, scale, estimate=spec.estimate)
        if not hidden_known:
            scale = _rescale_hidden(scale, hid, full.states)
            full = estimate_physics(residual, seqs, obs, n, scale, estimate=spec.estimate,
                                    start=full)
        residual, params, states_full, noise = full.residual, full.parameters, full.states, full.noise_std
        if validate:
            head_seqs = seqs[:-1] + [(U_seq[-1][:n_head], Y_seq[-1][:n_head])]
            with warnings.catch_warnings(record=True):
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
    # solving forward needs no gradients: a plant residual's numpy view is faster
    solver, solver_head = for_solving(residual), for_solving(residual_head)
    check = check_physics(solver, list(zip(U_seq, Y_seq)), states_full, obs, obs_span,
                          scale, noise)
    warn_if_mismatch(check, None)

    # ---- 2. the physics solved forward over the collocation inputs
    solvable = est.pretraining == "physics" and n_components == n
    if est.pretraining == "physics" and not solvable:
        warnings.warn(
            f"pretraining='physics' fell back to 'ridge': the residual has {n_components} "
            f"components for {n} states, and solving it forward needs one per state. "
            "Set pretraining='ridge' to silence this warning.", RuntimeWarning,
            stacklevel=user_stacklevel())
    est._fit_scalers(U_cat, Y_cat)  # the input scaling places the probes' inputs
    plans = _segment_plans(est, U_seq, colloc, n_head if validate else None)
    traj_final, traj_val = None, None
    if solvable:
        try:
            traj_final = [solve_forward(solver, states_full[p.seq][p.start_row], p.drive, scale)
                          for p in plans.final]
            if validate:
                p = plans.validation
                traj_val = solve_forward(solver_head, states_head[p.seq][p.start_row],
                                         p.drive, scale)
        except (PhysicsSolveError, ValueError) as exc:
            warnings.warn(f"pretraining='physics' fell back to 'ridge': {exc}. Set "
                          "pretraining='ridge' to silence this warning.", RuntimeWarning,
                          stacklevel=user_stacklevel())
            solvable, traj_final, traj_val = False, None, None

    # ---- scaling of every state, and the envelope
    extra = [t for t in (traj_final or [])] + ([traj_val] if traj_val is not None else [])
    _fit_state_scalers(est, U_cat, Y_cat, spec, obs_range, state_range, states_full, extra)
    est.n_states_ = n
    est.observed_states_ = obs.copy()
    est.state_envelope_ = _state_envelope(est, spec, Y_cat, obs_range, state_range,
                                          states_full, extra)
    lo_s = est.output_scaler_.transform(est.state_envelope_.lo)
    hi_s = est.output_scaler_.transform(est.state_envelope_.hi)

    # ---- 3. reservoir and teacher-forced rows
    rng = est._init_reservoir()
    sc = est.output_scaler_
    U_s = [est.input_scaler_.transform(u) for u in U_seq]
    X_full_s = [sc.transform(x) for x in _with_measured(states_full, Y_seq, obs)]
    X_head_s = [sc.transform(x) for x in
                _with_measured(states_head, Y_seq[:-1] + [Y_seq[-1][:n_head]], obs)]
    w = est.washout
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
    net = est._network()
    pi_rows = [stack_targets(r, x[w:]) for r, x in zip(esn_rows, X_full_s)]
    W_esn = _ridge(est, pi_rows)

    # ---- 4. trust on held-out measurements, and the refit
    segs_final = [_segment(p, pi_rows, X_full_s, est) for p in plans.final]
    phys_final = ([physics_rows(net, s, sc.transform(t), est._feedback_noise(rng, t.shape))
                   for s, t in zip(segs_final, traj_final)] if solvable else [])
    selection, chosen, W_start = None, None, W_esn
    # the physics earns trust by explaining the record within 1% of the range
    # beyond the noise, or at least as well as the ESN's own free run does
    esn_error = _record_error(net, W_esn, U_s, X_full_s, obs, obs_span / sc.scale_[obs], w)
    trusted = check.consistent or np.max(check.excess_error) <= np.max(esn_error)
    if solvable and not trusted:
        warnings.warn(
            "The physics is not accurate enough to trust: solved forward over the "
            "training inputs it misses the measurements by up to "
            f"{np.max(check.excess_error):.1%} of the range beyond the measurement noise "
            f"(physics_check_), more than 1% and more than the ESN's own free run "
            f"({np.max(esn_error):.1%}). The fit keeps the plain ESN readout "
            "(physics_weight_ = 0); estimate the residual's uncertain parameters "
            "(e.g. plant.residual(dt, estimate=(...))) to let the physics in.",
            PhysicsNotUsedWarning, stacklevel=user_stacklevel())
    elif solvable:
        if validate:
            last = len(U_seq) - 1
            pi_head = _prefix(pi_rows, n_head, w, X_head_s)
            W_esn_head = _ridge(est, pi_head)
            seg_val = _segment(plans.validation, pi_head, X_head_s, est)
            traj_val_s = sc.transform(traj_val)
            rows_val = physics_rows(net, seg_val, traj_val_s,
                                    est._feedback_noise(rng, traj_val.shape))
            # the probe's physics-solved rows are held out of the fit: they
            # test how each candidate extrapolates across the input range
            n_tail = n_last - n_head
            cut = plans.validation.n_fit
            phys_val = [_first_rows(rows_val, cut)]
            phys_val += [r for p, r in zip(plans.final, phys_final) if p.seq != last]
            cands = candidate_readouts(pi_head, phys_val, est.ridge, est.fit_intercept)
            pi_check, esn_check = _held_out_checks(net, U_s[-1], X_head_s[-1], X_full_s[-1],
                                                   n_head, plans, est, lo_s, hi_s,
                                                   sc.transform(traj_val))
            # the physics alone over the held-out stretch, from the state before it
            m = net.measured
            phys_err = float(np.mean((traj_val_s[:n_tail, m] - X_full_s[-1][n_head:, m]) ** 2))
            noise_floor = float(np.mean((noise / sc.scale_[obs]) ** 2))
            selection = select(cands, W_esn_head, esn_check, pi_check, phys_err, noise_floor)
            # the final readout may leave the envelope no more than the ESN does
            tolerance = max(ENVELOPE_TOLERANCE, _envelope_excess(net, segs_final, W_esn,
                                                                 lo_s, hi_s))
            # In ranking order: the continuous probe, then the restarted probe
            # segments: a candidate must stay in the envelope wherever the
            # ESN does (see Selection.stable_where_the_esn_is).
            for cand in selection.ranking:
                run = selection.runs.get(cand.label) or pi_check.run(cand.W_out)
                selection.scores[cand.label + " (probed)"] = run.error
                if not selection.accepts(run):
                    continue
                restarts = pi_check.restart_excess(cand.W_out, run)
                selection.scores[cand.label + " (restarts)"] = float(
                    np.max(restarts, initial=0.0))
                if not selection.stable_where_the_esn_is(restarts, ENVELOPE_TOLERANCE):
                    continue
                final = refit(cand, pi_rows, phys_final, est.ridge, est.fit_intercept)
                if _envelope_excess(net, segs_final, final.W_out, lo_s, hi_s) <= tolerance:
                    chosen = final
                    break
        else:
            cands = candidate_readouts(pi_rows, phys_final, est.ridge, est.fit_intercept)
            chosen = _best_by_physics(net, segs_final, cands, traj_final, sc, lo_s, hi_s)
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
    physics_network = chosen is not None or est.pretraining == "ridge" or not solvable

    # ---- 5. refinement
    history, n_iter, s_pair = {}, 0, None
    residual_scale = _residual_scale(est, n_components)
    max_iter = est.max_iter
    if max_iter == "auto":
        max_iter = 10 if est.pretraining == "ridge" or not solvable else 0
    if max_iter > 0 and physics_network:
        held = (U_s[-1], X_full_s[-1], n_head) if validate else None
        W_start, history, n_iter, s_pair, residual_scale = _refine(
            est, net, residual, pi_rows, segs_final, traj_final, W_start, residual_scale,
            held, plans, lo_s, hi_s, max_iter)
    # ---- attributes
    est.W_out_ridge_ = W_esn
    est.W_out_ = W_start
    est.residual_ = residual
    est.reconstructed_states_ = states_full[0] if len(states_full) == 1 else states_full
    est.physics_params_ = params
    est.physics_check_ = check
    est.physics_weight_ = float(chosen.weight) if chosen is not None else 0.0
    est.validation_scores_ = ({} if selection is None else
                              {"ESN": selection.esn_score, **selection.scores})
    est.trust_decision_ = ({} if selection is None else
                           dict(selection.decision(), trusted=chosen is not None,
                                reason=None if chosen is not None else selection.explain()))
    est.residual_scale_ = residual_scale
    est.n_iter_ = 1 + n_iter
    if history:
        rows = len(history["iteration"])
        history["physics_one_step_error"] = [float(np.max(check.one_step_error))] * rows
        history["physics_simulation_error"] = [float(np.max(check.simulation_error))] * rows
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


def _embed(Y, observed, n):
    out = np.zeros((len(Y), n))
    out[:, observed] = Y
    return out


def _with_measured(states, Y_seq, observed):
    """Full states with the measured components as measured (not smoothed)."""
    out = []
    for X, Y in zip(states, Y_seq):
        X = np.array(X[:len(Y)], copy=True)
        X[:, observed] = Y
        out.append(X)
    return out


def _state_scale(est, spec, obs_span, state_range):
    """Typical magnitude of every state; whether the unmeasured ones are known."""
    scale = np.ones(spec.n_states)
    scale[spec.observed] = obs_span
    if spec.fully_observed:
        return scale, True
    if state_range is not None:
        scale[spec.hidden] = _span(*state_range)[spec.hidden]
        return scale, True
    plant = getattr(est.residual, "plant", None)
    bounds = getattr(plant, "state_bounds", None)
    if bounds is not None:
        b = np.asarray(bounds, dtype=float)
        if b.shape == (2, spec.n_states) and np.all(np.isfinite(b[:, spec.hidden])):
            scale[spec.hidden] = _span(b[0], b[1])[spec.hidden]
            return scale, True
    return scale, False


def _rescale_hidden(scale, hidden, states):
    X = np.vstack(states)
    out = scale.copy()
    out[hidden] = _span(X[:, hidden].min(axis=0), X[:, hidden].max(axis=0))
    return out


def _fit_state_scalers(est, U_cat, Y_cat, spec, obs_range, state_range, states, extra):
    """The input scaler and one output scaler over every state.

    Measured states are scaled exactly as :class:`ESNRegressor` scales ``Y``
    (so the ESN inside the PI model is the plain ESN); unmeasured ones by
    ``state_range`` or by their reconstruction and physics-solved ranges.
    """
    est._fit_scalers(U_cat, Y_cat)
    obs_scaler = est.output_scaler_
    offset = np.zeros(spec.n_states)
    scale = np.ones(spec.n_states)
    offset[spec.observed] = obs_scaler.offset_
    scale[spec.observed] = obs_scaler.scale_
    if len(spec.hidden):
        H = np.vstack([X[:, spec.hidden] for X in list(states) + list(extra)])
        bounds = None
        if state_range is not None:
            bounds = (state_range[0][spec.hidden], state_range[1][spec.hidden])
        hs = AffineScaler(est.scaling).fit(H, bounds)
        offset[spec.hidden] = hs.offset_
        scale[spec.hidden] = hs.scale_
    est.output_scaler_ = AffineScaler.from_parts(est.scaling, offset, scale)


def _state_envelope(est, spec, Y_cat, obs_range, state_range, states, extra):
    """The range of every state: known ranges, else the record and the physics widened.

    Measured states span their measurements, unmeasured ones their
    reconstruction; both are widened to the physics-solved collocation
    trajectories and then by a quarter of the span on each side.
    """
    n = spec.n_states
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    lo[spec.observed], hi[spec.observed] = Y_cat.min(axis=0), Y_cat.max(axis=0)
    for X in states:
        lo[spec.hidden] = np.minimum(lo[spec.hidden], X[:, spec.hidden].min(axis=0))
        hi[spec.hidden] = np.maximum(hi[spec.hidden], X[:, spec.hidden].max(axis=0))
    for X in extra:
        lo, hi = np.minimum(lo, X.min(axis=0)), np.maximum(hi, X.max(axis=0))
    span = _span(lo, hi)
    lo, hi = lo - TRAINING_MARGIN * span, hi + TRAINING_MARGIN * span
    source = "training record and physics"
    if obs_range is not None:
        lo[spec.observed], hi[spec.observed] = obs_range
        source = "output_range"
    if state_range is not None:
        lo, hi = state_range[0].copy(), state_range[1].copy()
        source = "state_range"
    return OutputEnvelope(lo, hi, source)


def _teacher_force(est, reservoir, U_s, X_s, rng, x0=None, y0=None, skip=None):
    """Teacher-force scaled rows on ``reservoir`` with the estimator's feedback noise."""
    x0 = np.zeros(est.n_reservoir) if x0 is None else x0
    y0 = np.zeros(X_s.shape[1]) if y0 is None else y0
    skip = est.washout if skip is None else skip
    X = teacher_forced_states(U_s, X_s, reservoir, x0, y0, est._feedback_noise(rng, X_s.shape))
    return TeacherForcedSequence(est._features(X[skip:], U_s[skip:]), X_s[skip:], X[-1],
                                 X_s[-1], X)


def _ridge(est, rows):
    """The ridge readout of teacher-forced rows (eq. 23) with the user's ridge."""
    gram, cross = normal_equations(rows)
    return solve_ridge(gram, cross, ridge_penalty(len(gram), est.ridge, est.fit_intercept))


def _first_rows(rows, k):
    """The first ``k`` regression rows of a sequence (no washout: physics rows)."""
    return TeacherForcedSequence(rows.features[:k], rows.targets[:k], rows.states[k - 1],
                                 rows.targets[k - 1], rows.states[:k])


def _prefix(rows, n_head, washout, X_head_s):
    """The rows without the held-out end of the last sequence.

    The fed-back values of the kept steps are those of the full sequence, so
    their teacher-forced states are the full sequence's (causality): the
    prefix, with the targets of the head's states.
    """
    last = rows[-1]
    k = n_head - washout
    head = TeacherForcedSequence(last.features[:k], X_head_s[-1][washout:n_head],
                                 last.states[n_head - 1], last.targets[k - 1],
                                 last.states[:n_head])
    return list(rows[:-1]) + [head]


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
    from ._physics import Segment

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
    from ._refinement import HeldOutCheck

    from ._free_run import _probe_segments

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
    from ._free_run import _probe_inputs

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


def _residual_scale(est, k):
    """``residual_scale_`` when it does not need a free run."""
    if isinstance(est.residual_scale, str):
        return est.output_scaler_.scale_.copy() if k == est.n_states_ else None
    if est.residual_scale is None:
        return np.ones(k)
    scale = np.asarray(est.residual_scale, dtype=float).reshape(-1)
    if scale.shape != (k,) or np.any(scale <= 0) or not np.all(np.isfinite(scale)):
        raise ValueError(
            f"residual_scale must hold {k} positive finite numbers (one per "
            f"residual component); got {est.residual_scale!r}."
        )
    return scale


def _assign_plain(est, U_cat, Y_cat, lengths, spec, k):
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
    est.residual_scale_ = _residual_scale(est, k) if k is not None else None


def _refine(est, net, residual, rows, segments, trajectories, W_start, residual_scale, held,
            plans, lo_s, hi_s, max_iter):
    """Algorithm 1's refinement from ``W_start``; returns it and its record."""
    import torch

    from ._physics import PhysicsLoss
    from ._refinement import (CollocationRunner, DataTerm, GaussNewtonStep, GradientStep,
                              HeldOutCheck, TrainingProblem, refine)

    sc = est.output_scaler_
    Phi = np.vstack([r.features for r in rows])
    T = np.vstack([r.targets for r in rows])
    pen = np.ones(Phi.shape[1])
    if est.fit_intercept:
        pen[-1] = 0.0
    try:
        device = torch.device(est.device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device={est.device!r} is not a torch device: {exc}") from None
    dtype = getattr(torch, est.dtype)
    runner = CollocationRunner(net, segments)
    if residual_scale is None:
        probe = PhysicsLoss(residual, sc.offset_, sc.scale_, None, device, dtype)
        r = probe.evaluate(runner.design(W_start), W_start)
        scale = np.sqrt(np.mean(r ** 2, axis=0)) if r.size else np.ones(r.shape[1])
        residual_scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    physics = PhysicsLoss(residual, sc.offset_, sc.scale_, residual_scale, device, dtype)
    data = DataTerm(Phi, T, est.ridge, pen, net.measured)
    reference = (np.vstack([sc.transform(t) for t in trajectories])
                 if trajectories is not None else None)
    held_out = None
    if held is not None:
        U_last, X_last, n_head = held
        probe_U = np.concatenate([s.U_s for s in segments]) if segments else U_last[n_head:][::-1]
        held_out = HeldOutCheck(net, U_last[:n_head], X_last[:n_head], U_last[n_head:],
                                X_last[n_head:], probe_U, lo_s, hi_s)
    problem = TrainingProblem(data, physics, runner, est.loss_weighting, est.lambda_data,
                              est.lambda_physics, tuple(float(v) for v in est.s_init),
                              data_floor=data.mse(W_start), reference=reference,
                              held_out=held_out)
    if est.optimizer == "gauss-newton":
        step = GaussNewtonStep(est.damping)
    else:
        step = GradientStep(est.optimizer, est.learning_rate, est.inner_iter,
                            est.loss_weighting == "adaptive")
    out = refine(problem, W_start, step, max_iter=max_iter, tol=est.tol,
                 n_iter_no_change=est.n_iter_no_change, verbose=est.verbose,
                 callback=est.callback)
    s_pair = None
    if est.loss_weighting == "adaptive":
        s_pair = out.s if out.s is not None else (out.history["s_d"][-1], out.history["s_f"][-1])
    return out.W, out.history, out.n_iter, s_pair, residual_scale
