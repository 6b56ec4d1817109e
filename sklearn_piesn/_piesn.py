"""PhysicsInformedESNRegressor: PI-ESN and PI-ESN-a with control inputs."""

from numbers import Integral, Real

import warnings

import numpy as np
import torch
from sklearn.base import _fit_context
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from . import _sequences
from ._esn import ESNRegressor
from ._physics import CollocationDesign, PhysicsLoss, solve_trajectory
from ._reservoir import teacher_forced_states
from ._readout import ridge_penalty, solve_ridge
from ._teacher_forcing import TeacherForcedSequence, normal_equations
from ._training import DataTerm, TrainingProblem, first_order, gauss_newton

_DTYPES = {"float64": torch.float64, "float32": torch.float32}


class PhysicsInformedESNRegressor(ESNRegressor):
    r"""Echo state network whose readout is refined by a physics loss.

    Implements the dissertation's PI-ESN with external inputs and its
    self-adaptive variant PI-ESN-a (sec. 4.5-4.6, Algorithm 1).  The readout
    ``W_out`` is first the ridge solution of :class:`ESNRegressor`; then outer
    iterations regenerate the collocation states ``X_f`` by a free run over the
    collocation inputs ``u_colloc`` (inputs with no measured output, following
    the training data in time) and improve ``W_out`` with ``X_f`` frozen, to
    minimise

    .. math::

        L = \tfrac12 e^{-s_d} J_{data} + \tfrac12 e^{-s_f} J_{phy} + s_d + s_f
        \quad \text{(adaptive, eq. 37)} \qquad
        L = \lambda_{data} J_{data} + \lambda_{phy} J_{phy}
        \quad \text{(fixed, eq. 31)}

    with ``J_data`` the ridge-regularised mean squared error on the training
    rows (eq. 22-23) and ``J_phy`` the mean squared normalised residual of the
    plant over the collocation free run (eq. 29-30).  All parameters of
    :class:`ESNRegressor` have the same meaning here.

    Parameters
    ----------
    n_reservoir, spectral_radius, leak_rate, input_scaling, feedback_scaling
        As in :class:`ESNRegressor`.
    bias_scaling, input_connectivity, reservoir_connectivity, ridge, washout
        As in :class:`ESNRegressor`.
    readout_input, fit_intercept, scaling, input_range, output_range
        As in :class:`ESNRegressor`.
    random_state
        As in :class:`ESNRegressor`.
    residual : callable or None, default=None
        The plant's one-step residual ``r = residual(y_next, y, u)`` on torch
        tensors of shapes (n, n_outputs), (n, n_outputs), (n, n_inputs) in the
        user's physical units, returning (n, k); row ``n`` may depend only on
        row ``n`` of its arguments.  For example
        ``FourTank().residual(dt=1.0, scheme="euler")``, or a module-level
        function (so that the estimator pickles).  ``None`` gives a plain ESN.
    loss_weighting : {"adaptive", "fixed"}, default="adaptive"
        Self-adaptive balance (PI-ESN-a, eq. 37) or fixed weights (eq. 31).
    lambda_data, lambda_physics : float, default=1.0
        Weights of the fixed weighting.
    s_init : tuple of two floats, default=(1.0, 1.0)
        Initial ``(s_d, s_f)`` of the adaptive weights (sec. 5.1.2.3); used by
        the gradient optimizers ("adam", "lbfgs").  The Gauss-Newton optimizer
        sets them to their closed-form optimum at every step.
    pretraining : {"physics", "ridge"}, default="physics"
        Starting readout of the outer iterations.  "ridge" is Algorithm 1's
        ridge pretraining on the data alone.  "physics" adds *physics teacher
        forcing*: the residual is solved forward from the last measured output
        over the collocation inputs, giving the output sequence on which
        ``J_phy`` vanishes; the reservoir is driven by it (as teacher forcing
        drives it by measured outputs) and the readout is the ridge solution
        over training and collocation rows, weighted as the two losses are.
        It is kept only if its collocation free run strays less from the
        physics-solved trajectory than the ridge readout's, and every later
        step must not raise that deviation (``history_["deviation"]``): a
        multi-step physics error that, unlike the one-step ``J_phy``, also
        sees phase drift.  Needs a residual with one component per output
        that can be solved for ``y_next``; otherwise it falls back to "ridge"
        with a warning.
    physics_holdout : float in [0, 1), default=0.25
        Fraction at the end of each collocation sequence held out when
        ``pretraining="physics"`` ranks its ridge factors (by the deviation of
        the free run from the physics-solved trajectory there, which no fitted
        row has seen); the best three are then tried, refitted on all rows,
        against the ridge readout on the whole collocation free run.  0 scores
        on the whole collocation region.
    optimizer : {"gauss-newton", "lbfgs", "adam"}, default="gauss-newton"
        "gauss-newton" is a Levenberg-Marquardt method that exploits the
        least-squares form of both losses (matrix-free, preconditioned
        conjugate gradients); "lbfgs" and "adam" are the dissertation's.
    max_iter : int, default=10
        Maximum number of outer iterations (free-run regenerations of ``X_f``).
    inner_iter : int, default=50
        Optimizer steps per outer iteration for "adam" and "lbfgs" (M2 of
        Algorithm 1).  Gauss-Newton takes one damped step per regeneration.
    learning_rate : float, default=1e-3
        Learning rate of "adam" and initial step of "lbfgs" (use 1.0).
    damping : float, default=1e-3
        Initial relative Levenberg-Marquardt damping of "gauss-newton".
    tol : float, default=1e-4
        Stop when an accepted step lowers the loss by less than
        ``tol * max(1, |loss|)``.
    n_iter_no_change : int, default=2
        Stop after this many consecutive rejected outer iterations (steps
        that made the regenerated free run's physics or total loss, or its
        deviation from the physics-solved trajectory, worse).
    residual_scale : "auto", array-like of shape (k,) or None, default="auto"
        Divides each residual component before it enters ``J_phy``.  "auto"
        uses the output ranges when ``k == n_outputs`` (the residual then lives
        in the same normalised units as the data loss) and otherwise the RMS of
        each component on the pretrained network's free run.  ``None`` keeps
        physical units (the dissertation's ESP setting, which fails to balance).
    collocate_training : bool, default=False
        Also evaluate the physics loss on a free run over the training inputs
        (after the washout), so a physics prior acts even without
        ``u_colloc``.
    device : str or torch.device, default="cpu"
        Where the residual and its derivatives are evaluated.
    dtype : {"float64", "float32"}, default="float64"
        Precision of the physics computations.
    verbose : bool, default=False
        Print one line per outer iteration.
    callback : callable or None, default=None
        Called as ``callback(history)`` once the pretrained readout is
        recorded and after every outer iteration; return True to stop training
        (e.g. early stopping on your own validation data).

    Attributes
    ----------
    W_out_ridge_ : ndarray of shape (n_outputs, n_readout_features)
        The pretrained ridge readout.
    W_out_ : ndarray of shape (n_outputs, n_readout_features)
        The final (best) physics-informed readout.
    s_d_, s_f_ : float
        Final adaptive weights (only with ``loss_weighting="adaptive"``).
    residual_scale_ : ndarray of shape (k,)
        The residual normalisation used.
    pretraining_scores_ : dict
        With ``pretraining="physics"``: for every candidate starting readout
        (the ridge readout and the physics teacher-forced ones), the mean
        squared deviation of its free run from the physics-solved trajectory
        over the held-out collocation steps.  Training starts from the best
        physics candidate (of the three best scores) whose free run from the
        end of the training data strays less from that trajectory than the
        ridge readout's, else from the ridge readout; so the fitted network's
        collocation free run never strays more than its ESN's.
    n_iter_ : int
        Iterations of Algorithm 1 run, the ridge pretraining counting as the
        first (so a fit without physics has ``n_iter_ == 1``).
    history_ : dict of lists
        Per iteration (row 0 is the pretrained readout): ``j_data`` (eq. 22),
        ``j_data_penalised``, ``j_physics`` (eq. 30, on the regenerated free
        run), ``loss``, ``lambda_data``, ``lambda_physics``, ``s_d``, ``s_f``,
        ``accepted``, ``damping``, ``deviation`` (with ``pretraining="physics"``:
        mean squared deviation, in scaled outputs, of the collocation free run
        from the physics-solved trajectory; a step that raises it is rejected;
        NaN when there is no such trajectory, i.e. with ``pretraining="ridge"``
        or after the fall-back to it)
        and cumulative wall ``time`` in seconds.
    W_, W_in_, W_fb_, W_b_, input_scaler_, output_scaler_, n_features_in_, n_outputs_
        As in :class:`ESNRegressor`.

    See Also
    --------
    ESNRegressor : the purely data-driven network.
    sklearn_piesn.systems.Plant.residual : built-in residuals.

    References
    ----------
    .. [1] Mochiutti, "Physics-Informed Echo State Networks for Modeling
       Controllable Dynamical Systems", UFSC, 2023, Algorithm 1.
    .. [2] Doan, Polifke, Magri, "Physics-informed echo state networks for
       chaotic systems forecasting", ICCS 2019.
    .. [3] Xiang et al., "Self-adaptive loss balanced physics-informed neural
       networks", Neurocomputing 2022.

    Examples
    --------
    A first-order plant ``dy/dt = -y + u`` sampled with explicit Euler; the
    physics is written as a module-level residual and collocation inputs
    follow the training data:

    >>> import numpy as np
    >>> from sklearn_piesn import PhysicsInformedESNRegressor
    >>> def residual(y_next, y, u):
    ...     return y_next - y - 0.1 * (-y + u)
    >>> rng = np.random.default_rng(0)
    >>> U = np.repeat(rng.uniform(0, 1, 40), 25)[:, None]
    >>> Y = np.zeros((len(U), 1))
    >>> for n in range(len(U) - 1):
    ...     Y[n + 1] = Y[n] + 0.1 * (-Y[n] + U[n])
    >>> est = PhysicsInformedESNRegressor(n_reservoir=50, residual=residual,
    ...                                   washout=20, random_state=0)
    >>> est = est.fit(U[:200], Y[:200], u_colloc=U[200:600])
    >>> bool(est.history_["j_physics"][-1] < est.history_["j_physics"][0])
    True
    """

    _parameter_constraints = {
        **ESNRegressor._parameter_constraints,
        "residual": [callable, None],
        "loss_weighting": [StrOptions({"adaptive", "fixed"})],
        "lambda_data": [Interval(Real, 0, None, closed="left")],
        "lambda_physics": [Interval(Real, 0, None, closed="left")],
        "s_init": [tuple, list],
        "pretraining": [StrOptions({"physics", "ridge"})],
        "physics_holdout": [Interval(Real, 0, 1, closed="left")],
        "optimizer": [StrOptions({"gauss-newton", "lbfgs", "adam"})],
        "max_iter": [Interval(Integral, 0, None, closed="left")],
        "inner_iter": [Interval(Integral, 1, None, closed="left")],
        "learning_rate": [Interval(Real, 0, None, closed="neither")],
        "damping": [Interval(Real, 0, None, closed="neither")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "n_iter_no_change": [Interval(Integral, 1, None, closed="left")],
        "residual_scale": [StrOptions({"auto"}), "array-like", None],
        "collocate_training": ["boolean"],
        "device": [str, torch.device],
        "dtype": [StrOptions(set(_DTYPES))],
        "verbose": ["verbose"],
        "callback": [callable, None],
    }

    def __init__(
        self,
        n_reservoir=200,
        *,
        spectral_radius=0.8,
        leak_rate=1.0,
        input_scaling=0.1,
        feedback_scaling=0.1,
        bias_scaling=0.0,
        input_connectivity=0.5,
        reservoir_connectivity=1.0,
        ridge=1e-5,
        washout=50,
        readout_input=False,
        fit_intercept=False,
        scaling="minmax",
        input_range=None,
        output_range=None,
        random_state=None,
        residual=None,
        loss_weighting="adaptive",
        lambda_data=1.0,
        lambda_physics=1.0,
        s_init=(1.0, 1.0),
        pretraining="physics",
        physics_holdout=0.25,
        optimizer="gauss-newton",
        max_iter=10,
        inner_iter=50,
        learning_rate=1e-3,
        damping=1e-3,
        tol=1e-4,
        n_iter_no_change=2,
        residual_scale="auto",
        collocate_training=False,
        device="cpu",
        dtype="float64",
        verbose=False,
        callback=None,
    ):
        super().__init__(
            n_reservoir,
            spectral_radius=spectral_radius,
            leak_rate=leak_rate,
            input_scaling=input_scaling,
            feedback_scaling=feedback_scaling,
            bias_scaling=bias_scaling,
            input_connectivity=input_connectivity,
            reservoir_connectivity=reservoir_connectivity,
            ridge=ridge,
            washout=washout,
            readout_input=readout_input,
            fit_intercept=fit_intercept,
            scaling=scaling,
            input_range=input_range,
            output_range=output_range,
            random_state=random_state,
        )
        self.residual = residual
        self.loss_weighting = loss_weighting
        self.lambda_data = lambda_data
        self.lambda_physics = lambda_physics
        self.s_init = s_init
        self.pretraining = pretraining
        self.physics_holdout = physics_holdout
        self.optimizer = optimizer
        self.max_iter = max_iter
        self.inner_iter = inner_iter
        self.learning_rate = learning_rate
        self.damping = damping
        self.tol = tol
        self.n_iter_no_change = n_iter_no_change
        self.residual_scale = residual_scale
        self.collocate_training = collocate_training
        self.device = device
        self.dtype = dtype
        self.verbose = verbose
        self.callback = callback

    # ------------------------------------------------------------ colloc
    def _validate_colloc(self, u_colloc, n_train_seqs, train_lengths):
        if u_colloc is None:
            return []
        seqs, many = _sequences.as_sequence_list(u_colloc, "u_colloc")
        if not many and len(train_lengths) == 1 and np.shape(seqs[0])[:1] == (train_lengths[0],):
            raise ValueError(
                f"u_colloc has as many rows ({train_lengths[0]}) as the training "
                "inputs U. That is what scikit-learn's cross-validation produces when "
                "it slices a fit parameter of the same length as U by the CV indices, "
                "so it is refused: pass the collocation inputs as a list of arrays, "
                "u_colloc=[U_f], which search utilities pass through untouched."
            )
        out = []
        for i, s in enumerate(seqs):
            s = np.asarray(s, dtype=np.float64)
            if s.ndim == 1 and self.n_features_in_ == 1:
                s = s[:, None]
            if s.ndim != 2 or s.shape[1] != self.n_features_in_:
                raise ValueError(
                    f"u_colloc{'[%d]' % i if many else ''} has shape {s.shape}; it "
                    f"needs {self.n_features_in_} input columns like U."
                )
            if len(s) == 0:
                raise ValueError("u_colloc contains an empty sequence.")
            if not np.all(np.isfinite(s)):
                raise ValueError("Input u_colloc contains NaN or infinity.")
            out.append(s)
        if len(out) != n_train_seqs and n_train_seqs != 1:
            raise ValueError(
                f"Got {len(out)} collocation sequences for {n_train_seqs} training "
                "sequences: pass one per training sequence (each follows its own "
                "training sequence) or train on a single sequence."
            )
        return out

    def _segments(self, U_s, Y_s, design, colloc):
        """Starting points of the collocation free runs.

        Each segment is (x0, y_prev_scaled, u_prev_physical or None,
        U_scaled, U_physical); the first transition of a segment goes from the
        measured ``y_prev`` under ``u_prev``.
        """
        inv = self.input_scaler_.inverse_transform
        segs = []
        for i, u_f in enumerate(colloc):
            j = i if len(colloc) == len(U_s) else len(U_s) - 1
            x_end, y_end = design[j].end_state, design[j].last_output
            segs.append((x_end, y_end, inv(U_s[j][-1]), self.input_scaler_.transform(u_f), u_f))
        if self.collocate_training:
            w = self.washout
            for u, y in zip(U_s, Y_s):
                if w == 0:
                    x0, y0, u0 = np.zeros(self.n_reservoir), np.zeros(self.n_outputs_), None
                else:
                    X = teacher_forced_states(u[:w], y[:w], self._reservoir,
                                              np.zeros(self.n_reservoir), np.zeros(self.n_outputs_))
                    x0, y0, u0 = X[-1], y[w - 1], inv(u[w - 1])
                segs.append((x0, y0, u0, u[w:], inv(u[w:])))
        return segs

    def _collocation_design(self, segments, W_out):
        Phis, prevs, ymeas, us, masks = [], [], [], [], []
        offset = 0
        for x0, y0, u0, U_s, U_phys in segments:
            X, _ = self._free_run_scaled(U_s, x0, y0, W_out)
            n = len(U_s)
            Phis.append(self._features(X, U_s))
            prev = np.arange(offset - 1, offset + n - 1)
            prev[0] = -1
            prevs.append(prev)
            ym = np.zeros((n, self.n_outputs_))
            ym[0] = y0
            ymeas.append(ym)
            u_drive = np.vstack([(u0 if u0 is not None else U_phys[0])[None, :], U_phys[:-1]])
            us.append(u_drive)
            m = np.ones(n, dtype=bool)
            m[0] = u0 is not None
            masks.append(m)
            offset += n
        return CollocationDesign(np.vstack(Phis), np.concatenate(prevs), np.vstack(ymeas),
                                 np.vstack(us), np.concatenate(masks))

    # ------------------------------------------------------------------- fit
    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, U, Y, u_colloc=None):
        """Pretrain by ridge regression, then train with the physics loss.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs), or a list of such arrays
            Training inputs.
        y : array-like of shape (n_steps,) or (n_steps, n_outputs), or a list
            Measured training outputs ``Y``.
        u_colloc : array-like of shape (n_colloc, n_inputs), or a list, optional
            Collocation inputs: inputs that follow ``U`` in time, with no
            measured output.  Their free run starts from the reservoir state at
            the end of the training data.  A list gives several collocation
            sequences: one per training sequence, or several futures of a
            single training sequence.  Required when ``residual`` is set
            (unless ``collocate_training=True``).

        Returns
        -------
        self : PhysicsInformedESNRegressor
            The fitted estimator.
        """
        return self._transactional_fit(self._fit, U, Y, u_colloc)

    def _fit(self, U, Y, u_colloc):
        U_cat, Y_cat, lengths = self._validate_training_data(U, Y)
        self._fit_scalers(U_cat, Y_cat)
        U_s = _sequences.split(self.input_scaler_.transform(U_cat), lengths)
        Y_s = _sequences.split(self.output_scaler_.transform(Y_cat), lengths)
        rng = self._init_reservoir()
        design = [self._teacher_force(u, y, rng) for u, y in zip(U_s, Y_s)]
        self.W_out_ridge_ = self._ridge_readout(design)
        self.W_out_ = self.W_out_ridge_.copy()
        self.n_iter_ = 1
        self.history_ = {}
        if self.residual is None:
            return self
        colloc = self._validate_colloc(u_colloc, len(U_s), [len(u) for u in U_s])
        if not colloc and not self.collocate_training:
            raise ValueError(
                "residual is set but u_colloc is missing: pass the collocation "
                "inputs with fit(U, y, u_colloc=U_f), set collocate_training=True to "
                "apply the physics on the training inputs, or set residual=None for "
                "a plain ESN."
            )
        if len(self.s_init) != 2:
            raise ValueError(f"s_init must be a pair (s_d, s_f); got {self.s_init!r}.")
        segments = self._segments(U_s, Y_s, design, colloc)
        self._train_physics(U_s, Y_s, design, segments)
        return self

    def _make_physics(self, scale):
        return PhysicsLoss(
            self.residual, self.output_scaler_.offset_, self.output_scaler_.scale_,
            scale, torch.device(self.device), _DTYPES[self.dtype],
        )

    def _calibrate_residual_scale(self, segments, last_sequence):
        """Fix ``residual_scale_`` and check the residual's contract once."""
        probe = self._make_physics(None)
        # The measured training transitions check the residual's contract
        # (shape, finiteness) without a free run.
        U_s, Y_s = last_sequence
        U_meas = self.input_scaler_.inverse_transform(U_s)
        t = probe._t
        with torch.no_grad():
            r = probe.raw(t(Y_s[1:]), t(Y_s[:-1]), t(U_meas[:-1])).cpu().numpy()
        if not np.all(np.isfinite(r)):
            raise FloatingPointError(
                "residual returned NaN or infinity on the measured training data; "
                "check its domain guards (e.g. square roots of levels) and the units "
                "of its arguments (physical units, not scaled)."
            )
        k = r.shape[1]
        if isinstance(self.residual_scale, str):
            if k == self.n_outputs_:
                scale = self.output_scaler_.scale_.copy()
            else:
                # The data may satisfy the physics exactly: calibrate on the
                # pretrained network's free run instead.
                first = self._collocation_design(segments, self.W_out_ridge_)
                r = probe.evaluate(first, self.W_out_ridge_)
                scale = np.sqrt(np.mean(r ** 2, axis=0)) if r.size else np.ones(k)
                scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
        elif self.residual_scale is None:
            scale = np.ones(k)
        else:
            scale = np.asarray(self.residual_scale, dtype=float).reshape(-1)
            if scale.shape != (k,) or np.any(scale <= 0) or not np.all(np.isfinite(scale)):
                raise ValueError(
                    f"residual_scale must hold {k} positive finite numbers (one per "
                    f"residual component); got {self.residual_scale!r}."
                )
        self.residual_scale_ = scale

    #: Multiples of ``ridge`` tried for the physics teacher-forced readout:
    #: two decades below the user's ridge, which was tuned on fewer rows.  A
    #: third decade (x0.001) wins on the collocation region but extrapolates
    #: worse beyond it (forced Van der Pol, 10 runs: test MSE reduction 67%
    #: against 87% with x0.01 at the bottom).
    _PHYSICS_RIDGE_FACTORS = (10.0, 3.0, 1.0, 0.3, 0.1, 0.03, 0.01)
    #: Physics candidates (best held-out scores first) tried against the ridge
    #: readout on the free run from the end of the training data.
    _PHYSICS_TRIES = 3

    @staticmethod
    def _reference(segments, rows):
        """Row mask and scaled outputs of the physics-solved trajectories,
        aligned with the rows of the collocation design (or None)."""
        if not rows:
            return None
        solved = iter(rows)
        mask, Y_ref = [], []
        for seg in segments:
            n = len(seg[3])
            if seg[2] is None:
                mask.append(np.zeros(n, dtype=bool))
            else:
                mask.append(np.ones(n, dtype=bool))
                Y_ref.append(next(solved)[3])
        return np.concatenate(mask), np.vstack(Y_ref)

    def _physics_rows(self, segments):
        """Teacher-forced features and targets on the physics-solved trajectories.

        Returns a list (one per segment with a measured start) of
        ``(segment, X, Phi, Y_star_scaled)``, or None when the residual cannot
        be solved.
        """
        rows = []
        scaler = self.output_scaler_
        for x0, y0, u0, U_s, U_phys in segments:
            if u0 is None:
                continue
            drive = np.vstack([u0[None, :], U_phys[:-1]])
            y0_phys = scaler.inverse_transform(y0)
            try:
                Y_star = solve_trajectory(self.residual, y0_phys, drive, scaler.scale_)
            except (FloatingPointError, ValueError) as exc:
                warnings.warn(
                    f"pretraining='physics' fell back to 'ridge': {exc}. Set "
                    "pretraining='ridge' to silence this warning.", RuntimeWarning,
                )
                return None
            Y_star_s = scaler.transform(Y_star)
            X = teacher_forced_states(U_s, Y_star_s, self._reservoir, x0, y0)
            rows.append(((x0, y0, U_s), X, self._features(X, U_s), Y_star_s))
        return rows

    def _physics_pretraining(self, design, rows, full_deviation):
        """Physics teacher forcing, its ridge chosen on held-out collocation inputs.

        The readout is the ridge solution over the training rows and the
        teacher-forced rows of the physics-solved collocation trajectories.  The
        ridge factor is chosen by how far the network's free run strays from
        the physics-solved trajectory over the last ``physics_holdout`` fraction
        of each collocation sequence, fitted without those rows and started
        from the physics teacher-forced state where they begin (a multi-step
        physics error: unlike the one-step residual it also sees phase drift);
        the data-only ridge readout is scored too, for the record.  The best
        candidates are refitted on all rows, in order, until one whose free run
        from the end of the training data (``full_deviation``) strays less from
        the physics-solved trajectory than the ridge readout's; if none of the
        first ``_PHYSICS_TRIES`` does, the ridge readout is the start.  No
        measured output of the collocation region is used at any point.

        Returns
        -------
        W_out : ndarray
        scores : dict
            Held-out mean squared deviation (scaled outputs) of each candidate.
        """
        if self.loss_weighting == "fixed":
            if self.lambda_physics == 0:
                return self.W_out_ridge_, {}
            ratio = self.lambda_physics / max(self.lambda_data, np.finfo(float).tiny)
        else:
            ratio = float(np.exp(self.s_init[0] - self.s_init[1]))
        if not rows:
            return self.W_out_ridge_, {}
        # Physics-solved rows count as much as measured rows (each transition
        # is one sample of either kind), times the balance of the two losses.
        w = np.sqrt(ratio)
        segs = [(seg, X) for seg, X, _, _ in rows]
        rows = [(P, T) for _, _, P, T in rows]
        lengths = [len(T) for _, T in rows]
        cut = [n - max(1, int(round(self.physics_holdout * n))) if self.physics_holdout > 0 else n
               for n in lengths]

        # Normal equations of the fitted part and of the held-out tail, once.
        def part(P, T):
            return TeacherForcedSequence(w * P, w * T, None, None, None)

        g_fit, c_fit = normal_equations(
            list(design) + [part(P[:k], T[:k]) for (P, T), k in zip(rows, cut)])
        if any(k < n for k, n in zip(cut, lengths)):
            g_tail, c_tail = normal_equations(
                [part(P[k:], T[k:]) for (P, T), k in zip(rows, cut) if k < len(T)])
        else:
            g_tail, c_tail = 0.0, 0.0

        def fit(factor, with_tail=False):
            gram, cross = (g_fit + g_tail, c_fit + c_tail) if with_tail else (g_fit, c_fit)
            penalty = ridge_penalty(len(gram), factor * self.ridge, self.fit_intercept)
            return solve_ridge(gram, cross, penalty)

        candidates = [("ridge", None, self.W_out_ridge_)]
        for factor in self._PHYSICS_RIDGE_FACTORS:
            try:
                candidates.append((f"physics, ridge x{factor:g}", factor, fit(factor)))
            except FloatingPointError:
                continue
        held_out = self.physics_holdout > 0 and any(k < n for k, n in zip(cut, lengths))
        first = [k if held_out else 0 for k in cut]

        def deviation(W):
            # Free run over the held-out steps from the physics teacher-forced
            # state where they begin: a test of extrapolation to unseen inputs.
            errs = []
            for ((x0, y0, U_s), X), (_, T), k in zip(segs, rows, first):
                if k > 0:
                    x0, y0 = X[k - 1], T[k - 1]
                _, Y_s = self._free_run_scaled(U_s[k:], x0, y0, W)
                errs.append((Y_s - T[k:]) ** 2)
            e = float(np.mean(np.concatenate(errs)))
            return e if np.isfinite(e) else np.inf

        scores = {label: deviation(W) for label, _, W in candidates}
        # Best held-out scores first; the free run from the end of the training
        # data (which the held-out score does not test: it starts from
        # teacher-forced states) must stray less from the physics-solved
        # trajectory than the ridge readout's, else the next one is tried.
        ranked = sorted((c for c in candidates if c[1] is not None),
                        key=lambda c: scores[c[0]])[:self._PHYSICS_TRIES]
        d_ridge = full_deviation(self.W_out_ridge_)
        for label, factor, W in ranked:
            if not np.isfinite(scores[label]):
                break
            if held_out:
                W = fit(factor, with_tail=True)
            if full_deviation(W) < d_ridge:
                return W, scores
        return self.W_out_ridge_, scores

    def _train_physics(self, U_s, Y_s, design, segments):
        Phi = np.vstack([d.features for d in design])
        T = np.vstack([d.targets for d in design])
        n_feat = Phi.shape[1]
        pen = np.ones(n_feat)
        if self.fit_intercept:
            pen[-1] = 0.0
        self._calibrate_residual_scale(segments, (U_s[-1], Y_s[-1]))
        physics = self._make_physics(self.residual_scale_)

        def regenerate(W_out):
            return self._collocation_design(segments, W_out)

        data = DataTerm(Phi, T, self.ridge, pen)
        problem = TrainingProblem(
            data, physics, regenerate, self.loss_weighting, self.lambda_data,
            self.lambda_physics, tuple(float(v) for v in self.s_init),
            data_floor=data.mse(self.W_out_ridge_),
        )
        W_start, self.pretraining_scores_ = self.W_out_ridge_, {}
        if self.pretraining == "physics":
            rows = self._physics_rows(segments)
            problem.reference = self._reference(segments, rows)
            W_start, self.pretraining_scores_ = self._physics_pretraining(
                design, rows, problem.deviation)
        if self.optimizer == "gauss-newton":
            W, s, history, n_iter = gauss_newton(
                problem, W_start, max_iter=self.max_iter, tol=self.tol,
                damping=self.damping, n_iter_no_change=self.n_iter_no_change,
                verbose=self.verbose, callback=self.callback,
            )
        else:
            W, s, history, n_iter = first_order(
                problem, W_start, optimizer=self.optimizer,
                max_iter=self.max_iter, inner_iter=self.inner_iter,
                learning_rate=self.learning_rate, tol=self.tol,
                n_iter_no_change=self.n_iter_no_change,
                verbose=self.verbose, callback=self.callback,
            )
        self.W_out_ = W
        self.history_ = {k: np.asarray(v) for k, v in history.items()}
        self.n_iter_ = 1 + n_iter
        if self.loss_weighting == "adaptive":
            # Gauss-Newton keeps s at its closed-form optimum (recorded in the
            # history); the gradient optimizers return the s they trained.
            s_d, s_f = (self.history_["s_d"][-1], self.history_["s_f"][-1]) if s is None else s
            self.s_d_, self.s_f_ = float(s_d), float(s_f)

    def physics_residual(self, U, Y_pred=None, *, U_past=None, Y_past=None):
        """Residual of the plant along a free run (physical units).

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
        Y_pred : array-like, optional
            Outputs to check; by default the free-run prediction over ``U``.
        U_past, Y_past : array-like, optional
            Measured history, as in :meth:`predict`.

        Returns
        -------
        r : ndarray of shape (n_steps - 1, k)
            ``residual(Y[n+1], Y[n], U[n])`` for consecutive predicted rows.
        """
        check_is_fitted(self)
        if self.residual is None:
            raise ValueError("This estimator has no residual; set residual=... to use it.")
        if Y_pred is None:
            Y_pred = self.predict(U, U_past=U_past, Y_past=Y_past)
        U = np.asarray(U, dtype=float)
        Y = np.asarray(Y_pred, dtype=float).reshape(len(U), -1)
        t = lambda a: torch.as_tensor(a, dtype=_DTYPES[self.dtype])  # noqa: E731
        with torch.no_grad():
            r = self.residual(t(Y[1:]), t(Y[:-1]), t(U[:-1]))
        return r.cpu().numpy()
