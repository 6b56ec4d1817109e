"""
A grid search that respects time
================================

The dissertation chose the input and feedback scalings and the ridge factor by
grid search on a contiguous split: the first 500 measured steps train, the
next 300 validate, scored as a free run.  :mod:`sklearn_piesn.model_selection`
does this with scikit-learn's machinery; shuffled or interleaved folds would
leak the future into the past.  The numbers printed below are computed when
the page is built.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, PhysicsInformedESNRegressor
from sklearn_piesn.datasets import make_van_der_pol
from sklearn_piesn.model_selection import ContiguousSplit, grid_search

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"

data = make_van_der_pol(n_colloc=1000 if FAST else 2000, n_test=1000 if FAST else 3000)
n = 800
U, Y = data.U[:n], data.Y[:n]
scalings = [0.05, 0.2, 0.4] if FAST else [0.05, 0.1, 0.2, 0.3, 0.4, 0.6]
grid = {"input_scaling": scalings, "feedback_scaling": scalings,
        "ridge": [1e-6, 1e-4] if FAST else [1e-7, 1e-5, 1e-3]}
base = ESNRegressor(n_reservoir=50 if FAST else 100, spectral_radius=0.8, washout=50,
                    random_state=0)

# %%
# The search: 500 steps fit, 300 validate (with 50 measured steps of history)
search = grid_search(base, U, Y, param_grid=grid,
                     cv=ContiguousSplit(n_train=500, n_val=300, history=50))
print("best:", search.best_params_, "validation R^2 %.3f" % search.best_score_)

# %%
# The validation score over input and feedback scaling, at the best ridge
res = search.cv_results_
best_ridge = search.best_params_["ridge"]
S = np.full((len(scalings), len(scalings)), np.nan)
for p, s in zip(res["params"], res["mean_test_score"]):
    if p["ridge"] == best_ridge:
        S[scalings.index(p["input_scaling"]), scalings.index(p["feedback_scaling"])] = s
# R^2 runs from 1 down to minus infinity, and a free run charged for leaving
# the plant's range can score far below 0; -log10(1 - R^2) keeps every
# candidate apart (0 is R^2 = 0, 1 is R^2 = 0.9, 2 is R^2 = 0.99)
fig, ax = plt.subplots(figsize=(5, 4), layout="constrained")
im = ax.imshow(-np.log10(1.0 - S), origin="lower", cmap="viridis")
ax.set_xticks(range(len(scalings)), scalings)
ax.set_yticks(range(len(scalings)), scalings)
ax.set_xlabel(r"feedback scaling $\delta_{fb}$")
ax.set_ylabel(r"input scaling $\delta_{in}$")
ax.set_title(f"validation R$^2$ of the free run, as a log scale (ridge {best_ridge:g})")
fig.colorbar(im, ax=ax, label=r"$-\log_{10}(1 - R^2)$")
plt.show()

# %%
# The best network (refit on all 800 steps), then physics on top of it
best = search.best_estimator_
residual = data.plant.residual(data.dt, scheme="euler")
pi = PhysicsInformedESNRegressor(**best.get_params(), residual=residual)
pi.fit(U, Y, u_colloc=[data.u_colloc])
test = slice(n + len(data.u_colloc), None)
mse = {}
for name, m in [("ESN (searched)", best), ("PI-ESN-a", pi)]:
    P = m.predict(data.U[n:], U_past=U, Y_past=Y)
    mse[name] = np.mean((P[len(data.u_colloc):] - data.Y[test]) ** 2)
    print(f"{name:15s} test MSE {mse[name]:.4g}")
print("In this build the physics "
      + (f"lowers the searched ESN's test MSE by "
         f"{100 * (1 - mse['PI-ESN-a'] / mse['ESN (searched)']):.0f}%."
         if mse["PI-ESN-a"] < mse["ESN (searched)"] else "does NOT lower the test MSE."))
