"""A simulated cascaded-tanks rig whose equations miss overflow and whose sensor saturates.

The rig is simulated after the cascaded-tanks benchmark of Schoukens,
Mattson, Wigren and Noël (2016): a pump (input ``u``, V) fills an upper tank,
which drains into a lower one, whose level sensor (output ``y``, V) is the
only measurement.  Levels are in the sensor's volts.  The rig does three
things that the user's equations (:class:`CascadedTanks`) do not know:

- the upper tank overflows at :data:`X1_MAX`: what the pump delivers beyond
  it spills, and a share :data:`OVERFLOW_SHARE` of the spill lands in the
  lower tank;
- the lower tank overflows at :data:`X2_MAX`;
- the sensor saturates: the measurement is ``clip(x2 + e, 0, SENSOR_MAX)``,
  noise ``e`` included.

With the default APRBS pump signal between 0 and 10 V the upper tank is full
about a fifth of the time and the sensor saturated a few per cent of it.
"""

import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from .. import ESNRegressor, HybridESNRegressor
from ..datasets import aprbs
from ..systems import Plant, namespace

__all__ = ["CascadedTanks", "simulate_rig", "rig_run", "rig_scores", "TRUE_K"]

#: Sampling time of the benchmark, s.
DT = 4.0
#: Integration substeps of the simulated rig per sample.
SUBSTEPS = 40
#: Overflow levels of the upper and lower tank, and the sensor's top, V.
X1_MAX, X2_MAX, SENSOR_MAX = 10.0, 11.0, 10.0
#: Share of the upper tank's spill that lands in the lower tank.
OVERFLOW_SHARE = 0.5
#: The rig's true coefficients.
TRUE_K = dict(k1=0.06, k2=0.06, k3=0.07, k4=0.03)
U_LOW, U_HIGH = 0.0, 10.0
#: The coefficients estimated.  ``k2`` stays the user's guess: with the upper
#: tank unmeasured, ``(k1, k2, k4)`` and ``(k1 c, k2 / c, k4 c^2)`` predict
#: the same output, so one of the three must be fixed.
ESTIMATE = ("k1", "k3", "k4")
#: The echo state network of every model (the four-tank's settings at N_x 200).
ESN = dict(n_reservoir=200, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
           feedback_scaling=0.2, bias_scaling=0.0, ridge=1e-5, washout=50)


class CascadedTanks(Plant):
    r"""The user's equations of the rig: two tanks in cascade, no overflow.

    .. math::

        \dot x_1 = -k_1 \sqrt{x_1} + k_4 u, \qquad
        \dot x_2 = k_2 \sqrt{x_1} - k_3 \sqrt{x_2}

    States: the upper and lower levels ``x1, x2`` in the sensor's volts;
    input: the pump voltage ``u``; time in seconds.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn._experiments._rig import CascadedTanks
    >>> CascadedTanks().rhs(np.array([4.0, 1.0]), np.array([5.0])).round(4)
    array([0.03, 0.05])
    """

    state_names, state_units = ("x1", "x2"), ("V", "V")
    input_names, input_units = ("u",), ("V",)
    state_bounds = np.array([[0.0, 0.0], [X1_MAX, SENSOR_MAX]])
    input_bounds = np.array([[U_LOW], [U_HIGH]])
    default_dt = DT

    def __init__(self, k1=0.06, k2=0.06, k3=0.07, k4=0.03):
        self.k1, self.k2, self.k3, self.k4 = k1, k2, k3, k4

    def rhs(self, y, u):
        """:math:`(\\dot x_1, \\dot x_2)`, numpy, torch or CasADi alike."""
        xp = namespace(y, u)
        # a free run may dip below an empty tank: no outflow there
        r1 = (xp.relu(y[..., 0]) + 1e-9) ** 0.5
        r2 = (xp.relu(y[..., 1]) + 1e-9) ** 0.5
        return xp.stack([-self.k1 * r1 + self.k4 * u[..., 0],
                         self.k2 * r1 - self.k3 * r2])


def simulate_rig(U, x0, noise, rng):
    """The rig's levels and its saturated, noisy sensor reading.

    Parameters
    ----------
    U : ndarray of shape (n_steps, 1)
        Pump voltage, held over each sample.
    x0 : sequence of 2 floats
        Levels at the first sample, V.
    noise : float
        Standard deviation of the sensor noise, V.
    rng : numpy.random.Generator

    Returns
    -------
    X : ndarray of shape (n_steps, 2)
        The levels at each sample (explicit Euler over :data:`SUBSTEPS`
        substeps, each tank capped at its overflow level).
    y : ndarray of shape (n_steps, 1)
        ``clip(x2 + e, 0, SENSOR_MAX)``.
    """
    k = TRUE_K
    h = DT / SUBSTEPS
    x = np.array(x0, dtype=float)
    X = np.empty((len(U), 2))
    for n, u in enumerate(U[:, 0]):
        X[n] = x
        for _ in range(SUBSTEPS):
            r1, r2 = np.sqrt(max(x[0], 0.0)), np.sqrt(max(x[1], 0.0))
            x = x + h * np.array([-k["k1"] * r1 + k["k4"] * u, k["k2"] * r1 - k["k3"] * r2])
            spill = max(x[0] - X1_MAX, 0.0)
            x[0] -= spill
            x[1] = min(x[1] + OVERFLOW_SHARE * spill, X2_MAX)
    y = np.clip(X[:, 1:] + rng.normal(0.0, noise, (len(U), 1)), 0.0, SENSOR_MAX)
    return X, y


def _rmse(P, Y):
    return float(np.sqrt(np.mean((np.asarray(P) - Y) ** 2)))


def _physics_rmse(hybrid, U, hist, Y, estimated):
    """RMSE of the physics alone; infinite where its free run diverged.

    A physics alone whose equations run away (the stirred-tank reactor's,
    which let it ignite) raises; as a baseline it is worth nothing there.
    """
    try:
        return _rmse(hybrid.predict_physics(U, **hist, estimated=estimated), Y)
    except FloatingPointError:
        return np.inf


def rig_scores(kw, residual, observed_states, U_tr, Y_tr, U_va, truth, sensor_range=None):
    """The ESN and the default hybrid on one rig record, and each model's free-run RMSE.

    Parameters
    ----------
    kw : dict
        The networks' parameters (the same reservoir for both).
    residual : callable
        The user's physics, its uncertain parameters trainable.
    observed_states : list of int
    U_tr, Y_tr : ndarray
        The training record.
    U_va : ndarray
        The inputs after it, predicted in free run from the record.
    truth : ndarray
        What the predictions are scored against.
    sensor_range : pair or None, default=None
        The hybrid's ``sensor_range`` (the physics read through the sensor).

    Returns
    -------
    scores : dict
        RMSE of ``esn``, ``user`` and ``estimated`` (the physics alone with
        the user's and the estimated parameters; infinite where it diverged)
        and ``hybrid``, and the rule's ``winner``.
    hybrid : HybridESNRegressor
        Fitted.
    """
    hist = dict(U_past=U_tr, Y_past=Y_tr)
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        esn = ESNRegressor(**kw).fit(U_tr, Y_tr)
        hyb = HybridESNRegressor(**kw, residual=residual, observed_states=observed_states,
                                 sensor_range=sensor_range).fit(U_tr, Y_tr)
        scores = dict(esn=_rmse(esn.predict(U_va, **hist), truth),
                      user=_physics_rmse(hyb, U_va, hist, truth, estimated=False),
                      estimated=_physics_rmse(hyb, U_va, hist, truth, estimated=True),
                      hybrid=_rmse(hyb.predict(U_va, **hist), truth),
                      winner=hyb.model_choice_.winner.label)
    return scores, hyb


def rig_run(task):
    """One run: the ESN, the physics alone (user's, estimated) and the default hybrid.

    Parameters
    ----------
    task : dict
        ``seed`` (the reservoir, the two APRBS signals, the noise and the
        user's guess of every coefficient, 0.7-1.3 x the truth), ``noise``
        (V), and optionally ``n_train``, ``n_val`` (default 1024 each),
        ``n_reservoir`` and ``sensor_range`` (True: the hybrid is told the
        sensor's range, 0 to :data:`SENSOR_MAX`).

    Returns
    -------
    dict
        The task, the validation RMSE (V, against the measured output, over
        the ``n_val`` samples after the training record, predicted in free
        run from it) of ``esn``, ``user``, ``estimated`` and ``hybrid``, and
        the rule's ``winner``.
    """
    seed, noise = task["seed"], task["noise"]
    n_train, n_val = task.get("n_train", 1024), task.get("n_val", 1024)
    rng = np.random.default_rng(seed)
    U = np.vstack([aprbs(n_train, U_LOW, U_HIGH, 10, 60, random_state=2 * seed),
                   aprbs(n_val, U_LOW, U_HIGH, 10, 60, random_state=2 * seed + 1)])
    _, Y = simulate_rig(U, [1.0, 1.0], noise, rng)
    guess = CascadedTanks(**{name: v * rng.uniform(0.7, 1.3) for name, v in TRUE_K.items()})
    kw = dict(ESN, input_range=CascadedTanks.input_bounds,
              output_range=np.array([[0.0], [SENSOR_MAX]]), random_state=seed)
    kw["n_reservoir"] = task.get("n_reservoir", kw["n_reservoir"])
    sensor = (0.0, SENSOR_MAX) if task.get("sensor_range") else None
    scores, _ = rig_scores(kw, guess.residual(DT, scheme="rk4", estimate=ESTIMATE), [1],
                           U[:n_train], Y[:n_train], U[n_train:], Y[n_train:], sensor)
    return dict(task, **scores)
