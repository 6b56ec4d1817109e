"""Physics-informed echo state networks for controllable plants (sklearn-piesn).

The public API:

- :class:`ESNRegressor`, an echo state network with inputs and output feedback;
- :class:`PhysicsInformedESNRegressor`, the same network with a readout trained
  on the physics solved forward over collocation inputs, kept when held-out
  data confirm it;
- :class:`PhysicsLossESNRegressor`, the dissertation's PI-ESN and PI-ESN-a: the
  readout refined by Algorithm 1 on a data and a physics loss;
- :class:`HybridESNRegressor`, the physics as the backbone of every step and a
  network that learns what it misses, chosen on held-out data by one rule;
- :mod:`sklearn_piesn.systems`, the built-in plants and their residuals;
- :mod:`sklearn_piesn.datasets`, input signals and the dissertation's data sets;
- :mod:`sklearn_piesn.model_selection`, time-respecting splitters, grid search
  and Optuna helpers;
- :mod:`sklearn_piesn.exceptions`, the warnings the estimators emit;
- :mod:`sklearn_piesn.plotting`, figures of predictions, training curves and
  error studies (needs matplotlib);
- ``python -m sklearn_piesn reproduce EXPERIMENT``, the dissertation's
  experiments beside its published numbers.
"""

__version__ = "0.1.0"

from ._esn import ESNRegressor
from ._piesn import PhysicsInformedESNRegressor
from ._physics_loss_esn import PhysicsLossESNRegressor
from ._hybrid import HybridESNRegressor
from .exceptions import OutputRangeWarning

__all__ = ["ESNRegressor", "PhysicsInformedESNRegressor", "PhysicsLossESNRegressor",
           "HybridESNRegressor", "OutputRangeWarning", "__version__"]
