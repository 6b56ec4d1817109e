"""The warnings the estimators emit, to filter or to catch.

All derive from :class:`UserWarning`:

- :class:`OutputRangeWarning`: a free run left the plant's known output range
  by far (an unstable feedback loop);
- :class:`PhysicsMismatchWarning`: the physics explains the measured training
  record poorly;
- :class:`PhysicsNotUsedWarning`: the physics did not earn its place on
  held-out measurements, so the fit kept the plain ESN readout;
- :class:`IdentifiabilityWarning`: the measured data cannot determine a
  physical parameter that was to be estimated.

Examples
--------
>>> import warnings
>>> from sklearn_piesn.exceptions import PhysicsNotUsedWarning
>>> warnings.simplefilter("error", PhysicsNotUsedWarning)  # make it an error
>>> warnings.resetwarnings()
"""

__all__ = ["OutputRangeWarning", "PhysicsMismatchWarning", "PhysicsNotUsedWarning",
           "IdentifiabilityWarning"]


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
    >>> from sklearn_piesn.exceptions import PhysicsMismatchWarning
    >>> issubclass(PhysicsMismatchWarning, UserWarning)
    True
    """


class PhysicsNotUsedWarning(UserWarning):
    """The fit kept the plain ESN readout: the physics did not earn its place.

    Raised when no physics-informed candidate was at least as good as the
    plain ESN on the held-out end of the training record, or when the record
    is too short to check.

    Examples
    --------
    >>> from sklearn_piesn.exceptions import PhysicsNotUsedWarning
    >>> issubclass(PhysicsNotUsedWarning, UserWarning)
    True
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
