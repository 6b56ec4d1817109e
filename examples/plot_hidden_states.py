"""
Four-tank with two level sensors: reconstructing the upper tanks
=================================================================

Johansson's rig measures the two lower tanks only.  The upper levels h3 and
h4 feed the lower tanks through their outlets, so they leave a trace in the
measurements: with the physics over all four states, a physics-informed
model can reconstruct them.  Two are fitted beside an echo state network
trained on the same two columns: the dissertation's PI-ESN-a, which teaches
the physics to the network where the held-out end of the record confirms it
(and keeps the plain ESN readout where it does not), and the hybrid, whose
physics steps all four states while the network corrects only what it
misses.  The measurements carry noise of 1% of each level's range.

Every number on this page is computed when the page is built; the sentences
printed at the end say what they show, whichever model they favour.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, HybridESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_four_tank
from sklearn_piesn.plotting import plot_prediction

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

# %%
# Data with h1 and h2 measured
# ----------------------------
# ``observed`` picks the measured states, ``noise`` adds Gaussian measurement
# noise; ``data.states`` keeps the noise-free truth of every state, to score
# against.
data = make_four_tank(observed=("h1", "h2"), noise=0.01, n_colloc=1000 if FAST else 2000,
                      n_test=1000 if FAST else 2000, random_state=0)
n = 800
U, Y = data.U[:n], data.Y[:n]
print("measured:", data.output_names, " hidden:",
      [s for s in data.state_names if s not in data.output_names])

# %%
# An ESN on the measured columns and the PI-ESN-a over all four states
# --------------------------------------------------------------------
# ``observed_states=[0, 1]`` says which states the columns of ``Y`` measure.
# Only measured outputs are fed back, so the network inside is the ESN on the
# same reservoir; the unmeasured states are reconstructed along the training
# record by multiple shooting and read out of the reservoir.
params = dict(n_reservoir=200 if FAST else 400, feedback_scaling=0.2, ridge=1e-5,
              washout=50, input_range=data.input_range, output_range=data.output_range,
              random_state=0)
esn = ESNRegressor(**params).fit(U, Y)
pi = PhysicsInformedESNRegressor(**params, residual=data.plant.residual(data.dt),
                                 observed_states=[0, 1])
pi.fit(U, Y, u_colloc=[data.u_colloc])
print("physics weight of the chosen readout:", pi.physics_weight_)
hyb = HybridESNRegressor(**params, residual=data.plant.residual(data.dt),
                         observed_states=[0, 1])
hyb.fit(U, Y, u_colloc=[data.u_colloc])
print("the hybrid's rule chose:", hyb.model_choice_.winner.label)

# %%
# Free runs after the measured data
# ---------------------------------
E = esn.predict(data.U[n:], U_past=U, Y_past=Y)
S = pi.predict_states(data.U[n:], U_past=U, Y_past=Y)
H = hyb.predict_states(data.U[n:], U_past=U, Y_past=Y)
nf = len(data.u_colloc)
truth = data.states[n:]
test = slice(nf, None)
mse = lambda P, T: float(np.mean((P - T) ** 2))  # noqa: E731
esn_mse = mse(E[test], data.Y_true[n:][test])
pi_mse = mse(S[test][:, :2], data.Y_true[n:][test])
hyb_mse = mse(H[test][:, :2], data.Y_true[n:][test])
span = np.ptp(data.states, axis=0)
rmse = lambda P: np.sqrt(np.mean((P[test][:, 2:] - truth[test][:, 2:]) ** 2, axis=0)) / span[2:]  # noqa: E731
hidden_rmse, hybrid_rmse = rmse(S), rmse(H)
print(f"test MSE of h1, h2 [cm^2]: ESN {esn_mse:.4g}, PI-ESN-a {pi_mse:.4g}, "
      f"hybrid {hyb_mse:.4g}")
print(f"test RMS error of the reconstruction, % of the ranges of h3, h4: PI-ESN-a "
      f"{hidden_rmse[0]:.1%}, {hidden_rmse[1]:.1%}; hybrid {hybrid_rmse[0]:.1%}, "
      f"{hybrid_rmse[1]:.1%}")

# %%
# Measured, hidden truth, reconstruction and ESN
# ----------------------------------------------
# :func:`~sklearn_piesn.plotting.plot_prediction` draws the noise-free truth,
# the free runs and their errors: the measured levels h1, h2 with their noisy
# measurements, then the hidden h3, h4, which only the physics-informed
# models predict.
t = data.t[n:]
fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True, layout="constrained")
for j in range(2):
    axes[j].plot(t, data.Y[n:, j], color="0.65", lw=0.5, label="measured (1% noise)")
panels = dict(boundaries={"collocation | test": t[nf]}, time_unit="s")
plot_prediction(t, truth[:, :2], {"ESN": E, "PI-ESN-a": S[:, :2], "hybrid": H[:, :2]},
                axes=axes[:2], output_names=data.state_names[:2],
                output_units=data.state_units[:2], **panels)
plot_prediction(t, truth[:, 2:], {"PI-ESN-a reconstruction": S[:, 2:],
                                  "hybrid reconstruction": H[:, 2:]},
                axes=axes[2:], output_names=data.state_names[2:],
                output_units=data.state_units[2:], **panels)
axes[1].set_xlabel("")  # the panels share the time axis at the bottom
fig.suptitle("Four-tank, h3 and h4 unmeasured: free runs from the end of the 800 measured steps")
plt.show()

# %%
# What this build shows
# ---------------------
better = pi_mse <= 0.5 * esn_mse
print(("The PI-ESN-a predicts the measured levels with at most half the ESN's test error"
       if better else
       "In this build the PI-ESN-a does NOT halve the ESN's test error on the measured levels")
      + f" ({pi_mse:.4f} against {esn_mse:.4f} cm^2).")
print(("It reconstructs both hidden levels within 5% of their ranges."
       if np.all(hidden_rmse <= 0.05) else
       "Its reconstruction of the hidden levels is off by more than 5% of their ranges "
       f"(h3 {hidden_rmse[0]:.1%}, h4 {hidden_rmse[1]:.1%})."))
print(f"The hybrid estimator, whose rule chose {hyb.model_choice_.winner.label}, "
      + ("halves the ESN's test error" if hyb_mse <= 0.5 * esn_mse else
         "does NOT halve the ESN's test error")
      + f" ({hyb_mse:.3g} against {esn_mse:.4f} cm^2) and reconstructs h3 and h4 within "
      f"{hybrid_rmse.max():.1%} of their ranges.")
