"""
Writing the residual of your own plant
======================================

A plant that is not in the package: a single water tank filled by a pump and
drained through an orifice,

.. math::

    A \\dot h = k\\, u - a \\sqrt{2 g h}

with level ``h`` (cm) and pump voltage ``u`` (V).  We write its right-hand side
once, let :class:`~sklearn_piesn.systems.ODEPlant` simulate data and derive the
residual, and also write a residual by hand (a trapezoidal rule) to show the
contract: ``residual(y_next, y, u)`` on torch tensors in physical units, one
row per transition.

The data here come from an accurate integrator, not from the residual's own
scheme, so even the plant's equations simulated alone make an error of
their own, however small (printed below);
every number below is computed when the page is built.
"""

import os

import matplotlib.pyplot as plt
import numpy as np
import torch

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.plotting import plot_prediction
from sklearn_piesn.systems import ODEPlant, namespace

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"
A, K, A_OUT, G, DT = 30.0, 3.0, 0.1, 981.0, 1.0


def tank(y, u):
    """dh/dt for numpy arrays and torch tensors alike (``namespace``)."""
    xp = namespace(y, u)
    h = xp.relu(y[..., 0])  # a free run may dip below zero: no sqrt of negatives
    return xp.stack([(K * u[..., 0] - A_OUT * xp.sqrt(2 * G * h + 1e-9)) / A])


plant = ODEPlant(tank, states=("h",), inputs=("u",), units={"h": "cm", "u": "V"},
                 bounds={"h": (0.0, 60.0), "u": (0.5, 5.0)}, default_dt=DT)

# %%
# Data from an accurate integrator; training on the first 300 steps only
n_train, n_colloc, n_test = 300, 1500 if FAST else 2000, 1500 if FAST else 2000
U = aprbs(n_train + n_colloc + n_test, 0.5, 5.0, 60, 120, random_state=3)
Y = plant.simulate(U, y0=[10.0], method="LSODA")

# %%
# Two residuals
# -------------
# The plant's own (RK4, from ``tank``), and a hand-written trapezoidal one.


def trapezoidal_residual(y_next, y, u):
    def f(h):
        return (K * u - A_OUT * torch.sqrt(2 * G * h.clamp(min=0.0) + 1e-9)) / A

    return y_next - y - 0.5 * DT * (f(y) + f(y_next))


residuals = [("rk4", plant.residual(DT, scheme="rk4")),
             ("trapezoidal", trapezoidal_residual)]
for name, res in residuals:
    r = res(torch.as_tensor(Y[1:]), torch.as_tensor(Y[:-1]), torch.as_tensor(U[:-1]))
    rms = float(r.pow(2).mean().sqrt())
    print(f"{name:12s} residual on the exact data: RMS {rms:.2e} cm")

# %%
# ESN against PI-ESN-a, and the physics alone
# -------------------------------------------
# The physics alone steps the plant's RK4 scheme from the last measured level
# over the same inputs: what the equations give without any network.
params = dict(n_reservoir=100, spectral_radius=0.8, input_scaling=0.2,
              feedback_scaling=0.2, ridge=1e-6, washout=30, random_state=0,
              # known ranges: the pump's limits and the levels the tank can hold
              input_range=plant.input_bounds, output_range=plant.state_bounds)
esn = ESNRegressor(**params).fit(U[:n_train], Y[:n_train])
pi = PhysicsInformedESNRegressor(**params, residual=trapezoidal_residual)
pi.fit(U[:n_train], Y[:n_train], u_colloc=[U[n_train:n_train + n_colloc]])
preds = {name: m.predict(U[n_train:], U_past=U[:n_train], Y_past=Y[:n_train])
         for name, m in [("ESN", esn), ("PI-ESN-a", pi)]}
preds["physics alone"] = plant.simulate(U[n_train - 1:], Y[n_train - 1], method="rk4")[1:]
test = {name: np.mean((P[n_colloc:] - Y[n_train + n_colloc:]) ** 2)
        for name, P in preds.items()}
for name, value in test.items():
    print(f"{name:13s} test MSE {value:.3g} cm^2")
if test["PI-ESN-a"] < test["ESN"]:
    print(f"In this build the physics lowers the network's test MSE by "
          f"{100 * (1 - test['PI-ESN-a'] / test['ESN']):.0f}%.")
else:
    print("In this build the physics does NOT lower the network's test MSE "
          f"({test['PI-ESN-a']:.3g} against {test['ESN']:.3g} cm^2).")
best = min(test, key=test.get)
print(f"Lowest test MSE: {best}.")
t = DT * np.arange(len(U))
plot_prediction(t[n_train:], Y[n_train:], preds,
                boundaries={"collocation | test": t[n_train + n_colloc]},
                output_names=["h"], output_units=["cm"], time_unit="s",
                title="Your own plant: one tank")
plt.show()

# %%
# For a DAE, substitute the algebraic variables into the right-hand side (as
# the ESP does), or return the algebraic equations as extra residual columns.
