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
  RK4 step, for any plant;
- :class:`PlantResidual`: the same residual as a ``torch.nn.Module`` whose
  chosen physical parameters are trainable (``plant.residual(dt,
  estimate=...)``);
- :func:`with_linear_error`: a plant with a linear error term whose
  coefficients are parameters to estimate (:func:`linear_error_names`);
- :func:`namespace`: numpy or torch functions for writing a right-hand side
  once.

Importing this package does not import torch: :class:`PlantResidual` is
loaded on first access.
"""

from .._backend import namespace
from ._base import SCHEMES, SIMULATION_METHODS, ODEPlant, Plant, StepResidual
from ._esp import ElectricSubmersiblePump
from ._four_tank import FourTank
from ._linear_error import linear_error_names, with_linear_error
from ._van_der_pol import VanDerPol

__all__ = [
    "Plant",
    "ODEPlant",
    "VanDerPol",
    "FourTank",
    "ElectricSubmersiblePump",
    "StepResidual",
    "PlantResidual",
    "SCHEMES",
    "SIMULATION_METHODS",
    "namespace",
    "with_linear_error",
    "linear_error_names",
]


def __getattr__(name):
    # PlantResidual is a torch module; load it (and torch) only when asked for
    if name == "PlantResidual":
        from ._trainable import PlantResidual

        return PlantResidual
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
