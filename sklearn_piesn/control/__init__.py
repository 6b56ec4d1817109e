"""The fitted network in the loop: differentiable and CasADi exports, and MPC.

- :class:`NetworkModule` (``est.to_torch()``): the fitted network as a
  ``torch.nn.Module`` with a differentiable :meth:`~NetworkModule.rollout`
  and a :meth:`~NetworkModule.step` for receding-horizon use;
- :class:`HybridModule` (``est.to_torch()`` of a hybrid): the same for a
  model whose every step advances the plant's physics;
- :func:`casadi_step` (``est.to_casadi()``) and :func:`network_state`: one
  step as a CasADi ``Function`` and the state after a measured history, for
  do-mpc or any CasADi NLP (needs the ``control`` extra);
- :class:`NetworkPredictor`, :class:`PhysicsPredictor`,
  :class:`HybridPredictor`, :class:`TrackingMPC` and :func:`closed_loop`:
  set-point tracking with a network, a plant's physics or a hybrid as the
  internal model, and
  :func:`plot_closed_loop`, its figure (needs matplotlib);
- :func:`steady_staircase` and :func:`slowest_time_constant`: set points a
  plant can reach and how long it takes to settle, from its steady states.

torch is imported with this package; casadi only when a CasADi export is
built.
"""

from ._casadi_export import casadi_step, network_state
from ._mpc import ClosedLoopResult, TrackingMPC, closed_loop
from ._plot import plot_closed_loop
from ._predictors import HybridPredictor, NetworkPredictor, PhysicsPredictor
from ._setpoints import slowest_time_constant, steady_staircase
from ._hybrid_torch import HybridModule, HybridState
from ._torch_export import NetworkModule, NetworkState

__all__ = ["NetworkModule", "NetworkState", "HybridModule", "HybridState", "casadi_step", "network_state",
           "NetworkPredictor", "PhysicsPredictor", "HybridPredictor", "TrackingMPC", "ClosedLoopResult",
           "closed_loop", "plot_closed_loop", "steady_staircase", "slowest_time_constant"]
