"""
The network in the loop: MPC of the four-tank
=============================================

A PI-ESN is a plant model, and the model's job is often to sit inside a
controller.  Here the ESN and the PI-ESN-a of the four-tank example (800
measured samples, the PI-ESN-a also given 2000 steps of inputs and the plant's
equations) each become the internal model of the same model predictive
controller: h1 and h2 follow a staircase of set points, both pumps are bounded
to 0-5 V and moves are penalised.  The true physics as the internal model is
the ideal they are measured against.  The built-in simulator plays the plant.

``est.to_torch()`` turns the fitted network into a differentiable torch module;
:class:`~sklearn_piesn.control.TrackingMPC` minimises the tracking cost over a
20-step horizon with L-BFGS-B on its gradient (single shooting), and
re-plans at every step from the newest measurement.

Every number on this page is computed when the page is built.  With
``PIESN_EXAMPLES_FAST=1`` (the documentation build) the horizon is shorter
and only two set points are held, a minute each, so the fast numbers need
not show the full run's claims; the sentences printed after the table say
what the numbers of this build show.
"""

import os

import matplotlib.pyplot as plt
import numpy as np
import torch

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.control import (NetworkPredictor, PhysicsPredictor, TrackingMPC,
                                   closed_loop, plot_closed_loop, slowest_time_constant,
                                   steady_staircase)
from sklearn_piesn.datasets import make_four_tank

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

# %%
# Two identified models
# ---------------------
# The README's setting: 800 measured samples, the reservoir and scaling shared.
data = make_four_tank()
plant = data.plant
U, Y = data.U[:800], data.Y[:800]
params = dict(n_reservoir=400, feedback_scaling=0.2, ridge=1e-5,
              input_range=data.input_range, output_range=data.output_range, random_state=0)
esn = ESNRegressor(**params).fit(U, Y)
pi = PhysicsInformedESNRegressor(**params, residual=plant.residual(data.dt))
pi.fit(U, Y, u_colloc=[data.u_colloc])
print(f"training levels: h1 {Y[:, 0].min():.1f}-{Y[:, 0].max():.1f} cm, "
      f"h2 {Y[:, 1].min():.1f}-{Y[:, 1].max():.1f} cm")

# %%
# The fitted network as a torch module
# ------------------------------------
# ``rollout`` takes a batch of input scenarios in volts and returns levels in
# cm, like ``predict``, and is differentiable with respect to the inputs.
net = pi.to_torch()
U_future = torch.tensor(data.U[800:850][None], requires_grad=True)
levels = net.rollout(U_future, U, Y)
gap = np.abs(levels[0].detach().numpy() - pi.predict(data.U[800:850], U_past=U, Y_past=Y))
print(f"rollout vs predict: largest difference {gap.max():.1e} cm")
levels[0, -1, 0].backward()  # how h1 after 50 s depends on every input before
print(f"d h1[49] / d V1[0..49]: {U_future.grad[0, :, 0].sum():.3f} cm/V in all")

# %%
# Reachable set points
# --------------------
# Each set point is the steady state of a constant input inside 0-5 V, so it
# can be held; each is held four times the plant's slowest time constant
# (linearised at the steady states), rounded up to 50 s.
staircase = [(3.0, 2.0), (3.5, 3.0)] if FAST else [(3.0, 2.0), (3.5, 3.0), (2.0, 3.5),
                                                   (1.5, 1.5)]
tau = max(slowest_time_constant(plant, u) for u in staircase)
hold = 60 if FAST else 50 * int(np.ceil(4 * tau / 50))
set_points = steady_staircase(plant, staircase, hold, controlled=(0, 1))
start = (2.5, 1.0)
U_past = np.tile(start, (100, 1))  # the plant rests at this steady state
Y_past = np.tile(plant.steady_state(*start), (100, 1))
print(f"slowest time constant {tau:.0f} s; each set point held {hold} s")

# %%
# Closed loops
# ------------
# The same controller with three internal models.  The networks' reservoirs
# are teacher-forced by every measurement; predictions are their own.
horizon = 10 if FAST else 20
models = {"true physics": PhysicsPredictor(plant, data.dt),
          "ESN": NetworkPredictor(esn.to_torch()),
          "PI-ESN-a": NetworkPredictor(net)}
results = {}
for name, model in models.items():
    mpc = TrackingMPC(model, plant.input_bounds, horizon=horizon, controlled=(0, 1))
    # n_threads=1: a solve's small products do not pay for threads; nothing
    # else computes in this script meanwhile, so the process-wide limit is safe
    results[name] = closed_loop(plant, mpc, set_points, U_past, Y_past, dt=data.dt,
                                n_threads=1)
    r = results[name]
    print(f"{name:12s} IAE h1 {r.iae()[0]:6.1f}, h2 {r.iae()[1]:6.1f} cm s; "
          f"violations {r.input_violations() + r.output_violations()}; CPU per step "
          f"median {np.median(r.cpu_time):.3f} s, worst {r.cpu_time.max():.3f} s")

iae = {name: r.iae().mean() for name, r in results.items()}
gap_ideal = 100 * (iae["PI-ESN-a"] / iae["true physics"] - 1)
gain = 100 * (1 - iae["PI-ESN-a"] / iae["ESN"])
print(f"In this build the PI-ESN-a's mean IAE is {gap_ideal:+.0f}% against the true "
      f"physics' and {gain:.0f}% {'below' if gain >= 0 else 'above'} the ESN's.")
print("The full run (python -m sklearn_piesn reproduce mpc) states its targets: within 20% "
      "of the true physics and at least 40% below the ESN.")

plot_closed_loop(results, plant.state_names, plant.state_units, plant.input_names,
                 plant.input_units, title=f"Four-tank MPC, horizon {horizon} s")
plt.show()

# %%
# Where the ESN goes wrong
# ------------------------
# The second and third set points lie well outside the levels the 800
# training samples visited (printed above).  There the ESN's steady-state
# gain is wrong, so its controller
# settles with an offset that the plant's physics, learned by the PI-ESN-a
# over the collocation inputs, avoids.  ``NetworkPredictor(...,
# disturbance=True)`` adds the standard offset-free correction (a constant
# disturbance estimated from the newest measurement); it removes most of the
# ESN's offset, at the price of a controller that corrects a model instead of
# trusting one (see ``reproduce mpc``'s "offset-free" tables).
