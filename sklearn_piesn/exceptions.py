"""The warnings and errors the estimators emit, to filter or to catch.

The warnings all derive from :class:`UserWarning`:

- :class:`OutputRangeWarning`: a free run left the plant's known output range
  by far (an unstable feedback loop);
- :class:`PhysicsMismatchWarning`: the physics explains the measured training
  record poorly;
- :class:`PhysicsNotUsedWarning`: the physics did not earn its place on
  held-out measurements, so the fit kept the plain ESN readout;
- :class:`IdentifiabilityWarning`: the measured data cannot determine a
  physical parameter that was to be estimated;
- :class:`ShortHistoryWarning`: a prediction's measured history ``U_past`` is
  shorter than ``washout``, too short for the reservoir to forget its start;
- :class:`ModelChoiceWarning`: the hybrid's selection rule chose the plain ESN
  or the physics alone over every hybrid.

The error:

- :class:`PhysicsSolveError`: the residual gave NaN or infinity, or its
  forward solve did not converge (a :class:`FloatingPointError`).

Examples
--------
>>> import warnings
>>> from sklearn_piesn.exceptions import PhysicsNotUsedWarning
>>> warnings.simplefilter("error", PhysicsNotUsedWarning)  # make it an error
>>> warnings.resetwarnings()
"""

__all__ = ["OutputRangeWarning", "PhysicsMismatchWarning", "PhysicsNotUsedWarning",
           "IdentifiabilityWarning", "ShortHistoryWarning", "ModelChoiceWarning",
           "UnstableRefitWarning", "PhysicsSolveError"]


class OutputRangeWarning(UserWarning):
    """A free run left the known range of the plant's outputs by far.

    Raised by ``predict`` when the prediction leaves the output envelope by
    more than half its span on some output (outside the envelope doubled
    about its centre).

    Examples
    --------
    >>> import warnings
    >>> from sklearn_piesn.exceptions import OutputRangeWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", OutputRangeWarning)
    """


class PhysicsMismatchWarning(UserWarning):
    """The physics explains the measured training record poorly.

    Raised by ``PhysicsInformedESNRegressor.fit`` when the (estimated)
    physics, solved forward over the training inputs, misses a measured output
    by more than 20% of its range (see ``physics_check_``).

    Examples
    --------
    Valve splits far from the plant's (0.3 instead of 0.7 and 0.6) send the
    pumped water to the wrong tanks:

    >>> import warnings
    >>> from sklearn_piesn import PhysicsInformedESNRegressor
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> from sklearn_piesn.exceptions import PhysicsMismatchWarning
    >>> from sklearn_piesn.systems import FourTank
    >>> d = make_four_tank(n_train=400, n_val=0, n_colloc=400, n_test=0)
    >>> wrong = FourTank(gamma1=0.3, gamma2=0.3).residual(d.dt)
    >>> est = PhysicsInformedESNRegressor(50, input_range=d.input_range,
    ...                                   output_range=d.output_range, residual=wrong,
    ...                                   random_state=0)
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     est = est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])
    >>> any(issubclass(w.category, PhysicsMismatchWarning) for w in caught)
    True
    >>> est.physics_check_.contradicts_data, est.physics_weight_
    (True, 0.0)
    """


class PhysicsNotUsedWarning(UserWarning):
    """The fit kept the plain ESN readout: the physics did not earn its place.

    Raised when no physics-informed candidate was at least as good as the
    plain ESN on the held-out end of the training record, or when the record
    is too short to check.

    Examples
    --------
    Van der Pol physics with twice the plant's damping stays within 20% of
    the measurements (no mismatch) but is not accurate enough to teach the
    network; made an error, the warning stops the fit:

    >>> import warnings
    >>> from sklearn_piesn import PhysicsInformedESNRegressor
    >>> from sklearn_piesn.datasets import make_van_der_pol
    >>> from sklearn_piesn.exceptions import PhysicsNotUsedWarning
    >>> from sklearn_piesn.systems import VanDerPol
    >>> d = make_van_der_pol(n_train=400, n_val=0, n_colloc=400, n_test=0, washout=20)
    >>> est = PhysicsInformedESNRegressor(50, washout=20, random_state=0,
    ...                                   residual=VanDerPol(mu=2.0).residual(d.dt))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", PhysicsNotUsedWarning)
    ...     est.fit(d.U_train, d.Y_train, u_colloc=[d.u_colloc])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sklearn_piesn.exceptions.PhysicsNotUsedWarning: The physics is not accurate enough to trust: ...
    """


class IdentifiabilityWarning(UserWarning):
    """The measured data cannot determine a physical parameter to be estimated.

    Raised by ``PhysicsInformedESNRegressor.fit`` when an estimated parameter
    lies along a flat direction of the Gauss-Newton Jacobian or its standard
    error exceeds its scale.

    Examples
    --------
    >>> from sklearn_piesn.exceptions import IdentifiabilityWarning
    >>> issubclass(IdentifiabilityWarning, UserWarning)
    True
    """


class ShortHistoryWarning(UserWarning):
    """The measured history of a prediction is shorter than ``washout``.

    Raised by ``predict``, ``predict_states`` and ``physics_residual`` (and
    :func:`sklearn_piesn.control.network_state`) when ``U_past`` has fewer
    than ``washout`` steps, and by ``predict`` and ``predict_states`` given
    no history at all (``network_state`` without one is its documented zero
    state, and quiet).  The reservoir starts from the zero state, and
    ``fit`` discards the first ``washout`` states of every sequence because
    they still remember that start; after a shorter history the free run
    starts from such a state, so the prediction depends on where the history
    was cut.  Pass at least ``washout`` steps, or fit with a smaller
    ``washout``.

    Examples
    --------
    >>> import warnings
    >>> import numpy as np
    >>> from sklearn_piesn import ESNRegressor
    >>> from sklearn_piesn.exceptions import ShortHistoryWarning
    >>> U = np.linspace(0, 1, 300)[:, None]
    >>> est = ESNRegressor(n_reservoir=20, washout=50, random_state=0).fit(U, U[:, 0])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     _ = est.predict(U[:10], U_past=U[:5], Y_past=U[:5, 0])
    >>> [str(w.message).split(":")[0] for w in caught if w.category is ShortHistoryWarning]
    ['U_past has 5 steps, fewer than washout=50']
    """


class ModelChoiceWarning(UserWarning):
    """The selection rule chose a model that is not a hybrid.

    Raised by :meth:`HybridESNRegressor.fit
    <sklearn_piesn.HybridESNRegressor.fit>` when the plain ESN or the physics
    alone won the rule on the held-out blocks of the record;
    the message names the rule and the scores, which
    :attr:`~sklearn_piesn.HybridESNRegressor.model_choice_` holds.

    Examples
    --------
    >>> import warnings
    >>> from sklearn_piesn.exceptions import ModelChoiceWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", ModelChoiceWarning)
    """


class UnstableRefitWarning(UserWarning):
    """A search's refit on all the data is not the candidate the folds scored best.

    Raised by :func:`~sklearn_piesn.model_selection.grid_search` and
    :func:`~sklearn_piesn.model_selection.optuna_search` when the refit of
    the best-scored candidate left its output envelope in a free run, so the
    search kept the next stable one (``best_*`` then name the one kept and
    ``rejected_refits_`` those passed over), or when no refit of the first
    candidates was stable, so the estimator returned is unstable.

    Examples
    --------
    >>> import warnings
    >>> from sklearn_piesn.exceptions import UnstableRefitWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", UnstableRefitWarning)
    """


class PhysicsSolveError(FloatingPointError):
    """The physics residual gave NaN or infinity, or could not be solved forward.

    Raised by ``PhysicsInformedESNRegressor.fit`` and ``predict_physics``
    when the residual is not finite on a state it is evaluated at, or when
    solving ``residual(x_next, x, u) = 0`` for ``x_next`` leaves the finite
    numbers or does not converge.  The message names the step (or the row of
    the data), the state and the input where it happened.  The usual cause
    is a state outside the residual's domain, such as a noisy level below 0
    under a square root: guard the residual (``torch.sqrt(torch.clamp(h,
    min=0))`` instead of ``torch.sqrt(h)``); ``state_range`` does not clamp
    the states the physics is evaluated on.

    Examples
    --------
    A tank ``dh/dt = u - sqrt(h)`` whose measured level dips below 0 once:

    >>> import numpy as np
    >>> import torch
    >>> from sklearn_piesn import PhysicsInformedESNRegressor
    >>> from sklearn_piesn.exceptions import PhysicsSolveError
    >>> def tank(h_next, h, u):
    ...     return h_next - h - 0.1 * (u - torch.sqrt(h))
    >>> U = np.full((100, 1), 0.5)
    >>> Y = np.full((100, 1), 0.25)
    >>> Y[60] = -0.01
    >>> est = PhysicsInformedESNRegressor(20, washout=10, residual=tank,
    ...                                   collocate_training=True)
    >>> try:
    ...     est.fit(U, Y)
    ... except PhysicsSolveError as exc:
    ...     print(str(exc).split(". ")[0])  # doctest: +NORMALIZE_WHITESPACE
    the residual returned NaN on the measured training data at row 60 of Y (1 of its
    100 rows): residual(x_next, x, u) component [0] is [nan] at x = x_next = [-0.01],
    u = [0.5]; state 0 = -0.01 is outside the residual's domain (at a typical value,
    0.25, the residual is finite)
    """
