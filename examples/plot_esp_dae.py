"""
The electric submersible pump: a DAE
====================================

An ESP-lifted oil well (dissertation eq. 42-44) has three states of very
different size (pressures of about 1e7 Pa, a flow of about 1e-2 m^3/s) and an
algebraic part (reservoir inflow, choke flow, friction, pump head).  The
algebraic variables are explicit functions of the states and inputs, so the
DAE is an ODE after substitution, and its one-step residual is the physics
loss.  The residual must be *scaled*: in raw units its pressure components
are some eight orders of magnitude above its flow component (printed
below), so a raw physics loss sees only the pressures, and its size has
nothing to do with the data loss's; that is what broke the dissertation's
adaptive weights.

Every number on this page is computed when the page is built; the printed
sentences say what these numbers show.
"""

import os
import time

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_esp
from sklearn_piesn.plotting import plot_prediction

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

# %%
# Data: APRBS on the pump frequency (35-65 Hz) and the choke opening (0.1-1)
sizes = dict(n_train=4000, n_val=0, n_colloc=2000, n_test=2000) if FAST else {}
data = make_esp(**sizes)
n = len(data.U_train) + len(data.U_val)
U, Y = data.U[:n], data.Y[:n]
alg = data.plant.algebraic(data.Y[:3], data.U[:3])
print("algebraic variables at the first steps:",
      {k: np.round(v, 5) for k, v in alg.items()})

# %%
# The residual in raw and scaled units
# ------------------------------------
# A physics loss in raw units would be dominated by its largest component
# (the dissertation's ESP setting, which fails to balance).  Algorithm 1's
# loss (:class:`~sklearn_piesn.PhysicsLossESNRegressor`, ``residual_scale="auto"``)
# divides each residual component by the output's range, the same min-max
# scaling as the data, putting both losses in the same units.  The default
# estimator below needs no such balance: it solves the DAE forward and fits
# the readout to the trajectory.
residual = data.plant.residual(data.dt, scheme="euler")
r = residual(data.Y[1:n], data.Y[:n - 1], data.U[:n - 1])
span = Y.max(axis=0) - Y.min(axis=0)
rms_raw = np.sqrt(np.mean(r ** 2, axis=0))
print("RMS residual, raw:   ", rms_raw)
print("RMS residual, scaled:", np.sqrt(np.mean((r / span) ** 2, axis=0)))
print(f"In raw units the largest component's RMS is {rms_raw.max() / rms_raw.min():.1e} "
      "times the smallest's.")

# %%
# PI-ESN-a with the dissertation's Bayesian-search hyperparameters
# ----------------------------------------------------------------
# Beside it, the plain ESN (same reservoir) and the physics alone: the DAE
# stepped by explicit Euler at the data's 0.01 s from the last measured state.
params = dict(n_reservoir=300, spectral_radius=0.8, leak_rate=0.15,
              input_scaling=0.1, feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599,
              washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=0)
pi = PhysicsInformedESNRegressor(**params, residual=residual)
pi.fit(U, Y, u_colloc=[data.u_colloc])
esn = ESNRegressor(**params).fit(U, Y)
t0 = time.perf_counter()
P = pi.predict(data.U[n:], U_past=U, Y_past=Y)
t_net = time.perf_counter() - t0
E = esn.predict(data.U[n:], U_past=U, Y_past=Y)
t0 = time.perf_counter()
F = data.plant.simulate(np.vstack([U[-1:], data.U[n:]]), Y[-1], data.dt,
                        method="euler")[1:]
t_euler = time.perf_counter() - t0
mse = {name: np.mean(((pred - data.Y[n:]) / span) ** 2)
       for name, pred in [("physics alone", F), ("ESN", E), ("PI-ESN-a", P)]}
for name, value in mse.items():
    print(f"{name:13s} MSE over collocation + test (min-max scaled outputs): {value:.3g}")
if mse["PI-ESN-a"] < mse["ESN"]:
    print(f"In this build the physics lowers the network's MSE by "
          f"{100 * (1 - mse['PI-ESN-a'] / mse['ESN']):.0f}%.")
else:
    print("In this build the physics does NOT lower the network's MSE "
          f"({mse['PI-ESN-a']:.3g} against {mse['ESN']:.3g}).")
print(f"The physics alone ({mse['physics alone']:.2g}) needs no network and took "
      f"{t_euler:.2f} s against the network's {t_net:.2f} s free run for the same "
      f"{len(F)} steps.")

plot_prediction(data.t[n:], data.Y[n:], {"ESN": E, "PI-ESN-a": P, "physics alone": F},
                boundaries={"collocation | test": data.t[n + len(data.u_colloc)]},
                output_names=data.plant.state_names, output_units=data.plant.state_units,
                time_unit="s", title="ESP: free runs after the training data")
plt.show()
