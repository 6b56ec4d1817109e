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
                 bounds={"h": (0.0, 60.0), "u": (0.0, 5.0)}, default_dt=DT)

# %%
# Data from an accurate integrator; training on the first 300 steps only
n_train, n_colloc, n_test = 300, 1000 if FAST else 2000, 1000 if FAST else 2000
U = aprbs(n_train + n_colloc + n_test, 0.5, 5.0, 60, 120, random_state=3)
Y = plant.simulate(U, y0=[10.0], method="LSODA")

# %%
# Two residuals
# -------------
# The plant's own (RK4, from ``tank``), and a hand-written trapezoidal one.


def trapezoidal_residual(y_next, y, u):
    f = lambda h: (K * u - A_OUT * torch.sqrt(2 * G * h.clamp(min=0.0) + 1e-9)) / A  # noqa: E731
    return y_next - y - 0.5 * DT * (f(y) + f(y_next))


for name, res in [("rk4", plant.residual(DT, scheme="rk4")), ("trapezoidal", trapezoidal_residual)]:
    r = res(torch.as_tensor(Y[1:]), torch.as_tensor(Y[:-1]), torch.as_tensor(U[:-1]))
    print(f"{name:12s} residual on the exact data: RMS {float(r.pow(2).mean().sqrt()):.2e} cm")

# %%
# ESN against PI-ESN-a
params = dict(n_reservoir=50 if FAST else 100, spectral_radius=0.8, input_scaling=0.2,
              feedback_scaling=0.2, ridge=1e-6, washout=30, random_state=0)
esn = ESNRegressor(**params).fit(U[:n_train], Y[:n_train])
pi = PhysicsInformedESNRegressor(**params, residual=trapezoidal_residual)
pi.fit(U[:n_train], Y[:n_train], u_colloc=[U[n_train:n_train + n_colloc]])
preds = {name: m.predict(U[n_train:], U_past=U[:n_train], Y_past=Y[:n_train])
         for name, m in [("ESN", esn), ("PI-ESN-a", pi)]}
for name, P in preds.items():
    print(f"{name:9s} test MSE {np.mean((P[n_colloc:] - Y[n_train + n_colloc:]) ** 2):.4f} cm^2")
t = DT * np.arange(len(U))
plot_prediction(t[n_train:], Y[n_train:], preds, boundaries=[t[n_train + n_colloc]],
                output_names=["h"], output_units=["cm"], title="Your own plant: one tank")
plt.show()

# %%
# For a DAE, substitute the algebraic variables into the right-hand side (as
# the ESP does), or return the algebraic equations as extra residual columns.
