"""A simulated stirred-tank reactor whose equations miss a heat loss and whose sensor saturates.

A second rig of the package's own, unlike the cascaded tanks of
:mod:`sklearn_piesn._experiments._rig` in every respect that matters to a
hybrid model: an exothermic first-order reaction ``A -> B`` in a cooled
continuous stirred tank (the textbook reactor of Seborg, Edgar, Mellichamp
and Doyle, *Process Dynamics and Control*, and of many MPC studies), whose
rate grows exponentially with the temperature (Arrhenius), so the physics is
stiff in one direction and a wrong parameter moves the whole steady-state
map.  The coolant temperature ``Tc`` (K) is the input; the reactor
temperature ``T`` (K) is the only measurement, and the concentration ``C``
of ``A`` (mol/L) is hidden.  The rig does two things that the user's
equations (:class:`StirredTank`) do not know:

- the reactor loses heat through its wall to the hall at :data:`T_AMBIENT`,
  at the rate :data:`HEAT_LOSS` ``(T - T_ambient)``;
- the temperature sensor reads at most :data:`SENSOR_MAX`: the measurement
  is ``min(T + e, SENSOR_MAX)``, noise ``e`` included.

The user's cooling coefficient ``ua`` is a guess 0.8-1.2 x the truth and is
estimated from the data; every other coefficient is the truth.
"""

import numpy as np

from ..datasets import aprbs
from ..systems import Plant, namespace
from ._rig import rig_scores

__all__ = ["StirredTank", "simulate_reactor", "reactor_run"]

#: Sampling time, minutes.
DT = 0.05
#: The hall's temperature and the wall's heat-loss rate the user's equations lack, K and 1/min.
T_AMBIENT, HEAT_LOSS = 300.0, 0.3
#: The top of the temperature sensor's range, K.
SENSOR_MAX = 325.0
#: The coolant temperature's range, K.
TC_LOW, TC_HIGH = 290.0, 305.0
#: The state the record starts from: C (mol/L), T (K).
X0 = (0.9, 320.0)
#: The coefficient estimated.
ESTIMATE = ("ua",)
#: The echo state network of every model.
ESN = dict(n_reservoir=200, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
           feedback_scaling=0.2, bias_scaling=0.0, ridge=1e-5, washout=50)


class StirredTank(Plant):
    r"""The user's equations of the reactor: a cooled CSTR, ``A -> B``, no heat loss.

    .. math::

        \dot C = \frac{q}{V} (C_f - C) - r, \qquad
        \dot T = \frac{q}{V} (T_f - T) + \frac{-\Delta H}{\rho c_p} r
                 + \frac{UA}{V \rho c_p} (T_c - T), \qquad
        r = k_0 e^{-E/(R T)} C

    with ``q/V = 1 /min``, ``C_f = 1 mol/L``, ``T_f = 350 K``,
    ``-dH/(rho c_p) = 209.2 K L/mol``, ``E/R = 8750 K``,
    ``k_0 = 7.2e10 /min`` and ``UA/(V rho c_p)`` the parameter ``ua``
    (2.092 /min).  States ``C`` (mol/L) and ``T`` (K), input ``Tc`` (K), time
    in minutes.

    Examples
    --------
    Half the feed converted at 350 K with the coolant at 300 K is the
    textbook's (unstable) steady state: both derivatives vanish, to the
    three digits of its coefficients.

    >>> import numpy as np
    >>> from sklearn_piesn._experiments._reactor import StirredTank
    >>> StirredTank().rhs(np.array([0.5, 350.0]), np.array([300.0])).round(3)
    array([ 0.   , -0.007])
    """

    state_names, state_units = ("C", "T"), ("mol/L", "K")
    input_names, input_units = ("Tc",), ("K",)
    state_bounds = np.array([[0.0, 300.0], [1.0, 500.0]])
    input_bounds = np.array([[TC_LOW], [TC_HIGH]])
    default_dt = DT

    def __init__(self, ua=2.092, heat_loss=0.0):
        self.ua, self.heat_loss = ua, heat_loss

    def rhs(self, y, u):
        """:math:`(\\dot C, \\dot T)`, numpy, torch or CasADi alike."""
        xp = namespace(y, u)
        C, T = y[..., 0], y[..., 1]
        rate = 7.2e10 * xp.exp(-8750.0 / T) * C
        dT = (1.0 * (350.0 - T) + 209.2 * rate + self.ua * (u[..., 0] - T)
              - self.heat_loss * (T - T_AMBIENT))
        return xp.stack([1.0 * (1.0 - C) - rate, dT])


def simulate_reactor(U, noise, rng):
    """The reactor's true states and its saturated, noisy temperature reading.

    Parameters
    ----------
    U : ndarray of shape (n_steps, 1)
        Coolant temperature, K, held over each sample.
    noise : float
        Standard deviation of the sensor noise, K.
    rng : numpy.random.Generator
        Draws the noise.

    Returns
    -------
    X : ndarray of shape (n_steps, 2)
        ``C`` and ``T`` at each sample (LSODA, from :data:`X0`), with the
        heat loss.
    y : ndarray of shape (n_steps, 1)
        ``min(T + e, SENSOR_MAX)``.
    """
    X = StirredTank(heat_loss=HEAT_LOSS).simulate(U, y0=X0, method="LSODA")
    y = np.minimum(X[:, 1:] + rng.normal(0.0, noise, (len(U), 1)), SENSOR_MAX)
    return X, y


def reactor_run(task):
    """One run: the ESN, the physics alone (user's, estimated) and the default hybrid.

    Parameters
    ----------
    task : dict
        ``seed`` (the reservoir, the two APRBS coolant signals, the noise and
        the user's guess of ``ua``), ``noise`` (K), and optionally
        ``n_train`` and ``n_val`` (default 1000 and 2000 samples) and
        ``sensor_range`` (True: the hybrid is told that the sensor reads at
        most :data:`SENSOR_MAX`).

    Returns
    -------
    dict
        The task; the validation RMSE (K, against the sensor's noise-free
        reading ``min(T, SENSOR_MAX)``, over the ``n_val`` samples after the
        training record, predicted in free run from it; infinite for a free
        run that diverged) of ``esn``, ``user``, ``estimated`` and
        ``hybrid``; the rule's ``winner``; ``ua``, the user's guess as a
        multiple of the truth, and ``ua_estimated``; and ``saturated``, the
        share of training samples at the sensor's top.
    """
    seed, noise = task["seed"], task["noise"]
    n_train, n_val = task.get("n_train", 1000), task.get("n_val", 2000)
    rng = np.random.default_rng(seed)
    U = np.vstack([aprbs(n_train, TC_LOW, TC_HIGH, 20, 80, random_state=2 * seed),
                   aprbs(n_val, TC_LOW, TC_HIGH, 20, 80, random_state=2 * seed + 1)])
    X, Y = simulate_reactor(U, noise, rng)
    truth = np.minimum(X[n_train:, 1:], SENSOR_MAX)
    factor = rng.uniform(0.8, 1.2)
    guess = StirredTank(ua=2.092 * factor)
    kw = dict(ESN, input_range=StirredTank.input_bounds,
              output_range=np.array([[300.0], [SENSOR_MAX]]), random_state=seed)
    sensor = (None, SENSOR_MAX) if task.get("sensor_range") else None
    scores, hyb = rig_scores(kw, guess.residual(DT, scheme="rk4", estimate=ESTIMATE), [1],
                             U[:n_train], Y[:n_train], U[n_train:], truth, sensor)
    return dict(task, **scores, ua=factor,
                ua_estimated=hyb.physics_params_["ua"].value / 2.092,
                saturated=float(np.mean(Y[:n_train] >= SENSOR_MAX)))
