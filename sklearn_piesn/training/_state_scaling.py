"""The scaling and envelope of every state of a physics-informed model.

Measured states are scaled by their known ranges (``output_range``) or the
record's; unmeasured ones by ``state_range`` or, when it is not given, by the
span of their reconstruction along the record, so that every state the
network reads or predicts lies in about ``[-1, 1]``.  The envelope is the
range a free run may visit before it is charged as leaving the plant's
physical range.
"""

import numpy as np

from .._envelope import TRAINING_MARGIN, OutputEnvelope
from .._scaling import AffineScaler

__all__ = ["_span", "_state_scale", "_rescale_hidden", "_fit_state_scalers",
           "_state_envelope", "_embed", "_with_measured"]


def _span(lo, hi):
    return np.where(hi > lo, hi - lo, np.maximum(np.abs(hi), 1.0))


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
