"""Johansson's quadruple-tank process (dissertation eq. 41)."""

import numpy as np

from .._arguments import store_arguments
from .._backend import namespace
from ._base import Plant

__all__ = ["FourTank"]

# Smoothing length of the guarded square root, in cm: its relative error is
# (_SQRT_EPS / h)^2 / 4, below 1e-13 for levels above 1 micrometre.
_SQRT_EPS = 1e-6


def _sqrt_level(h, xp):
    r"""Guarded :math:`\sqrt{\max(h, 0)}`, finite with finite gradients everywhere.

    ``relu(h) * (h^2 + eps^2)^(-1/4)`` equals ``sqrt(h)`` up to a relative
    ``(eps/h)^2/4`` for ``h > 0`` and is exactly 0 for ``h <= 0`` (an empty
    tank does not drain). ``sqrt(clamp(h, 0))`` would be equivalent in value,
    but its torch gradient at ``h <= 0`` is ``0 * inf = nan``; here the
    derivative is bounded by ``eps^(-1/2)``.
    """
    return xp.relu(h) * (h * h + _SQRT_EPS**2) ** -0.25


class FourTank(Plant):
    r"""Quadruple-tank process of Johansson (2000) (dissertation eq. 41).

    .. math::

        \dot h_1 &= -\frac{a_1}{A_1}\sqrt{2 g h_1} + \frac{a_3}{A_1}\sqrt{2 g h_3}
                   + \frac{\gamma_1 k_1}{A_1} V_1 \\
        \dot h_2 &= -\frac{a_2}{A_2}\sqrt{2 g h_2} + \frac{a_4}{A_2}\sqrt{2 g h_4}
                   + \frac{\gamma_2 k_2}{A_2} V_2 \\
        \dot h_3 &= -\frac{a_3}{A_3}\sqrt{2 g h_3} + \frac{(1 - \gamma_2) k_2}{A_3} V_2 \\
        \dot h_4 &= -\frac{a_4}{A_4}\sqrt{2 g h_4} + \frac{(1 - \gamma_1) k_1}{A_4} V_1

    States: the levels ``h1..h4`` in cm (tanks 1 and 2 at the bottom);
    inputs: the pump voltages ``V1, V2`` in V; time in seconds.

    Parameters
    ----------
    A1, A2, A3, A4 : float, default=28, 32, 28, 32
        Tank cross-sections, cm^2.
    a1, a2, a3, a4 : float, default=0.071
        Outlet cross-sections, cm^2. The dissertation uses 0.071 for all
        four; Johansson (2000) has a2 = a4 = 0.057, see :meth:`johansson`.
    g : float, default=981
        Gravity, cm/s^2.
    k1, k2 : float, default=3.33, 3.35
        Pump gains, cm^3/(V s) (Johansson's minimum-phase case; the value
        is lost in the dissertation's text).
    gamma1, gamma2 : float, default=0.7, 0.6
        Valve split ratios (minimum-phase since gamma1 + gamma2 > 1).

    Attributes
    ----------
    state_names : ("h1", "h2", "h3", "h4")
    input_names : ("V1", "V2")
    state_bounds : ndarray of shape (2, 4)
        Lows 0 and highs ``1.2 h_ss``, with ``h_ss`` the steady state at the
        largest inputs (the process is monotone, so levels started below it
        stay below it); highs about 41, 27, 5.4, 3.0 cm with the defaults.
    input_bounds : ndarray of shape (2, 2)
        ``[[0, 0], [5, 5]]`` V (lows, highs), the dissertation's APRBS range.
    default_dt : float
        1 s (sec. 5.2.1).
    default_method : str
        ``"euler"``, as in the dissertation.

    Notes
    -----
    Guards, shared by simulation and residual because both evaluate this
    :meth:`rhs`:

    - the square root is ``relu(h) (h^2 + eps^2)^(-1/4)`` with
      ``eps = 1e-6`` cm: zero outflow at a negative level, finite values and
      finite torch gradients for every finite input (a network in free run
      can predict a negative level without turning the physics loss into
      NaN);
    - :meth:`simulate` additionally clips the levels at 0 after every step
      (:meth:`project`): an explicit Euler step can overshoot an emptying
      tank below 0 (when ``h < (dt a/A sqrt(2g))^2``, about 0.01 cm at
      dt = 1 s). At a clipped step the Euler residual of the data is not
      zero: it measures that overshoot.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import FourTank
    >>> plant = FourTank()
    >>> Y = plant.simulate(np.full((3000, 2), 3.0), y0=[2, 2, 2, 2])
    >>> bool(np.allclose(Y[-1], plant.steady_state(3.0, 3.0), rtol=1e-4))
    True
    >>> FourTank.johansson()
    FourTank(a2=0.057, a4=0.057)
    """

    state_names = ("h1", "h2", "h3", "h4")
    state_units = ("cm", "cm", "cm", "cm")
    input_names = ("V1", "V2")
    input_units = ("V", "V")
    default_dt = 1.0
    default_method = "euler"

    def __init__(
        self,
        A1=28.0,
        A2=32.0,
        A3=28.0,
        A4=32.0,
        a1=0.071,
        a2=0.071,
        a3=0.071,
        a4=0.071,
        g=981.0,
        k1=3.33,
        k2=3.35,
        gamma1=0.7,
        gamma2=0.6,
    ):
        store_arguments(self, locals())

    @classmethod
    def johansson(cls, **params):
        """Make the plant with Johansson's (2000) outlets a2 = a4 = 0.057 cm^2.

        Parameters
        ----------
        **params : float
            Other parameters of :class:`FourTank` (``a2`` and ``a4`` too),
            overriding the defaults.

        Returns
        -------
        FourTank
            The plant, ``a2 = a4 = 0.057`` unless given.

        Examples
        --------
        The smaller outlets raise the level of tank 2 at full voltage from
        22.9 cm to 35.5 cm:

        >>> from sklearn_piesn.systems import FourTank
        >>> round(float(FourTank.johansson().steady_state(5.0, 5.0)[1]), 1)
        35.5
        >>> FourTank.johansson(gamma1=0.43, gamma2=0.34)  # gamma1 + gamma2 < 1: non-minimum phase
        FourTank(a2=0.057, a4=0.057, gamma1=0.43, gamma2=0.34)
        """
        return cls(**{"a2": 0.057, "a4": 0.057, **params})

    @property
    def input_bounds(self):
        """``[[0, 0], [5, 5]]``: both pump voltages from 0 V to 5 V.

        Examples
        --------
        >>> from sklearn_piesn.systems import FourTank
        >>> lo, hi = FourTank().input_bounds
        >>> lo.tolist(), hi.tolist()
        ([0.0, 0.0], [5.0, 5.0])
        """
        return np.array([[0.0, 0.0], [5.0, 5.0]])

    @property
    def state_bounds(self):
        """Lows 0 cm and highs 1.2 times the levels in equilibrium with 5 V on both pumps.

        Examples
        --------
        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().state_bounds[1].round(1)  # highs, cm
        array([40.9, 27.5,  5.4,  3. ])
        """
        h_max = self.steady_state(*self.input_bounds[1])
        return np.stack([np.zeros(4), 1.2 * h_max])

    def rhs(self, y, u):
        """Right-hand side of eq. 41, batched, numpy or torch (see :meth:`Plant.rhs`).

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., 4)
            Levels ``h1..h4``, cm; a negative level drains nothing.
        u : ndarray or torch.Tensor of shape (..., 2)
            Pump voltages ``V1, V2``, V.

        Returns
        -------
        dydt : same type as the inputs, shape (..., 4)
            Rates of change of the levels, cm/s.

        Examples
        --------
        The levels in equilibrium do not change; at empty tanks the torch
        gradient is finite (the guarded square root):

        >>> import numpy as np
        >>> import torch
        >>> from sklearn_piesn.systems import FourTank
        >>> plant = FourTank()
        >>> h_ss = plant.steady_state(3.0, 3.0)
        >>> float(np.abs(plant.rhs(h_ss, np.array([3.0, 3.0]))).max()) < 1e-12
        True
        >>> h = torch.zeros(4, dtype=torch.float64, requires_grad=True)
        >>> plant.rhs(h, torch.tensor([1.0, 1.0], dtype=torch.float64)).sum().backward()
        >>> bool(torch.isfinite(h.grad).all())
        True
        """
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        r = (2.0 * self.g) ** 0.5
        s = _sqrt_level(y, xp)  # all four levels at once: a few array ops, not 16
        s1, s2, s3, s4 = s[..., 0], s[..., 1], s[..., 2], s[..., 3]
        V1, V2 = u[..., 0], u[..., 1]
        q1, q2, q3, q4 = self.a1 * r * s1, self.a2 * r * s2, self.a3 * r * s3, self.a4 * r * s4
        return xp.stack(
            [
                (-q1 + q3 + self.gamma1 * self.k1 * V1) / self.A1,
                (-q2 + q4 + self.gamma2 * self.k2 * V2) / self.A2,
                (-q3 + (1.0 - self.gamma2) * self.k2 * V2) / self.A3,
                (-q4 + (1.0 - self.gamma1) * self.k1 * V1) / self.A4,
            ]
        )

    def project(self, y):
        r"""Clip simulated levels at 0 (a tank cannot hold a negative level).

        Parameters
        ----------
        y : ndarray, torch.Tensor or CasADi object array of shape (..., 4)
            Levels just stepped, cm.

        Returns
        -------
        y : same type and shape as ``y``
            :math:`\max(h_i, 0)` for each level.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().project(np.array([-0.01, 3.0, 0.0, 1.5]))
        array([0. , 3. , 0. , 1.5])
        """
        return namespace(y).relu(y)

    def steady_state(self, V1, V2):
        r"""Compute the levels in equilibrium with constant voltages (closed form).

        Each outflow equals the tank's inflow, e.g.
        :math:`h_3 = ((1-\gamma_2) k_2 V_2 / (a_3 \sqrt{2g}))^2` and
        :math:`h_1 = ((\gamma_1 k_1 V_1 + (1-\gamma_2) k_2 V_2) / (a_1 \sqrt{2g}))^2`.

        Parameters
        ----------
        V1, V2 : float
            Non-negative pump voltages, V.

        Returns
        -------
        h : ndarray of shape (4,)
            Levels in cm.

        Examples
        --------
        Both pumps at 5 V (the levels quoted for the dissertation's plant):

        >>> from sklearn_piesn.systems import FourTank
        >>> FourTank().steady_state(5.0, 5.0).round(1)
        array([34.1, 22.9,  4.5,  2.5])
        """
        V1, V2 = float(V1), float(V2)
        if V1 < 0 or V2 < 0:
            raise ValueError(f"steady_state needs non-negative voltages, got V1={V1}, V2={V2}.")
        r = (2.0 * self.g) ** 0.5
        in3 = (1.0 - self.gamma2) * self.k2 * V2
        in4 = (1.0 - self.gamma1) * self.k1 * V1
        in1 = self.gamma1 * self.k1 * V1 + in3
        in2 = self.gamma2 * self.k2 * V2 + in4
        return np.array(
            [(in1 / (self.a1 * r)) ** 2, (in2 / (self.a2 * r)) ** 2, (in3 / (self.a3 * r)) ** 2, (in4 / (self.a4 * r)) ** 2]
        )
