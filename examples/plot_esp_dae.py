"""
The electric submersible pump: a DAE
====================================

An ESP-lifted oil well (dissertation eq. 42-44) has three states of very
different size (pressures of about 1e7 Pa, a flow of about 1e-2 m^3/s) and an
algebraic part (reservoir inflow, choke flow, friction, pump head).  The
algebraic variables are explicit functions of the states and inputs, so the
DAE is an ODE after substitution, and its one-step residual is the physics
loss.  The residual must be *scaled*: in raw units the physics loss is ~1e15
times the data loss, which is what broke the dissertation's adaptive weights.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_esp
from sklearn_piesn.plotting import plot_prediction

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

# %%
# Data: APRBS on the pump frequency (35-65 Hz) and the choke opening (0.1-1)
sizes = dict(n_train=2000, n_val=0, n_colloc=500, n_test=1000) if FAST else {}
data = make_esp(**sizes)
n = len(data.U_train) + len(data.U_val)
U, Y = data.U[:n], data.Y[:n]
alg = data.plant.algebraic(data.Y[:3], data.U[:3])
print("algebraic variables at the first steps:", {k: np.round(v, 5) for k, v in alg.items()})

# %%
# The residual in raw and scaled units
# ------------------------------------
# ``residual_scale="auto"`` divides each residual component by the output's
# range (the same min-max scaling as the data), putting both losses in the
# same units.
residual = data.plant.residual(data.dt, scheme="euler")
r = residual(data.Y[1:n], data.Y[:n - 1], data.U[:n - 1])
span = Y.max(axis=0) - Y.min(axis=0)
print("RMS residual, raw:   ", np.sqrt(np.mean(r ** 2, axis=0)))
print("RMS residual, scaled:", np.sqrt(np.mean((r / span) ** 2, axis=0)))

# %%
# PI-ESN-a with the dissertation's Bayesian-search hyperparameters
params = dict(n_reservoir=100 if FAST else 300, spectral_radius=0.8, leak_rate=0.15,
              input_scaling=0.1, feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599,
              washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=0)
pi = PhysicsInformedESNRegressor(**params, residual=residual, residual_scale="auto")
pi.fit(U, Y, u_colloc=[data.u_colloc], )
P = pi.predict(data.U[n:], U_past=U, Y_past=Y)
esn = PhysicsInformedESNRegressor(**params).fit(U, Y)  # residual=None: the plain ESN
E = esn.predict(data.U[n:], U_past=U, Y_past=Y)
for name, pred in [("ESN", E), ("PI-ESN-a", P)]:
    print(f"{name:9s} test MSE (min-max scaled outputs):",
          np.mean(((pred - data.Y[n:]) / span) ** 2).round(5))

plot_prediction(data.t[n:], data.Y[n:], {"ESN": E, "PI-ESN-a": P},
                boundaries=[data.t[n + len(data.u_colloc)]],
                output_names=data.plant.state_names, output_units=data.plant.state_units,
                title="ESP: free runs after the training data")
plt.show()
