"""ESNRegressor: an echo state network with inputs and output feedback."""

from numbers import Integral, Real
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, _fit_context
from sklearn.metrics import r2_score
from sklearn.utils import check_random_state, metadata_routing
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import (
    _get_feature_names,
    check_is_fitted,
    validate_data,
)

from . import _sequences
from ._envelope import OutputEnvelope, warn_if_far
from ._free_run import evaluate_free_run, penalised_score, predicted_rows_weights
from ._input_checks import (
    PredictionInputsMixin,
    RangeOfFit,
    check_dense_finite,
    check_steps,
    names_of_sequences,
)
from ._network import Network
from ._readout import readout_features, ridge_readout, split_readout
from ._reservoir import Reservoir, initialize_weights, teacher_forced_states
from ._scaling import AffineScaler, check_range, warn_if_far_outside
from ._sensor import warn_if_unreadable
from ._teacher_forcing import TeacherForcedSequence


class FittedStructure(NamedTuple):
    """The settings a fitted network was built with, frozen by ``fit``.

    Predictions, scores and exports read these, not the constructor's
    parameters, so that ``set_params`` without a refit changes no fitted
    model (``leak_rate`` enters every state update, ``readout_input`` and
    ``fit_intercept`` the layout of ``W_out_``, ``washout`` the history of a
    scored block).

    Attributes
    ----------
    leak_rate : float
        ``alpha`` of eq. 20.
    readout_input, fit_intercept : bool
        Whether ``W_out_`` reads the scaled inputs and a constant.
    washout : int
        Rows of history before a scored block's free run.
    """

    leak_rate: float
    readout_input: bool
    fit_intercept: bool
    washout: int

    @classmethod
    def of(cls, estimator):
        """The structure an estimator's parameters give now."""
        return cls(float(estimator.leak_rate), bool(estimator.readout_input),
                   bool(estimator.fit_intercept), int(estimator.washout))


class ESNRegressor(PredictionInputsMixin, RegressorMixin, BaseEstimator):
    r"""Echo state network regressor for dynamical systems with inputs.

    A recurrent network whose reservoir is random and fixed; only the linear
    readout ``W_out`` is trained, by ridge regression on teacher-forced states,
    and predictions are free runs (closed loop) that feed the network's own
    output back.  With the time convention of the package (row ``n`` of ``U``
    and ``Y`` are the input and the output at step ``n``):

    .. math::

        x[n] = (1 - \alpha)\, x[n-1]
               + \alpha \tanh\big(W^{in} u[n] + W x[n-1] + W^{fb} y[n-1] + W^{b}\big)

        y[n] = W^{out} x[n]

    which is the dissertation's eq. 20-21 (eq. 26 with the measured ``y`` during
    training).  ``W_out`` solves eq. 23,
    ``W_out = Y X^T (X X^T + gamma I)^{-1}``, over every row after the washout.
    Inputs and outputs are scaled inside the estimator (min-max by default,
    eq. 28), so predictions come back in the user's units.

    Parameters
    ----------
    n_reservoir : int, default=200
        Number of reservoir units, N_x.
    spectral_radius : float, default=0.8
        Spectral radius rho(W) that the random reservoir matrix is rescaled to
        (eq. 27).  Values below 1 usually give the echo state property.
    leak_rate : float in (0, 1], default=1.0
        Leak rate alpha; 1 is a non-leaky reservoir, small values slow it down.
    input_scaling : float, default=0.1
        The scale delta_in of the input weights: nonzero entries of ``W_in``
        are +delta_in or -delta_in.
    feedback_scaling : float, default=0.1
        The scale delta_fb of the feedback weights: ``W_fb`` is uniform in
        [-delta_fb, delta_fb].
    bias_scaling : float, default=0.0
        The scale delta_b of the bias: ``W_b`` is uniform in [-delta_b, delta_b].
    input_connectivity : float in [0, 1], default=0.5
        Fraction of nonzero entries of ``W_in`` (the dissertation's 0.5).
    reservoir_connectivity : float in (0, 1], default=1.0
        Fraction of nonzero entries of ``W``; below 1 gives a sparse reservoir.
    ridge : float, default=1e-5
        Tikhonov factor gamma of eq. 23.
    feedback_noise : float, default=0.0
        Standard deviation, in scaled output units (min-max scaled outputs
        span [0, 1]), of Gaussian noise added to the fed-back outputs while
        teacher forcing during ``fit``:
        ``x[n] = ... W^{fb} (y[n-1] + nu[n-1])``, ``nu ~ N(0, sigma^2)``.
        The standard regulariser of output feedback (Jaeger 2002): the readout
        learns to correct small errors in its own fed-back prediction, which
        keeps free runs on noisy data from drifting away.  Drawn from
        ``random_state`` after the reservoir; 0 gives exactly the plain fit.
    washout : int, default=50
        Warm-up steps at the start of every training sequence whose states are
        dropped from the regression.  :meth:`score` uses the same number of rows
        as measured history.
    readout_input : bool, default=False
        Whether the readout also sees the (scaled) input, ``y = W_out [x; u]``.
    fit_intercept : bool, default=False
        Whether the readout has a constant term (not penalised by ``ridge``).
    scaling : {"minmax", "standard"} or None, default="minmax"
        How inputs and outputs are scaled before they enter the network,
        fitted on the training data.  ``None`` feeds them unscaled.
    input_range, output_range : pair (lo, hi) or None, default=None
        Known physical range of each input (actuator limits, e.g. ``(0, 5)``
        V for a pump) or output column: ``lo`` and ``hi`` are scalars or
        arrays with one value per column, so the pair has shape
        ``(2, n_columns)``.  With ``scaling="minmax"`` it replaces the
        training data's minimum and maximum in eq. 28, so that a short
        training record that visits only a few input levels does not map the
        rest of the operating range far outside [0, 1].  ``output_range`` is
        also the envelope that free runs are checked against (see
        :attr:`output_envelope_`).  ``None`` fits the range on the data.
    random_state : int, RandomState instance or None, default=None
        Seeds the reservoir and the feedback noise.  An int gives the same
        network at every fit.

    Attributes
    ----------
    W_ : ndarray of shape (n_reservoir, n_reservoir)
        Reservoir matrix W.
    W_in_ : ndarray of shape (n_reservoir, n_inputs)
        Input matrix W_in.
    W_fb_ : ndarray of shape (n_reservoir, n_outputs)
        Feedback matrix W_fb.
    W_b_ : ndarray of shape (n_reservoir,)
        Bias W_b.
    W_out_ : ndarray of shape (n_outputs, n_readout_features)
        Trained readout; columns are the state, then the input (if
        ``readout_input``), then the intercept (if ``fit_intercept``).
    input_scaler_, output_scaler_ : AffineScaler
        The fitted scaling of inputs and outputs.
    output_envelope_ : OutputEnvelope
        The range ``[lo, hi]`` of each output that free runs are checked
        against: ``output_range`` when given, else the training data's range
        widened by a quarter of its span on each side.  :meth:`predict` warns
        (:class:`~sklearn_piesn.OutputRangeWarning`) when a free run leaves
        it by more than half its span, and :meth:`score` charges a free run
        that leaves it.
    n_features_in_ : int
        Number of input columns.
    feature_names_in_ : ndarray of str
        Input column names, when ``U`` was a DataFrame or a list of DataFrames
        with the same columns.  Inputs given later as DataFrames (``U``,
        ``U_past``, each frame of a batch) must have these columns in this
        order.
    output_names_in_ : ndarray of str
        Output column names, when ``Y`` was a DataFrame or a list of
        DataFrames with the same columns.  Measured outputs given later as
        DataFrames (``Y_past``, the ``y`` of :meth:`score`) must have these
        columns in this order; arrays are taken to be in it.  Absent when
        ``Y`` had no column names.
    n_outputs_ : int
        Number of outputs.

    See Also
    --------
    PhysicsInformedESNRegressor : The same network with a physics-informed readout.

    References
    ----------
    .. [1] Mochiutti, "Physics-Informed Echo State Networks for Modeling
       Controllable Dynamical Systems", UFSC, 2023, sec. 4.2-4.3.
    .. [2] Jaeger, "The echo state approach to analysing and training recurrent
       neural networks", GMD report 148, 2001.
    .. [3] Jaeger, "Short term memory in echo state networks", GMD report 152,
       2002 (noise on the feedback while training).

    Examples
    --------
    Identify a first-order plant ``y[n+1] = 0.9 y[n] + 0.1 u[n]`` and forecast
    it under known future inputs, continuing from the measured history:

    >>> import numpy as np
    >>> from sklearn_piesn import ESNRegressor
    >>> rng = np.random.default_rng(0)
    >>> U = np.repeat(rng.uniform(0, 1, 60), 20)[:, None]
    >>> Y = np.zeros(len(U))
    >>> for n in range(len(U) - 1):
    ...     Y[n + 1] = 0.9 * Y[n] + 0.1 * U[n, 0]
    >>> esn = ESNRegressor(n_reservoir=100, random_state=0).fit(U[:800], Y[:800])
    >>> Y_hat = esn.predict(U[800:], U_past=U[:800], Y_past=Y[:800])
    >>> Y_hat.shape
    (400,)
    >>> bool(np.sqrt(np.mean((Y_hat - Y[800:]) ** 2)) < 0.05)
    True

    Several scenarios at once, continuing the same history (one
    matrix-matrix product per step):

    >>> scenarios = np.stack([U[800:], 1.0 - U[800:]])
    >>> esn.predict(scenarios, U_past=U[:800], Y_past=Y[:800]).shape
    (2, 400)
    """

    # U is the data (scikit-learn's X), not metadata for a router to pass on
    __metadata_request__fit = {"U": metadata_routing.UNUSED}
    __metadata_request__predict = {"U": metadata_routing.UNUSED}
    __metadata_request__score = {"U": metadata_routing.UNUSED}

    _parameter_constraints = {
        "n_reservoir": [Interval(Integral, 1, None, closed="left")],
        "spectral_radius": [Interval(Real, 0, None, closed="left")],
        "leak_rate": [Interval(Real, 0, 1, closed="right")],
        "input_scaling": [Interval(Real, 0, None, closed="left")],
        "feedback_scaling": [Interval(Real, 0, None, closed="left")],
        "bias_scaling": [Interval(Real, 0, None, closed="left")],
        "input_connectivity": [Interval(Real, 0, 1, closed="both")],
        "reservoir_connectivity": [Interval(Real, 0, 1, closed="right")],
        "ridge": [Interval(Real, 0, None, closed="left")],
        "feedback_noise": [Interval(Real, 0, None, closed="left")],
        "washout": [Interval(Integral, 0, None, closed="left")],
        "readout_input": ["boolean"],
        "fit_intercept": ["boolean"],
        "scaling": [StrOptions({"minmax", "standard"}), None],
        "input_range": ["array-like", None],
        "output_range": ["array-like", None],
        "random_state": ["random_state"],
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
        feedback_noise=0.0,
        washout=50,
        readout_input=False,
        fit_intercept=False,
        scaling="minmax",
        input_range=None,
        output_range=None,
        random_state=None,
    ):
        self.n_reservoir = n_reservoir
        self.spectral_radius = spectral_radius
        self.leak_rate = leak_rate
        self.input_scaling = input_scaling
        self.feedback_scaling = feedback_scaling
        self.bias_scaling = bias_scaling
        self.input_connectivity = input_connectivity
        self.reservoir_connectivity = reservoir_connectivity
        self.ridge = ridge
        self.feedback_noise = feedback_noise
        self.washout = washout
        self.readout_input = readout_input
        self.fit_intercept = fit_intercept
        self.scaling = scaling
        self.input_range = input_range
        self.output_range = output_range
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags

    # ------------------------------------------------------------ fitting
    def _reset(self):
        """Forget every fitted attribute, so that a refit starts clean."""
        for name in [k for k in vars(self) if k.endswith("_") and not k.startswith("__")]:
            delattr(self, name)

    def _transactional_fit(self, fit, *args):
        """Run ``fit(*args)``; if it raises, restore the estimator as it was."""
        before = dict(vars(self))
        try:
            self._reset()
            fit(*args)
        except BaseException:
            vars(self).clear()
            vars(self).update(before)
            raise
        return self

    def _validate_training_data(self, U, Y):
        """Validate the training sequences; returns stacked arrays and lengths."""
        U_seqs, u_many = _sequences.as_sequence_list(U, "U")
        if Y is None:
            Y_seqs, y_many = [None], False
        elif u_many and isinstance(Y, (list, tuple)) and all(
                _sequences.ndim(y, f"Y[{i}]") in (1, 2) for i, y in enumerate(Y)):
            # Several single-output sequences may come as a list of 1-D arrays.
            Y_seqs, y_many = list(Y), True
        else:
            Y_seqs, y_many = _sequences.as_sequence_list(Y, "Y")
        if u_many or y_many:
            if not (u_many and y_many):
                many, one = ("U", "Y") if u_many else ("Y", "U")
                raise ValueError(
                    f"{many} holds a collection of sequences (a list of them or a 3-D "
                    f"array) but {one} is a single sequence; pass both as one sequence "
                    "(2-D) or both as lists of the same number of sequences."
                )
            if len(U_seqs) != len(Y_seqs):
                raise ValueError(
                    "U and Y must hold the same number of sequences; got "
                    f"{len(U_seqs)} input and {len(Y_seqs)} output sequences."
                )
            for i, (u, y) in enumerate(zip(U_seqs, Y_seqs)):
                n_u = check_dense_finite(u, f"U[{i}]")[:1]
                n_y = check_dense_finite(y, f"Y[{i}]")[:1]
                if n_u != n_y:
                    raise ValueError(
                        f"Sequence {i}: U has {len(u)} steps but Y has {len(y)}; "
                        "each input sequence needs one output row per step."
                    )
            input_names = names_of_sequences(U_seqs, "U")
            output_names = names_of_sequences(Y_seqs, "Y")
            U_cat, lengths = _sequences.concatenate(U_seqs, "U")
            Y_cat, _ = _sequences.concatenate(Y_seqs, "Y")
        else:
            U_cat, Y_cat, lengths = U_seqs[0], Y_seqs[0], None
            # validate_data keeps the input names of a frame, never the outputs'
            input_names, output_names = None, _get_feature_names(Y_cat)
            u_shape = check_dense_finite(U_cat, "U")
            check_steps(u_shape, "U")
            n_u = u_shape[:1]
            if Y_cat is not None:
                n_y = check_dense_finite(Y_cat, "Y")[:1]
                if n_u and n_y and n_u != n_y:
                    raise ValueError(
                        f"U has {n_u[0]} steps but Y has {n_y[0]}; pass one output row per "
                        "input step."
                    )
        U_cat, Y_cat = validate_data(
            self, U_cat, Y_cat, multi_output=True, y_numeric=True,
            dtype=np.float64, reset=True,
        )
        if input_names is not None:  # the stacked frames lost them
            self.feature_names_in_ = input_names
        if output_names is not None:
            self.output_names_in_ = output_names
        if lengths is None:
            lengths = [U_cat.shape[0]]
        self._y_1d = Y_cat.ndim == 1
        Y_cat = Y_cat.reshape(len(Y_cat), -1)
        self.n_outputs_ = Y_cat.shape[1]
        for i, n in enumerate(lengths):
            if n <= self.washout:
                raise ValueError(
                    f"washout={self.washout} leaves no training rows in sequence {i}, "
                    f"which has {n} steps; reduce washout or pass longer sequences."
                )
        return U_cat, Y_cat, lengths

    def _fit_scalers(self, U_cat, Y_cat):
        """Fit the input and output scaling and the output envelope."""
        input_range = check_range(self.input_range, U_cat.shape[1], "input_range", self.scaling)
        output_range = check_range(self.output_range, Y_cat.shape[1], "output_range",
                                   self.scaling)
        warn_if_far_outside(U_cat, input_range, "input_range", "U")
        warn_if_far_outside(Y_cat, output_range, "output_range", "Y")
        self.input_scaler_ = AffineScaler(self.scaling).fit(U_cat, input_range)
        self.output_scaler_ = AffineScaler(self.scaling).fit(Y_cat, output_range)
        # what predict checks its data against (the physics-informed fits
        # replace output_scaler_ by one over every state)
        self._ranges_of_fit = {
            name: RangeOfFit(sc.lo_, sc.hi_, given is not None)
            for name, sc, given in (("input_range", self.input_scaler_, input_range),
                                    ("output_range", self.output_scaler_, output_range))}
        self.output_envelope_ = (
            OutputEnvelope(output_range[0], output_range[1], "output_range")
            if output_range is not None else OutputEnvelope.from_training(Y_cat))

    def _init_reservoir(self):
        """Draw the reservoir; returns the generator, to draw feedback noise next.

        Every fit starts here, so here the settings the network is built with
        are frozen (:class:`FittedStructure`).
        """
        self._structure = FittedStructure.of(self)
        rng = check_random_state(self.random_state)
        self.W_, self.W_in_, self.W_fb_, self.W_b_ = initialize_weights(
            rng,
            self.n_reservoir,
            self.n_features_in_,
            self.n_outputs_,
            spectral_radius=self.spectral_radius,
            input_scaling=self.input_scaling,
            feedback_scaling=self.feedback_scaling,
            bias_scaling=self.bias_scaling,
            input_connectivity=self.input_connectivity,
            reservoir_connectivity=self.reservoir_connectivity,
        )
        return rng

    def __setstate__(self, state):
        super().__setstate__(state)
        if "W_" in self.__dict__ and "_structure" not in self.__dict__:
            # fitted before fit kept its settings (an earlier 0.1.0 pickle): they
            # are the parameters it was pickled with
            self._structure = FittedStructure.of(self)

    @property
    def _reservoir(self):
        return Reservoir(self.W_, self.W_in_, self.W_fb_, self.W_b_, self._structure.leak_rate)

    @property
    def _fitted_washout(self):
        """Rows of history before a scored block, as fitted."""
        return self._structure.washout

    @property
    def _score_history(self):
        """Leading rows of a scored block that are its measured history."""
        return self._fitted_washout

    def _features(self, X, U_s):
        st = self._structure
        return readout_features(X, U_s, st.readout_input, st.fit_intercept)

    def _readout(self, W_out=None):
        st = self._structure
        return split_readout(
            self.W_out_ if W_out is None else W_out,
            self.W_.shape[0], self.n_features_in_,
            st.readout_input, st.fit_intercept,
        )

    def _feedback_noise(self, rng, shape):
        """Noise on the fed-back outputs (None without ``feedback_noise``)."""
        if self.feedback_noise == 0:
            return None
        return rng.normal(0.0, self.feedback_noise, size=shape)

    def _teacher_force(self, U_s, Y_s, rng, x0=None, y0=None, skip=None):
        """Teacher-force one sequence (scaled) and keep its regression rows.

        The first ``skip`` rows (default ``washout``) are dropped from the
        regression; the sequence starts from ``x0, y0`` (default zero).
        """
        x0 = np.zeros(self.W_.shape[0]) if x0 is None else x0
        y0 = np.zeros(Y_s.shape[1]) if y0 is None else y0
        skip = self.washout if skip is None else skip
        X = teacher_forced_states(U_s, Y_s, self._reservoir, x0, y0,
                                  self._feedback_noise(rng, Y_s.shape))
        return TeacherForcedSequence(self._features(X[skip:], U_s[skip:]), Y_s[skip:],
                                     X[-1], Y_s[-1], X)

    def _ridge_readout(self, sequences, ridge=None):
        return ridge_readout(sequences, self.ridge if ridge is None else ridge,
                             self.fit_intercept)

    def _fit(self, U, Y):
        U_cat, Y_cat, lengths = self._validate_training_data(U, Y)
        warn_if_unreadable(Y_cat, lengths, type(self).__name__,
                           getattr(self, "output_names_in_", None))
        self._fit_scalers(U_cat, Y_cat)
        U_s = _sequences.split(self.input_scaler_.transform(U_cat), lengths)
        Y_s = _sequences.split(self.output_scaler_.transform(Y_cat), lengths)
        rng = self._init_reservoir()
        self.W_out_ = self._ridge_readout(
            [self._teacher_force(u, y, rng) for u, y in zip(U_s, Y_s)])

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, U, Y):
        """Train the readout by ridge regression with teacher forcing.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs), or a list of such arrays
            Input sequence(s); row ``n`` is the input at step ``n``.
        Y : array-like of shape (n_steps,) or (n_steps, n_outputs), or a list
            Output sequence(s); row ``n`` is the plant output at step ``n``.
            Each sequence starts from a zero reservoir state and drops its own
            first ``washout`` rows from the regression.

        Returns
        -------
        self : ESNRegressor
            The fitted estimator.  A fit that raises leaves the estimator as
            it was before.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.linspace(0, 1, 300)[:, None]
        >>> est = ESNRegressor(n_reservoir=30, random_state=0).fit(U, np.sin(3 * U[:, 0]))
        >>> est.W_out_.shape
        (1, 30)
        """
        return self._transactional_fit(self._fit, U, Y)

    # ---------------------------------------------------------- prediction
    def _history(self, U_past, Y_past, n_scenarios, validated=False):
        """Reservoir state and last fed-back output (scaled) after a history.

        Returns ``(x, y_prev)`` of shapes (N_x,), (N_y,) or, for a batch of
        ``n_scenarios``, (n_scenarios, N_x), (n_scenarios, N_y).  A user's
        history (``validated=False``) shorter than ``washout`` warns; the
        package's own callers pass validated blocks, whose history is the
        ``washout`` rows of a scored block or the whole block.
        """
        if U_past is None and Y_past is None:
            if not validated:
                self._warn_if_short_history(0)
            x, y = np.zeros(self.W_.shape[0]), np.zeros(self._n_network_outputs)
        elif U_past is None:
            raise ValueError(
                "Y_past was given without U_past: pass the inputs of the history "
                "steps as U_past."
            )
        elif Y_past is None:
            raise ValueError(
                "Pass U_past and Y_past together: the history is driven by teacher "
                "forcing and needs both the inputs and the measured outputs."
            )
        else:
            if not validated:
                U_past, Y_past = self._validated_history(U_past, Y_past)
            if U_past.ndim == 3 and n_scenarios is not None and len(U_past) != n_scenarios:
                raise ValueError(
                    f"U_past holds {len(U_past)} scenario histories but U holds "
                    f"{n_scenarios} scenarios; pass one history per scenario (3-D) or "
                    "one shared history (2-D)."
                )
            if U_past.ndim == 3 and n_scenarios is None:
                raise ValueError(
                    "U_past is a batch of histories (3-D) but U is a single "
                    "sequence; pass a 2-D U_past, or a batch of scenarios as U."
                )
            Y_past = self._embed(Y_past)
            if len(U_past.shape) == 3:  # time first inside the loops
                U_past, Y_past = U_past.transpose(1, 0, 2), Y_past.transpose(1, 0, 2)
            x, y = self._history_state(self.input_scaler_.transform(U_past),
                                       self.output_scaler_.transform(Y_past))
        if n_scenarios is not None and x.ndim == 1:
            x = np.broadcast_to(x, (n_scenarios, x.size)).copy()
            y = np.broadcast_to(y, (n_scenarios, y.size)).copy()
        return x, y

    @property
    def _n_network_outputs(self):
        """Outputs the network predicts and feeds back (all measured here)."""
        return self.n_outputs_

    @property
    def _measured_outputs(self):
        """Which network outputs the columns of Y measure (all of them here)."""
        return np.ones(self.n_outputs_, dtype=bool)

    def _embed(self, Y):
        """Measured outputs as network outputs (the same here)."""
        return Y

    def _network(self):
        """The fitted network as plain data (see :class:`~sklearn_piesn._network.Network`)."""
        check_is_fitted(self)
        st = self._structure
        return Network(self._reservoir, st.readout_input, st.fit_intercept,
                       self.n_features_in_, self._measured_outputs,
                       self.input_scaler_.offset_, self.input_scaler_.scale_,
                       self.output_scaler_.offset_, self.output_scaler_.scale_)

    def _history_state(self, U_s, Y_s):
        """State after a scaled history (time first); see :meth:`Network.warm_up`."""
        return self._network().warm_up(U_s, Y_s, self.W_out_)

    def _free_run_scaled(self, U_s, x0, y_prev, W_out=None):
        """Free run in the scaled space (time first); returns states and outputs."""
        return self._network().free_run(U_s, x0, y_prev,
                                        self.W_out_ if W_out is None else W_out)

    def _predict_network(self, U, U_past, Y_past, validated=False):
        """Free run of every network output, physical units, no checks of range.

        ``U`` 2-D gives (n_steps, N_y); a batch (3-D or a list) gives
        (n_scenarios, n_steps, N_y).  ``validated=True`` skips the input
        checks for arrays that already passed them (the scorers run several
        free runs over one validated block).
        """
        check_is_fitted(self)
        U = U if validated else self._validate_inputs(U)
        batched = U.ndim == 3
        x0, y_prev = self._history(U_past, Y_past, len(U) if batched else None, validated)
        U_s = self.input_scaler_.transform(U)
        if batched:
            U_s = U_s.transpose(1, 0, 2)
        Y_s = self._network().free_run_outputs(U_s, x0, y_prev, self.W_out_)
        Y = self.output_scaler_.inverse_transform(Y_s)
        if batched:
            Y = Y.transpose(1, 0, 2)
        if not np.all(np.isfinite(Y)):
            raise FloatingPointError(
                "The free run produced non-finite outputs; the readout W_out is "
                "too large for the feedback loop. Increase ridge or reduce "
                "feedback_scaling."
            )
        return Y

    def _predict(self, U, U_past=None, Y_past=None, validated=False):
        """The measured outputs of a free run (2-D or 3-D), without warnings."""
        return self._predict_network(U, U_past, Y_past, validated)

    def _format_output(self, Y):
        return Y[..., 0] if self._y_1d else Y

    def predict(self, U, *, U_past=None, Y_past=None):
        """Free-run prediction over the inputs ``U``.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs) or (n_scenarios, n_steps, n_inputs)
            Future inputs: one sequence, or several scenarios of equal length
            (a 3-D array or a list of 2-D arrays), run together with one
            matrix-matrix product per step.
        U_past, Y_past : array-like, optional
            Measured history that precedes ``U``.  The reservoir is first driven
            through it by teacher forcing and the free run continues from the
            state reached, exactly as if the history preceded ``U`` in one
            sequence.  For a batch, a 2-D history is shared by every scenario
            and a 3-D one, of shapes (n_scenarios, n_past, n_inputs) and
            (n_scenarios, n_past, n_outputs), gives each scenario its own.
            Without history the run starts from the zero state.  A history
            needs at least ``washout`` steps for the state reached not to
            depend on where it starts.

        Returns
        -------
        Y : ndarray of shape (n_steps,) or (n_steps, n_outputs), with a leading n_scenarios axis for a batch
            Predicted outputs in the user's units.

        Warns
        -----
        OutputRangeWarning
            When the free run leaves :attr:`output_envelope_` by more than
            half its span (see :meth:`output_excursion`).
        ShortHistoryWarning
            When ``U_past`` has fewer than ``washout`` steps, or none is given.
        UserWarning
            When ``U``, ``U_past`` or ``Y_past`` lie far outside the range of fit
            (more than half a span outside ``input_range`` / ``output_range``,
            10 spans outside the training data's range where none was given):
            data in other units, or a swapped history.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.repeat(np.random.default_rng(0).uniform(0, 1, 30), 20)[:, None]
        >>> Y = np.convolve(U[:, 0], np.full(10, 0.1))[:len(U)]   # a moving average
        >>> est = ESNRegressor(n_reservoir=50, random_state=0).fit(U[:400], Y[:400])
        >>> est.predict(U[400:], U_past=U[:400], Y_past=Y[:400]).shape
        (200,)
        """
        Y = self._predict(U, U_past, Y_past)
        warn_if_far(self.output_excursion(Y), "The free run of predict",
                    getattr(self, "output_names_in_", None),
                    range_given=self.output_range is not None)
        return self._format_output(Y)

    def output_excursion(self, Y):
        """How far outputs leave the known output range (:attr:`output_envelope_`).

        The excursion of a value ``y`` from ``[lo, hi]`` is
        ``max(lo - y, y - hi, 0) / (hi - lo)``: 0 inside, 0.5 on the boundary
        of the range doubled about its centre.

        Parameters
        ----------
        Y : array-like of shape (n_steps,) or (n_steps, n_outputs), or with a leading n_scenarios axis
            Outputs in the user's units, typically a prediction.

        Returns
        -------
        excursion : RangeExcursion
            ``max_excess`` and ``fraction_outside`` per output, the first step
            more than half a span outside (``first_far_step``, None if none),
            and the envelope ``lo, hi``.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.linspace(0, 1, 300)[:, None]
        >>> est = ESNRegressor(n_reservoir=20, output_range=(0.0, 1.0),
        ...                    random_state=0).fit(U, U[:, 0])
        >>> exc = est.output_excursion(np.array([0.5, 1.2, 2.0]))
        >>> exc.max_excess, exc.far
        (array([1.]), True)
        """
        check_is_fitted(self)
        Y = np.asarray(Y, dtype=float)
        n = self.n_outputs_
        if n == 1 and Y.ndim in (1, 2) and Y.shape[-1] != 1:
            Y = Y[..., None]   # a 1-D Y's prediction, one scenario or a batch
        if Y.ndim not in (2, 3) or Y.shape[-1] != n:
            raise ValueError(
                f"Y has shape {Y.shape} but the estimator has {n} measured output(s): "
                f"pass outputs of shape (n_steps, {n}) or (n_scenarios, n_steps, {n}), "
                "in the columns of fit (a prediction of this estimator has that shape)."
            )
        return self.output_envelope_.excursion(Y.reshape(-1, n))

    def score(self, U, y, sample_weight=None):
        """R^2 of a free run after ``washout`` rows of history, stability-checked.

        The first ``washout`` rows are measured history (teacher forcing) and
        the rest is predicted in free run.  The free run then continues for a
        stability probe (ten times the block's length, 4,000 to 20,000 steps:
        the block's inputs replayed, then steps across the input range), and
        every probe step outside :attr:`output_envelope_` is charged as error,
        its distance outside plus the block's variance:
        ``R^2 = 1 - (SSE + sum (d^2 + sigma^2)) / SST``
        (see :mod:`sklearn_piesn._free_run`).  A network that stays in
        range scores its plain free-run R^2; one whose feedback loop diverges
        after the block scores lower the farther it goes, so cross-validation
        does not reward a late divergence.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
            Inputs of the scored block.
        y : array-like of shape (n_steps,) or (n_steps, n_outputs)
            The measured outputs ``Y`` of the same steps (named ``y`` because
            scikit-learn's scorers pass it by that name).
        sample_weight : array-like of shape (n_steps,) or (n_predicted,), optional
            Weights of the predicted rows (``n_predicted = n_steps -
            washout``; a hybrid that steps the physics keeps at least one row
            of history), or of every row of ``U`` (as scikit-learn's
            cross-validation slices them), the history's then unused.

        Returns
        -------
        score : float
            The penalised R^2 (uniform average over outputs).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.repeat(np.random.default_rng(0).uniform(0, 1, 30), 20)[:, None]
        >>> Y = np.convolve(U[:, 0], np.full(10, 0.1))[:len(U)]
        >>> est = ESNRegressor(n_reservoir=50, random_state=0).fit(U[:400], Y[:400])
        >>> bool(est.score(U[400:], Y[400:]) > 0.9)
        True
        """
        ev = self._evaluate_free_run(U, y)
        weights = predicted_rows_weights(sample_weight, len(U), len(ev.Y_true))
        return penalised_score(ev, r2_score, sample_weight=weights)

    def _evaluate_free_run(self, U, Y):
        """Validate a scored block once and evaluate its free run and probe."""
        check_is_fitted(self)
        U = self._validate_inputs(U)
        if U.ndim != 2:
            raise ValueError("score takes one sequence U of shape (n_steps, n_inputs).")
        Y = self._validate_outputs(Y, (len(U),), "y", "U")
        if len(U) <= self._score_history:
            why = f"washout={self._fitted_washout}"
            if self._score_history > self._fitted_washout:
                why += ", and at least one where the physics steps from a measured state"
            raise ValueError(
                f"Scoring needs more than {self._score_history} steps of U and Y (the first "
                f"{self._score_history} rows are history: {why}); got {len(U)}."
            )
        return evaluate_free_run(self, U, Y)

    # ------------------------------------------------------------ control
    # (exports for control; torch and casadi are imported only when called)
    def to_torch(self, dtype="float64", device="cpu"):
        """The fitted network as a differentiable ``torch.nn.Module``.

        See :class:`sklearn_piesn.control.NetworkModule`: ``rollout(U,
        U_past, Y_past)`` equals :meth:`predict` on tensors of shape (B, T,
        n_inputs) and is differentiable with respect to ``U``; ``step(u,
        state)`` carries the state for receding-horizon use.

        Parameters
        ----------
        dtype : {"float64", "float32"}, default="float64"
            Floating-point type of the module's buffers and of its rollouts.
        device : str or torch.device, default="cpu"
            Where the buffers live (e.g. ``"cuda"``); inputs must be there too.

        Returns
        -------
        module : sklearn_piesn.control.NetworkModule
            A copy of the fitted arrays as buffers; later fits of this
            estimator do not change it.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.linspace(0, 1, 300)[:, None]
        >>> est = ESNRegressor(n_reservoir=20, random_state=0).fit(U, U[:, 0] ** 2)
        >>> est.to_torch().rollout(U[None, :5]).shape
        torch.Size([1, 5, 1])
        """
        from .control._torch_export import NetworkModule

        return NetworkModule(self, dtype=dtype, device=device)

    def to_casadi(self):
        """One step of the fitted network as a CasADi ``Function``, for do-mpc or any NLP.

        ``(state, u) -> (next_state, y)`` with ``state = [x; y_fed_back]``
        (physical units); see :func:`sklearn_piesn.control.casadi_step`, and
        :func:`sklearn_piesn.control.network_state` for the state after a
        measured history.  Needs casadi (``pip install
        "sklearn-piesn[control]"``).

        Returns
        -------
        step : casadi.Function
            ``(state, u) -> (next_state, y)`` of length ``n_reservoir +
            n_outputs`` (PI-ESN: ``n_states_``) state and ``n_features_in_``
            inputs, the fitted arrays as constants.

        Examples
        --------
        A network of two outputs: its state holds the reservoir, then both.

        >>> import numpy as np
        >>> from sklearn_piesn import ESNRegressor
        >>> U = np.linspace(0, 1, 300)[:, None]
        >>> est = ESNRegressor(n_reservoir=20, random_state=0).fit(U, np.hstack([U, U ** 2]))
        >>> step = est.to_casadi()
        >>> step.name_in(), step.size1_in("state")
        (['state', 'u'], 22)
        """
        from .control._casadi_export import casadi_step

        return casadi_step(self)
