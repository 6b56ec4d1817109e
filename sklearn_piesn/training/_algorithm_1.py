r"""Algorithm 1 (the dissertation's refinement) wired to a physics-informed fit.

:func:`refinement_stage` is the fit's last stage: it chooses the number of
outer iterations on the held-out end of the record, with a readout fitted
without it, then runs them on the whole record.  :func:`_refine` builds one
refinement problem (the teacher-forced rows as the data term, the
collocation segments and the residual as the physics term, a held-out
stretch as an optional acceptance check) and runs
:func:`sklearn_piesn._refinement.refine` with the estimator's optimizer
settings:

.. math::

    \min_{W^{out}}\; \tfrac{1}{2 s_d^2} J_{data}(W^{out})
    + \tfrac{1}{2 s_f^2} J_{phy}(W^{out}) + \log s_d s_f

(eq. 37 with the self-adaptive weights; fixed weights ``lambda_data``,
``lambda_physics`` otherwise).
"""

import inspect
import warnings
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .._readout import ridge_readout
from .._warn import user_stacklevel
from ._pi_segments import _prefix, _segment

__all__ = ["Algorithm1Settings", "Refined", "_refine", "_residual_scale", "refinement_stage"]


@dataclass(frozen=True)
class Algorithm1Settings:
    """Algorithm 1's settings for one fit, read once from the estimator.

    :class:`~sklearn_piesn.PhysicsLossESNRegressor` takes each as a
    constructor parameter of the same name (``start`` is its
    ``pretraining``); :class:`~sklearn_piesn.PhysicsInformedESNRegressor`
    uses these defaults, and runs the refinement only where its physics
    teacher forcing cannot (``max_iter="auto"``).

    Examples
    --------
    >>> from sklearn_piesn.training._algorithm_1 import Algorithm1Settings
    >>> s = Algorithm1Settings()
    >>> s.iterations(physics_pretrained=True), s.iterations(physics_pretrained=False)
    (0, 10)
    """

    start: str = "physics"
    max_iter: object = "auto"
    loss_weighting: str = "adaptive"
    lambda_data: float = 1.0
    lambda_physics: float = 1.0
    s_init: tuple = (1.0, 1.0)
    optimizer: str = "gauss-newton"
    inner_iter: int = 50
    learning_rate: float = 1e-3
    damping: float = 1e-3
    tol: float = 1e-4
    n_iter_no_change: int = 2
    residual_scale: object = "auto"
    device: object = "cpu"
    dtype: str = "float64"
    verbose: bool = False
    callback: object = None

    @classmethod
    def of(cls, est):
        """The settings of ``est``: its parameters where it has them, else the defaults."""
        params = est.get_params(deep=False)
        kw = {f.name: params[f.name] for f in fields(cls) if f.name in params}
        if "pretraining" in params:
            kw["start"] = params["pretraining"]
        settings = cls(**kw)
        if len(settings.s_init) != 2:
            raise ValueError(f"s_init must be a pair (s_d, s_f); got {settings.s_init!r}.")
        return settings

    @property
    def ignores_physics(self):
        """Fixed weights with ``lambda_physics = 0``: the loss is the plain ESN's."""
        return self.loss_weighting == "fixed" and self.lambda_physics == 0

    def iterations(self, physics_pretrained):
        """Outer iterations to run: "auto" runs 10 only without physics teacher forcing."""
        if self.max_iter == "auto":
            return 0 if physics_pretrained else 10
        return int(self.max_iter)


def _residual_scale(settings, est, k):
    """``residual_scale_`` when it does not need a free run."""
    if isinstance(settings.residual_scale, str):
        return est.output_scaler_.scale_.copy() if k == est.n_states_ else None
    if settings.residual_scale is None:
        return np.ones(k)
    scale = np.asarray(settings.residual_scale, dtype=float).reshape(-1)
    if scale.shape != (k,) or np.any(scale <= 0) or not np.all(np.isfinite(scale)):
        raise ValueError(
            f"residual_scale must hold {k} positive finite numbers (one per "
            f"residual component); got {settings.residual_scale!r}."
        )
    return scale


def _refine(settings, est, net, residual, rows, segments, trajectories, W_start,
            residual_scale, held, plans, lo_s, hi_s, max_iter, gate=True):
    """Algorithm 1's refinement from ``W_start``; returns it and its record.

    ``held`` (history and held-out stretch) adds the held-out check; with
    ``gate=False`` it is only recorded, not a condition of acceptance.
    """
    import torch

    from .._physics import PhysicsLoss
    from .._refinement import (CollocationRunner, DataTerm, GaussNewtonStep, GradientStep,
                              HeldOutCheck, TrainingProblem, refine)

    sc = est.output_scaler_
    Phi = np.vstack([r.features for r in rows])
    T = np.vstack([r.targets for r in rows])
    pen = np.ones(Phi.shape[1])
    if est.fit_intercept:
        pen[-1] = 0.0
    try:
        device = torch.device(settings.device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device={settings.device!r} is not a torch device: {exc}") from None
    dtype = getattr(torch, settings.dtype)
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
    problem = TrainingProblem(data, physics, runner, settings.loss_weighting,
                              settings.lambda_data, settings.lambda_physics,
                              tuple(float(v) for v in settings.s_init),
                              data_floor=data.mse(W_start), reference=reference,
                              held_out=held_out, held_out_gates=gate)
    if settings.optimizer == "gauss-newton":
        step = GaussNewtonStep(settings.damping)
    else:
        step = GradientStep(settings.optimizer, settings.learning_rate, settings.inner_iter,
                            settings.loss_weighting == "adaptive")
    out = refine(problem, W_start, step, max_iter=max_iter, tol=settings.tol,
                 n_iter_no_change=settings.n_iter_no_change, verbose=settings.verbose,
                 callback=settings.callback)
    s_pair = None
    if settings.loss_weighting == "adaptive":
        s_pair = out.s if out.s is not None else (out.history["s_d"][-1], out.history["s_f"][-1])
    return out.W, out.history, out.n_iter, s_pair, residual_scale


@dataclass(frozen=True)
class Refined:
    """Stage 5: Algorithm 1's readout and its record (the start when it did not run)."""

    W_out: np.ndarray
    history: dict
    n_iter: int
    s_pair: object
    residual_scale: object
    #: the held-out error after each iteration of the run that chose the count
    held_out_errors: np.ndarray = field(default_factory=lambda: np.empty(0))


def refinement_stage(settings, est, held, phys, coll, rows, trust, residual_scale, max_iter):
    """5. Algorithm 1: its iterations chosen on the held-out stretch, then run on the record.

    The held-out check of a refinement is honest only if the readout it
    checks was fitted without the stretch: a first run refines the start
    readout fitted on the head (its data rows, and the physics solved from
    the head's estimate) and records the held-out error of every iteration;
    the final run refines the whole record's start readout for as many outer
    iterations as the first one took to its lowest held-out error (early
    stopping, with the count refitted on all the data).
    """
    net, w = rows.net, est.washout
    if held.validate:
        pi_head = _prefix(rows.pi_rows, held.n_head, w, rows.X_head_s)
        W_head = (trust.W_start_head if trust.W_start_head is not None else
                  ridge_readout(pi_head, est.ridge, est.fit_intercept))
        segs, trajs = _head_segments(est, held, phys, coll, pi_head, rows.X_head_s)
        check = (rows.U_s[-1], rows.X_full_s[-1], held.n_head)
        quiet = replace(settings, verbose=False, callback=None)
        try:
            _, chosen, *_ = _refine(quiet, est, net, phys.residual_head, pi_head, segs, trajs,
                                    W_head, residual_scale, check, coll.plans, rows.lo_s,
                                    rows.hi_s, max_iter, gate=False)
            # early stopping: as many iterations as the lowest held-out error took
            errors = np.asarray(chosen["held_out_error"], dtype=float)
            best = int(np.argmin(np.where(np.isfinite(errors), errors, np.inf)))
            max_iter = int(chosen["iteration"][best])
        except FloatingPointError as exc:
            # no step can be validated: the fit keeps the start readout
            warnings.warn(f"Algorithm 1 ran no refinement step: the run that chooses the "
                          f"number of steps, from the readout fitted without the held-out "
                          f"stretch, could not start: {exc}", RuntimeWarning,
                          stacklevel=user_stacklevel())
            chosen, max_iter = {"held_out_error": []}, 0
    W, history, n_iter, s_pair, scale = _refine(
        settings, est, net, phys.residual, rows.pi_rows, trust.segs_final, coll.traj_final,
        trust.W_start, residual_scale, None, coll.plans, rows.lo_s, rows.hi_s, max_iter)
    errors = np.asarray(chosen["held_out_error"], dtype=float) if held.validate else np.empty(0)
    return Refined(W, history, n_iter, s_pair, scale, errors)


def _head_segments(est, held, phys, coll, pi_head, X_head_s):
    """The physics segments and their solved trajectories as the head's estimate sees them.

    The validation plan's fitted part (the held-out stretch and the
    collocation inputs after it) on the last sequence, the final plans on
    the others; no trajectories where the physics is not solved forward.
    """
    plans = coll.plans
    last = len(X_head_s) - 1
    val = plans.validation
    fitted = replace(val, U_phys=val.U_phys[:val.n_fit], n_fit=None)
    others = plans.others(last)
    segs = [_segment(p, pi_head, X_head_s, est) for p in [fitted] + others]
    if not coll.solvable:
        return segs, None
    trajs_others = (coll.traj_val_others if coll.traj_val_others is not None else
                    plans.others(last, coll.traj_final))
    return segs, [coll.traj_val[:val.n_fit]] + list(trajs_others)


def ignored_settings(est, runs):
    """The settings given a non-default value that this fit does not use, and why.

    Parameters
    ----------
    est : PhysicsInformedESNRegressor
        An estimator with Algorithm 1's settings among its parameters (a
        :class:`~sklearn_piesn.PhysicsLossESNRegressor`); others have none
        to ignore.
    runs : bool
        Whether Algorithm 1's refinement runs in this fit.

    Returns
    -------
    list of (str, str)
        ``(name=value, reason)`` pairs, empty when every setting given acts.

    Examples
    --------
    >>> from sklearn_piesn import PhysicsLossESNRegressor
    >>> from sklearn_piesn.training._algorithm_1 import ignored_settings
    >>> est = PhysicsLossESNRegressor(learning_rate=0.01, damping=0.1)
    >>> ignored_settings(est, runs=True)
    [('learning_rate=0.01', "optimizer='gauss-newton' does not use it")]
    """
    defaults = {k: p.default for k, p in inspect.signature(type(est)).parameters.items()}
    settings = {f.name for f in fields(Algorithm1Settings)} - {"start", "max_iter"}
    if not settings & set(defaults):
        return []

    def changed(name):
        value, default = getattr(est, name), defaults[name]
        try:
            return bool(value != default) if not isinstance(value, (tuple, list)) else \
                tuple(value) != tuple(default)
        except (TypeError, ValueError):
            return value is not default

    if not runs:
        why = ("Algorithm 1's refinement does not run in this fit (max_iter=0)"
               if est.max_iter == 0 else
               "Algorithm 1's refinement does not run in this fit (pretraining='physics' "
               "starts it only from a readout that the held-out check confirmed, and none "
               "was)")
        # a positive max_iter asked for steps that did not run: say so even at
        # its default
        named = settings | ({"max_iter"} if est.max_iter else set())
        return [(f"{n}={getattr(est, n)!r}", why)
                for n in (f.name for f in fields(Algorithm1Settings)) if n in named
                and (changed(n) or n == "max_iter")]
    out = []
    if est.optimizer == "gauss-newton":
        for n in ("learning_rate", "inner_iter", "s_init"):
            out.append((n, "optimizer='gauss-newton' does not use it"))
    else:
        out.append(("damping", f"optimizer={est.optimizer!r} does not use it (Gauss-Newton's)"))
        if est.loss_weighting == "fixed":
            out.append(("s_init", "loss_weighting='fixed' does not use it"))
    if est.loss_weighting == "adaptive":
        for n in ("lambda_data", "lambda_physics"):
            out.append((n, "loss_weighting='adaptive' balances the losses itself"))
    return [(f"{n}={getattr(est, n)!r}", why) for n, why in out if changed(n)]
