"""PhysicsLossESNRegressor: the dissertation's PI-ESN and PI-ESN-a, trained by Algorithm 1."""

from numbers import Integral, Real

from sklearn.utils._param_validation import Interval, StrOptions

from ._arguments import extend_parameters
from ._piesn import PhysicsInformedESNRegressor

_DTYPES = ("float64", "float32")


@extend_parameters(
    PhysicsInformedESNRegressor, pretraining="ridge", loss_weighting="adaptive",
    lambda_data=1.0, lambda_physics=1.0, s_init=(1.0, 1.0), optimizer="gauss-newton",
    max_iter=10, inner_iter=50, learning_rate=1e-3, damping=1e-3, tol=1e-4,
    n_iter_no_change=2, residual_scale="auto", device="cpu", dtype="float64", verbose=False,
    callback=None)
class PhysicsLossESNRegressor(PhysicsInformedESNRegressor):
    r"""Echo state network whose readout minimises a data and a physics loss (Algorithm 1).

    The dissertation's PI-ESN (fixed weights, eq. 31) and its self-adaptive
    PI-ESN-a (eq. 37), sec. 4.5-4.6.  Starting from a readout (by default the
    plain ESN's ridge readout, as published), Algorithm 1's outer iterations
    regenerate the free run over the collocation inputs ``u_colloc`` and
    improve ``W_out`` with that run frozen, to minimise

    .. math::

        L &= \tfrac12 e^{-s_d} J_{data} + \tfrac12 e^{-s_f} J_{phy} + s_d + s_f
        && \text{(adaptive, eq. 37)}

        L &= \lambda_{data} J_{data} + \lambda_{phy} J_{phy}
        && \text{(fixed, eq. 31)}

    with ``J_data`` the mean squared error of the measured outputs on the
    training rows (eq. 22-23) and ``J_phy`` the mean squared normalised
    residual over the collocation free run (eq. 29-30).  A step is kept only
    if it lowers the loss without raising ``J_phy`` or the free run's
    deviation from the physics-solved trajectory.  The held-out end of the
    record chooses how many outer iterations to run (early stopping): a
    first run refines the start readout fitted without that stretch and
    records its error there after every iteration; the final run refines
    the whole record's start readout for as many iterations as the first
    run took to its lowest held-out error.  So the stretch judges readouts
    that were not fitted on it.

    Everything else (estimation of the physics and of unmeasured states, the
    physics check, scaling, the network, prediction and export) is
    :class:`PhysicsInformedESNRegressor`'s, whose default training (physics
    teacher forcing, no refinement) this class replaces; so are its methods
    (:meth:`~PhysicsInformedESNRegressor.fit`, ``predict``,
    :meth:`~PhysicsInformedESNRegressor.predict_states`,
    :meth:`~PhysicsInformedESNRegressor.predict_physics`, ``score``, the
    exports), documented there.  The package's
    studies (``reproduce``) report both, beside the plain ESN and the physics
    alone, in the rows "PI-ESN-a" and "PI-ESN-a, Alg. 1 (L-BFGS)".

    Parameters
    ----------
    n_reservoir, spectral_radius, leak_rate, input_scaling, feedback_scaling : number
        As in :class:`ESNRegressor` (same defaults): N_x, rho(W), alpha,
        delta_in and delta_fb.
    bias_scaling, input_connectivity, reservoir_connectivity, ridge : float
        As in :class:`ESNRegressor`: delta_b, the densities of ``W_in`` and
        ``W``, and gamma, which also weighs the ridge prior of the refinement.
    feedback_noise, washout, readout_input, fit_intercept, scaling : object
        As in :class:`ESNRegressor`.
    input_range, output_range, random_state : object
        As in :class:`ESNRegressor`.
    residual, observed_states, state_range, estimate_parameters : object
        As in :class:`PhysicsInformedESNRegressor`.
    validation_fraction : float in [0, 0.5), default=0.2
        The held-out end of the last training sequence that chooses the
        number of outer iterations (no check when it is too short).  With
        ``pretraining="physics"`` it also decides, as in
        :class:`PhysicsInformedESNRegressor`, whether the physics-trained
        readout is the start.
    collocate_training : bool, default=False
        As in :class:`PhysicsInformedESNRegressor`: the physics also acts on
        the training inputs.
    pretraining : {"ridge", "physics"}, default="ridge"
        The readout Algorithm 1 starts from: the plain ESN's ridge readout
        (as published), or the readout of the physics teacher forcing.  With
        "physics", a readout the held-out check does not confirm is not
        refined: the fit keeps the plain ESN readout, and warns that
        Algorithm 1 did not run.
    loss_weighting : {"adaptive", "fixed"}, default="adaptive"
        Self-adaptive weights ``s_d, s_f`` (PI-ESN-a, eq. 37) or fixed
        weights ``lambda_data, lambda_phy`` (PI-ESN, eq. 31).
    lambda_data, lambda_physics : float, default=1.0
        The weights lambda_data and lambda_phy of the fixed weighting.
        ``lambda_physics=0`` gives the plain ESN; ``lambda_data`` must be
        positive (the readout is a model of the data).
    s_init : tuple of two floats, default=(1.0, 1.0)
        Initial ``(s_d, s_f)`` of the adaptive weights (sec. 5.1.2.3), trained
        by the gradient optimizers ("adam", "lbfgs").  The Gauss-Newton step
        keeps them at their closed-form optimum, so it does not read them.
    optimizer : {"gauss-newton", "lbfgs", "adam"}, default="gauss-newton"
        Refinement step: a Levenberg-Marquardt step exploiting the
        least-squares form of both losses (reads ``damping``), or the
        dissertation's L-BFGS / Adam (read ``learning_rate``, ``inner_iter``,
        ``s_init``).
    max_iter : int, default=10
        Outer iterations of Algorithm 1 (0 skips it).
    inner_iter : int, default=50
        Optimizer steps per outer iteration for "adam" and "lbfgs".
    learning_rate : float, default=1e-3
        Learning rate of "adam" and initial step of "lbfgs" (use 1.0).
    damping : float, default=1e-3
        Initial relative Levenberg-Marquardt damping of "gauss-newton".
    tol : float, default=1e-4
        Stop when an accepted step lowers the loss by less than
        ``tol * max(1, |loss|)``.
    n_iter_no_change : int, default=2
        Stop after this many consecutive rejected outer iterations.
    residual_scale : "auto", array-like of shape (k,) or None, default="auto"
        Divides each residual component before it enters ``J_phy``.  "auto"
        uses the state ranges when ``k == n_states`` (the residual then lives
        in the same normalised units as the data loss) and otherwise the RMS of
        each component on the start readout's free run.  ``None`` keeps
        physical units (the dissertation's ESP setting, which fails to balance).
    device : str or torch.device, default="cpu"
        Where the residual and its derivatives are evaluated.
    dtype : {"float64", "float32"}, default="float64"
        Precision of the refinement's physics computations.
    verbose : bool, default=False
        Print one line per outer iteration.
    callback : callable or None, default=None
        Called as ``callback(history)`` with the refinement history after its
        first row and every iteration; return True to stop.

    Attributes
    ----------
    W_out_, W_out_ridge_, physics_weight_, residual_ : object
        As in :class:`PhysicsInformedESNRegressor` (``W_out_``: the refined
        readout; ``physics_weight_``: the weight of the physics rows in the
        start readout, 0 when it is the ridge readout).
    s_d_, s_f_ : float
        Final adaptive weights (``loss_weighting="adaptive"``).
    residual_scale_ : ndarray of shape (k,)
        The residual normalisation used.
    n_iter_ : int
        Outer iterations run, plus one for the starting readout.
    history_ : dict of ndarray
        One entry per outer iteration of the final run, as described in
        :class:`PhysicsInformedESNRegressor`.
    held_out_errors_ : ndarray
        The held-out error after each iteration of the run that chose the
        number of iterations (its minimum sets ``n_iter_ - 1``); empty
        without a held-out stretch.
    n_states_, observed_states_, reconstructed_states_, physics_params_ : object
        As in :class:`PhysicsInformedESNRegressor`, and so are the other
        fitted attributes.

    See Also
    --------
    PhysicsInformedESNRegressor : The package's default physics-informed
        training, which this class shares everything else with.
    HybridESNRegressor : The physics as the backbone, a network for what it
        misses.

    References
    ----------
    .. [1] Mochiutti, "Physics-Informed Echo State Networks for Modeling
       Controllable Dynamical Systems", UFSC, 2023, Algorithm 1.
    .. [2] Xiang et al., "Self-adaptive loss balanced physics-informed neural
       networks", Neurocomputing 2022.

    Examples
    --------
    The forced Van der Pol oscillator, trained by Algorithm 1 from the ridge
    readout with the self-adaptive weights of PI-ESN-a; ``history_`` holds
    the starting readout and every outer iteration:

    >>> from sklearn_piesn import PhysicsLossESNRegressor
    >>> from sklearn_piesn.datasets import make_van_der_pol
    >>> d = make_van_der_pol(n_train=400, n_val=0, n_colloc=400, n_test=100, washout=20)
    >>> est = PhysicsLossESNRegressor(
    ...     40, washout=20, input_range=d.input_range, output_range=d.output_range,
    ...     residual=d.plant.residual(d.dt), max_iter=3, random_state=0)
    >>> est = est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    >>> 1 <= est.n_iter_ <= 4, len(est.history_["loss"]) == est.n_iter_
    (True, True)
    """

    _parameter_constraints = {
        **PhysicsInformedESNRegressor._parameter_constraints,
        "pretraining": [StrOptions({"physics", "ridge"})],
        "loss_weighting": [StrOptions({"adaptive", "fixed"})],
        "lambda_data": [Interval(Real, 0, None, closed="neither")],
        "lambda_physics": [Interval(Real, 0, None, closed="left")],
        "s_init": [tuple, list],
        "optimizer": [StrOptions({"gauss-newton", "lbfgs", "adam"})],
        "max_iter": [Interval(Integral, 0, None, closed="left")],
        "inner_iter": [Interval(Integral, 1, None, closed="left")],
        "learning_rate": [Interval(Real, 0, None, closed="neither")],
        "damping": [Interval(Real, 0, None, closed="neither")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "n_iter_no_change": [Interval(Integral, 1, None, closed="left")],
        "residual_scale": [StrOptions({"auto"}), "array-like", None],
        "device": "no_validation",
        "dtype": [StrOptions(set(_DTYPES))],
        "verbose": ["verbose"],
        "callback": [callable, None],
    }
