"""PhysicsInformedESNRegressor: a readout taught by the physics and checked on held-out data."""

from numbers import Real

import numpy as np
from sklearn.base import _fit_context
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from ._arguments import extend_parameters
from ._esn import ESNRegressor
from .physics._inputs import PHYSICS_PARAMETERS, PhysicsInputsMixin
from .training._algorithm_1 import Algorithm1Settings


@extend_parameters(ESNRegressor, **PHYSICS_PARAMETERS, collocate_training=False)
class PhysicsInformedESNRegressor(PhysicsInputsMixin, ESNRegressor):
    r"""Echo state network whose readout is trained with the plant's physics.

    The package's physics-informed training of the dissertation's PI-ESN
    with external inputs (sec. 4.5-4.6), for physics that may be wrong or
    partly unknown and plants whose states are partly unmeasured: the
    readout is taught by the physics solved forward, and kept only where
    held-out measurements confirm it.  A fit runs four stages:

    1. **Estimation** (when the residual has trainable parameters or some
       states are unmeasured): the residual's trainable ``nn.Parameter``\ s and
       the full state trajectory are estimated from the measured record by
       multiple shooting (output error, robust to measurement noise); the
       fitted copy is :attr:`residual_`, the values :attr:`physics_params_`.
       :attr:`physics_check_` then says how well the physics explains the
       record, one step ahead and solved forward; a poor fit warns.
    2. **Physics teacher forcing**: the residual
       is solved forward from the last measured state over the collocation
       inputs ``u_colloc`` (inputs with no measured output), the reservoir is
       driven along that trajectory, and readouts are fitted on measured and
       physics-solved rows for a grid of physics weights ``w``
       (:data:`~sklearn_piesn._pretraining.PHYSICS_WEIGHTS`) and ridge factors.
    3. **Trust**: the last ``validation_fraction`` of the training record is
       held out; the plain ESN readout and each candidate, fitted without it,
       free-run over it from the history before it and on through the
       collocation inputs.  Only a candidate whose held-out error (charged for
       leaving the plant's envelope, :attr:`state_envelope_`) is no worse than
       the ESN's is used, refitted on the whole record; otherwise ``fit``
       keeps the plain ESN readout and says so in a warning.
    4. **Refinement** (Algorithm 1), only where the physics cannot be solved
       forward (a residual without exactly one component per state, e.g.
       extra algebraic equations, or a solve that fails): the fit then warns and refines the ridge readout with the
       default settings of :class:`PhysicsLossESNRegressor`, which runs
       Algorithm 1 by design and exposes its settings.

    The dissertation's own training, Algorithm 1 from the ridge readout with
    fixed (PI-ESN, eq. 31) or self-adaptive (PI-ESN-a, eq. 37) loss weights,
    is :class:`PhysicsLossESNRegressor`; :class:`HybridESNRegressor` keeps
    the physics as the model's backbone instead.  All parameters of
    :class:`ESNRegressor` have the same meaning here.

    Parameters
    ----------
    n_reservoir : int, default=200
        As in :class:`ESNRegressor`: the dissertation's N_x.
    spectral_radius, leak_rate, input_scaling, feedback_scaling : float
        As in :class:`ESNRegressor` (same defaults): rho(W), alpha, delta_in
        and delta_fb.
    bias_scaling, input_connectivity, reservoir_connectivity, ridge : float
        As in :class:`ESNRegressor` (same defaults): delta_b, the density of
        ``W_in`` and of ``W``, and the Tikhonov factor gamma (eq. 23).
    feedback_noise : float, default=0.0
        As in :class:`ESNRegressor`; it also applies to the physics-solved rows.
    washout : int, default=50
        As in :class:`ESNRegressor`.
    readout_input, fit_intercept : bool, default=False
        As in :class:`ESNRegressor`.
    scaling : {"minmax", "standard"} or None, default="minmax"
        As in :class:`ESNRegressor`.
    input_range, output_range : pair (lo, hi) or None, default=None
        As in :class:`ESNRegressor`; ``output_range`` is the range of the
        measured outputs (the columns of ``Y``).
    random_state : int, RandomState instance or None, default=None
        As in :class:`ESNRegressor`.
    residual : callable, torch.nn.Module or None, default=None
        The plant's one-step residual ``r = residual(x_next, x, u)`` (the
        discretised equations whose mean square is J_phy, eq. 29-30) over the
        full state vector, on torch tensors of shapes (n, n_states),
        (n, n_states), (n, n_inputs) in physical units, returning (n, k); row
        ``n`` may depend only on row ``n`` of its arguments.  For example
        ``FourTank().residual(dt=1.0)``, or a module-level function (so that
        the estimator pickles).  A ``torch.nn.Module`` may hold trainable
        ``nn.Parameter``\ s (e.g. ``FourTank().residual(1.0, estimate=("a1",
        "a2"))``): they are estimated in ``fit`` (see ``estimate_parameters``);
        the module passed is never changed.  ``None`` gives a plain ESN.
    observed_states : sequence of int or None, default=None
        The state index (in the residual's state vector) that each column of
        ``Y`` measures.  The network predicts every state; the data loss
        covers the measured ones and the physics all of them.  The
        unmeasured states along the training record are reconstructed by
        multiple shooting (no initial values needed) and are the readout's
        targets there; only measured outputs are fed back (see ``W_fb_``).  ``None``: the
        columns of ``Y`` are all the states, in order.  Needs a residual that
        knows its state count (an ``n_states`` attribute, as plant residuals
        have).
    state_range : pair (lo, hi) or None, default=None
        Known range of every state (shape (2, n_states)), for the scaling of
        the unmeasured states and the envelope; default: the measured
        outputs' ranges, and for unmeasured states the range of their
        reconstruction and of the physics-solved trajectory.
    estimate_parameters : {"auto", True, False}, default="auto"
        Whether to estimate the residual's trainable parameters: "auto" when it
        has any; True requires some (an error otherwise); False keeps them at
        their values (the physics frozen).
    validation_fraction : float in [0, 0.5), default=0.2
        Fraction of the last training sequence held out for the trust
        decision (at least 20 steps; with less data, or 0, the physics is not
        validated and the fit keeps the ESN readout with a warning, unless
        ``validation_fraction=0``, which trusts the physics without check).
    collocate_training : bool, default=False
        Also use the physics over the training inputs (after the washout), so
        a physics prior acts even without ``u_colloc``.

    Attributes
    ----------
    W_out_ridge_ : ndarray of shape (n_states, n_readout_features)
        The plain ESN readout on the whole record (rows of unmeasured states:
        their reconstruction, for :meth:`predict_states`).
    W_out_ : ndarray of shape (n_states, n_readout_features)
        The fitted readout.
    n_states_ : int
        States the network predicts (the residual's state count).
    observed_states_ : ndarray of int
        The state of each column of ``Y``.
    residual_ : callable
        The residual used: a fitted copy of a module with estimated
        parameters, else the residual passed.
    nominal_residual_ : callable or None
        The residual as passed when the model was fitted (the user's
        parameters), which :meth:`predict_physics` with ``estimated=False``
        steps: a later ``set_params(residual=...)`` changes no fitted model.
    reconstructed_states_ : ndarray of shape (n_steps, n_states), or a list of them
        Every state along the training record (one array per training
        sequence): the multiple-shooting reconstruction when some states are
        unmeasured or parameters were estimated, else the measurements.
    physics_params_ : dict of str to ParameterEstimate
        Each estimated parameter's ``value``, ``std_error`` (NaN where the
        data do not determine it) and ``initial`` value; empty when nothing
        was estimated.
    physics_check_ : PhysicsCheck
        ``one_step_error``, ``simulation_error`` and ``noise_level`` of each
        measured output (fractions of its span): how well :attr:`residual_`
        explains the training record.
    physics_weight_ : float
        Weight ``w`` of the physics-solved rows in the chosen readout; 0 when
        the plain ESN readout was kept.
    validation_scores_ : dict of str to float
        Held-out error of the ESN (key ``"ESN"``) and of each physics
        candidate (``inf`` when ruled out without a probe).  Keys with a
        suffix are not errors of the same kind: ``"<candidate> (probed)"``
        is the candidate's penalised error over the held-out stretch
        continued by its stability probe, and ``"<candidate> (restarts)"``
        the largest excursion outside the envelope over the restarted probe
        segments (0 inside), for the candidates that reached those checks in
        ranking order.  Compare only the unsuffixed keys with each other.
    trust_decision_ : dict
        The numbers of the trust decision: ``esn_error`` and
        ``physics_error`` (the physics alone) on the held-out stretch, the
        measurement ``noise_floor``, the ``margin`` and the ``bar``
        (``noise_floor + margin * (esn_error - noise_floor)``) that the
        physics alone and a candidate must reach, the ``confirmed``
        candidates, whether the physics was ``trusted``, and the ``reason``
        when it was not (the sentence of the warning).  Empty without a
        held-out check.
    state_envelope_ : OutputEnvelope
        The range of every state that free runs are checked against.
    output_envelope_ : OutputEnvelope
        The same for the measured outputs, as in :class:`ESNRegressor`.
    s_d_, s_f_ : float
        Final adaptive weights, set only when Algorithm 1 ran with them (the
        fallback above, or :class:`PhysicsLossESNRegressor` with
        ``loss_weighting="adaptive"``).
    residual_scale_ : ndarray of shape (k,)
        The residual normalisation used.
    n_iter_ : int
        Refinement iterations run, plus one for the starting readout.
    history_ : dict of ndarray
        One entry per refinement iteration (entry 0: the starting readout),
        under the keys ``iteration``, ``j_data`` (eq. 22, measured outputs),
        ``j_physics`` (eq. 30, on the regenerated free run), ``penalty`` (the
        ridge prior), ``loss`` (eq. 31 or 37), ``lambda_data`` and
        ``lambda_physics`` (the effective weights), ``s_d`` and ``s_f`` (NaN
        with fixed weights), ``accepted``, ``step_control`` (the damping of
        "gauss-newton", the learning rate of "adam" and "lbfgs"),
        ``deviation`` (mean squared deviation, scaled, of the collocation free
        run from the physics-solved trajectory; NaN without one),
        ``held_out_error`` (NaN: the final run has no held-out check; see
        :attr:`held_out_errors_`), ``time`` (cumulative seconds), and the physics check of the
        residual used, ``physics_one_step_error`` and
        ``physics_simulation_error`` (worst measured output).  Empty when no
        refinement ran.
    held_out_errors_ : ndarray of shape (n_rows,)
        When Algorithm 1 ran with a held-out stretch: the held-out error
        after each iteration (row 0: the start) of the run that chose the
        number of iterations, refined from a readout fitted without the
        stretch; empty otherwise.
    W_, W_in_, W_fb_, W_b_, input_scaler_, output_scaler_ : ndarray or AffineScaler
        As in :class:`ESNRegressor`; ``W_fb_`` and ``output_scaler_`` cover
        the ``n_states_`` network outputs.  Only measured outputs are fed
        back (the columns of ``W_fb_`` of unmeasured states are zero): the
        reservoir observes the measured history and the unmeasured states are
        read out of it, so teacher forcing, a warm-up over ``U_past, Y_past``
        and the collocation free runs need no values of them, and the
        reservoir is the plain ESN's.
    n_features_in_, n_outputs_, feature_names_in_, output_names_in_ : int or ndarray
        As in :class:`ESNRegressor` (``output_names_in_``: the names of the
        measured outputs, the columns of ``Y``).

    See Also
    --------
    ESNRegressor : The purely data-driven network.
    sklearn_piesn.systems.Plant.residual : Built-in residuals, with trainable
        parameters.

    References
    ----------
    .. [1] Mochiutti, "Physics-Informed Echo State Networks for Modeling
       Controllable Dynamical Systems", UFSC, 2023, Algorithm 1.
    .. [2] Doan, Polifke, Magri, "Physics-informed echo state networks for
       chaotic systems forecasting", ICCS 2019.
    .. [3] Xiang et al., "Self-adaptive loss balanced physics-informed neural
       networks", Neurocomputing 2022.
    .. [4] Bock, Plitt, "A multiple shooting algorithm for direct solution of
       optimal control problems", IFAC 1984.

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
    >>> est = est.fit(U[:200], Y[:200], u_colloc=[U[200:600]])
    >>> est.physics_weight_ > 0
    True
    """

    _parameter_constraints = {
        **ESNRegressor._parameter_constraints,
        "residual": [callable, None],
        "observed_states": ["array-like", None],
        "state_range": ["array-like", None],
        "estimate_parameters": [StrOptions({"auto"}), "boolean"],
        "validation_fraction": [Interval(Real, 0, 0.5, closed="left")],
        "collocate_training": ["boolean"],
    }

    # ------------------------------------------------------------ network
    @property
    def _n_network_outputs(self):
        return self.n_states_

    @property
    def _measured_outputs(self):
        m = np.zeros(self.n_states_, dtype=bool)
        m[self.observed_states_] = True
        return m

    def _embed(self, Y):
        """Measured outputs (..., n_outputs) as network outputs (..., n_states)."""
        out = np.zeros(Y.shape[:-1] + (self.n_states_,))
        out[..., self.observed_states_] = Y
        return out

    def _predict(self, U, U_past=None, Y_past=None, validated=False):
        return self._predict_network(U, U_past, Y_past, validated)[..., self.observed_states_]

    def predict_states(self, U, *, U_past=None, Y_past=None):
        """Free-run prediction of every state, measured or not.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs, as in :meth:`predict`.
        U_past, Y_past : array-like, optional
            Measured history (``Y_past`` holds the measured columns, like
            ``Y``).  Its unmeasured states are the network's own predictions
            while the measured ones are teacher-forced, so no initial values
            of hidden states are needed.

        Returns
        -------
        X : ndarray of shape (n_steps, n_states), with a leading n_scenarios axis for a batch
            Every state in physical units; the columns ``observed_states_``
            equal :meth:`predict`.

        Examples
        --------
        The four-tank with only the lower levels measured (h3, h4 hidden):

        >>> import numpy as np
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(observed=("h1", "h2"), n_train=400, n_val=0,
        ...                    n_colloc=400, n_test=100)
        >>> est = PhysicsInformedESNRegressor(
        ...     60, feedback_scaling=0.2, input_range=d.input_range,
        ...     residual=d.plant.residual(d.dt), observed_states=[0, 1],
        ...     random_state=0).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
        >>> est.predict_states(d.U_test, U_past=d.U_train, Y_past=d.Y_train).shape
        (100, 4)
        """
        return self._predict_network(U, U_past, Y_past)

    # --------------------------------------------------------------- fit
    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, U, Y, u_colloc=None):
        """Estimate the physics, train the readout with it, and check it on data.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs), or a list of such arrays
            Training inputs.
        Y : array-like of shape (n_steps,) or (n_steps, n_outputs), or a list
            Measured training outputs (the states ``observed_states``).
        u_colloc : list of array-like of shape (n_colloc, n_inputs), optional
            Collocation inputs: inputs that follow ``U`` in time, with no
            measured output.  Their free run starts from the reservoir state at
            the end of the training data.  A list gives several collocation
            sequences: one per training sequence, or several futures of a
            single training sequence.  Required when ``residual`` is set
            (unless ``collocate_training=True``).

        Returns
        -------
        self : PhysicsInformedESNRegressor
            The fitted estimator.  A fit that raises leaves the estimator as
            it was before.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=400, n_test=100)
        >>> est = PhysicsInformedESNRegressor(
        ...     60, feedback_scaling=0.2, input_range=d.input_range,
        ...     output_range=d.output_range, residual=d.plant.residual(d.dt),
        ...     random_state=0).fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
        >>> bool(est.physics_weight_ > 0)   # the held-out data confirmed the physics
        True
        """
        return self._transactional_fit(self._fit, U, Y, u_colloc)

    def _fit(self, U, Y, u_colloc):
        from ._piesn_fit import fit_physics_informed

        settings = Algorithm1Settings.of(self)  # validated with or without physics
        if self.residual is None:
            self._fit_without_physics(U, Y, u_colloc)
            self._warn_without_physics(u_colloc)
            self._finish_plain()
            return
        if settings.ignores_physics:
            super()._fit(U, Y)
            self._finish_plain()
            return
        fit_physics_informed(self, settings, U, Y, u_colloc)

    def _finish_plain(self):
        """Attributes of a fit that uses no physics (a plain ESN)."""
        self.n_states_ = self.n_outputs_
        self.observed_states_ = np.arange(self.n_outputs_)
        self.W_out_ridge_ = self.W_out_.copy()
        self.residual_ = self.residual
        self.nominal_residual_ = self.residual
        self.reconstructed_states_ = None
        self.physics_params_ = {}
        self.physics_weight_ = 0.0
        self.validation_scores_ = {}
        self.trust_decision_ = {}
        self.state_envelope_ = self.output_envelope_
        self.physics_check_ = None
        self.residual_scale_ = None
        self.n_iter_ = 1
        self.history_ = {}
        self.held_out_errors_ = np.empty(0)

    # ---------------------------------------------------------- physics
    def predict_physics(self, U, *, U_past, Y_past, estimated=True):
        """The physics alone, solved forward from the end of a measured history.

        The baseline of every PI-ESN result: the plant's own model simulated
        from the last measured state over the same inputs.  Unmeasured states
        at the end of the history are reconstructed from it by the physics
        (multiple shooting over the history).

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence or a batch of scenarios.
        U_past, Y_past : array-like
            Measured history (needed: the physics starts from its last state):
            one shared, or one per scenario (3-D).
        estimated : bool, default=True
            Use the fitted residual :attr:`residual_` (estimated parameters);
            False uses the residual as passed.

        Returns
        -------
        Y : ndarray of shape (n_steps, n_outputs), with a leading n_scenarios axis for a batch
            The measured outputs of the physics' trajectory; row ``n`` is the
            state after the inputs ``U_past[-1], U[0], ..., U[n-1]``.

        Examples
        --------
        Only the position ``h1`` of the Van der Pol oscillator measured: the
        physics reconstructs the velocity ``h2`` along the history and,
        exact on Euler data, reproduces the test record:

        >>> import numpy as np
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_van_der_pol
        >>> d = make_van_der_pol(observed=["h1"], n_train=400, n_val=0, n_colloc=400,
        ...                      n_test=100, washout=20)
        >>> est = PhysicsInformedESNRegressor(40, washout=20, observed_states=[0],
        ...                                   input_range=d.input_range,
        ...                                   output_range=d.output_range,
        ...                                   residual=d.plant.residual(d.dt), random_state=0)
        >>> est = est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
        >>> P = est.predict_physics(d.U_test, U_past=d.U[:800], Y_past=d.Y[:800])
        >>> P.shape, bool(np.allclose(P, d.Y_test))
        ((100, 1), True)
        """
        from ._estimation import estimate_physics
        from ._rollout import for_solving, solve_forward

        check_is_fitted(self)
        if self.nominal_residual_ is None:
            raise ValueError("This estimator was fitted without a residual; set "
                             "residual=... and fit again to use it.")
        if U_past is None or Y_past is None:
            raise ValueError("predict_physics steps the physics from the last measured "
                             "state: pass the measured history with U_past= and Y_past=.")
        U = self._validate_inputs(U)
        U_past, Y_past = self._validated_history(U_past, Y_past, warn_short=False)
        if U.ndim == 3 or U_past.ndim == 3:
            # a batch of scenarios, one history each or one shared: one solve each
            n = len(U) if U.ndim == 3 else None
            if U.ndim != 3 or (U_past.ndim == 3 and len(U_past) != n):
                held = f"{n} scenarios" if n is not None else "a single sequence"
                raise ValueError(
                    f"U_past holds {len(U_past)} scenario histories but U holds {held}; "
                    "pass one history per scenario (3-D) or one shared history (2-D).")
            hist = (zip(U_past, Y_past) if U_past.ndim == 3
                    else [(U_past, Y_past)] * n)
            return np.stack([self.predict_physics(u, U_past=up, Y_past=yp,
                                                  estimated=estimated)
                             for u, (up, yp) in zip(U, hist)])
        residual = self.residual_ if estimated else self.nominal_residual_
        scale = self.output_scaler_.scale_
        if len(np.setdiff1d(np.arange(self.n_states_), self.observed_states_)):
            est = estimate_physics(residual, [(U_past, Y_past)], self.observed_states_,
                                   self.n_states_, scale, estimate=False)
            x_end = est.states[0][-1]
        else:
            x_end = self._embed(Y_past[-1])
        drive = np.vstack([U_past[-1:], U[:-1]])
        X = solve_forward(for_solving(residual), x_end, drive, scale)
        return self._format_output(X[:, self.observed_states_])

    def physics_residual(self, U, Y_pred=None, *, U_past=None, Y_past=None):
        """Residual of the plant along a free run (physical units).

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
            Inputs of the run.
        Y_pred : array-like of shape (n_steps, n_states), optional
            States to check; by default the free run's :meth:`predict_states`.
        U_past, Y_past : array-like, optional
            Measured history, as in :meth:`predict`.

        Returns
        -------
        r : ndarray of shape (n_steps - 1, k)
            ``residual_(X[n+1], X[n], U[n])`` for consecutive rows.

        Examples
        --------
        Along the free run over the collocation inputs, and along the
        Euler-simulated measurements, which obey the physics exactly:

        >>> import numpy as np
        >>> from sklearn_piesn import PhysicsInformedESNRegressor
        >>> from sklearn_piesn.datasets import make_van_der_pol
        >>> d = make_van_der_pol(n_train=300, n_val=0, n_colloc=300, n_test=0, washout=20)
        >>> residual = d.plant.residual(d.dt)
        >>> est = PhysicsInformedESNRegressor(40, washout=20, residual=residual, random_state=0)
        >>> est = est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
        >>> est.physics_residual(d.u_colloc, U_past=d.U_train, Y_past=d.Y_train).shape
        (299, 2)
        >>> float(np.abs(est.physics_residual(d.u_colloc, d.Y_colloc)).max()) < 1e-12
        True
        """
        import torch

        check_is_fitted(self)
        if self.residual_ is None:
            raise ValueError("This estimator was fitted without a residual; set "
                             "residual=... and fit again to use it.")
        if Y_pred is None:
            Y_pred = self.predict_states(U, U_past=U_past, Y_past=Y_past)
        U = self._validate_inputs(U)
        if U.ndim != 2:
            raise ValueError("physics_residual takes one sequence U of shape "
                             "(n_steps, n_inputs).")
        X = np.asarray(Y_pred, dtype=float)
        if X.ndim == 1 and self.n_states_ == 1:
            X = X[:, None]
        if X.shape != (len(U), self.n_states_):
            raise ValueError(
                f"Y_pred must hold every state at every step of U, shape "
                f"({len(U)}, {self.n_states_}); got {X.shape}.")
        if not np.all(np.isfinite(X)):
            raise ValueError("Input Y_pred contains NaN or infinity.")
        t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
        with torch.no_grad():
            r = self.residual_(t(X[1:]), t(X[:-1]), t(U[:-1]))
        return r.cpu().numpy()

