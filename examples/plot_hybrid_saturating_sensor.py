"""
A sensor that saturates: ``sensor_range``
=========================================

A tank filled by a pump and drained through a valve,

.. math::

    A \\dot h = k\\, u - s\\, a \\sqrt{2 g h} - c\\, h,

whose level sensor reads at most 12 cm: above it, the record says 12 cm
while the level goes on rising.  The user's equations miss the seepage
``c h`` and guess the outlet area ``a`` 30% large (estimated).

Read as the level, the clipped record misleads the physics: the estimate of
``a`` is biased, and a history that ends saturated starts the physics at
12 cm.  Told where the sensor saturates (``sensor_range=(None, 12.0)``), the
:class:`~sklearn_piesn.HybridESNRegressor` steps the level itself, fits
its correction only where the sensor reads the level, and reports every
output as the sensor would read it; ``predict_states`` gives the level.
Every number below is computed when the page is built, except the
benchmark's in the last section.
"""

import os
import warnings

import matplotlib.pyplot as plt
import numpy as np

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.exceptions import ModelChoiceWarning
from sklearn_piesn.systems import Plant, namespace

FAST = os.environ.get("PIESN_EXAMPLES_FAST") == "1"
TOP, DT = 12.0, 2.0   # the sensor's top (cm), the sampling time (s)
#: ``bench_new_plants.py``'s seed 3, where the record saturates less often
#: than the test (6% against 19%) and, without the range, the hybrid did worst
SEED = 3


class DrainedTank(Plant):
    """The rig's equations, seepage ``c h`` included; the user's set ``c = 0``."""

    state_names, state_units = ("h",), ("cm",)
    input_names, input_units = ("pump", "valve"), ("V", "-")
    state_bounds = np.array([[0.0], [40.0]])
    input_bounds = np.array([[0.5, 0.2], [5.0, 1.0]])
    default_dt = DT

    def __init__(self, a=0.12, c=0.15):
        self.a, self.c = a, c

    def rhs(self, y, u):
        xp = namespace(y, u)
        level = xp.relu(y[..., 0])   # a free run may dip below empty
        outflow = u[..., 1] * self.a * xp.sqrt(1962.0 * level + 1e-9)
        return xp.stack([(3.0 * u[..., 0] - outflow - self.c * level) / 30.0])


rig = DrainedTank()
users = DrainedTank(a=0.156, c=0.0)   # no seepage, the outlet guessed 30% large

# %%
# The record: 2% noise, then the sensor's clip
# --------------------------------------------
n_train, n_test = 800, 400 if FAST else 800
n = n_train + n_test
U = np.hstack([aprbs(n, 0.5, 5.0, 15, 60, random_state=SEED),
               aprbs(n, 0.2, 1.0, 20, 80, random_state=SEED + 100)])
H = rig.simulate(U, y0=[5.0], method="LSODA")
noise = np.random.default_rng(SEED).normal(0.0, 0.02 * np.ptp(H), H.shape)
Y = np.minimum(H + noise, TOP)            # what the sensor records
reading = np.minimum(H, TOP)              # its noise-free reading: the target
print(f"The sensor is saturated in {np.mean(Y[:n_train] >= TOP):.0%} of the record and "
      f"{np.mean(reading[n_train:] >= TOP):.0%} of the test; the level reaches "
      f"{H.max():.1f} cm.")

# %%
# The ESN and the default with and without the sensor's range
# -----------------------------------------------------------
# The same reservoir for all; the outlet area is estimated in both fits.
params = dict(n_reservoir=150, spectral_radius=0.8, input_scaling=0.3, feedback_scaling=0.2,
              ridge=1e-6, washout=50, random_state=SEED,
              input_range=rig.input_bounds, output_range=rig.state_bounds)
history = dict(U_past=U[:n_train], Y_past=Y[:n_train])
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    esn = ESNRegressor(**params).fit(U[:n_train], Y[:n_train])
for w in caught:   # the ESN too says the record looks clipped: it has no sensor_range
    print(f"ESN: {w.category.__name__}: {w.message}")
preds, models = {"ESN": esn.predict(U[n_train:], **history)}, {}
for name, sensor_range in (("without the range", None), ("with the range", (None, TOP))):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = HybridESNRegressor(**params, sensor_range=sensor_range,
                                 residual=users.residual(DT, scheme="rk4", estimate=("a",)))
        est.fit(U[:n_train], Y[:n_train])
    for w in caught:   # without the range, the fit says the record looks clipped
        if not issubclass(w.category, ModelChoiceWarning):
            print(f"{name}: {w.category.__name__}: {w.message}")
    models[name] = est
    preds[f"default, {name}"] = est.predict(U[n_train:], **history)
    preds[f"physics alone, {name}"] = est.predict_physics(U[n_train:], **history)
    a_alone = est.physics_params_['a'].value
    print(f"{name}: the rule chose {est.model_choice_.winner.label}; outlet area estimated "
          f"alone {a_alone:.4f} (the rig's is 0.12"
          + (": a larger one stands in for the missing seepage)" if a_alone > 0.12 else ")"),
          end="")
    if est.error_term_residual_ is not None:
        print(", with the linear error term, which models the seepage, "
              f"{est.error_term_residual_.parameter_values()['a']:.4f}", end="")
    print()
for label, P in preds.items():
    mse = float(np.mean((P - reading[n_train:]) ** 2))
    print(f"{label:32s} test MSE against the sensor's noise-free reading: {mse:.3g} cm^2")
# Against the reading, a model that does not know the sensor is charged for
# every level it predicts above 12 cm, even a right one.  Against the rig's
# level, each default's own level: without the range its prediction is its
# level, with the range ``predict_states`` gives it.
for name, model in models.items():
    level = (model.predict_states(U[n_train:], **history) if name == "with the range"
             else preds[f"default, {name}"])
    print(f"default, {name}: test MSE of its level against the rig's: "
          f"{float(np.mean((level[:, 0] - H[n_train:, 0]) ** 2)):.3g} cm^2")

# %%
# What the sensor reads, and the level above it
# ---------------------------------------------
# ``predict`` reads through the sensor; ``predict_states`` is the level the
# physics steps, which goes on above the sensor's top.  No reading constrains
# the level up there: it is the chosen model's (the physics with its error
# term or its correction) extrapolated, and may miss the rig's peak.
levels = models["with the range"].predict_states(U[n_train:], **history)
t = DT * np.arange(n_train, n) / 60.0
fig, ax = plt.subplots(figsize=(9, 4.5))
ax.plot(t, H[n_train:, 0], color="0.6", lw=3, label="level (the rig)")
ax.plot(t, reading[n_train:, 0], color="k", lw=1.2, label="sensor reading (noise-free)")
for label, style in (("ESN", dict(color="tab:blue", ls="-")),
                     ("default, without the range", dict(color="tab:red", ls="--")),
                     ("default, with the range", dict(color="tab:green", ls="-"))):
    ax.plot(t, preds[label][:, 0], lw=1.2, label=label, **style)
ax.plot(t, levels[:, 0], color="darkgreen", ls=":", lw=2.2,
        label="default with the range: its level (predict_states)")
ax.axhline(TOP, color="tab:purple", ls="-.", lw=1)
ax.annotate("sensor's top, 12 cm", (t[0], TOP), xytext=(4, 4), textcoords="offset points",
            color="tab:purple")
ax.set_xlabel("time (min)")
ax.set_ylabel("h (cm)")
ax.set_title("A level sensor that saturates at 12 cm: free run over the test")
ax.legend(loc="upper left", fontsize=8, ncol=2)
fig.tight_layout()
plt.show()

# %%
# Measured by the benchmark, not on this page: over its five seeds
# (``benchmarks/bench_new_plants.py``, rows ``saturating`` and
# ``saturating-known``) the default's mean test MSE falls
# from 1.34 to 1.06e-10 cm^2 without noise and from 1.1 to 0.00235 cm^2 with
# 2% when the range is given (the rule taking the physics with its linear
# error term: the seepage is linear in the level), against the ESN's 2.1 and
# 0.943 and the estimated physics' 0.25 and 0.249 (read through the same
# sensor).  Without the error term the hybrid's fell from 2.11 to 0.0781 and
# from 1.24 to 0.194.
