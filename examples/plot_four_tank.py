"""
Identifying the four-tank process from 800 samples
==================================================

Johansson's quadruple-tank process has two pumps and four coupled tanks whose
levels follow Torricelli's law (dissertation eq. 41).  We measure 800 steps
(500 train + 300 validation in the dissertation), fit a plain echo state
network, then refine it with the plant's equations over 2000 further steps of
*inputs only*, and compare both on the collocation region and on unseen test
data (dissertation sec. 5.2.2, fig. 35).  Beside them stands the plant's own
model simulated alone from the last measured state: the physics the network
is given, and the error it cannot beat when that physics is exact.

Every number on this page is computed when the page is built; the sentences
printed after the table say what these numbers show.
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.plotting import plot_prediction

# %%
# The data set
# ------------
# Two APRBS pump voltages in [0, 5] V, explicit Euler at dt = 1 s.  The
# collocation outputs ``Y_colloc`` exist only to evaluate: training never sees them.
n_colloc, n_test = 2000, 2000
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
params = dict(n_reservoir=400, spectral_radius=0.8, leak_rate=1.0,
              input_scaling=0.1, feedback_scaling=0.2, ridge=1e-5, washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=0)
esn = ESNRegressor(**params).fit(U, Y)
residual = data.plant.residual(data.dt, scheme="euler")
pi = PhysicsInformedESNRegressor(**params, residual=residual)
pi.fit(U, Y, u_colloc=[data.u_colloc])

# %%
# Free runs after the measured data
# ---------------------------------
# Both networks continue from the end of the training data over the
# collocation and test inputs, feeding back their own predictions.  The
# physics alone is the plant's model stepped by explicit Euler (the scheme of
# the physics loss) from the last measured level, ``U[n - 1]`` acting first.
preds = {name: m.predict(data.U[n:], U_past=U, Y_past=Y)
         for name, m in [("ESN", esn), ("PI-ESN-a", pi)]}
physics = data.plant.simulate(np.vstack([U[-1:], data.U[n:]]), Y[-1], data.dt,
                              method="euler")[1:]
truth = data.Y[n:]
mse = {}
for name, P in [("physics alone", physics), *preds.items()]:
    mse[name] = (np.mean((P[:n_colloc] - truth[:n_colloc]) ** 2),
                 np.mean((P[n_colloc:] - truth[n_colloc:]) ** 2))
    print(f"{name:13s} MSE collocation {mse[name][0]:.3g} cm^2, "
          f"test {mse[name][1]:.3g} cm^2")

change = 100 * (1 - mse["PI-ESN-a"][1] / mse["ESN"][1])
if change > 0:
    print(f"In this build the physics lowers the test MSE by {change:.0f}% "
          f"({mse['ESN'][1]:.3g} -> {mse['PI-ESN-a'][1]:.3g} cm^2).")
else:
    print(f"In this build the physics does NOT help: the PI-ESN-a's test MSE is "
          f"{-change:.0f}% above the ESN's ({mse['PI-ESN-a'][1]:.3g} against "
          f"{mse['ESN'][1]:.3g} cm^2).")
print(f"The exact physics alone reaches {mse['physics alone'][1]:.2g} cm^2: these "
      "data were made by the same Euler steps, so no network can do better here.")

plot_prediction(data.t[n:], truth, preds,
                boundaries={"collocation | test": data.t[n + n_colloc]},
                output_names=data.plant.state_names, output_units=data.plant.state_units,
                time_unit="s", title="Four-tank: free runs after 800 measured steps")
plt.show()

# %%
# How the physics earned its place
# --------------------------------
# The fit tried readouts taught by the physics-solved trajectory with several
# weights.  Each had to bring its free run over a held-out stretch of the
# measured record below a bar between the ESN's error there and the noise
# (``validation_scores_``, scaled MSE; ``inf`` marks a candidate ruled out
# before its probe), and then stay in the plant's envelope over a long
# stability probe.  Where the physics alone predicts the stretch as well as
# the best of them, the candidate whose free run follows the physics-solved
# trajectory most closely wins, not the one with the lowest held-out error:
# the stretch is short, and the physics covers the collocation region too;
# otherwise the lowest held-out error wins.  ``physics_weight_`` is the weight
# kept, 0 when the plain ESN readout won; ``trust_decision_`` holds the bar.
for name, score in pi.validation_scores_.items():
    if name.endswith(("(probed)", "(restarts)")):
        continue  # the probes' own figures, not held-out errors
    print(f"  {str(name):36s} held-out error {score:.3g}")
print(f"bar to reach: {pi.trust_decision_['bar']:.3g}; weight of the physics-solved rows "
      f"kept: {pi.physics_weight_:g}")
