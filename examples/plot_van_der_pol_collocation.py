"""
Forced Van der Pol: the value of collocation inputs
===================================================

The physics loss needs only *inputs*: wherever the plant will be driven, the
network can be checked against the equations without a single measurement.
Here the forced Van der Pol oscillator (dissertation eq. 40) is learned from
800 measured steps, and the PI-ESN-a is given more and more collocation steps
after them.  The test region is the same for every network.

Every number on this page is computed when the page is built (the fast build
of the documentation tries fewer collocation sizes on the same data); the
printed sentences say what these numbers show.
"""

import os
import warnings

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, OutputRangeWarning, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_van_der_pol
from sklearn_piesn.plotting import plot_prediction

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

n = 800
n_colloc_max = 2000
data = make_van_der_pol(n_colloc=n_colloc_max, n_test=3000)
U, Y = data.U[:n], data.Y[:n]
test = slice(n + n_colloc_max, None)
params = dict(n_reservoir=200, spectral_radius=0.8, input_scaling=0.1,
              feedback_scaling=1.0, ridge=1e-4, washout=50,
              # known ranges: the input bounds and the plant's operating envelope
              input_range=data.input_range, output_range=data.output_range,
              random_state=1)
residual = data.plant.residual(data.dt, scheme="euler")

# %%
# More collocation steps
# ----------------------
# ``n_f = 0`` is the plain ESN.  Each PI-ESN-a uses the first ``n_f``
# collocation inputs after the training data.
sizes = [0, 500, 2000] if FAST else [0, 250, 500, 1000, 2000]
test_mse, preds = [], {}
for n_f in sizes:
    if n_f == 0:
        model = ESNRegressor(**params).fit(U, Y)
    else:
        model = PhysicsInformedESNRegressor(**params, residual=residual)
        model.fit(U, Y, u_colloc=[data.U[n:n + n_f]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", OutputRangeWarning)
        P = model.predict(data.U[n:], U_past=U, Y_past=Y)
    if caught:  # said below, with the model's error, instead of as a bare warning
        print(f"N_f = {n_f:5d}: the free run leaves the output range by far (an unstable "
              "feedback loop); its error counts in the MSE")
    test_mse.append(np.mean((P[n_colloc_max:] - data.Y[test]) ** 2))
    preds["ESN" if n_f == 0 else f"PI-ESN-a, N_f={n_f}"] = P
    print(f"N_f = {n_f:5d}: test MSE {test_mse[-1]:.4f}")

best = sizes[int(np.argmin(test_mse))]
print("In this build the lowest test MSE is the "
      + ("plain ESN's: the collocation inputs did not help." if best == 0
         else f"PI-ESN-a's with N_f = {best}."))

fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
bars = ax.bar([str(s) for s in sizes], test_mse,
              color=["tab:red"] + ["tab:blue"] * (len(sizes) - 1))
ax.legend(bars[:2], ["ESN", "PI-ESN-a"], fontsize=8)
ax.set_yscale("log")
ax.set_xlabel("collocation steps $N_f$ (0 = plain ESN)")
ax.set_ylabel("test MSE [dimensionless]")
ax.set_title("Forced Van der Pol: test error against $N_f$")
plt.show()

# %%
# The predictions
# ---------------
# The background shows each model's absolute error; the dotted line is where
# the longest collocation region ends and the test region begins.
keep = {k: preds[k] for k in ("ESN", f"PI-ESN-a, N_f={sizes[-1]}")}
plot_prediction(data.t[n:], data.Y[n:], keep,
                boundaries={"collocation | test": data.t[n + n_colloc_max]},
                output_names=data.plant.state_names, output_units=("dimensionless",) * 2,
                time_unit="s", title="Forced Van der Pol: the ESN and the PI-ESN-a over "
                                     "the collocation and test inputs")
plt.show()

# %%
# Collocation inputs that cover the operating range
# -------------------------------------------------
# The dissertation (fig. 30) found N_f = 2000 worse than 1000 or 1500; the
# line printed above says which size did best in this build.  Where the
# inputs go may matter as much as how many there are: the test region may
# force the oscillator at levels that neither training nor collocation
# visited (the lines below print whether it does).  The physics needs no
# measurement, so collocation inputs can be *designed*: here a second
# collocation sequence, an APRBS over the whole input range, starts from the
# same end of the training data (``u_colloc`` takes a list of futures of the
# training sequence).  Whether it helps is measured, not assumed: the printed
# verdict compares it with the longest plain collocation run.
from sklearn_piesn.datasets import aprbs  # noqa: E402

seen = np.unique(data.U[:n + n_colloc_max])
unseen = np.unique(data.U[test])
print(f"input levels of training + collocation: {np.round(seen, 2)}")
print(f"input levels of the test region: {np.round(unseen, 2)}; above any seen before: "
      f"{np.round(unseen[unseen > seen.max()], 2)}")
designed = aprbs(n_colloc_max, *data.input_range, 500, 800, random_state=99)
cover = PhysicsInformedESNRegressor(**params, residual=residual)
cover.fit(U, Y, u_colloc=[data.U[n:n + n_colloc_max], designed])
P = cover.predict(data.U[n:], U_past=U, Y_past=Y)
mse_cover = np.mean((P[n_colloc_max:] - data.Y[test]) ** 2)
print(f"PI-ESN-a with the designed collocation inputs: test MSE {mse_cover:.3g} against "
      f"{test_mse[-1]:.3g} without them: the designed inputs "
      + ("help here." if mse_cover < test_mse[-1] else "do NOT help in this build."))
plot_prediction(data.t[n:], data.Y[n:],
                {"PI-ESN-a, N_f=%d" % sizes[-1]: preds[f"PI-ESN-a, N_f={sizes[-1]}"],
                 "PI-ESN-a, + designed inputs": P},
                boundaries={"collocation | test": data.t[n + n_colloc_max]},
                output_names=data.plant.state_names, output_units=("dimensionless",) * 2,
                time_unit="s", title="Forced Van der Pol: collocation inputs as recorded "
                                     "and with a designed sequence added")
plt.show()
