"""
A plant whose equations miss a term: the hybrid model
=====================================================

A tank filled by a pump and drained through an orifice,

.. math::

    A \\dot h = k\\, u - a \\sqrt{2 g h} - c\\, h

where the user's equations know the pump and the orifice but not the small
seepage ``c h`` through the tank's wall.  The physics alone, which drains
the tank too slowly, then drifts above the measured level; an echo state network alone has only 400 measured
steps to learn the whole plant from.

:class:`~sklearn_piesn.HybridESNRegressor` keeps the user's equations as the
backbone of every step, ``h_hat[n] = Phi(h_hat[n-1], u[n-1]) + correction``,
and trains the network only on what they miss.  Its ``fit`` compares the
plain ESN, the physics alone, the physics with a linear error term whose
coefficients it estimates (``error_term="linear"``, the default: the seepage
``c h`` is such a term) and each hybrid variant on held-out blocks of the
record (its end and the blocks before it) and keeps the simplest within one
standard error of the best (``model_choice_``).  The same rule without the
error term (``error_term=None``) shows what the network alone learns.
Every number below is computed when the page is built.
"""

import os
import warnings

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.plotting import plot_prediction
from sklearn_piesn.systems import ODEPlant, namespace

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"
A, K, A_OUT, G, DT, SEEPAGE = 30.0, 3.0, 0.1, 981.0, 1.0, 0.02


def tank(y, u, seepage=0.0):
    """dh/dt for numpy arrays and torch tensors alike (``namespace``)."""
    xp = namespace(y, u)
    h = xp.relu(y[..., 0])  # a free run may dip below zero: no sqrt of negatives
    return xp.stack([(K * u[..., 0] - A_OUT * xp.sqrt(2 * G * h + 1e-9)
                      - seepage * h) / A])


def true_tank(y, u):
    return tank(y, u, seepage=SEEPAGE)


spec = dict(states=("h",), inputs=("u",), units={"h": "cm", "u": "V"},
            bounds={"h": (0.0, 60.0), "u": (0.5, 5.0)}, default_dt=DT)
truth = ODEPlant(true_tank, **spec)      # what the rig does
user = ODEPlant(tank, **spec)            # what the user's equations say

# %%
# Data from the true plant, with 1% sensor noise
# ----------------------------------------------
n_train, n_test = 400, 1000 if FAST else 2000
U = aprbs(n_train + n_test, 0.5, 5.0, 40, 100, random_state=3)
Y_true = truth.simulate(U, y0=[10.0], method="LSODA")
rng = np.random.default_rng(0)
Y = Y_true + rng.normal(0.0, 0.01 * np.ptp(Y_true), Y_true.shape)

# %%
# The plain ESN, the physics alone and the hybrid, on the same reservoir
# ----------------------------------------------------------------------
params = dict(n_reservoir=100, spectral_radius=0.8, input_scaling=0.2,
              feedback_scaling=0.2, ridge=1e-6, washout=30, random_state=0,
              input_range=user.input_bounds, output_range=user.state_bounds)
esn = ESNRegressor(**params).fit(U[:n_train], Y[:n_train])
hybrid = HybridESNRegressor(**params, residual=user.residual(DT, scheme="rk4"))
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    hybrid.fit(U[:n_train], Y[:n_train])
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    network = HybridESNRegressor(**params, residual=user.residual(DT, scheme="rk4"),
                                 error_term=None).fit(U[:n_train], Y[:n_train])
history = dict(U_past=U[:n_train], Y_past=Y[:n_train])
preds = {
    "ESN": esn.predict(U[n_train:], **history),
    "physics alone": hybrid.predict_physics(U[n_train:], **history),
    "default": hybrid.predict(U[n_train:], **history),
    "hybrid (error_term=None)": network.predict(U[n_train:], **history),
}
test = {name: float(np.mean((P - Y_true[n_train:]) ** 2)) for name, P in preds.items()}
for name, value in test.items():
    print(f"{name:24s} test MSE against the noise-free level: {value:.3g} cm^2")
choice = hybrid.model_choice_
print(f"The rule chose: {choice.winner.label} (best of each kind on the held-out "
      f"blocks: {choice.summary()}); without the error term: "
      f"{network.model_choice_.winner.label}.")
for w in caught:
    print("Warning:", w.message)
best = min(test, key=test.get)
print(f"Lowest test MSE: {best}.")

# %%
# How much of the prediction is physics
# -------------------------------------
# ``predict_components`` splits a hybrid's prediction into the physics'
# one-step prediction from the model's own previous level and the
# network's correction, which here stands in for the seepage.
if network.model_choice_.winner.kind == "hybrid":
    parts = network.predict_components(U[n_train:], **history)
    print(f"correction: RMS {np.sqrt(np.mean(parts.correction ** 2)):.3g} cm; "
          f"correction_share_ {network.correction_share_[0]:.3g} of the level's variation")

t = DT * np.arange(len(U))
plot_prediction(t[n_train:], Y_true[n_train:], preds, output_names=["h"],
                output_units=["cm"], time_unit="s",
                title="A tank whose equations miss the seepage")
plt.show()
