"""Plant base class: one right-hand side, from which simulation and physics follow.

A plant is defined by its right-hand side ``f(y, u)`` (dy/dt for a constant
input over the step) and its metadata (names, units, bounds). The base class
derives from that single definition

- :meth:`Plant.step`, one explicit Euler or RK4 step;
- :meth:`Plant.simulate`, a trajectory for a piecewise-constant input
  (explicit Euler, RK4, or a scipy integrator);
- :meth:`Plant.residual`, the one-step physics residual used by the PI-ESN
  loss (:class:`StepResidual`, or a :class:`PlantResidual` whose physical
  parameters are trainable).

so that the physics a network is trained with is exactly the physics that
produced its data.
"""

import numbers

import numpy as np
from scipy.integrate import solve_ivp
from sklearn.base import BaseEstimator

from ._residual import SCHEMES, StepResidual, _check_dt, checked_derivative

__all__ = ["Plant", "ODEPlant", "StepResidual", "SCHEMES", "SIMULATION_METHODS"]

#: Explicit fixed-step schemes run by :meth:`Plant.simulate` itself.
_FIXED_STEP = ("euler", "rk4")
#: Adaptive integrators delegated to :func:`scipy.integrate.solve_ivp`.
_SCIPY_METHODS = ("Radau", "BDF", "LSODA", "RK45", "DOP853", "RK23")
#: Every ``method`` accepted by :meth:`Plant.simulate`.
SIMULATION_METHODS = _FIXED_STEP + _SCIPY_METHODS

# A trajectory this many state-bound spans away from the bounds is treated as
# divergent: far beyond any physical range, but well before overflow.
_DIVERGENCE_SPANS = 1e3


class Plant(BaseEstimator):
    r"""Base class of a controllable plant :math:`\dot y = f(y, u)`.

    A subclass writes only :meth:`rhs` and its metadata (the class
    attributes below and, if the bounds depend on parameters, the
    ``state_bounds``/``input_bounds`` properties), and :meth:`project` if
    the plant has a hard limit (a level that cannot go below 0): every
    forward solve of the physics then steps with :meth:`advance`. Constructor arguments are
    the plant's parameters, stored verbatim under their own names and never
    used as metadata names, so :class:`sklearn.base.BaseEstimator` provides
    ``get_params``, ``set_params``, ``repr`` (the parameters that differ from
    their defaults) and :func:`sklearn.base.clone`, and the plant pickles.

    Attributes
    ----------
    state_names, state_units : tuple of str
        Names and units of the states (the measured outputs ``y``).
    input_names, input_units : tuple of str
        Names and units of the inputs ``u``.
    n_states, n_inputs : int
        Number of states and inputs.
    state_bounds, input_bounds : ndarray of shape (2, n)
        Physically sensible ranges of the states and inputs, row 0 the lows
        and row 1 the highs (the estimators' ``(lo, hi)`` convention:
        ``lo, hi = plant.input_bounds`` and ``input_range=plant.input_bounds``
        work directly): the range the plant visits under its data set's
        excitation. Used to scale integrator tolerances and to detect
        divergence, and useful to scale a physics residual.
    default_dt : float
        Sampling time of the dissertation's data set, in seconds.
    default_method : str
        Integrator used by :meth:`simulate` when ``method`` is None.

    See Also
    --------
    ODEPlant : A plant from a bare right-hand-side function.
    StepResidual : The one-step physics residual.

    Notes
    -----
    Any scalar real parameter can be made trainable
    (``plant.residual(dt, estimate=("damping",))``, a
    :class:`PlantResidual`): :meth:`rhs` is then evaluated with that
    attribute set to a 0-d torch tensor. Write it with arithmetic and
    ``namespace`` functions on the parameters (``self.g ** 0.5``, not
    ``np.sqrt(self.g)`` or ``float(self.g)``), as the built-in plants do.

    Time convention (discrete time, step ``dt``): ``Y[n]`` is the state at
    ``t = n dt`` and ``U[n]`` is held constant over ``[n dt, (n+1) dt)``, so
    ``Y[n+1]`` is produced from ``Y[n]`` and ``U[n]``; with explicit Euler
    ``Y[n+1] = Y[n] + dt f(Y[n], U[n])``.

    Examples
    --------
    A user's plant as a subclass, here a forced damped pendulum:

    >>> import numpy as np
    >>> from sklearn_piesn.systems import Plant, namespace
    >>> class Pendulum(Plant):
    ...     state_names, state_units = ("theta", "omega"), ("rad", "rad/s")
    ...     input_names, input_units = ("torque",), ("N m",)
    ...     state_bounds = np.array([[-np.pi, -10.0], [np.pi, 10.0]])  # lows, highs
    ...     input_bounds = np.array([[-1.0], [1.0]])
    ...     default_dt = 0.01
    ...     def __init__(self, damping=0.1):
    ...         self.damping = damping
    ...     def rhs(self, y, u):
    ...         xp = namespace(y, u)
    ...         theta, omega = y[..., 0], y[..., 1]
    ...         return xp.stack([omega, -xp.sin(theta) - self.damping * omega + u[..., 0]])
    >>> plant = Pendulum(damping=0.2)
    >>> plant
    Pendulum(damping=0.2)
    >>> Y = plant.simulate(np.zeros((100, 1)), y0=[0.5, 0.0], method="rk4")
    >>> Y.shape
    (100, 2)
    >>> r = plant.residual(dt=0.01, scheme="rk4")
    >>> float(np.abs(r(Y[1:], Y[:-1], np.zeros((99, 1)))).max()) < 1e-12
    True
    """

    state_names = ()
    state_units = ()
    input_names = ()
    input_units = ()
    state_bounds = np.empty((2, 0))
    input_bounds = np.empty((2, 0))
    default_dt = None
    default_method = "euler"

    # ---------------------------------------------------------------- metadata
    @property
    def n_states(self):
        """Number of states, ``len(state_names)``.

        Examples
        --------
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump, FourTank, VanDerPol
        >>> [plant.n_states for plant in (VanDerPol(), FourTank(), ElectricSubmersiblePump())]
        [2, 4, 3]
        """
        return len(self.state_names)

    @property
    def n_inputs(self):
        """Number of inputs, ``len(input_names)``: the columns of ``U``.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.systems import FourTank
        >>> plant = FourTank()
        >>> U = np.full((5, plant.n_inputs), 3.0)  # both pumps at 3 V
        >>> plant.simulate(U, y0=[2, 2, 2, 2]).shape
        (5, 4)
        """
        return len(self.input_names)

    # --------------------------------------------------------------- equations
    def rhs(self, y, u):
        r"""Right-hand side :math:`\dot y = f(y, u)` of the plant's equations.

        A subclass writes it once, with operations valid on numpy arrays and
        torch tensors alike (:func:`~sklearn_piesn.systems.namespace`);
        simulation and the physics residual both call it.

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., n_states)
            States, in the units of :attr:`state_units`.
        u : ndarray or torch.Tensor of shape (..., n_inputs)
            Inputs, in the units of :attr:`input_units`.

        Returns
        -------
        dydt : same type as the inputs, shape (..., n_states)
            The time derivative of each state, per second. Numpy in, numpy
            out; torch in, torch out (same dtype and device, differentiable).
            Leading dimensions broadcast.

        Examples
        --------
        The Van der Pol oscillator at rest under a unit input,
        :math:`f((0, 0), 1) = (0, 1)`:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> VanDerPol().rhs(np.zeros(2), np.ones(1))
        array([0., 1.])
        """
        raise NotImplementedError(f"{type(self).__name__} must implement rhs(y, u).")

    def step(self, y, u, dt, scheme="euler"):
        r"""One explicit step of length ``dt`` with ``u`` held constant.

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., n_states)
            State at the start of the step.
        u : ndarray or torch.Tensor of shape (..., n_inputs)
            Input, held over the step.
        dt : float
            Step length, s.
        scheme : {"euler", "rk4"}, default="euler"
            ``"euler"``: :math:`y + \Delta t f(y, u)`; ``"rk4"``: the
            classical fourth-order Runge-Kutta step.

        Returns
        -------
        y_next : same type and shape as ``y``
            The state after ``dt``, as the scheme approximates it.

        Examples
        --------
        An Euler step of the unforced Van der Pol oscillator from (2, 0),
        :math:`(2, 0) + 0.1\, f((2, 0), 0) = (2, 0) + 0.1\, (0, -2)`:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> VanDerPol().step(np.array([2.0, 0.0]), np.zeros(1), dt=0.1)
        array([ 2. , -0.2])
        """
        f = self.rhs
        if scheme == "euler":
            return y + dt * checked_derivative(self, f(y, u))
        if scheme == "rk4":
            k1 = checked_derivative(self, f(y, u))
            k2 = f(y + (0.5 * dt) * k1, u)
            k3 = f(y + (0.5 * dt) * k2, u)
            k4 = f(y + dt * k3, u)
            return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        raise ValueError(f"step() supports the explicit schemes {_FIXED_STEP}, got {scheme!r}.")

    def advance(self, y, u, dt, scheme="euler"):
        r"""One step of the plant as the simulator takes it: :meth:`step`, then :meth:`project`.

        :math:`y_{n+1} = \mathrm{project}(\mathrm{step}(y_n, u_n))`.  Every
        forward solve of the physics takes its steps with it: :meth:`simulate`
        with a fixed-step method, the physics alone and the physics step of
        the hybrid models, the physics-solved trajectories of the PI-ESN, and
        the torch and CasADi exports.  So the physics alone reproduces its own
        simulator's data exactly, also where a tank runs empty.  The
        residual (:meth:`residual`) stays the unprojected equation
        ``y_next - step(y, u)``: the physics loss and the parameter
        estimation differentiate it, and a clipped step's derivative is 0.

        Parameters
        ----------
        y : ndarray, torch.Tensor or CasADi object array of shape (..., n_states)
            State at the start of the step.
        u : same type, shape (..., n_inputs)
            Input, held over the step.
        dt : float
            Step length, s.
        scheme : {"euler", "rk4"}, default="euler"
            As in :meth:`step`.

        Returns
        -------
        y_next : same type and shape as ``y``
            The state after ``dt``, within the plant's domain.

        Examples
        --------
        A four-tank whose pumps are off: Euler at ``dt = 5`` s would take the
        nearly empty tanks below 0, and the plant's projection stops them at 0:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import FourTank
        >>> plant = FourTank()
        >>> y = np.array([0.05, 0.05, 0.05, 0.05])
        >>> bool((plant.step(y, np.zeros(2), 5.0) < 0).any())
        True
        >>> plant.advance(y, np.zeros(2), 5.0).min()
        np.float64(0.0)
        """
        return self.project(self.step(y, u, dt, scheme))

    def project(self, y):
        """Map a state just stepped back into the plant's domain.

        Applied by :meth:`advance` after every fixed step and by
        :meth:`simulate` after every integrator segment. The default is the
        identity; a plant with a hard physical limit (tank levels cannot be
        negative) overrides it and documents it, written like :meth:`rhs`
        with :func:`~sklearn_piesn.systems.namespace`, so that it holds on
        numpy arrays, torch tensors and CasADi symbols alike (the exports
        step the plant on them).

        Parameters
        ----------
        y : ndarray, torch.Tensor or CasADi object array of shape (..., n_states)
            States just stepped.

        Returns
        -------
        y : same type and shape as ``y``
            The states within the plant's domain; here ``y`` itself.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> VanDerPol().project(np.array([-2.5, 1.0]))  # no hard limit
        array([-2.5,  1. ])
        """
        return y

    def residual(self, dt, scheme="euler", estimate=None, bounds=None):
        """Return the one-step physics residual of this plant.

        Parameters
        ----------
        dt : float
            Sampling time, > 0.
        scheme : {"euler", "trapezoidal", "rk4"}, default="euler"
        estimate : str or sequence of str, default=None
            Parameters to make trainable (names of scalar real constructor
            arguments, e.g. ``("a1", "a2")``); None or empty: none.
        bounds : dict of str to (float, float), default=None
            Ranges of estimated parameters; without bounds an estimated
            parameter must be positive and stays positive.

        Returns
        -------
        StepResidual or PlantResidual
            A :class:`StepResidual` (numpy and torch; torch is not imported)
            when nothing is estimated, otherwise a :class:`PlantResidual`, a
            ``torch.nn.Module`` with the same ``forward(y_next, y, u)``.

        Examples
        --------
        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().residual(1.0)
        StepResidual(FourTank(), dt=1.0, scheme='euler')
        >>> r = FourTank().residual(1.0, estimate=("gamma1",), bounds={"gamma1": (0.0, 1.0)})
        >>> type(r).__name__, r.parameter_values()
        ('PlantResidual', {'gamma1': 0.7})
        """
        names = () if estimate is None else (estimate,) if isinstance(estimate, str) else tuple(estimate)
        if not names:
            if bounds:
                raise ValueError(f"bounds {bounds!r} given but estimate names no parameter to estimate.")
            return StepResidual(self, dt, scheme)
        from ._trainable import PlantResidual  # imports torch, only when needed

        return PlantResidual(self, dt, scheme, estimate=names, bounds=bounds)

    # -------------------------------------------------------------- simulation
    def _check_U_y0(self, U, y0):
        U = np.asarray(U, dtype=float)
        if U.ndim == 1 and self.n_inputs == 1:
            U = U.reshape(-1, 1)
        if U.ndim != 2 or U.shape[1] != self.n_inputs:
            raise ValueError(
                f"U must be a 2-D array of shape (n_steps, {self.n_inputs}) "
                f"(inputs {self.input_names}), got shape {U.shape}."
            )
        if U.shape[0] < 1:
            raise ValueError("U must have at least one row (one time step).")
        if not np.all(np.isfinite(U)):
            bad = int(np.argmax(~np.all(np.isfinite(U), axis=1)))
            raise ValueError(f"U must be finite; row {bad} is {U[bad]}.")
        y0 = np.asarray(y0, dtype=float)
        if y0.size != self.n_states or y0.ndim > 2:
            raise ValueError(
                f"y0 must have {self.n_states} entries (states {self.state_names}), got shape {y0.shape}."
            )
        y0 = y0.reshape(self.n_states)
        if not np.all(np.isfinite(y0)):
            raise ValueError(f"y0 must be finite, got {y0}.")
        return U, y0

    def _checked_bounds(self, name):
        """``state_bounds`` or ``input_bounds`` as a float (2, n) array, checked."""
        n = self.n_states if name == "state_bounds" else self.n_inputs
        bounds = np.asarray(getattr(self, name), dtype=float)
        if bounds.shape != (2, n) or np.any(bounds[0] > bounds[1]):
            raise ValueError(
                f"{type(self).__name__}.{name} must be an array of shape (2, {n}), row 0 the lows and "
                f"row 1 the highs (low <= high), got {bounds.tolist()!r}."
            )
        return bounds

    def _state_scale(self, y0):
        """Per-state magnitude, for absolute tolerances and divergence checks."""
        scale = np.max(np.abs(self._checked_bounds("state_bounds")), axis=0)
        fallback = np.maximum(np.abs(y0), 1.0)
        return np.where(np.isfinite(scale) & (scale > 0), scale, fallback)

    def _check_trajectory(self, Y, method, dt):
        finite = np.all(np.isfinite(Y), axis=1)
        lo, hi = self._checked_bounds("state_bounds")
        span = np.where(np.isfinite(lo) & np.isfinite(hi), hi - lo, np.inf)
        span = np.where(span > 0, span, np.inf)
        with np.errstate(invalid="ignore"):
            far = (Y < lo - _DIVERGENCE_SPANS * span) | (Y > hi + _DIVERGENCE_SPANS * span)
        bad = ~finite | far.any(axis=1)
        if bad.any():
            n = int(np.argmax(bad))
            what = "non-finite" if not finite[n] else "diverged far outside state_bounds"
            raise RuntimeError(
                f"{type(self).__name__}.simulate(method={method!r}, dt={dt}) left the valid domain at step {n}: "
                f"the state is {what} (Y[{n}] = {Y[n]}, previous {Y[n - 1] if n else None}). "
                "Use a smaller dt, an accurate integrator (method='LSODA' or 'Radau'), "
                "or an initial state and inputs within state_bounds/input_bounds."
            )

    def simulate(self, U, y0, dt=None, method=None, *, rtol=1e-9, atol=None):
        r"""Simulate the plant for a piecewise-constant input sequence.

        Parameters
        ----------
        U : array-like of shape (n_steps, n_inputs)
            Inputs; ``U[n]`` is held over ``[n dt, (n+1) dt)``. A 1-D array
            is accepted when the plant has one input. The last row has no
            effect on ``Y`` (it would produce ``Y[n_steps]``).
        y0 : array-like of shape (n_states,)
            Initial state ``Y[0]``.
        dt : float, default=None
            Sampling time in seconds; None uses :attr:`default_dt`.
        method : str, default=None
            ``"euler"`` (explicit Euler), ``"rk4"`` (classical Runge-Kutta,
            one step per sample), or a :func:`scipy.integrate.solve_ivp`
            method (``"Radau"``, ``"BDF"``, ``"LSODA"``, ``"RK45"``,
            ``"DOP853"``, ``"RK23"``), which integrates each constant-input
            segment in one adaptive solve and reports the sampling grid. None
            uses :attr:`default_method`.
        rtol : float, default=1e-9
            Relative tolerance of the scipy integrators.
        atol : float or array-like of shape (n_states,), default=None
            Absolute tolerance of the scipy integrators; None uses ``rtol``
            times each state's magnitude (from :attr:`state_bounds`), because
            the states of a plant can differ by orders of magnitude.

        Returns
        -------
        Y : ndarray of shape (n_steps, n_states)
            ``Y[0] = y0`` and ``Y[n+1]`` is the state after applying ``U[n]``.

        Raises
        ------
        ValueError
            Malformed or non-finite ``U``, ``y0``, ``dt``, unknown ``method``.
        RuntimeError
            The trajectory becomes non-finite or diverges, or the integrator
            fails; the message names the step.

        Examples
        --------
        Explicit Euler, :math:`Y_{n+1} = Y_n + \Delta t\, f(Y_n, U_n)`, has
        a global error of order :math:`\Delta t`; halving ``dt`` about halves
        its distance to an accurate solution:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> plant = VanDerPol()
        >>> def euler_error(dt):
        ...     U = np.ones((round(2.0 / dt) + 1, 1))
        ...     Y = plant.simulate(U, y0=[2.0, 0.0], dt=dt, method="euler")
        ...     Y_ref = plant.simulate(U, y0=[2.0, 0.0], dt=dt, method="LSODA")
        ...     return np.abs(Y - Y_ref).max()
        >>> round(float(euler_error(0.02) / euler_error(0.01)), 1)
        2.0
        """
        U, y0 = self._check_U_y0(U, y0)
        self._checked_bounds("state_bounds")  # a malformed declaration fails before the run
        dt = _check_dt(self.default_dt if dt is None else dt)
        method = self.default_method if method is None else method
        if method not in SIMULATION_METHODS:
            raise ValueError(f"method must be one of {SIMULATION_METHODS}, got {method!r}.")
        n_steps = U.shape[0]
        Y = np.empty((n_steps, self.n_states))
        Y[0] = y0
        with np.errstate(all="ignore"):
            if method in _FIXED_STEP:
                self._simulate_fixed(U, Y, dt, method)
            else:
                self._simulate_scipy(U, Y, dt, method, rtol, atol)
        self._check_trajectory(Y, method, dt)
        return Y

    def _simulate_fixed(self, U, Y, dt, method):
        y = Y[0]
        for n in range(U.shape[0] - 1):
            y = self.advance(y, U[n], dt, method)
            Y[n + 1] = y
            if not np.isfinite(y).all():
                Y[n + 2 :] = np.nan  # let _check_trajectory report step n + 1
                return

    def _simulate_scipy(self, U, Y, dt, method, rtol, atol):
        n_steps = U.shape[0]
        if n_steps < 2:
            return
        atol = rtol * self._state_scale(Y[0]) if atol is None else np.broadcast_to(np.asarray(atol, float), (self.n_states,))
        # rows where the input changes start a new constant-input segment;
        # U[n_steps - 1] never acts, so segments end at n_steps - 1
        changes = np.flatnonzero(np.any(U[1 : n_steps - 1] != U[: n_steps - 2], axis=1)) + 1
        starts = np.concatenate(([0], changes))
        ends = np.concatenate((changes, [n_steps - 1]))
        for a, b in zip(starts, ends):
            u = U[a]
            m = b - a
            t_eval = dt * np.arange(1, m + 1)
            sol = solve_ivp(
                _ScipyRHS(self, u),
                (0.0, m * dt),  # the plant is autonomous in t, so each segment starts at 0
                Y[a],
                method=method,
                t_eval=t_eval,
                rtol=rtol,
                atol=atol,
                vectorized=True,
            )
            if sol.status != 0 or sol.y.shape[1] != m:
                raise RuntimeError(
                    f"{type(self).__name__}.simulate(method={method!r}) failed in the segment of steps {a}..{b} "
                    f"(input {u}): {sol.message}. Try another method, a looser rtol, or inputs within input_bounds."
                )
            Y[a + 1 : b + 1] = self.project(sol.y.T)
            if not np.isfinite(Y[b]).all():
                Y[b + 1 :] = np.nan
                return



class _ScipyRHS:
    """solve_ivp's ``fun(t, y)`` for a constant input (vectorized over columns)."""

    __slots__ = ("plant", "u")

    def __init__(self, plant, u):
        self.plant = plant
        self.u = u

    def __call__(self, t, y):
        if y.ndim == 1:
            return checked_derivative(self.plant, self.plant.rhs(y, self.u))
        return checked_derivative(self.plant, self.plant.rhs(y.T, self.u)).T


class ODEPlant(Plant):
    r"""A plant from a user's right-hand-side function.

    Parameters
    ----------
    func : callable
        ``func(y, u) -> dy/dt`` with ``y`` of shape (..., n_states) and ``u``
        of shape (..., n_inputs), written with operations valid on numpy
        arrays and torch tensors (:func:`sklearn_piesn.systems.namespace`
        gives ``stack``, ``sqrt``, ``exp`` and friends for both). It must be a
        module-level function (not a lambda or closure) for the plant, and
        the estimators holding its residual, to be picklable.
    states : int or sequence of str
        The state names, or their number (names ``"y0", "y1", ...``).
    inputs : int or sequence of str
        The input names, or their number (names ``"u0", ...``).
    units : dict of str to str, default=None
        Unit of each named state or input; missing names get ``"-"``.
    bounds : dict of str to (float, float), default=None
        Sensible ``(low, high)`` of each named state or input; missing names
        are unbounded, ``(-inf, inf)``.
    default_dt : float, default=None
        Sampling time used by :meth:`simulate` when ``dt`` is None.
    default_method : str, default="euler"
        Integrator used by :meth:`simulate` when ``method`` is None.

    Attributes
    ----------
    state_names, input_names : tuple of str
        Resolved from ``states`` and ``inputs``.
    state_units, input_units : tuple of str
        Resolved from ``units``.
    state_bounds, input_bounds : ndarray of shape (2, n)
        Resolved from ``bounds``: row 0 the lows, row 1 the highs.

    Notes
    -----
    The constructor arguments are stored unchanged (scikit-learn's
    convention); the metadata a :class:`Plant` exposes are derived from them
    on access under other names, so that ``get_params`` returns exactly what
    was given and :func:`sklearn.base.clone` rebuilds the same plant. Invalid
    metadata raise a ``ValueError`` naming the argument when first used.
    Units and bounds are keyed by name, so state and input names must then be
    distinct.

    Examples
    --------
    The forced Van der Pol oscillator (dissertation eq. 40) as a bare
    function (in a module; shown here at the prompt):

    >>> import numpy as np
    >>> from sklearn_piesn.systems import ODEPlant, VanDerPol, namespace
    >>> def vdp(y, u):
    ...     xp = namespace(y, u)
    ...     h1, h2 = y[..., 0], y[..., 1]
    ...     return xp.stack([h2, (1 - h1**2) * h2 - h1 + u[..., 0]])
    >>> plant = ODEPlant(vdp, states=("h1", "h2"), inputs=("u",),
    ...                  bounds={"h1": (-3.0, 3.0), "u": (0.0, 2.0)})
    >>> plant.state_names, plant.n_inputs
    (('h1', 'h2'), 1)
    >>> plant.input_bounds
    array([[0.],
           [2.]])
    >>> U = np.full((200, 1), 0.5)
    >>> Y = plant.simulate(U, y0=[2.0, 2.0], dt=0.03)
    >>> bool(np.allclose(Y, VanDerPol().simulate(U, y0=[2.0, 2.0], dt=0.03)))
    True
    >>> r = plant.residual(dt=0.03)  # explicit Euler, eq. 29
    >>> float(np.abs(r(Y[1:], Y[:-1], U[:-1])).max()) < 1e-12
    True
    """

    def __init__(self, func, states, inputs, *, units=None, bounds=None, default_dt=None, default_method="euler"):
        self.func = func
        self.states = states
        self.inputs = inputs
        self.units = units
        self.bounds = bounds
        self.default_dt = default_dt
        self.default_method = default_method

    def rhs(self, y, u):
        r"""The user's right-hand side, :math:`\dot y = f(y, u)` = ``func(y, u)``.

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., n_states)
            ``func``'s first argument: the states, ordered as
            :attr:`state_names`.
        u : ndarray or torch.Tensor of shape (..., n_inputs)
            ``func``'s second argument, the inputs (:attr:`input_names`).

        Returns
        -------
        dydt : same type as the inputs, shape (..., n_states)
            What ``func`` returns, unchanged.

        Examples
        --------
        A tank draining through an orifice, :math:`\dot h = q - \sqrt{h}`:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import ODEPlant
        >>> def tank(y, u):
        ...     return u - y**0.5
        >>> ODEPlant(tank, states=["h"], inputs=["q"]).rhs(np.array([4.0]), np.array([1.0]))
        array([-1.])
        """
        return self.func(y, u)

    @property
    def state_names(self):
        """Names of the states: ``states``, or ``("y0", "y1", ...)`` for a count.

        Examples
        --------
        >>> from sklearn_piesn.systems import ODEPlant, VanDerPol
        >>> ODEPlant(VanDerPol().rhs, states=2, inputs=1).state_names
        ('y0', 'y1')
        """
        return _signal_names(self.states, "y", "states")

    @property
    def input_names(self):
        """Names of the inputs: ``inputs`` (one name may be a bare string), or ``("u0", ...)``.

        Examples
        --------
        >>> from sklearn_piesn.systems import ODEPlant, VanDerPol
        >>> plant = ODEPlant(VanDerPol().rhs, states=("h1", "h2"), inputs="u")
        >>> plant.input_names, plant.n_inputs
        (('u',), 1)
        """
        return _signal_names(self.inputs, "u", "inputs")

    @property
    def state_units(self):
        r"""Unit of each state, from ``units``; ``"-"`` for a state it does not name.

        Examples
        --------
        A point mass pushed by a force, :math:`\dot x = v`, :math:`\dot v = F`
        (unit mass):

        >>> from sklearn_piesn.systems import ODEPlant, namespace
        >>> def mass(y, u):
        ...     return namespace(y, u).stack([y[..., 1], u[..., 0]])
        >>> ODEPlant(mass, ("x", "v"), ("F",), units={"x": "m", "F": "N"}).state_units
        ('m', '-')
        """
        return self._units_of(self.state_names)

    @property
    def input_units(self):
        """Unit of each input, from ``units``; ``"-"`` for an input it does not name.

        Examples
        --------
        The four-tank equations wrapped, the unit of only ``V1`` given:

        >>> from sklearn_piesn.systems import FourTank, ODEPlant
        >>> plant = ODEPlant(FourTank().rhs, states=4, inputs=("V1", "V2"), units={"V1": "V"})
        >>> dict(zip(plant.input_names, plant.input_units))
        {'V1': 'V', 'V2': '-'}
        """
        return self._units_of(self.input_names)

    @property
    def state_bounds(self):
        """``(low, high)`` of each state from ``bounds`` as columns; ``(-inf, inf)`` if not named.

        Examples
        --------
        >>> from sklearn_piesn.systems import ODEPlant, VanDerPol
        >>> ODEPlant(VanDerPol().rhs, ("h1", "h2"), ("u",), bounds={"h1": (-3, 3)}).state_bounds
        array([[ -3., -inf],
               [  3.,  inf]])
        """
        return self._bounds_of(self.state_names)

    @property
    def input_bounds(self):
        """``(low, high)`` of each input from ``bounds`` as columns; ``(-inf, inf)`` if not named.

        Examples
        --------
        The inputs' lows and highs, unpacked as the estimators' ``input_range``:

        >>> from sklearn_piesn.systems import ODEPlant, VanDerPol
        >>> lo, hi = ODEPlant(VanDerPol().rhs, 2, 1, bounds={"u0": (0, 2)}).input_bounds
        >>> float(lo[0]), float(hi[0])
        (0.0, 2.0)
        """
        return self._bounds_of(self.input_names)

    def _by_name(self, mapping, name):
        """Check a dict keyed by state and input names; None is empty."""
        if mapping is None:
            return {}
        if not hasattr(mapping, "keys"):
            raise ValueError(f"{name} must be a dict keyed by state or input names, got {mapping!r}.")
        known = self.state_names + self.input_names
        if len(set(known)) < len(known):
            raise ValueError(
                f"{name} is keyed by name, so states and inputs need distinct names; got "
                f"states {self.state_names} and inputs {self.input_names}."
            )
        unknown = [key for key in mapping if key not in known]
        if unknown:
            raise ValueError(f"{name} has unknown names {unknown}; the states and inputs are {known}.")
        return mapping

    def _units_of(self, names):
        units = self._by_name(self.units, "units")
        return tuple(str(units.get(name, "-")) for name in names)

    def _bounds_of(self, names):
        bounds = self._by_name(self.bounds, "bounds")
        out = np.tile([[-np.inf], [np.inf]], (1, len(names)))
        for j, name in enumerate(names):
            if name in bounds:
                try:
                    lo, hi = (float(v) for v in bounds[name])
                except (TypeError, ValueError):
                    raise ValueError(f"bounds[{name!r}] must be a pair (low, high), got {bounds[name]!r}.") from None
                if not lo <= hi:
                    raise ValueError(f"bounds[{name!r}] must have low <= high, got {bounds[name]!r}.")
                out[:, j] = lo, hi
        return out


def _signal_names(spec, prefix, name):
    """Names from a count or a sequence of names (ODEPlant's states, inputs)."""
    if isinstance(spec, numbers.Integral) and not isinstance(spec, bool):
        if spec < 0:
            raise ValueError(f"{name} must be a non-negative count or a sequence of names, got {spec!r}.")
        return tuple(f"{prefix}{i}" for i in range(int(spec)))
    names = (spec,) if isinstance(spec, str) else spec
    try:
        names = tuple(names)
    except TypeError:
        raise ValueError(f"{name} must be a count or a sequence of names, got {spec!r}.") from None
    if not all(isinstance(s, str) and s for s in names):
        raise ValueError(f"{name} must hold non-empty strings, got {spec!r}.")
    if len(set(names)) < len(names):
        raise ValueError(f"{name} must hold distinct names, got {spec!r}.")
    return names
