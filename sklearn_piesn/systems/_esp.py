"""Electric submersible pump (ESP) lifted oil well (dissertation eq. 42-44)."""

import numpy as np
from scipy.optimize import brentq
from sklearn.utils import Bunch

from .._arguments import store_arguments
from .._backend import namespace
from ._base import Plant

__all__ = ["ElectricSubmersiblePump"]

# Smoothing scales of the guards (see _signed_sqrt, _friction_power). Both are
# far below the plant's operating values (pressure differences ~1e5-1e7 Pa,
# flows ~1e-2 m^3/s), so the relative change of the model there is < 1e-10.
_DP_EPS = 1.0  # Pa
_Q_EPS = 1e-8  # m^3/s


def _signed_sqrt(x):
    """Smooth ``sign(x) sqrt(|x|)``: ``x (x^2 + eps^2)^(-1/4)``.

    Defined for backflow through the choke (p_wh < p_m); unlike
    ``sign(x) * sqrt(abs(x))`` its torch gradient at 0 is finite.
    """
    return x * (x * x + _DP_EPS**2) ** -0.25


def _friction_power(q):
    """Smooth ``sign(q) |q|^(7/4)``: ``q (q^2 + eps^2)^(3/8)``.

    The Blasius friction ``q^2 (mu / (rho D q))^(1/4)`` is ``|q|^(7/4)``
    up to constants; friction opposes the flow, hence the sign, and the
    smoothing keeps the gradient finite at q = 0 (for float32 too).
    """
    return q * (q * q + _Q_EPS**2) ** 0.375


class ElectricSubmersiblePump(Plant):
    r"""ESP-lifted oil well, a DAE reduced to three ODEs (dissertation eq. 42-44).

    Differential part (eq. 42):

    .. math::

        \dot p_{bh} &= \frac{\beta_1}{V_1} (q_r - q) \\
        \dot p_{wh} &= \frac{\beta_2}{V_2} (q - q_c) \\
        \dot q &= \frac{1}{M} \left(p_{bh} - p_{wh} - \rho g (h_1 + h_2)
                  - F_1 - F_2 + \rho g H\right)

    Algebraic part (eq. 43-44), see :meth:`algebraic`:

    .. math::

        q_r &= PI\, (p_r - p_{bh}), \qquad
        q_c = C_c\, z\, \mathrm{sign}(p_{wh} - p_m) \sqrt{|p_{wh} - p_m|} \\
        F_i &= 0.158\, \frac{\rho L_i q^2}{D_i A_i^2}
               \left(\frac{\mu}{\rho D_i q}\right)^{1/4}, \quad i = 1, 2 \\
        H &= C_H \left(c_0 + c_1 q_0 - c_2 q_0^2\right) (f / f_0)^2, \quad
        q_0 = \frac{q}{C_Q} \frac{f_0}{f} \\
        C_H &= 1 - 0.03 \mu, \quad
        C_Q = 2.7944 \mu^4 - 6.8104 \mu^3 + 6.0032 \mu^2 - 2.6266 \mu + 1

    States: bottom-hole pressure ``p_bh`` (Pa), wellhead pressure ``p_wh``
    (Pa), average flow ``q`` (m^3/s); inputs: pump frequency ``f`` (Hz) and
    choke opening ``z`` (-); time in seconds.

    Parameters
    ----------
    g : float, default=9.81
        Gravity, m/s^2.
    C_c : float, default=2e-5
        Choke constant, m^3/(s Pa^0.5).
    A1, A2 : float, default=0.008107
        Pipe cross-sections below and above the pump, m^2.
    D1, D2 : float, default=0.1016
        Pipe diameters, m.
    h1, h2 : float, default=200, 800
        Heights below and above the pump, m (``h_w = h1 + h2``).
    L1, L2 : float, default=500, 1200
        Pipe lengths, m. The dissertation's table prints L2 = 1.2 m, a typo.
    V1, V2 : float, default=4.054, 9.729
        Pipe volumes, m^3.
    beta1, beta2 : float, default=1.5e9
        Bulk moduli, Pa. The dissertation prints ``V1/beta1`` in eq. 42, a
        typo for ``beta1/V1``.
    M : float, default=1.992e8
        Fluid inertia parameter, kg/m^4.
    rho : float, default=950
        Density, kg/m^3.
    p_r : float, default=1.26e7
        Reservoir pressure, Pa.
    PI : float, default=2.32e-9
        Productivity index, m^3/(s Pa). The dissertation prints 2.32e9, a typo.
    mu : float, default=0.025
        Viscosity, Pa s.
    p_m : float, default=2e6
        Manifold pressure, Pa (20 bar).
    f0 : float, default=60
        Reference pump frequency, Hz.
    c0, c1, c2 : float, default=9.5970e2, 7.4959e3, 1.2454e6
        Pump head polynomial coefficients.

    Attributes
    ----------
    state_names : ("p_bh", "p_wh", "q")
    input_names : ("f", "z")
    state_bounds : ndarray of shape (2, 3)
        Lows ``(60e5, 15e5, -0.01)`` and highs ``(140e5, 110e5, 0.02)``
        (p_bh, p_wh in Pa, q in m^3/s): the steady states
        over the input box (q 3.3e-3..1.49e-2 m^3/s, p_bh 62..112 bar, p_wh
        21..106 bar) and the transients of the dissertation's data set,
        which from its initial state can briefly reverse the flow (q < 0,
        p_bh > p_r) when the first pump frequency is low.
    input_bounds : ndarray of shape (2, 2)
        ``[[35, 0.1], [65, 1]]``: f in 35..65 Hz, z in 0.1..1.
    default_dt : float
        0.01 s (sec. 5.3.1).
    default_method : str
        ``"LSODA"``: an accurate stiff-capable integrator (the dissertation
        used the DAE solver Gekko); chosen by measurement, see
        ``benchmarks/bench_simulation.py``.

    Notes
    -----
    Guards, so that values and torch gradients are finite for every finite
    state and input (a network's prediction can be anywhere):

    - the choke's ``sign(dp) sqrt|dp|`` is ``dp (dp^2 + eps^2)^(-1/4)``
      with eps = 1 Pa, smooth through ``p_wh = p_m``;
    - the friction's ``q^2 (mu/(rho D q))^(1/4) = |q|^(7/4) (...)`` is
      written ``q (q^2 + eps^2)^(3/8)`` with eps = 1e-8 m^3/s: defined and
      opposing the flow for ``q <= 0``;
    - ``H`` is expanded as ``C_H (c0 (f/f0)^2 + c1 (q/C_Q)(f/f0) - c2
      (q/C_Q)^2)``, algebraically identical, so ``f = 0`` does not divide by
      zero.

    The raw states differ by ~9 orders of magnitude: scale a physics
    residual per state (e.g. by the spans of :attr:`state_bounds`) before
    summing its squares.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import ElectricSubmersiblePump
    >>> esp = ElectricSubmersiblePump()
    >>> y_ss = esp.steady_state(50.0, 0.5)
    >>> [f"{v:.4g}" for v in y_ss]
    ['8.311e+06', '2.99e+06', '0.00995']
    >>> Y = esp.simulate(np.tile([50.0, 0.5], (3000, 1)), y0=[70e5, 20e5, 0.01])
    >>> bool(np.allclose(Y[-1], y_ss, rtol=1e-3))
    True
    >>> round(float(esp.algebraic(y_ss, [50.0, 0.5]).H))
    592
    """

    state_names = ("p_bh", "p_wh", "q")
    state_units = ("Pa", "Pa", "m^3/s")
    input_names = ("f", "z")
    input_units = ("Hz", "-")
    default_dt = 0.01
    default_method = "LSODA"

    def __init__(
        self,
        g=9.81,
        C_c=2e-5,
        A1=0.008107,
        A2=0.008107,
        D1=0.1016,
        D2=0.1016,
        h1=200.0,
        h2=800.0,
        L1=500.0,
        L2=1200.0,
        V1=4.054,
        V2=9.729,
        beta1=1.5e9,
        beta2=1.5e9,
        M=1.992e8,
        rho=950.0,
        p_r=1.26e7,
        PI=2.32e-9,
        mu=0.025,
        p_m=2e6,
        f0=60.0,
        c0=9.5970e2,
        c1=7.4959e3,
        c2=1.2454e6,
    ):
        store_arguments(self, locals())

    @property
    def state_bounds(self):
        """Lows and highs of ``(p_bh, p_wh, q)``: 60-140 bar, 15-110 bar, -0.01-0.02 m^3/s.

        Examples
        --------
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> lo, hi = ElectricSubmersiblePump().state_bounds
        >>> (lo[:2] / 1e5).tolist(), (hi[:2] / 1e5).tolist()  # the pressures in bar
        ([60.0, 15.0], [140.0, 110.0])
        """
        return np.array([[6.0e6, 1.5e6, -0.01], [1.4e7, 1.1e7, 0.02]])

    @property
    def input_bounds(self):
        """``[[35, 0.1], [65, 1]]``: pump frequency 35-65 Hz, choke opening 0.1-1.

        Examples
        --------
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> ElectricSubmersiblePump().input_bounds
        array([[35. ,  0.1],
               [65. ,  1. ]])
        """
        return np.array([[35.0, 0.1], [65.0, 1.0]])

    def _friction_coefficients(self):
        """Constants K_i with F_i = K_i sign(q)|q|^(7/4)."""
        rho, mu = self.rho, self.mu
        return tuple(
            0.158 * rho * L / (D * A * A) * (mu / (rho * D)) ** 0.25
            for L, D, A in ((self.L1, self.D1, self.A1), (self.L2, self.D2, self.A2))
        )

    def _pump_coefficients(self):
        mu = self.mu
        C_H = 1.0 - 0.03 * mu
        C_Q = 2.7944 * mu**4 - 6.8104 * mu**3 + 6.0032 * mu**2 - 2.6266 * mu + 1.0
        return C_H, C_Q

    def _algebraic(self, p_bh, p_wh, q, f, z):
        K1, K2 = self._friction_coefficients()
        C_H, C_Q = self._pump_coefficients()
        q_r = self.PI * (self.p_r - p_bh)
        q_c = self.C_c * z * _signed_sqrt(p_wh - self.p_m)
        qf = _friction_power(q)
        F1, F2 = K1 * qf, K2 * qf
        fr = f / self.f0
        qq = q / C_Q
        H = C_H * (self.c0 * fr * fr + self.c1 * qq * fr - self.c2 * qq * qq)
        return q_r, q_c, F1, F2, H

    def algebraic(self, y, u):
        """Algebraic variables of eq. 43-44 at states ``y`` and inputs ``u``.

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., 3)
            States ``(p_bh, p_wh, q)`` in Pa, Pa, m^3/s.
        u : ndarray or torch.Tensor of shape (..., 2)
            Inputs ``(f, z)``: pump frequency in Hz, choke opening.

        Returns
        -------
        Bunch
            ``q_r`` (reservoir inflow, m^3/s), ``q_c`` (choke flow, m^3/s),
            ``F1``, ``F2`` (friction pressure drops below and above the pump,
            Pa) and ``H`` (pump head, m), each of shape (...).

        Examples
        --------
        In equilibrium the reservoir inflow, the average flow and the
        choke flow are one, :math:`q_r = q = q_c`:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> esp = ElectricSubmersiblePump()
        >>> y_ss = esp.steady_state(50.0, 0.5)
        >>> a = esp.algebraic(y_ss, [50.0, 0.5])
        >>> bool(np.isclose(a.q_r, y_ss[2]) and np.isclose(a.q_c, y_ss[2]))
        True
        >>> round(float(a.F1 + a.F2) / 1e5, 1)  # friction, bar
        15.2
        """
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        q_r, q_c, F1, F2, H = self._algebraic(y[..., 0], y[..., 1], y[..., 2], u[..., 0], u[..., 1])
        return Bunch(q_r=q_r, q_c=q_c, F1=F1, F2=F2, H=H)

    def rhs(self, y, u):
        """Right-hand side of eq. 42, batched, numpy or torch (see :meth:`Plant.rhs`).

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., 3)
            Bottom-hole and wellhead pressures (Pa) and the average flow
            (m^3/s), ``(p_bh, p_wh, q)``.
        u : ndarray or torch.Tensor of shape (..., 2)
            Pump frequency ``f`` (Hz) and choke opening ``z``.

        Returns
        -------
        dydt : same type as the inputs, shape (..., 3)
            ``(dp_bh/dt, dp_wh/dt)`` in Pa/s and ``dq/dt`` in m^3/s^2.

        Examples
        --------
        From the data set's initial state at f = 50 Hz, z = 0.5 both
        pressures build up while the flow slows down:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> dydt = ElectricSubmersiblePump().rhs(np.array([70e5, 20e5, 0.01]), np.array([50.0, 0.5]))
        >>> (dydt[:2] / 1e5).round(1)  # bar/s
        array([11.1, 15.4])
        >>> bool(dydt[2] < 0)
        True
        """
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        p_bh, p_wh, q = y[..., 0], y[..., 1], y[..., 2]
        q_r, q_c, F1, F2, H = self._algebraic(p_bh, p_wh, q, u[..., 0], u[..., 1])
        rho_g = self.rho * self.g
        return xp.stack(
            [
                (self.beta1 / self.V1) * (q_r - q),
                (self.beta2 / self.V2) * (q - q_c),
                (p_bh - p_wh - rho_g * (self.h1 + self.h2) - F1 - F2 + rho_g * H) / self.M,
            ]
        )

    def steady_state(self, f, z):
        """Equilibrium states for constant inputs (scipy root finding).

        At equilibrium ``q = q_r = q_c``, which gives ``p_bh`` and ``p_wh``
        as functions of ``q``; the momentum balance is then a scalar
        equation in ``q``, bracketed on ``[0, PI p_r]`` and solved with
        :func:`scipy.optimize.brentq`.

        Parameters
        ----------
        f : float
            Pump frequency, Hz (> 0).
        z : float
            Choke opening (> 0).

        Returns
        -------
        y : ndarray of shape (3,)
            ``(p_bh, p_wh, q)`` in Pa, Pa, m^3/s.

        Examples
        --------
        >>> from sklearn_piesn.systems import ElectricSubmersiblePump
        >>> p_bh, p_wh, q = ElectricSubmersiblePump().steady_state(50.0, 0.5).tolist()
        >>> round(p_bh / 1e5, 1), round(p_wh / 1e5, 1), round(q * 3600, 1)  # bar, bar, m^3/h
        (83.1, 29.9, 35.8)
        """
        f, z = float(f), float(z)
        if not (np.isfinite(f) and np.isfinite(z) and f > 0 and z > 0):
            raise ValueError(f"steady_state needs finite f > 0 and z > 0, got f={f}, z={z}.")
        u = np.array([f, z])

        def states(q):
            return np.array([self.p_r - q / self.PI, self.p_m + (q / (self.C_c * z)) ** 2, q])

        def momentum(q):
            return self.rhs(states(q), u)[2]

        q_max = self.PI * self.p_r
        if momentum(0.0) <= 0 or momentum(q_max) >= 0:
            raise RuntimeError(f"No steady state with 0 < q < {q_max:.3g} m^3/s at f={f} Hz, z={z}.")
        # p_wh inverts the exact square root; the guard changes it by a
        # relative (1 Pa / (p_wh - p_m))^2 / 4 < 1e-12, below brentq's tolerance
        return states(brentq(momentum, 0.0, q_max, xtol=1e-15, rtol=1e-14))
