"""Built-in plants, a user-plant wrapper and the one-step physics residual.

Each plant is defined once by its right-hand side ``f(y, u)``, which works on
numpy arrays and torch tensors alike; simulation (:meth:`Plant.simulate`) and
the physics residual of the PI-ESN loss (:meth:`Plant.residual`) are both
derived from it.

- :class:`VanDerPol`: forced Van der Pol oscillator (dissertation eq. 40);
- :class:`FourTank`: Johansson's quadruple-tank process (eq. 41);
- :class:`ElectricSubmersiblePump`: ESP-lifted oil well (eq. 42-44);
- :class:`ODEPlant`: a plant from a user's right-hand-side function;
- :class:`StepResidual`: the residual of one Euler (eq. 29), trapezoidal or
  RK4 step, for any plant.
"""

from .._backend import namespace
from ._base import SCHEMES, SIMULATION_METHODS, ODEPlant, Plant, StepResidual
from ._esp import ElectricSubmersiblePump
from ._four_tank import FourTank
from ._van_der_pol import VanDerPol

__all__ = [
    "Plant",
    "ODEPlant",
    "VanDerPol",
    "FourTank",
    "ElectricSubmersiblePump",
    "StepResidual",
    "SCHEMES",
    "SIMULATION_METHODS",
    "namespace",
]
