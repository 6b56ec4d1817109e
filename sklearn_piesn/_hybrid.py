"""HybridESNRegressor: the plant's physics as the backbone, a network learns what it misses."""

import warnings
from numbers import Real
from typing import NamedTuple

import numpy as np
from sklearn.base import _fit_context
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from . import _sequences
from ._arguments import extend_parameters
from ._esn import ESNRegressor
from .training._state_scaling import _rescale_hidden, _span, _state_scale
from ._scaling import AffineScaler, check_range, check_state_range
from ._sensor import SensorRange, checked_sensor_range
from ._warn import user_stacklevel
from .exceptions import ModelChoiceWarning
from .physics._inputs import PHYSICS_PARAMETERS, PhysicsInputsMixin
from .training._hybrid_fit import (
    MIN_HELD_OUT,
    RIDGE_GRID,
    HybridData,
    HybridSettings,
    esn_network,
    esn_readout,
    fit_readout,
    reconstruct,
    saturated_steps,
    score_candidates,
    split_record,
    steps_of,
    unvalidated_choice,
)
from .training._hybrid_error_term import error_term_fits
from .training._hybrid_readout import correction_share
from .training._hybrid_network import AUTO_VARIANTS, VARIANTS, HybridNetwork
from .training._hybrid_start import HistoryStart
from .training._rule import LINEAR_ERROR, CandidateScore, ModelChoice, warn_not_a_hybrid

__all__ = ["HybridESNRegressor", "HybridComponents"]


class HybridComponents(NamedTuple):
    """A hybrid prediction split into its physics and its learned correction.

    Attributes
    ----------
    physics : ndarray
        The physics' one-step prediction of every measured output
        (``C p[n]``), from the model's own previous state.
    correction : ndarray
        What the network adds to it (``C s_hat[n] - C p[n]``).
    prediction : ndarray
        Their sum, :meth:`HybridESNRegressor.predict`.
    """

    physics: np.ndarray
    correction: np.ndarray
    prediction: np.ndarray


@extend_parameters(ESNRegressor, **PHYSICS_PARAMETERS, hybrid="auto", correction_ridge="auto",
                   collocation_weight=0.0, sensor_range=None, error_term="linear")
class HybridESNRegressor(PhysicsInputsMixin, ESNRegressor):
    r"""Hybrid model: the physics steps the plant, an echo state network corrects it.

    Where :class:`PhysicsInformedESNRegressor` learns the whole plant and
    uses the physics as a teacher (so it can be no better than its physics),
    a hybrid keeps the physics as the backbone of every step and trains the
    network only on what the physics misses.  With ``p[n] = Phi(s_hat[n-1],
    u[n-1])`` the residual solved one step forward from the model's own last
    state, the measured states of the ``"output"`` variant are

    .. math::

        C \hat z[n] = C z(p[n]) + W^{out} [x[n];\, z(p[n]);\, u[n];\, 1]

    with ``x[n]`` the reservoir state driven by the inputs and the fed-back
    outputs (eq. 20), ``z`` the scaled states and ``C`` the measured ones;
    unmeasured states follow the physics.  ``W_out`` is a ridge regression
    on teacher-forced rows, so a strong ridge gives the physics alone and a
    weak one lets the network correct it.  The variants (see
    :mod:`sklearn_piesn.training._hybrid_network`) are ``"output"``,
    ``"full"`` (the physics also drives the reservoir), ``"input"`` (only
    drives it) and ``"parallel"`` (the physics simulated alone, nothing
    measured fed back: robust to measurement noise).

    ``fit`` decides by **one rule** which model to use: the plain ESN on the
    same reservoir, the physics alone (the user's parameters, the estimated
    ones, and the estimated ones with a linear error term, ``error_term``)
    and every hybrid variant at every ridge of the grid are
    fitted on the record without a held-out block and free-run over it, in
    four blocked folds (the end of each sequence and the blocks of its length
    before it, :mod:`sklearn_piesn.training._folds`), each scored by its
    normalised error, charged for leaving the plant's envelope on a
    stability probe.  The simplest candidate within one
    standard error of the best (the one-standard-error rule; simplest: the
    estimated physics, the user's physics, the physics with its linear error
    term, the backbone hybrids from the
    strongest ridge to the weakest, the input hybrid, the ESN) wins and is
    refitted on the whole record
    (:mod:`sklearn_piesn.training._rule`).  :attr:`model_choice_` holds the
    scores, and a :class:`~sklearn_piesn.exceptions.ModelChoiceWarning` says
    so when the winner is not a hybrid.

    Parameters
    ----------
    n_reservoir : int, default=200
        Reservoir units ``N_x``, as in :class:`ESNRegressor`.
    spectral_radius, leak_rate, input_scaling, feedback_scaling : float
        As in :class:`ESNRegressor` (``rho``, ``alpha``, ``delta_in``,
        ``delta_fb``); ``feedback_scaling`` also scales ``W_p``, the weights
        of the physics prediction in the reservoir's drive.
    bias_scaling, input_connectivity, reservoir_connectivity : float
        As in :class:`ESNRegressor`.
    ridge : float, default=1e-5
        The plain ESN's ridge ``gamma`` (eq. 23), for the ESN candidate.
    feedback_noise : float, default=0.0
        Standard deviation (scaled units) of noise on the fed-back states in
        teacher forcing, for the ESN and the feedback variants; it also
        perturbs the state the physics steps from.
    washout : int, default=50
        Leading rows of each sequence left out of the regression.
    readout_input, fit_intercept : bool, default=False
        As in :class:`ESNRegressor`.
    scaling : {"minmax", "standard"} or None, default="minmax"
        As in :class:`ESNRegressor`.
    input_range, output_range : pair (lo, hi) or None, default=None
        As in :class:`ESNRegressor`; ``output_range`` is also the envelope of
        the stability probe.
    random_state : int, RandomState instance or None, default=None
        Draws the reservoir (the plain ESN's), ``W_p`` (from a stream seeded
        by the generator's state after the reservoir) and the feedback noise.
    residual : callable, torch.nn.Module or None, default=None
        The plant's one-step residual ``r = residual(x_next, x, u)`` over the
        full state (physical units, one component per state), as for
        :class:`PhysicsInformedESNRegressor`; trainable ``nn.Parameter``\ s
        are estimated.  ``None`` gives the plain ESN.
    observed_states : sequence of int or None, default=None
        The state each column of ``Y`` measures (None: all, in order).
        Unmeasured states are reconstructed along the record by multiple
        shooting and, at prediction, over the measured history.
    state_range : pair (lo, hi) or None, default=None
        Known range of every state, for the scaling of unmeasured ones (it
        has no effect, and says so, when every state is measured).
    estimate_parameters : {"auto", True, False}, default="auto"
        Whether to estimate the residual's trainable parameters.
    validation_fraction : float in [0, 0.5), default=0.2
        Fraction of each sequence held out for the rule (at least 20 steps):
        its end, and in the rule's later folds the blocks of that length
        before it.
        0 holds nothing out: the model is then the ``hybrid`` variant named
        (``"auto"``: ``"output"``) at ``correction_ridge`` (``"auto"``: 1e-1,
        the middle of the grid), and :attr:`model_choice_` says so; so is it,
        with a warning, when the record is too short to hold out.
    hybrid : {"auto", "output", "full", "input", "parallel"}, default="auto"
        The hybrid variant; "auto" lets the rule try the output, full and
        parallel hybrids (the input hybrid, which has no physics backbone, was
        the worst model wherever it won in the mismatch study; it is tried
        only by name).  A variant named here is the only hybrid the rule
        tries, beside the ESN and the physics alone, which it may still
        choose; with ``validation_fraction=0`` it is the model.
    correction_ridge : float or "auto", default="auto"
        Ridge of the correction readout; "auto" lets the rule try
        ``1e-6 ... 1e4``.  A number fixes it for every hybrid the rule tries
        (the rule may still choose the ESN or the physics alone, unless
        ``validation_fraction=0``).
    collocation_weight : float >= 0, default=0.0
        Weight :math:`w` of the physics loss over the collocation inputs
        passed to :meth:`fit`.  The physics alone continues the record over
        ``u_colloc``, where its residual vanishes, and each of its steps
        enters the correction's ridge regression as a row whose correction is
        zero, weighted ``w`` against a measured step:
        :math:`\min_W \sum_{rec} \lVert t - W f \rVert^2 + w \sum_{colloc}
        \lVert t_c - W f_c \rVert^2 + \beta \lVert W \rVert^2`
        (:func:`~sklearn_piesn.training._hybrid_fit.collocation_rows`; per row,
        so it weighs ``w n_colloc / n_record`` against the record).  It
        pulls the correction towards the physics where the record has no
        data.  0 (the default) leaves the collocation inputs to the rule's
        stability probe: in the mismatch study with a term missing, a weight
        of 1e-3 ended 6, 8 and 8 of 10 runs worse than without on the
        four-tank, Van der Pol and the ESP (the correction the missing term
        needs is shrunk where the physics' run stays near the record), and
        doubled Van der Pol's mean, while it lowered the means of the other
        two by taming one run each that extrapolates (see the user guide's
        hybrid page, and ``benchmarks/bench_collocation.py``).
    sensor_range : pair (lo, hi), "auto" or None, default=None
        The range each measured output's sensor reads, in ``Y``'s units
        (scalars, or one value per output; None or +-inf for a side that
        does not saturate).  A reading at or beyond a bound is *saturated*: it
        says only that the state is there or beyond, :math:`y = \min(\max(C
        s, y_{lo}), y_{hi})`.  The physics then steps the state itself (a
        level above its sensor's top goes on rising and draining as the
        equations say): the reconstruction matches a saturated reading
        one-sided, the correction is not fitted to it, a history's
        saturated last state is reconstructed, and every physics and hybrid
        output (``predict``, ``score``, the rule's held-out scores,
        ``predict_physics``, the exports) is the sensor's reading of the
        model's state; :meth:`predict_states` gives the state itself.  The
        plain ESN candidate learns the readings as they are.  The pair is
        ``(lo, hi)``, each a scalar or one value per output (not one pair
        per output).  A sensor that adds its noise after it saturates reads
        just inside the bound: give the bound a noise level inside the
        range it reads, or such readings count as measured.  ``"auto"``
        takes the extremes the record sits at as a clipped sensor's does
        (:func:`~sklearn_piesn._sensor.looks_clipped`), none where it looks
        unclipped; :attr:`sensor_range_` says which.
    error_term : {"linear"} or None, default="linear"
        ``"linear"``: the rule also tries the physics with a term linear in
        the scaled state and input added to every measured state's equation
        (an unmeasured state's stays the user's),
        :math:`\dot s = f(s, u; \theta) + D E [z(s); z(u); 1]`
        (:func:`sklearn_piesn.systems.with_linear_error`), its coefficients
        ``E`` estimated with the residual's uncertain parameters by the same
        output-error multiple shooting, on the head of the record for the
        rule's first fold and on the whole record for the others and the
        refit (:mod:`~sklearn_piesn.training._hybrid_error_term`).  Any
        smooth missing term is linear to first order where the record
        operates, and such a term extrapolates as the equations do: on the
        mismatch study's four-tank with its leak missing the mean test MSE
        fell from 0.0202 to 8.96e-6 cm^2 without noise and from 0.0345 to
        0.0181 with 1%, on Van der Pol with its friction missing from 0.277
        to 2.3e-24 (see the user guide's hybrid page and
        ``benchmarks/bench_linear_error.py``).  It needs a
        residual made by ``plant.residual(dt, ...)`` (a plain function's
        plant is unknown: the candidate is then not offered) and a
        validated fit (``validation_fraction > 0``); it costs one more
        multiple-shooting estimate on the head and one on the record, with
        ``n_states x (n_states + n_inputs + 1)`` more parameters.  None
        does without it.

    Attributes
    ----------
    model_choice_ : :class:`~sklearn_piesn.model_selection.ModelChoice`
        The winner (``winner.kind`` is ``"hybrid"``, ``"physics"`` or
        ``"esn"``), every candidate's held-out scores, the rule, and where
        free runs start after a history (``start``: the last measured state,
        the physics' smoothed reconstruction of it, or the physics simulated
        over the last steps from the state measured or smoothed there,
        whichever let the physics alone predict the held-out blocks best).
    W_out_ : ndarray of shape (n_outputs, n_readout_features)
        The plain ESN's readout on the whole record (the baseline, and the
        model when the ESN wins).
    W_correction_ : ndarray of shape (n_outputs, n_hybrid_features) or None
        The winning hybrid's correction readout.
    W_p_ : ndarray of shape (n_reservoir, n_states)
        Weights of the scaled physics prediction in the reservoir's drive.
    hybrid_network_ : HybridNetwork or None
        The winning hybrid's fixed part.
    residual_ : callable
        The residual with the estimated parameters.
    nominal_residual_ : callable or None
        The residual as passed when the model was fitted (the user's
        parameters): what :meth:`predict_physics` with ``estimated=False``
        and the rule's ``physics (user)`` candidate step, so that a later
        ``set_params(residual=...)`` changes no fitted model.
    physics_params_ : dict of str to ParameterEstimate
    error_term_residual_ : PlantResidual or None
        The physics with its linear error term estimated on the whole record
        (``error_term="linear"``; None where it was not fitted), what predicts
        when the rule chooses ``physics (linear error term)``, and
        :meth:`predict_physics` with ``error_term=True``.
    error_term_params_ : dict of str to ParameterEstimate
        Its coefficients (``error_<state>_<state, input or 1>``, see
        :func:`sklearn_piesn.systems.linear_error_names`); its physical
        parameters are in ``error_term_residual_.parameter_values()``.
    n_states_ : int
    observed_states_ : ndarray of int
    state_scaler_ : AffineScaler
        The scaling of every state.
    reconstructed_states_ : list of ndarray
        Every state along each training sequence.
    sensor_range_ : tuple of ndarray (lo, hi) or None
        The sensors' range the fit used (``-inf``/``inf`` where a side does
        not saturate), as given or found (``sensor_range="auto"``); None
        without one.
    correction_share_ : ndarray of shape (n_outputs,)
        RMS of the correction over RMS of the output's variation along the
        training record (teacher-forced): 0 is the physics alone.
    W_, W_in_, W_fb_, W_b_, input_scaler_, output_scaler_, output_envelope_
        As in :class:`ESNRegressor` (the shared reservoir).

    See Also
    --------
    PhysicsInformedESNRegressor : The dissertation's PI-ESN and PI-ESN-a.

    References
    ----------
    .. [1] Pathak et al., "Hybrid forecasting of chaotic processes: using
       machine learning in conjunction with a knowledge-based model", Chaos
       28, 041101 (2018).
    .. [2] Duncan et al., "Optimizing the combination of data-driven and
       model-based elements in hybrid reservoir computing", Chaos 33, 103109
       (2023).

    Examples
    --------
    A first-order plant ``dy/dt = -y + u - 0.3 y^2`` whose physics misses the
    quadratic loss:

    >>> import numpy as np
    >>> from sklearn_piesn import HybridESNRegressor
    >>> def residual(y_next, y, u):
    ...     return y_next - y - 0.1 * (-y + u)
    >>> rng = np.random.default_rng(0)
    >>> U = np.repeat(rng.uniform(0, 1, 60), 20)[:, None]
    >>> Y = np.zeros((len(U), 1))
    >>> for n in range(len(U) - 1):
    ...     Y[n + 1] = Y[n] + 0.1 * (-Y[n] + U[n] - 0.3 * Y[n] ** 2)
    >>> est = HybridESNRegressor(50, washout=20, residual=residual, random_state=0)
    >>> est = est.fit(U[:900], Y[:900])
    >>> est.model_choice_.winner.kind
    'hybrid'
    """

    _parameter_constraints = {
        **ESNRegressor._parameter_constraints,
        "residual": [callable, None],
        "observed_states": ["array-like", None],
        "state_range": ["array-like", None],
        "estimate_parameters": [StrOptions({"auto"}), "boolean"],
        "validation_fraction": [Interval(Real, 0, 0.5, closed="left")],
        "hybrid": [StrOptions({"auto", *VARIANTS})],
        "correction_ridge": [StrOptions({"auto"}), Interval(Real, 0, None, closed="left")],
        "collocation_weight": [Interval(Real, 0, None, closed="left")],
        "sensor_range": ["array-like", StrOptions({"auto"}), None],
        "error_term": [StrOptions({"linear"}), None],
    }

    # ------------------------------------------------------------ fit
    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, U, Y, u_colloc=None):
        """Estimate the physics, fit every candidate and keep the one the rule picks.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs), or a list of such arrays
            Training inputs.
        Y : array-like of shape (n_steps,) or (n_steps, n_outputs), or a list
            Measured outputs (the states ``observed_states``).
        u_colloc : list of array-like of shape (n_colloc, n_inputs), optional
            Inputs with no measured output; the candidates' free runs continue
            over them as part of the stability probe, and with a
            ``collocation_weight`` the physics loss over them joins the
            correction's regression.  Several sequences are run one after
            the other, as one continuation of the last training sequence
            (any number of them, whatever the number of training sequences).

        Returns
        -------
        self : HybridESNRegressor
            A fit that raises leaves the estimator as it was.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=100)
        >>> est = HybridESNRegressor(60, residual=d.plant.residual(d.dt),
        ...                          output_range=d.output_range, random_state=0)
        >>> est = est.fit(d.U_train, d.Y_train)
        >>> sorted({c.kind for c in est.model_choice_.candidates})
        ['esn', 'hybrid', 'physics']
        """
        return self._transactional_fit(self._fit, U, Y, u_colloc)

    def _fit(self, U, Y, u_colloc):
        if self.residual is None:
            self._fit_plain(U, Y, u_colloc)
            return
        U_cat, Y_cat, lengths = self._validate_training_data(U, Y)
        spec = self._residual_spec(Y_cat)
        self._check_residual_output(spec, U_cat, Y_cat)
        colloc = self._collocation_run(u_colloc, lengths)
        U_seq, Y_seq = _sequences.split(U_cat, lengths), _sequences.split(Y_cat, lengths)
        obs, n = spec.observed, spec.n_states
        split, settings = self._split(lengths, spec)
        sensor = checked_sensor_range(self.sensor_range, Y_cat, lengths)
        saturated = saturated_steps(Y_seq, sensor)

        full, head, scale, state_range = self._physics_fits(spec, U_seq, Y_seq, Y_cat, split,
                                                            sensor)
        errors = None if self.error_term is None else error_term_fits(
            head, U_seq, Y_seq, split, obs, n, scale, estimate=spec.estimate, sensor=sensor)

        # ---- scalings and the reservoir (the plain ESN's, bit for bit)
        self._fit_scalers(U_cat, Y_cat)
        s_offset, s_scale = self._state_scaling(spec, full.states, state_range)
        rng = self._init_reservoir()
        u_sc = (self.input_scaler_.offset_, self.input_scaler_.scale_)
        esn = esn_network(self._reservoir, settings, (s_offset, s_scale), u_sc, obs)
        # W_p from a stream of its own, seeded by the generator's state after the
        # reservoir: it depends on random_state only, not on the feedback noise
        # drawn next or on the record's length
        w_p_rng = np.random.default_rng(rng.get_state()[1])
        W_p = w_p_rng.uniform(-self.feedback_scaling, self.feedback_scaling,
                              size=(self.n_reservoir, n))
        self.W_out_ = esn_readout(esn, settings, U_seq, Y_seq, rng)

        step_of = steps_of(U_seq, full.states, scale)

        def build(variant, residual):
            return HybridNetwork(variant, self._reservoir, W_p, step_of(residual), obs,
                                 *u_sc, s_offset, s_scale, self.readout_input,
                                 self.fit_intercept, self.washout)

        # ---- the rule, and the winner refitted on the whole record
        if split.validated:
            data = HybridData(U_seq, Y_seq, obs, n, split, self.input_scaler_.lo_,
                              self.input_scaler_.hi_,
                              colloc, esn, step_of, scale, sensor, saturated)
            choice = score_candidates(build, settings, data, head, full, self.residual,
                                      self.output_envelope_, rng, errors)
        else:
            choice = unvalidated_choice(settings)
        winner = choice.winner
        hybrid_net, W_corr = None, None
        if winner.kind == "hybrid":
            hybrid_net = build(winner.variant, full.residual)
            W_corr = fit_readout(hybrid_net, settings, U_seq, full.states, [winner.ridge],
                                 rng, colloc, saturated)[0]
        self.n_states_ = n
        self.observed_states_ = obs.copy()
        self.residual_ = full.residual
        self.nominal_residual_ = self.residual
        self.physics_params_ = full.parameters
        self.error_term_residual_ = None if errors is None else errors.full.residual
        self.error_term_params_ = {} if errors is None else errors.coefficients
        self.reconstructed_states_ = full.states
        self.state_scaler_ = AffineScaler.from_parts(self.scaling, s_offset, s_scale)
        self.W_p_ = W_p
        self.hybrid_network_ = hybrid_net
        self.W_correction_ = W_corr
        self.model_choice_ = choice
        self._scale = scale
        self._sensor = sensor
        self.sensor_range_ = None if sensor is None else (sensor.lo.copy(), sensor.hi.copy())
        self.correction_share_ = (
            correction_share(hybrid_net, W_corr, U_seq, full.states, self.washout)
            if hybrid_net is not None else np.zeros(len(obs)))
        if winner.kind != "hybrid":
            warn_not_a_hybrid(choice)

    def _physics_fits(self, spec, U_seq, Y_seq, Y_cat, split, sensor=None):
        """The physics estimated on the whole record and on its head, and the state scale."""
        obs, n = spec.observed, spec.n_states
        obs_range = check_range(self.output_range, len(obs), "output_range", self.scaling)
        state_range = check_state_range(self.state_range, n, self.scaling, Y_cat, obs,
                                        "and it scales the unmeasured states")
        if state_range is not None and not len(spec.hidden):
            warnings.warn(
                "state_range has no effect: every state is measured, and measured states "
                "are scaled as Y is (by output_range, or by the data); it scales the "
                "unmeasured states only.", UserWarning, stacklevel=user_stacklevel())
        obs_span = (_span(*obs_range) if obs_range is not None
                    else _span(Y_cat.min(axis=0), Y_cat.max(axis=0)))
        scale, hidden_known = _state_scale(self, spec, obs_span, state_range)
        heads = (split.of(U_seq), split.of(Y_seq))
        # the head first, then the whole record from it: the candidates are
        # scored with physics that has not seen the held-out end (the rule's
        # first fold; its later folds take the whole record's)
        with warnings.catch_warnings():
            if split.validated:
                # the head is part of the record: its warnings repeat the record's
                warnings.simplefilter("ignore")
            head = reconstruct(self.residual, *heads, obs, n, scale, estimate=spec.estimate,
                               sensor=sensor)
            if not hidden_known:
                scale = _rescale_hidden(scale, spec.hidden, head.states)
                head = reconstruct(self.residual, *heads, obs, n, scale,
                                   estimate=spec.estimate, start=head, sensor=sensor)
        full = head
        if split.validated:
            full = reconstruct(self.residual, U_seq, Y_seq, obs, n, scale,
                               estimate=spec.estimate, start=head, sensor=sensor)
        return full, head, scale, state_range

    def _split(self, lengths, spec):
        """The held-out ends of the sequences, and the settings that follow from them."""
        split = split_record(lengths, self.validation_fraction, self.washout)
        settings = self._settings(spec, split.validated)
        if self.validation_fraction > 0 and not split.validated:
            warnings.warn(
                f"The record is too short to hold out validation_fraction="
                f"{self.validation_fraction} of it (at least {MIN_HELD_OUT} steps held out "
                f"and {MIN_HELD_OUT} before them beyond washout={self.washout}), so no model "
                f"is chosen on held-out data: the fit uses the {settings.variants[0]} hybrid "
                f"at correction_ridge={settings.ridges[0]:g}. Pass a longer record, or set "
                "validation_fraction=0, hybrid= and correction_ridge= to choose yourself.",
                ModelChoiceWarning, stacklevel=user_stacklevel())
        return split, settings

    def _settings(self, spec, validated):
        """What the parameters ask of the fit; without validation, one model."""
        variants = AUTO_VARIANTS if self.hybrid == "auto" else (self.hybrid,)
        if self.correction_ridge != "auto":
            ridges = (float(self.correction_ridge),)
        elif validated:
            ridges = RIDGE_GRID
        else:
            ridges = (RIDGE_GRID[len(RIDGE_GRID) // 2],)
        if self.hybrid == "auto" and not validated:
            variants = ("output",)
        return HybridSettings(variants, ridges, float(self.ridge), int(self.washout),
                              float(self.feedback_noise), bool(self.readout_input),
                              bool(self.fit_intercept), bool(spec.estimate),
                              float(self.collocation_weight))

    def _state_scaling(self, spec, states, state_range):
        """Offsets and scales of every state: measured ones as the ESN scales ``Y``."""
        n = spec.n_states
        offset, scale = np.zeros(n), np.ones(n)
        offset[spec.observed] = self.output_scaler_.offset_
        scale[spec.observed] = self.output_scaler_.scale_
        if len(spec.hidden):
            if state_range is not None:
                lo, hi = state_range[0][spec.hidden], state_range[1][spec.hidden]
            else:
                H = np.vstack([S[:, spec.hidden] for S in states])
                lo, hi = H.min(axis=0), H.max(axis=0)
            offset[spec.hidden] = lo
            scale[spec.hidden] = _span(lo, hi)
        return offset, scale

    def _fit_plain(self, U, Y, u_colloc):
        """``residual=None``: the plain ESN, and what then has no effect said."""
        self._fit_without_physics(U, Y, u_colloc)
        # checked all the same, so that a bad sensor_range is refused with or
        # without physics
        if not (isinstance(self.sensor_range, str) and self.sensor_range == "auto"):
            SensorRange.check(self.sensor_range, self.n_outputs_)
        self._warn_without_physics(u_colloc, self._unused_without_physics())
        self._finish_plain()

    def _collocation_run(self, u_colloc, lengths):
        """The collocation inputs as one run (None without), with a useless weight said.

        Several sequences are one run of the physics, one after the other,
        continuing the last training sequence (see :meth:`fit`).
        """
        colloc = self._validate_colloc(u_colloc, lengths, per_sequence=False)
        colloc = np.vstack(colloc) if colloc else None
        if self.collocation_weight and (colloc is None or len(colloc) <= self.washout):
            given = ("fit was given none" if colloc is None else
                     f"u_colloc has {len(colloc)} steps, and the first washout={self.washout} "
                     "of them warm the reservoir up")
            warnings.warn(
                f"collocation_weight={self.collocation_weight:g} has no effect: the physics "
                f"loss runs over collocation inputs, and {given}; pass "
                "u_colloc=[U_f] (inputs without measured outputs) longer than washout.",
                UserWarning, stacklevel=user_stacklevel())
        return colloc

    def _unused_without_physics(self):
        """The settings given that act only on the physics, each as ``name=value``."""
        set_here = {"hybrid": self.hybrid != "auto",
                    "correction_ridge": not (isinstance(self.correction_ridge, str)
                                             and self.correction_ridge == "auto"),
                    "collocation_weight": bool(self.collocation_weight),
                    "state_range": self.state_range is not None,
                    "sensor_range": self.sensor_range is not None}
        # one line each, an array's repr included
        return [f"{name}={' '.join(repr(getattr(self, name)).split())}"
                for name, given in set_here.items() if given]

    def _finish_plain(self):
        self._sensor = None
        self._scale = None  # the state scale of an earlier fit with physics
        self.sensor_range_ = None
        self.n_states_ = self.n_outputs_
        self.observed_states_ = np.arange(self.n_outputs_)
        self.residual_ = None
        self.nominal_residual_ = None
        self.physics_params_ = {}
        self.error_term_residual_ = None
        self.error_term_params_ = {}
        self.reconstructed_states_ = None
        self.state_scaler_ = self.output_scaler_
        self.W_p_ = None
        self.hybrid_network_ = None
        self.W_correction_ = None
        self.model_choice_ = ModelChoice(
            CandidateScore("ESN", "esn", None, self.ridge, np.nan, np.nan), (), False)
        self.correction_share_ = np.zeros(self.n_outputs_)

    # ------------------------------------------------------------ prediction
    @property
    def _uses_physics(self):
        return self.model_choice_.winner.kind != "esn"

    @property
    def _score_history(self):
        # the physics steps from the last measured state, so a scored block
        # starts with one row of history even at washout=0
        w = self._fitted_washout
        return max(w, 1) if self._uses_physics else w

    def _history_start(self, kind=None, estimated=True, error_term=False):
        """The :class:`HistoryStart` of the winner (``kind=None``) or of the physics alone.

        ``estimated``: the estimated parameters (else the user's);
        ``error_term``: the physics with its linear error term.
        """
        winner = self.model_choice_.winner
        if kind is None:
            kind = winner.kind
            # the physics the rule chose: the user's parameters, the estimated
            # ones, or those with the linear error term
            estimated = not (kind == "physics" and winner.variant == "user")
            error_term = kind == "physics" and winner.variant == LINEAR_ERROR
        if error_term:
            residual = self.error_term_residual_
        else:
            residual = self.residual_ if estimated else self.nominal_residual_
        net = self.hybrid_network_ if kind == "hybrid" else None
        return HistoryStart(net, residual, self.observed_states_, self.n_states_, self._scale,
                            self.model_choice_.start, self._fitted_washout, self._sensor)

    def _physics_alone_step(self, hs):
        """The physics alone's step of a :class:`HistoryStart`, for predict and the exports.

        Linearised (an implicit scheme's chord matrix) at the middle of the
        input range, where no scenario is: a scenario's run is then its own in
        a batch, and the exports step as ``predict`` does.
        """
        u_mid = 0.5 * (self.input_scaler_.lo_ + self.input_scaler_.hi_)
        return hs.physics_step(u_mid, self.output_scaler_.offset_)

    def _start(self, U, U_past, Y_past, start, validated=False):
        """The batch's start (one row per scenario) from its measured history.

        ``validated=True``: the history passed the checks already (a scored
        block's), as in :meth:`ESNRegressor._history`.
        """
        if (U_past is None) != (Y_past is None):
            given, missing = ("U_past", "Y_past") if Y_past is None else ("Y_past", "U_past")
            raise ValueError(
                f"{given} was given without {missing}: pass U_past and Y_past together, the "
                "inputs and the measured outputs of the same history steps.")
        if U_past is None:
            raise ValueError(
                f"The {self.model_choice_.winner.label} model steps the physics from the "
                "last measured state: pass the measured history with U_past= and Y_past= "
                "(at least 1 step of inputs and measured outputs before U, the last "
                f"measured state; washout={self._fitted_washout} steps warm the reservoir "
                "up). A scorer named by string (scoring="
                "'neg_mean_squared_error') calls predict without one: score with est.score "
                "or sklearn_piesn.model_selection.make_free_run_scorer, which take the "
                "fold's first rows as the history.")
        if not validated:
            U_past, Y_past = self._validated_history(U_past, Y_past,
                                                     warn_short=start.network is not None)
        batched = U.ndim == 3
        if U_past.ndim == 3 and (not batched or len(U_past) != len(U)):
            raise ValueError(
                f"U_past holds {len(U_past)} scenario histories but U holds "
                f"{len(U) if batched else 'a single sequence'}; pass one history per "
                "scenario (3-D) or one shared history (2-D).")
        return start.batch(U_past, Y_past, len(U)) if batched else start(U_past, Y_past)

    def _run(self, U, U_past, Y_past, kind=None, estimated=True, validated=False,
             error_term=False):
        """States and physics predictions (physical units) of a free run.

        ``kind`` is the winner's by default; ``"physics"`` runs the physics
        alone (``error_term``: with its linear error term).
        """
        hs = self._history_start(kind, estimated, error_term)
        start = self._start(U, U_past, Y_past, hs, validated)
        U_t = U.transpose(1, 0, 2) if U.ndim == 3 else U[:, None, :]
        if hs.network is not None:
            S, P, _ = hs.network.run(self.W_correction_, start, U_t)
        else:
            step = self._physics_alone_step(hs)
            drive = np.concatenate([start.u[None], U_t[:-1]])
            S = step.run(start.s, drive)
            P = S
        if not np.all(np.isfinite(S)):
            raise FloatingPointError(self._diverged(S, kind, estimated, error_term))
        S, P = (S.transpose(1, 0, 2), P.transpose(1, 0, 2)) if U.ndim == 3 else (S[:, 0], P[:, 0])
        return S, P

    def _diverged(self, S, kind, estimated, error_term=False):
        """What a free run ``S`` (steps, rows, states) that left the finite numbers says."""
        step = int(np.flatnonzero(~np.isfinite(S).all(axis=(1, 2)))[0]) + 1
        winner = self.model_choice_.winner
        if kind == "physics":
            which = ("its linear error term" if error_term else
                     "estimated parameters" if estimated else "the residual as passed")
            name = f"physics alone ({which})"
        else:
            name = f"{winner.label} model"
        fix = (", or the correction is unstable (set correction_ridge higher)"
               if kind != "physics" and winner.kind == "hybrid" else "")
        return (f"The free run of the {name} left the finite numbers at step {step} of "
                f"{len(S)}: the residual returned NaN or infinity for a state outside its "
                "domain (clamp it inside the residual, e.g. torch.clamp(h, min=0) under a "
                "square root), or an explicit scheme ran away on stiff equations (a "
                "shorter dt, or an implicit scheme such as scheme='trapezoidal')" + fix + ".")

    def _predict_network(self, U, U_past, Y_past, validated=False):
        check_is_fitted(self)
        if not self._uses_physics:
            return super()._predict_network(U, U_past, Y_past, validated)
        U = U if validated else self._validate_inputs(U)
        return self._run(U, U_past, Y_past, validated=validated)[0]

    def _read(self, Y):
        """The physics' measured states as the sensors read them (``sensor_range``)."""
        return Y if self._sensor is None else self._sensor.read(Y)

    def _predict(self, U, U_past=None, Y_past=None, validated=False):
        Y = self._predict_network(U, U_past, Y_past, validated)
        return Y if not self._uses_physics else self._read(Y[..., self.observed_states_])

    def predict(self, U, *, U_past=None, Y_past=None):
        r"""Free-run prediction of the measured outputs over the inputs ``U``.

        The model the rule chose runs on from the end of the measured
        history: the physics steps ``p[n] = Phi(s_hat[n-1], u[n-1])`` from
        the state reached there (``model_choice_.start``), and a hybrid adds
        its correction, :math:`C \hat z[n] = C z(p[n]) + W^{out} f[n]`.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence, or several scenarios of equal length
            (a 3-D array or a list of 2-D arrays), run together.
        U_past, Y_past : array-like
            Measured history that precedes ``U`` (``Y_past`` holds the
            measured columns).  Required when the model uses the physics:
            the physics needs a state to step from, which is estimated from
            the history (unmeasured states reconstructed over it).  For a
            batch, a 2-D history is shared by every scenario and a 3-D one
            gives each scenario its own.  Only a fit without a residual (the
            plain ESN) may start from the zero state without one.

        Returns
        -------
        Y : ndarray of shape (n_steps,) or (n_steps, n_outputs), with a leading n_scenarios axis for a batch
            Predicted outputs in the user's units, as the sensors read them
            where ``sensor_range`` is given.

        Warns
        -----
        OutputRangeWarning
            When the free run leaves :attr:`output_envelope_` by more than
            half its span.
        ShortHistoryWarning
            When ``U_past`` has fewer than ``washout`` steps.
        UserWarning
            When the data lie far outside the range of fit, as for
            :meth:`ESNRegressor.predict <sklearn_piesn.ESNRegressor.predict>`.

        Examples
        --------
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=100)
        >>> est = HybridESNRegressor(60, residual=d.plant.residual(d.dt), random_state=0)
        >>> est = est.fit(d.U_train, d.Y_train)
        >>> est.predict(d.U_test, U_past=d.U_train, Y_past=d.Y_train).shape
        (100, 4)
        """
        return super().predict(U, U_past=U_past, Y_past=Y_past)

    def predict_states(self, U, *, U_past=None, Y_past=None):
        """Free-run prediction of every state, measured or not.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence or a batch of scenarios.
        U_past, Y_past : array-like
            Measured history (``Y_past`` holds the measured columns).

        Returns
        -------
        S : ndarray of shape (n_steps, n_states), with a leading n_scenarios axis for a batch
            The unmeasured states are the physics' own steps (NaN when the
            rule chose the plain ESN, which has no equations for them).  The
            measured ones are the model's states, not clipped to
            ``sensor_range``: where a sensor saturates, what it would read
            is ``predict``'s.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(observed=("h1", "h2"), n_train=600, n_val=0, n_colloc=0,
        ...                    n_test=100)
        >>> est = HybridESNRegressor(60, residual=d.plant.residual(d.dt),
        ...                          observed_states=[0, 1], random_state=0)
        >>> est = est.fit(d.U_train, d.Y_train)
        >>> est.predict_states(d.U_test, U_past=d.U_train, Y_past=d.Y_train).shape
        (100, 4)
        """
        check_is_fitted(self)
        if not self._uses_physics:
            Y = super()._predict_network(U, U_past, Y_past)
            out = np.full(Y.shape[:-1] + (self.n_states_,), np.nan)
            out[..., self.observed_states_] = Y
            return out
        return self._run(self._validate_inputs(U), U_past, Y_past)[0]

    def predict_components(self, U, *, U_past, Y_past):
        """The prediction split into the physics' steps and the network's correction.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence or a batch of scenarios.
        U_past, Y_past : array-like
            Measured history.

        Returns
        -------
        HybridComponents
            ``physics + correction == prediction`` for every measured output
            (with a ``sensor_range``, ``prediction`` is the sensors' reading
            of that sum).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=100)
        >>> est = HybridESNRegressor(60, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          random_state=0).fit(d.U_train, d.Y_train)
        >>> c = est.predict_components(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
        >>> bool(np.allclose(c.physics + c.correction, c.prediction))
        True
        """
        check_is_fitted(self)
        if not self._uses_physics:
            why = ("It was fitted with residual=None, so it is the plain ESN"
                   if self.residual_ is None else "The rule chose the plain ESN")
            raise ValueError(f"{why}: the prediction has no physics part (see "
                             "model_choice_).")
        S, P = self._run(self._validate_inputs(U), U_past, Y_past)
        obs = self.observed_states_
        # shaped as predict's output (1-D for a model fitted on a 1-D Y)
        return HybridComponents(*(self._format_output(a) for a in
                                  (P[..., obs], S[..., obs] - P[..., obs],
                                   self._read(S[..., obs]))))

    def predict_physics(self, U, *, U_past, Y_past, estimated=True, error_term=False):
        """The physics alone, stepped from the last state of a measured history.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence or a batch of scenarios.
        U_past, Y_past : array-like
            Measured history.
        estimated : bool, default=True
            Use :attr:`residual_` (estimated parameters); False the residual
            as passed.
        error_term : bool, default=False
            Use :attr:`error_term_residual_`, the physics with its estimated
            linear error term (``estimated`` is then ignored); an error when
            the fit has none.

        Returns
        -------
        Y : ndarray of shape (n_steps, n_outputs), with a leading n_scenarios axis for a batch
            The measured outputs of the physics' trajectory, in the user's units.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=600, n_val=0, n_colloc=0, n_test=100)
        >>> est = HybridESNRegressor(60, residual=d.plant.residual(d.dt),
        ...                          random_state=0).fit(d.U_train, d.Y_train)
        >>> P = est.predict_physics(d.U_test, U_past=d.U_train, Y_past=d.Y_train)
        >>> bool(np.allclose(P, d.Y_test))      # Euler data: the physics is exact
        True
        """
        check_is_fitted(self)
        if self.nominal_residual_ is None:
            raise ValueError("This estimator was fitted without a residual; set "
                             "residual=... and fit again to use it.")
        if error_term and self.error_term_residual_ is None:
            raise ValueError(
                "This fit has no physics with a linear error term: it is estimated only "
                "with error_term='linear', a residual made by plant.residual(dt, ...) and "
                "validation_fraction > 0 (the rule chooses it).")
        S, _ = self._run(self._validate_inputs(U), U_past, Y_past, "physics", estimated,
                         error_term=error_term)
        return self._format_output(self._read(S[..., self.observed_states_]))

    # ------------------------------------------------------------ control
    def _refuse_export(self, what):
        check_is_fitted(self)
        if self._uses_physics:
            raise NotImplementedError(
                f"{what} exports a network alone, and this model steps the physics "
                f"(the rule chose {self.model_choice_.winner.label}): an export without "
                "its physics would not be the model that was fitted. Use est.to_torch(), "
                "whose HybridModule carries the physics step.")

    def to_torch(self, dtype="float64", device="cpu"):
        """The fitted model as a differentiable torch module, the physics step inside.

        A :class:`sklearn_piesn.control.HybridModule` when the rule chose a
        hybrid or the physics alone (its ``rollout(U, U_past, Y_past)``
        equals :meth:`predict`, differentiable with respect to ``U`` through
        the physics too), the network's
        :class:`~sklearn_piesn.control.NetworkModule` when it chose the
        plain ESN.

        Parameters
        ----------
        dtype : {"float64", "float32"}, default="float64"
            Floating-point type of the module's buffers.
        device : str or torch.device, default="cpu"
            Where the buffers live.

        Returns
        -------
        module : HybridModule or NetworkModule
            A copy of the fitted model; later fits of this estimator do not
            change it.

        Raises
        ------
        TypeError
            When the residual does not evaluate on torch tensors (write it
            with :func:`sklearn_piesn.systems.namespace`).

        Examples
        --------
        >>> import numpy as np, torch
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=30)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> net = est.fit(d.U_train, d.Y_train).to_torch()
        >>> type(net).__name__, net.rollout(torch.tensor(d.U_test)[None], d.U_train,
        ...                                 d.Y_train).shape
        ('HybridModule', torch.Size([1, 30, 4]))
        """
        check_is_fitted(self)
        if self._uses_physics:
            from .control._hybrid_torch import HybridModule

            return HybridModule(self, dtype=dtype, device=device)
        return super().to_torch(dtype, device)

    def to_casadi(self):
        """One step of the fitted model as a CasADi ``Function``, the physics step inside.

        When the rule chose a hybrid or the physics alone, the step of
        :func:`sklearn_piesn.control._hybrid_casadi.hybrid_casadi_step`:
        ``(state, u) -> (next_state, y)`` with ``state = [x; s; u_prev]``
        (reservoir, every physics state, last input), the physics written
        from the same equations as ``predict`` (implicit schemes solved by
        CasADi's Newton rootfinder); :func:`sklearn_piesn.control.network_state`
        gives the state after a measured history.  When it chose the plain
        ESN, the network's step (:meth:`ESNRegressor.to_casadi`).

        Returns
        -------
        step : casadi.Function
            ``(state, u) -> (next_state, y)``, the fitted arrays as constants.

        Raises
        ------
        TypeError
            When the residual does not evaluate on CasADi symbols (write it
            with :func:`sklearn_piesn.systems.namespace`).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import HybridESNRegressor
        >>> from sklearn_piesn.datasets import make_four_tank
        >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=0, n_test=10)
        >>> est = HybridESNRegressor(30, residual=d.plant.residual(d.dt), hybrid="output",
        ...                          validation_fraction=0, random_state=0)
        >>> est.fit(d.U_train, d.Y_train).to_casadi().size1_in("state")   # 30 + 4 + 2
        36
        """
        check_is_fitted(self)
        if self._uses_physics:
            from .control._hybrid_casadi import hybrid_casadi_step

            return hybrid_casadi_step(self)
        return super().to_casadi()
