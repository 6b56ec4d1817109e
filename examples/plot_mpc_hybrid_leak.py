"""
MPC with the hybrid, on a plant whose equations miss a term
===========================================================

The four-tank rig of this example leaks from its two lower tanks, a term
``-c h`` in their balances that the user's equations (the package's
:class:`~sklearn_piesn.systems.FourTank`) do not have.  Three internal models
are fitted on the same 800 measured samples and put, one after the other,
into the same set-point tracking MPC:

- the plain ESN;
- the user's physics alone (no leak);
- the default :class:`~sklearn_piesn.HybridESNRegressor` ("hybrid" below):
  the user's physics steps every prediction, with its outlet areas
  estimated from the record, and its rule chooses what corrects it, a
  reservoir or a linear error term in the equations (estimated with the
  outlets), or nothing.

The true physics, leak included, is the ideal they are measured against.
``est.to_torch()`` of the hybrid carries its physics step, and
:class:`~sklearn_piesn.control.HybridPredictor` serves it to
:class:`~sklearn_piesn.control.TrackingMPC` (single shooting, L-BFGS-B on the
gradient of the predicted tracking cost).

Every number on this page is computed when the page is built.  With
``PIESN_EXAMPLES_FAST=1`` (the documentation build) the horizon is shorter
and two set points are held a minute each; ``reproduce mpc`` runs the full
comparison (its *leak missing* table).
"""

import os
import warnings

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn.control import (HybridPredictor, NetworkPredictor, PhysicsPredictor,
                                   TrackingMPC, closed_loop, plot_closed_loop,
                                   steady_staircase)
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.systems import FourTank, namespace

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"


class LeakyFourTank(FourTank):
    """The rig: the four-tank with a leak of 0.003 h (1/s) from tanks 1 and 2."""

    def rhs(self, y, u):
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        zero = 0.0 * y[..., 0]
        leak = xp.stack([0.003 * y[..., 0], 0.003 * y[..., 1], zero, zero])
        return super().rhs(y, u) - leak


# %%
# Three models from the same record
# ---------------------------------
rig = LeakyFourTank()
data = make_four_tank(plant=rig, random_state=0)
U, Y = data.U[:800], data.Y[:800]
params = dict(n_reservoir=400, feedback_scaling=0.2, ridge=1e-5,
              input_range=data.input_range, output_range=data.output_range, random_state=0)
esn = ESNRegressor(**params).fit(U, Y)
hybrid = HybridESNRegressor(**params,
                            residual=FourTank().residual(data.dt, estimate=("a1", "a2")))
with warnings.catch_warnings():
    warnings.simplefilter("ignore", ModelChoiceWarning)  # the rule's choice is printed below
    hybrid.fit(U, Y)
print(f"The hybrid's rule chose: {hybrid.model_choice_.winner.label}. a1, a2 estimated "
      f"alone {hybrid.physics_params_['a1'].value:.4f}, "
      f"{hybrid.physics_params_['a2'].value:.4f} cm^2 (the rig's 0.071: the outlets absorb "
      "part of the leak)", end="")
if hybrid.error_term_residual_ is not None:
    est = hybrid.error_term_residual_.parameter_values()
    print(f"; with the linear error term {est['a1']:.4f}, {est['a2']:.4f} cm^2", end="")
print(".")

# %%
# The same controller around each model
# -------------------------------------
horizon, hold = (10, 60) if FAST else (20, 300)
levels = ((3.0, 2.0), (3.5, 3.0)) if FAST else ((3.0, 2.0), (3.5, 3.0), (2.0, 3.5),
                                              (1.5, 1.5))
set_points = steady_staircase(rig, levels, hold, (0, 1))
U_past = np.tile((2.5, 1.0), (100, 1))
Y_past = np.tile(rig.steady_state(2.5, 1.0), (100, 1))
models = {
    "true physics (with the leak)": PhysicsPredictor(rig, data.dt),
    "user's physics (no leak)": PhysicsPredictor(FourTank(), data.dt),
    "ESN": NetworkPredictor(esn.to_torch()),
    # named by what its rule chose: a reservoir, or the physics with an error term
    f"hybrid ({hybrid.model_choice_.winner.label})": HybridPredictor(hybrid.to_torch()),
}
results, cpu = {}, {}
for name, model in models.items():
    mpc = TrackingMPC(model, rig.input_bounds, horizon=horizon, controlled=(0, 1))
    results[name] = closed_loop(rig, mpc, set_points, U_past, Y_past, dt=data.dt,
                                n_threads=1)
    cpu[name] = float(np.median(results[name].cpu_time))

ideal = results["true physics (with the leak)"].iae().mean()
print(f"{'internal model':36s} {'mean IAE [cm s]':>16s} {'vs true physics':>16s} "
      f"{'CPU per step [ms]':>18s}")
for name, res in results.items():
    iae = res.iae().mean()
    gap = 100 * (iae / ideal - 1)
    gap = 0.0 if abs(gap) < 0.05 else gap   # no "-0.0%"
    print(f"{name:36s} {iae:16.1f} {gap:+15.1f}% {1e3 * cpu[name]:18.1f}")
# The CPU column is each controller's median time per step, optimiser
# iterations included: a model the optimiser needs more iterations with (the
# user's physics, which keeps missing the set point) costs more per step
# than its own prediction, and PhysicsPredictor differentiates the plant's
# equations by torch's autograd where HybridPredictor runs its horizon in
# numpy with an adjoint gradient (about 6.5 ms against 1.0 ms for one
# prediction and its gradient at horizon 20, measured apart).
violations = sum(r.input_violations() + r.output_violations() for r in results.values())
print(f"Constraint violations over all loops: {violations}.")

# %%
# The closed loops
# ----------------
# Set points dashed, the pumps' bounds grey.  A model serves the controller
# as well as its loop follows the one of the true physics; the table above
# gives the same comparison in numbers.
plot_closed_loop(results, rig.state_names, rig.state_units, rig.input_names,
                 rig.input_units, title=f"MPC of a leaking four-tank, horizon {horizon} s")
plt.show()
