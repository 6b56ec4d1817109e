"""The one-step residual of a plant, the physics that the estimators are given.

:class:`StepResidual` turns a plant's right-hand side into the residual
``r = F(y_next, y, u)`` of a one-step scheme; :meth:`Plant.residual
<sklearn_piesn.systems.Plant.residual>` returns it, and
:class:`~sklearn_piesn.systems.PlantResidual` (trainable parameters) builds on
it.  It lives apart from the plants so that both import it and neither the
other.
"""

import numbers

import numpy as np

from .._backend import namespace

__all__ = ["SCHEMES", "StepResidual"]

#: Residual schemes accepted by :class:`StepResidual`.
SCHEMES = ("euler", "trapezoidal", "rk4")


def _check_dt(dt, name="dt"):
    if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
        raise ValueError(f"{name} must be a positive finite real number, got {dt!r}.")
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"{name} must be a positive finite real number, got {dt!r}.")
    return dt


def _check_scheme(scheme):
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}.")
    return scheme


def checked_derivative(plant, f):
    """``f``, a value of ``plant.rhs``, once its last axis is checked to hold one value per state.

    An ``rhs`` that returns fewer components than the plant has states (one
    term left out of its ``xp.stack``) would otherwise be broadcast over
    every state: each state would silently get the first one's derivative.
    Numpy arrays and torch tensors are checked; symbolic CasADi values pass
    as they are.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import VanDerPol
    >>> from sklearn_piesn.systems._residual import checked_derivative
    >>> checked_derivative(VanDerPol(), np.zeros((3, 2))).shape
    (3, 2)
    >>> checked_derivative(VanDerPol(), np.zeros((3, 1)))
    Traceback (most recent call last):
    ...
    ValueError: VanDerPol.rhs returned 1 component per row for 2 states (h1, h2): ...
    """
    shape = getattr(f, "shape", None)
    if shape is None or not (isinstance(f, np.ndarray) or type(f).__module__.startswith("torch")):
        return f
    n = plant.n_states
    if len(shape) == 0 or shape[-1] != n:
        got = 1 if len(shape) == 0 else shape[-1]
        names = ", ".join(plant.state_names)
        raise ValueError(
            f"{type(plant).__name__}.rhs returned {got} component{'s' if got != 1 else ''} per "
            f"row for {n} states ({names}): it must return one derivative per state, stacked "
            "along the last axis in the order of state_names (xp.stack([dx1, dx2, ...]) with "
            f"{n} terms).")
    return f

class _PlantDimensions:
    """``n_states`` and ``n_inputs`` of a residual, those of its ``plant``."""

    @property
    def n_states(self):
        """Number of states of :attr:`plant`: the columns of ``y``, ``y_next`` and the residual.

        Examples
        --------
        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().residual(dt=1.0).n_states
        4
        """
        return self.plant.n_states

    @property
    def n_inputs(self):
        """Number of inputs of :attr:`plant`, the columns of ``u``.

        Examples
        --------
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> r = ElectricSubmersiblePump().residual(dt=0.01, scheme="rk4")
        >>> r.n_inputs, r.plant.input_names
        (2, ('f', 'z'))
        """
        return self.plant.n_inputs


class StepResidual(_PlantDimensions):
    r"""One-step physics residual of a plant, for the PI-ESN physics loss.

    For consecutive states ``y = y[n]``, ``y_next = y[n+1]`` and the input
    ``u = u[n]`` held over the step, the residual of the scheme is

    - ``"euler"`` (dissertation eq. 29):
      :math:`r = y_{n+1} - y_n - \Delta t\, f(y_n, u_n)`;
    - ``"trapezoidal"``:
      :math:`r = y_{n+1} - y_n - \tfrac{\Delta t}{2}\,(f(y_n, u_n) + f(y_{n+1}, u_n))`;
    - ``"rk4"``: :math:`r = y_{n+1} - \mathrm{RK4}(y_n, u_n, \Delta t)`, the
      classical Runge-Kutta step with ``u`` held constant.

    On exact trajectories the residual is the scheme's local error,
    :math:`O(\Delta t^{p+1})` with order p = 1, 2, 4.

    Parameters
    ----------
    plant : Plant
        The plant whose :meth:`Plant.rhs` defines ``f``.
    dt : float
        Sampling time, > 0.
    scheme : {"euler", "trapezoidal", "rk4"}, default="euler"

    Attributes
    ----------
    plant, dt, scheme
        As given.
    n_states, n_inputs : int
        The plant's dimensions.

    Notes
    -----
    The residual is in the plant's physical units. States of very different
    magnitude (the ESP: Pa ~1e7 and m^3/s ~1e-2) must be scaled by the caller
    before they are squared and summed into a loss, e.g. by the spans of
    ``plant.state_bounds``. The object holds only the plant and two scalars,
    so it pickles and deep-copies (``sklearn.base.clone``, joblib).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import VanDerPol
    >>> plant = VanDerPol()
    >>> U = np.ones((50, 1))
    >>> Y = plant.simulate(U, y0=[2.0, 2.0], dt=0.03, method="euler")
    >>> r = plant.residual(dt=0.03, scheme="euler")
    >>> r
    StepResidual(VanDerPol(), dt=0.03, scheme='euler')
    >>> float(np.abs(r(Y[1:], Y[:-1], U[:-1])).max())
    0.0
    """

    def __init__(self, plant, dt, scheme="euler"):
        # a plant by what it offers (a Plant's rhs, step and dimensions), so that
        # this module need not import the Plant class that returns residuals
        if not all(hasattr(plant, a) for a in ("rhs", "step", "n_states", "n_inputs")):
            raise TypeError(f"plant must be a Plant instance, got {type(plant).__name__}.")
        self.plant = plant
        self.dt = _check_dt(dt)
        self.scheme = _check_scheme(scheme)

    def __call__(self, y_next, y, u):
        """Evaluate the residual row by row.

        Parameters
        ----------
        y_next, y : ndarray or torch.Tensor of shape (n, n_states)
        u : ndarray or torch.Tensor of shape (n, n_inputs)

        Returns
        -------
        r : same type as the inputs, shape (n, n_states)
            Row n depends only on row n of the arguments.
        """
        xp = namespace(y_next, y, u)
        y_next, y, u = xp.cast(y_next, y, u)
        if y.shape[-1:] != (self.n_states,) or y_next.shape[-1:] != (self.n_states,):
            raise ValueError(
                f"y and y_next must have {self.n_states} columns, got shapes {tuple(y.shape)}, {tuple(y_next.shape)}."
            )
        if u.shape[-1:] != (self.n_inputs,):
            raise ValueError(f"u must have {self.n_inputs} columns, got shape {tuple(u.shape)}.")
        dt = self.dt
        if self.scheme == "trapezoidal":
            f = self.plant.rhs
            return y_next - y - (0.5 * dt) * (checked_derivative(self.plant, f(y, u))
                                              + f(y_next, u))
        return y_next - self.plant.step(y, u, dt, self.scheme)

    def __repr__(self):
        return f"StepResidual({self.plant!r}, dt={self.dt!r}, scheme={self.scheme!r})"

    def __eq__(self, other):
        return (
            type(other) is type(self)
            and type(other.plant) is type(self.plant)
            and repr(other.plant) == repr(self.plant)
            and other.dt == self.dt
            and other.scheme == self.scheme
        )

    def __hash__(self):
        return hash((type(self.plant).__name__, repr(self.plant), self.dt, self.scheme))
