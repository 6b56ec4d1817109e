"""
Identifying the four-tank process from 800 samples
==================================================

Johansson's quadruple-tank process has two pumps and four coupled tanks whose
levels follow Torricelli's law (dissertation eq. 41).  We measure 800 steps
(500 train + 300 validation in the dissertation), fit a plain echo state
network, then refine it with the plant's equations over 2000 further steps of
*inputs only*, and compare both on the collocation region and on unseen test
data (dissertation sec. 5.2.2, fig. 35).
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.plotting import plot_prediction, plot_training_history

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

# %%
# The data set
# ------------
# Two APRBS pump voltages in [0, 5] V, explicit Euler at dt = 1 s.  The
# collocation outputs ``Y_colloc`` exist only to evaluate: training never sees them.
n_colloc, n_test = (500, 500) if FAST else (2000, 2000)
data = make_four_tank(n_colloc=n_colloc, n_test=n_test)
n = 800
U, Y = data.U[:n], data.Y[:n]
print(data.plant, data.U.shape, data.Y.shape)

# %%
# ESN and PI-ESN-a with the same reservoir
# ----------------------------------------
# The dissertation's hyperparameters; the same ``random_state`` and ranges give
# the same reservoir and scaling, so the ESN's readout is one of the starts the
# physics-informed fit weighs (it keeps its physics teacher-forced readout only
# if that free run strays less from the physics-solved trajectory).
params = dict(n_reservoir=100 if FAST else 400, spectral_radius=0.8, leak_rate=1.0,
              input_scaling=0.1, feedback_scaling=0.2, ridge=1e-5, washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=0)
esn = ESNRegressor(**params).fit(U, Y)
pi = PhysicsInformedESNRegressor(**params, residual=data.plant.residual(data.dt, scheme="euler"))
pi.fit(U, Y, u_colloc=[data.u_colloc])

# %%
# Free runs after the measured data
# ---------------------------------
# Both networks continue from the end of the training data over the
# collocation and test inputs, feeding back their own predictions.
preds = {name: m.predict(data.U[n:], U_past=U, Y_past=Y)
         for name, m in [("ESN", esn), ("PI-ESN-a", pi)]}
truth = data.Y[n:]
for name, P in preds.items():
    mse_c = np.mean((P[:n_colloc] - truth[:n_colloc]) ** 2)
    mse_t = np.mean((P[n_colloc:] - truth[n_colloc:]) ** 2)
    print(f"{name:9s} MSE collocation {mse_c:.4f} cm^2, test {mse_t:.4f} cm^2")

plot_prediction(data.t[n:], truth, preds, boundaries=[data.t[n + n_colloc]],
                output_names=data.plant.state_names, output_units=data.plant.state_units,
                title="Four-tank: free runs after 800 measured steps")
plt.show()

# %%
# How the physics training went
# -----------------------------
# ``history_`` holds both losses and the adaptive weights per iteration.
plot_training_history(pi.history_, title="PI-ESN-a training")
plt.show()
