"""A plant's one-step residual with some of its physical parameters trainable.

The only module of :mod:`sklearn_piesn.systems` that imports torch; it is
imported by :meth:`Plant.residual` when parameters are to be estimated.
"""

import copy
import math
import numbers

import numpy as np
import torch

from .._backend import is_tensor
from ._residual import StepResidual, _PlantDimensions

__all__ = ["PlantResidual"]

# Bounds of a parameter whose bounds are not given: a physical constant is
# positive, and the log coordinate keeps it so.
_POSITIVE = (0.0, math.inf)


def _to_physical(z, lo, hi):
    """Physical value of the unconstrained coordinate ``z`` (a tensor or a float) within ``(lo, hi)``."""
    if math.isinf(lo) and math.isinf(hi):
        return z
    tensor = is_tensor(z)
    exp = torch.exp if tensor else _exp
    if math.isinf(hi):
        return lo + exp(z)
    if math.isinf(lo):
        return hi - exp(z)
    return lo + (hi - lo) * (torch.sigmoid(z) if tensor else _sigmoid(z))


def _exp(z):
    """``math.exp``, infinite where it overflows (as torch's is)."""
    try:
        return math.exp(z)
    except OverflowError:
        return math.inf


def _sigmoid(z):
    """The logistic function of a float, without overflow at either end."""
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def _to_unconstrained(value, lo, hi):
    """Inverse of :func:`_to_physical` for a float strictly inside ``(lo, hi)``."""
    if math.isinf(lo) and math.isinf(hi):
        return value
    if math.isinf(hi):
        return math.log(value - lo)
    if math.isinf(lo):
        return math.log(hi - value)
    p = (value - lo) / (hi - lo)
    return math.log(p) - math.log1p(-p)


def _estimated_names(plant, estimate):
    """The names to estimate, checked against the plant's scalar real parameters."""
    names = (estimate,) if isinstance(estimate, str) else tuple(estimate)
    params = plant.get_params(deep=False)
    real = sorted(k for k, v in params.items() if isinstance(v, numbers.Real)
                  and not isinstance(v, bool) and k != "default_dt")
    for name in names:
        if not isinstance(name, str) or name not in params:
            if callable(params.get("func")):
                # an ODEPlant: its equations are a function, whose constants
                # are not parameters
                raise ValueError(
                    f"estimate: {name!r} is not a parameter of {type(plant).__name__}, whose "
                    "right-hand side is a plain function with no parameters of its own. "
                    f"To estimate {name!r}, subclass sklearn_piesn.systems.Plant with "
                    f"{name!r} as a constructor argument and write rhs with it (see the user "
                    "guide's 'A residual for your own plant')."
                )
            raise ValueError(
                f"estimate: {name!r} is not a parameter of {type(plant).__name__}; "
                f"its real-valued parameters are {real}."
            )
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(
                f"estimate: parameter {name!r} of {type(plant).__name__} is not a real number "
                f"(got {value!r}); only scalar real parameters can be estimated."
            )
        if not math.isfinite(value):
            raise ValueError(f"estimate: parameter {name!r} must be finite to be estimated, got {value!r}.")
    if len(set(names)) < len(names):
        raise ValueError(f"estimate must name each parameter once, got {names}.")
    return names


def _parameter_bounds(plant, names, bounds):
    """``{name: (lo, hi)}`` for every estimated name, each containing its value."""
    bounds = {} if bounds is None else dict(bounds)
    extra = sorted(set(bounds) - set(names))
    if extra:
        raise ValueError(f"bounds names parameters that are not estimated: {extra}; estimate is {names}.")
    out = {}
    for name in names:
        value = float(getattr(plant, name))
        if name not in bounds:
            if not value > 0:
                raise ValueError(
                    f"estimate: parameter {name!r} = {value!r} is not positive; an estimated parameter is "
                    f"positive by default (it is trained as log({name})). Give its range in bounds, e.g. "
                    f"bounds={{{name!r}: (lo, hi)}}, or (-inf, inf) for an unconstrained one."
                )
            out[name] = _POSITIVE
            continue
        try:
            lo, hi = (float(v) for v in bounds[name])
        except (TypeError, ValueError):
            raise ValueError(f"bounds[{name!r}] must be a pair (lo, hi), got {bounds[name]!r}.") from None
        if not lo < hi:
            raise ValueError(f"bounds[{name!r}] must have lo < hi, got {bounds[name]!r}.")
        if not lo < value < hi:
            raise ValueError(
                f"bounds[{name!r}] = {bounds[name]!r} must contain the initial value {name} = {value!r} "
                "strictly inside (the transform reaches the ends only in the limit)."
            )
        out[name] = (lo, hi)
    return out


class PlantResidual(_PlantDimensions, torch.nn.Module):
    r"""One-step physics residual of a plant with trainable physical parameters.

    ``forward(y_next, y, u)`` is the :class:`StepResidual` of the same
    scheme, evaluated on a copy of the plant whose estimated parameters are
    replaced by torch tensors, so the plant's own :meth:`Plant.rhs` is the
    one source of the equations; with the parameters at their initial values
    it equals ``plant.residual(dt, scheme)``.

    Each estimated parameter :math:`\theta` is an ``nn.Parameter`` ``z`` in an
    unconstrained coordinate:

    .. math::

        \theta = \begin{cases}
            e^{z} & \text{no bounds (the default: a positive constant)} \\
            \mathrm{lo} + (\mathrm{hi} - \mathrm{lo})\,\sigma(z)
                & \text{bounds } (\mathrm{lo}, \mathrm{hi}) \\
            \mathrm{lo} + e^{z} \text{ or } \mathrm{hi} - e^{z}
                & \text{one infinite end} \\
            z & (-\infty, \infty)
        \end{cases}

    with :math:`\sigma` the logistic function, so gradient steps on ``z``
    can never leave the bounds.

    Usually made by :meth:`Plant.residual` with ``estimate``.

    Parameters
    ----------
    plant : Plant
        The plant; its current parameter values are the initial values.
    dt : float
        Sampling time, > 0.
    scheme : {"euler", "trapezoidal", "rk4"}, default="euler"
        See :class:`StepResidual`.
    estimate : str or sequence of str, default=()
        Names of the scalar real parameters of ``plant`` to make trainable.
    bounds : dict of str to (float, float), default=None
        ``(lo, hi)`` of estimated parameters; a parameter without bounds must
        be positive and stays positive. An initial value must lie strictly
        inside its bounds.

    Attributes
    ----------
    plant : Plant
        The plant as given (its parameters are not changed by training).
    dt : float
    scheme : str
    estimate : tuple of str
        The estimated parameters, in order.
    bounds : dict of str to (float, float)
        The bounds of every estimated parameter, ``(0, inf)`` where none was
        given.
    unconstrained : torch.nn.ParameterDict
        The trainable coordinates ``z``, float64 (``.to()`` converts and moves
        them). Freeze one with ``unconstrained[name].requires_grad_(False)``.
    n_states, n_inputs : int
        The plant's dimensions.

    See Also
    --------
    StepResidual : The residual with fixed parameters.
    Plant.residual : Makes either.

    Notes
    -----
    The class is defined at module level and holds only the plant, floats and
    its parameters, so it deep-copies (:func:`sklearn.base.clone` of an
    estimator holding it) and pickles. Inputs that are not tensors are
    converted to the parameters' dtype and device.

    Examples
    --------
    Estimate the outlet areas of tanks 2 and 4 from data of Johansson's
    plant (a2 = a4 = 0.057 cm^2), starting from the dissertation's 0.071:

    >>> import numpy as np
    >>> import torch
    >>> from sklearn_piesn.datasets import aprbs
    >>> from sklearn_piesn.systems import FourTank
    >>> U = aprbs(500, 0.0, 5.0, 100, 200, n_inputs=2, random_state=0)
    >>> Y = FourTank.johansson().simulate(U, y0=[2.0, 2.0, 2.0, 2.0])
    >>> residual = FourTank().residual(dt=1.0, estimate=("a2", "a4"))
    >>> residual.parameter_values()
    {'a2': 0.071, 'a4': 0.071}
    >>> y_next, y, u = (torch.as_tensor(a) for a in (Y[1:], Y[:-1], U[:-1]))
    >>> opt = torch.optim.Adam(residual.parameters(), lr=0.05)
    >>> for _ in range(100):
    ...     opt.zero_grad()
    ...     loss = residual(y_next, y, u).pow(2).mean()
    ...     loss.backward()
    ...     opt.step()
    >>> {k: round(v, 3) for k, v in residual.parameter_values().items()}
    {'a2': 0.057, 'a4': 0.057}
    >>> plant = residual.to_plant()  # numpy simulation with the estimates
    >>> type(plant).__name__, round(plant.a2, 3)
    ('FourTank', 0.057)
    """

    def __init__(self, plant, dt, scheme="euler", estimate=(), bounds=None):
        super().__init__()
        # StepResidual checks the plant, dt and scheme once, here
        fixed = StepResidual(plant, dt, scheme)
        self.plant = plant
        self.dt = fixed.dt
        self.scheme = fixed.scheme
        self.estimate = _estimated_names(plant, estimate)
        self.bounds = _parameter_bounds(plant, self.estimate, bounds)
        self.unconstrained = torch.nn.ParameterDict(
            {
                name: torch.nn.Parameter(
                    torch.tensor(_to_unconstrained(float(getattr(plant, name)), *self.bounds[name]), dtype=torch.float64)
                )
                for name in self.estimate
            }
        )

    def physical_parameters(self):
        r"""The estimated parameters in physical units, :math:`\theta(z)` of each.

        Returns
        -------
        dict of str to torch.Tensor
            0-d tensors, differentiable with respect to :attr:`unconstrained`.

        Examples
        --------
        Within bounds ``(0, 1)``, :math:`\gamma = \sigma(z)`, whose derivative
        at :math:`\gamma = 0.7` is :math:`\gamma (1 - \gamma) = 0.21`:

        >>> from sklearn_piesn.systems import FourTank
        >>> residual = FourTank().residual(1.0, estimate="gamma1", bounds={"gamma1": (0.0, 1.0)})
        >>> gamma1 = residual.physical_parameters()["gamma1"]
        >>> gamma1.backward()
        >>> round(float(residual.unconstrained["gamma1"].grad), 4)
        0.21
        """
        return {name: _to_physical(z, *self.bounds[name]) for name, z in self.unconstrained.items()}

    def parameter_values(self):
        """The estimated parameters' current values.

        Returns
        -------
        dict of str to float
            Each estimated parameter's value, in the order of :attr:`estimate`.

        Examples
        --------
        >>> from sklearn_piesn.systems import VanDerPol
        >>> VanDerPol(mu=0.5).residual(0.03, estimate="mu").parameter_values()
        {'mu': 0.5}
        """
        return {name: float(value.detach()) for name, value in self.physical_parameters().items()}

    def to_plant(self):
        """A new plant of the same class with the current values (floats).

        Its numpy simulation uses the estimated physics.

        Returns
        -------
        Plant
            A shallow copy of :attr:`plant` with the estimated parameters set
            to :meth:`parameter_values`; the other parameters as given (the
            same objects: a plant stores its parameters verbatim and derives
            nothing from them in its constructor).  A copy, not a
            :func:`~sklearn.base.clone`: the multiple shooting's numpy
            evaluations make one at every trial point (:meth:`plant_at`),
            and a clone of a plant with many parameters costs a millisecond.

        Examples
        --------
        >>> import math
        >>> import torch
        >>> from sklearn_piesn.systems import FourTank
        >>> residual = FourTank(k1=3.0).residual(1.0, estimate=("a2", "a4"))
        >>> with torch.no_grad():  # as if trained to a2 = 0.06 (a2 = exp(z))
        ...     _ = residual.unconstrained["a2"].fill_(math.log(0.06))
        >>> plant = residual.to_plant()
        >>> type(plant).__name__, round(plant.a2, 6), round(plant.a4, 6), plant.k1
        ('FourTank', 0.06, 0.071, 3.0)
        """
        plant = copy.copy(self.plant)
        for name, value in self.parameter_values().items():
            setattr(plant, name, value)
        return plant

    def plant_at(self, unconstrained):
        r"""A new plant of the same class with the parameters at given unconstrained coordinates.

        The map :math:`\theta(z)` of :meth:`physical_parameters`, in floats:
        what the multiple shooting's numpy passes evaluate at every trial
        point, without a round trip through the module's tensors.  It agrees
        with :meth:`to_plant` at the same coordinates to rounding (``math``'s
        exponential against torch's).

        Parameters
        ----------
        unconstrained : dict of str to float or array-like of shape (P,)
            The coordinate ``z`` of some of the estimated parameters; the
            others keep the plant's values as given.  ``P`` coordinates of a
            parameter make a batch of ``P`` plants (below).

        Returns
        -------
        Plant
            A shallow copy of :attr:`plant` (see :meth:`to_plant`).  A
            parameter given ``P`` coordinates is a float array of shape
            ``(P, 1)``: the plant is a batch of ``P`` plants, which steps
            states of shape ``(P, n_rows, n_states)`` wherever its equations
            are written element by element (the multiple shooting's
            Jacobian steps every parameter's perturbation so at once).

        Examples
        --------
        Within bounds ``(0, 1)``, :math:`\gamma = \sigma(z)`, so ``z = 0`` is the middle:

        >>> from sklearn_piesn.systems import FourTank
        >>> residual = FourTank().residual(1.0, estimate="gamma1", bounds={"gamma1": (0.0, 1.0)})
        >>> residual.plant_at({"gamma1": 0.0}).gamma1
        0.5
        >>> residual.plant_at({"gamma1": [0.0, 100.0]}).gamma1
        array([[0.5],
               [1. ]])
        """
        plant = copy.copy(self.plant)
        for name, z in unconstrained.items():
            lo, hi = self.bounds[name]
            if np.ndim(z):
                value = np.array([_to_physical(float(v), lo, hi) for v in np.ravel(z)])[:, None]
            else:
                value = float(_to_physical(float(z), lo, hi))
            setattr(plant, name, value)
        return plant

    def _plant_with_tensors(self):
        """A shallow copy of the plant whose estimated parameters are tensors."""
        plant = copy.copy(self.plant)
        for name, value in self.physical_parameters().items():
            setattr(plant, name, value)
        return plant

    def forward(self, y_next, y, u):
        """Evaluate the residual row by row, as :meth:`StepResidual.__call__`.

        Parameters
        ----------
        y_next : torch.Tensor or ndarray of shape (n, n_states)
            States one step later, ``y[n+1]``.
        y : torch.Tensor or ndarray of shape (n, n_states)
            States ``y[n]``.
        u : torch.Tensor or ndarray of shape (n, n_inputs)
            Inputs ``u[n]``, held over the step.

        Returns
        -------
        r : torch.Tensor of shape (n, n_states)
            Differentiable with respect to the inputs and the parameters.

        Examples
        --------
        With the parameters at their initial values it is the plant's
        :class:`StepResidual`, here zero on the plant's own Euler steps:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> U = np.ones((20, 1))
        >>> Y = VanDerPol().simulate(U, y0=[2.0, 2.0], dt=0.03)
        >>> r = VanDerPol().residual(0.03, estimate="mu")(Y[1:], Y[:-1], U[:-1])
        >>> tuple(r.shape), float(r.detach().abs().max())
        ((19, 2), 0.0)
        """
        if not any(is_tensor(a) for a in (y_next, y, u)):
            ref = next(iter(self.unconstrained.values()), None)
            dtype, device = (torch.float64, None) if ref is None else (ref.dtype, ref.device)
            y_next, y, u = (torch.as_tensor(a, dtype=dtype, device=device) for a in (y_next, y, u))
        return StepResidual(self._plant_with_tensors(), self.dt, self.scheme)(y_next, y, u)

    def extra_repr(self):
        """Describe the module in its ``repr``: the plant, ``dt``, ``scheme`` and the current estimates.

        Returns
        -------
        str
            What :class:`torch.nn.Module` puts between the parentheses.

        Examples
        --------
        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().residual(1.0, estimate="a2").extra_repr()
        "FourTank(), dt=1.0, scheme='euler', estimated: a2=0.071"
        """
        values = ", ".join(f"{name}={value:.6g}" for name, value in self.parameter_values().items())
        return f"{self.plant!r}, dt={self.dt!r}, scheme={self.scheme!r}, estimated: {values}"
