"""
Training curves of the adaptive weights
=======================================

PI-ESN-a balances the data loss and the physics loss with two learned weights
(dissertation eq. 37):

.. math::

    L = \\tfrac12 e^{-s_d} J_{data} + \\tfrac12 e^{-s_f} J_{phy} + s_d + s_f

At the optimum :math:`e^{s} = J/2`, so each loss is divided by (about) its
own size.  The PI-ESN with fixed weights :math:`\\lambda_{data} =
\\lambda_{phy} = 1` is its simpler sibling.  The weights are learned by the
refinement iterations of Algorithm 1, which
:class:`~sklearn_piesn.PhysicsLossESNRegressor` runs from the ridge readout
(``pretraining="ridge"``, the dissertation's method); the package's default
:class:`~sklearn_piesn.PhysicsInformedESNRegressor` trains on the physics
solved forward instead and runs no refinement.  So this page fits Algorithm
1 as published, and ``history_`` records every iteration, starting from the
ridge readout.  The numbers printed below are computed when the page is
built.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import PhysicsLossESNRegressor
from sklearn_piesn.datasets import make_van_der_pol
from sklearn_piesn.plotting import plot_training_history

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

data = make_van_der_pol(n_colloc=1000 if FAST else 2000, n_test=1000 if FAST else 3000)
n = 800
U, Y = data.U[:n], data.Y[:n]
params = dict(n_reservoir=100 if FAST else 200, spectral_radius=0.8, input_scaling=0.1,
              feedback_scaling=1.0, ridge=1e-4, washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=0)
residual = data.plant.residual(data.dt)

models = {}
for name, weighting in [("PI-ESN-a", "adaptive"), ("PI-ESN", "fixed")]:
    models[name] = PhysicsLossESNRegressor(
        **params, residual=residual, loss_weighting=weighting, pretraining="ridge")
    models[name].fit(U, Y, u_colloc=[data.u_colloc])

# %%
# The adaptive run: both losses and the weights s_d, s_f
h = models["PI-ESN-a"].history_
plot_training_history(h, title="PI-ESN-a: losses and adaptive weights")
plt.show()
print("final s_d, s_f:", np.round(h["s_d"][-1], 2), np.round(h["s_f"][-1], 2))
steps = h["accepted"][1:]
print(f"refinement steps accepted: {int(np.sum(steps))} of {len(steps)}")
if len(steps) == 0:
    print(f"Algorithm 1 stopped where it started.  The ridge readout fits the training "
          f"data almost exactly (J_data = {h['j_data'][0]:.1e}), so the adaptive weights "
          f"put e^-s_d / 2 = {h['lambda_data'][0]:.2g} on the data loss against "
          f"e^-s_f / 2 = {h['lambda_physics'][0]:.3g} on the physics loss (J_phy = "
          f"{h['j_physics'][0]:.2g}), and no step lowers their sum: the PI-ESN-a is the "
          "ridge readout.  The fixed weights below "
          + ("move it." if len(models["PI-ESN"].history_["accepted"]) > 1
             else "do not move it either."))
elif np.sum(steps) < len(steps):
    print("A rejected step leaves the readout where it was, so its stretch of the "
          "curves is flat: the regenerated free run's loss did not fall.")
    if h["j_data"][0] < 1e-6:
        print(f"Here the ridge readout already fits the training data almost exactly "
              f"(J_data = {h['j_data'][0]:.1e} at the start), which leaves Algorithm 1 "
              "little to gain; the package's default, physics teacher forcing, does "
              "not run these iterations.")
share = np.exp(-h["s_d"][-1]) / (np.exp(-h["s_d"][-1]) + np.exp(-h["s_f"][-1]))
print(f"relative weight of the data loss: {100 * share:.1f} %")

# %%
# The fixed weighting, for comparison
plot_training_history(models["PI-ESN"].history_, title="PI-ESN: fixed weights")
plt.show()

# %%
# Both on the test region
test = slice(n + len(data.u_colloc), None)
mse = {}
for name, m in models.items():
    P = m.predict(data.U[n:], U_past=U, Y_past=Y)
    mse[name] = np.mean((P[len(data.u_colloc):] - data.Y[test]) ** 2)
    print(f"{name:9s} test MSE {mse[name]:.4g}")
a, f = mse["PI-ESN-a"], mse["PI-ESN"]
print("In this build the two weightings give "
      + ("the same test MSE (to 1%)." if abs(a - f) <= 0.01 * max(a, f)
         else f"a {'lower' if a < f else 'higher'} test MSE with the adaptive weights."))
