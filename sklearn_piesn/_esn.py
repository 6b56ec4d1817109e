"""ESNRegressor: an echo state network with inputs and output feedback."""

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin, _fit_context
from sklearn.metrics import r2_score
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from . import _sequences
from ._readout import readout_features, ridge_penalty, solve_ridge, split_readout
from ._reservoir import free_run_states, initialize_weights, teacher_forced_states
from ._scaling import AffineScaler, check_range
from ._threads import limit_blas


class ESNRegressor(RegressorMixin, BaseEstimator):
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
        delta_in: nonzero entries of ``W_in`` are +delta_in or -delta_in.
    feedback_scaling : float, default=0.1
        delta_fb: ``W_fb`` is uniform in [-delta_fb, delta_fb].
    bias_scaling : float, default=0.0
        delta_b: ``W_b`` is uniform in [-delta_b, delta_b].
    input_connectivity : float in [0, 1], default=0.5
        Fraction of nonzero entries of ``W_in`` (the dissertation's 0.5).
    reservoir_connectivity : float in (0, 1], default=1.0
        Fraction of nonzero entries of ``W``; below 1 gives a sparse reservoir.
    ridge : float, default=1e-5
        Tikhonov factor gamma of eq. 23.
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
        ``(2, n_columns)`` (not one ``(lo, hi)`` pair per column).  With ``scaling="minmax"`` it replaces the training data's
        minimum and maximum in eq. 28, so that a short training record that
        visits only a few input levels does not map the rest of the operating
        range far outside [0, 1].  ``None`` fits the range on the data.
    random_state : int, RandomState instance or None, default=None
        Seeds the reservoir.  An int gives the same network at every fit.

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
    n_features_in_ : int
        Number of input columns.
    n_outputs_ : int
        Number of outputs.

    See Also
    --------
    PhysicsInformedESNRegressor : the same network with a physics-informed readout.

    References
    ----------
    .. [1] Mochiutti, "Physics-Informed Echo State Networks for Modeling
       Controllable Dynamical Systems", UFSC, 2023, sec. 4.2-4.3.
    .. [2] Jaeger, "The echo state approach to analysing and training recurrent
       neural networks", GMD report 148, 2001.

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
    """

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

    # ------------------------------------------------------------------ data
    def _validate_training_data(self, U, Y):
        """Validate and scale training sequences; returns scaled lists."""
        U_seqs, u_many = _sequences.as_sequence_list(U, "U")
        if Y is None:
            Y_seqs, y_many = [None], False
        elif u_many and isinstance(Y, (list, tuple)) and all(np.ndim(y) in (1, 2) for y in Y):
            # Several single-output sequences may come as a list of 1-D arrays.
            Y_seqs, y_many = list(Y), True
        else:
            Y_seqs, y_many = _sequences.as_sequence_list(Y, "Y")
        if u_many or y_many:
            if not (u_many and y_many) or len(U_seqs) != len(Y_seqs):
                raise ValueError(
                    "U and Y must both be single sequences or lists of the same "
                    f"number of sequences; got {len(U_seqs)} input and "
                    f"{len(Y_seqs)} output sequence(s)."
                )
            for i, (u, y) in enumerate(zip(U_seqs, Y_seqs)):
                if len(u) != len(y):
                    raise ValueError(
                        f"Sequence {i}: U has {len(u)} steps but Y has {len(y)}; "
                        "each input sequence needs one output row per step."
                    )
            U_cat, lengths = _sequences.concatenate(U_seqs)
            Y_cat, _ = _sequences.concatenate(Y_seqs)
        else:
            U_cat, Y_cat, lengths = U_seqs[0], Y_seqs[0], None
        U_cat, Y_cat = validate_data(
            self, U_cat, Y_cat, multi_output=True, y_numeric=True,
            dtype=np.float64, reset=True,
        )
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
        self.input_scaler_ = AffineScaler(self.scaling).fit(
            U_cat, check_range(self.input_range, U_cat.shape[1], "input_range", self.scaling))
        self.output_scaler_ = AffineScaler(self.scaling).fit(
            Y_cat, check_range(self.output_range, Y_cat.shape[1], "output_range", self.scaling))
        U_s = _sequences.split(self.input_scaler_.transform(U_cat), lengths)
        Y_s = _sequences.split(self.output_scaler_.transform(Y_cat), lengths)
        return U_s, Y_s

    def _validate_inputs(self, U, name="U"):
        """Validate prediction inputs (a single sequence) and scale them."""
        U = validate_data(self, U, dtype=np.float64, reset=False)
        return self.input_scaler_.transform(U)

    def _validate_outputs(self, Y, n_steps, name="Y_past"):
        Y = np.asarray(Y, dtype=np.float64)
        if Y.ndim == 1 and self.n_outputs_ == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != self.n_outputs_:
            raise ValueError(
                f"{name} must have shape ({n_steps}, {self.n_outputs_}); got "
                f"{Y.shape}."
            )
        if Y.shape[0] != n_steps:
            raise ValueError(
                f"U_past has {n_steps} steps but {name} has {Y.shape[0]}; pass the "
                "measured outputs of the same steps as U_past."
            )
        if not np.all(np.isfinite(Y)):
            raise ValueError(f"Input {name} contains NaN or infinity.")
        return self.output_scaler_.transform(Y)

    # ------------------------------------------------------------- reservoir
    @property
    def _weights(self):
        return self.W_, self.W_in_, self.W_fb_, self.W_b_

    def _init_reservoir(self):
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

    def _features(self, X, U_s):
        return readout_features(X, U_s, self.readout_input, self.fit_intercept)

    def _readout_parts(self, W_out=None):
        return split_readout(
            self.W_out_ if W_out is None else W_out,
            self.n_reservoir, self.n_features_in_,
            self.readout_input, self.fit_intercept,
        )

    def _teacher_forced(self, U_s, Y_s):
        """Per sequence: readout features and targets after washout, end state."""
        zero_x, zero_y = np.zeros(self.n_reservoir), np.zeros(self.n_outputs_)
        design = []
        for u, y in zip(U_s, Y_s):
            X = teacher_forced_states(u, y, self._weights, self.leak_rate, zero_x, zero_y)
            w = self.washout
            design.append((self._features(X[w:], u[w:]), y[w:], X[-1], y[-1]))
        return design

    def _normal_equations(self, design):
        """``Phi^T Phi`` and ``Phi^T Y`` summed over sequences (eq. 23)."""
        n_feat = design[0][0].shape[1]
        gram = np.zeros((n_feat, n_feat))
        cross = np.zeros((n_feat, self.n_outputs_))
        for Phi, T, *_ in design:
            gram += Phi.T @ Phi
            cross += Phi.T @ T
        return gram, cross

    def _ridge_readout(self, design, ridge=None):
        gram, cross = self._normal_equations(design)
        ridge = self.ridge if ridge is None else ridge
        return solve_ridge(gram, cross, ridge_penalty(len(gram), ridge, self.fit_intercept))

    # ------------------------------------------------------------------- api
    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, U, y):
        """Train the readout by ridge regression with teacher forcing.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs), or a list of such arrays
            Input sequence(s); row ``n`` is the input at step ``n``.
        y : array-like of shape (n_steps,) or (n_steps, n_outputs), or a list
            Output sequence(s) ``Y``; row ``n`` is the plant output at step ``n``.
            Each sequence starts from a zero reservoir state and drops its own
            first ``washout`` rows from the regression.

        Returns
        -------
        self : ESNRegressor
            The fitted estimator.
        """
        with limit_blas(self.n_reservoir):
            U_s, Y_s = self._validate_training_data(U, y)
            self._init_reservoir()
            self.W_out_ = self._ridge_readout(self._teacher_forced(U_s, Y_s))
        return self

    def _history_state(self, U_past, Y_past):
        """Reservoir state and last scaled output after a measured history."""
        x0, y_prev = np.zeros(self.n_reservoir), np.zeros(self.n_outputs_)
        if U_past is None and Y_past is None:
            return x0, y_prev
        if U_past is None or Y_past is None:
            raise ValueError(
                "Pass U_past and Y_past together: the history is driven by teacher "
                "forcing and needs both the inputs and the measured outputs."
            )
        U_past_s = self._validate_inputs(U_past, "U_past")
        Y_past_s = self._validate_outputs(Y_past, U_past_s.shape[0])
        X = teacher_forced_states(
            U_past_s, Y_past_s, self._weights, self.leak_rate, x0, y_prev
        )
        return X[-1], Y_past_s[-1]

    def _free_run_scaled(self, U_s, x0, y_prev, W_out=None):
        """Free run in the scaled space; returns states and scaled outputs."""
        W_out = self.W_out_ if W_out is None else W_out
        X = free_run_states(
            U_s, self._weights, self.leak_rate, self._readout_parts(W_out), x0, y_prev
        )
        return X, self._features(X, U_s) @ W_out.T

    def _format_output(self, Y_s):
        Y = self.output_scaler_.inverse_transform(Y_s)
        if not np.all(np.isfinite(Y)):
            raise FloatingPointError(
                "The free run produced non-finite outputs; the readout W_out is "
                "too large for the feedback loop. Increase ridge or reduce "
                "feedback_scaling."
            )
        return Y.ravel() if self._y_1d else Y

    def predict(self, U, *, U_past=None, Y_past=None):
        """Free-run prediction over the inputs ``U``.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
            Future inputs.
        U_past, Y_past : array-like, optional
            Measured history that precedes ``U``.  The reservoir is first driven
            through it by teacher forcing and the free run continues from the
            state reached, exactly as if the history preceded ``U`` in one
            sequence.  Without history the run starts from the zero state.

        Returns
        -------
        Y : ndarray of shape (n_steps,) or (n_steps, n_outputs)
            Predicted outputs in the user's units.
        """
        check_is_fitted(self)
        if U_past is None and Y_past is not None:
            raise ValueError(
                "Y_past was given without U_past: pass the inputs of the history "
                "steps as U_past."
            )
        with limit_blas(self.n_reservoir):
            x0, y_prev = self._history_state(U_past, Y_past)
            U_s = self._validate_inputs(U)
            _, Y_s = self._free_run_scaled(U_s, x0, y_prev)
        return self._format_output(Y_s)

    def score(self, U, y, sample_weight=None):
        """R^2 of a free run over the rows after the first ``washout``.

        The first ``washout`` rows are used as measured history (teacher
        forcing) and the rest is predicted in free run, which makes
        cross-validation score the closed-loop behaviour honestly.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
        y : array-like of shape (n_steps,) or (n_steps, n_outputs)
            The measured outputs ``Y`` of the same steps.
        sample_weight : array-like of shape (n_steps - washout,), optional

        Returns
        -------
        score : float
            R^2 (uniform average over outputs).
        """
        check_is_fitted(self)
        U = validate_data(self, U, dtype=np.float64, reset=False)
        Y = np.asarray(y, dtype=np.float64)
        if len(Y) != len(U):
            raise ValueError(f"U has {len(U)} steps but Y has {len(Y)}.")
        w = self.washout
        if len(U) <= w:
            raise ValueError(
                f"score needs more than washout={w} steps; got {len(U)}."
            )
        if w:
            Y_hat = self.predict(U[w:], U_past=U[:w], Y_past=Y[:w])
        else:
            Y_hat = self.predict(U)
        return r2_score(Y[w:].reshape(Y_hat.shape), Y_hat, sample_weight=sample_weight)
