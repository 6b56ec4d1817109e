"""The forced Van der Pol oscillator (dissertation eq. 38-40)."""

import numpy as np

from .._backend import namespace
from ._base import Plant

__all__ = ["VanDerPol"]


class VanDerPol(Plant):
    r"""Forced Van der Pol oscillator (dissertation eq. 40).

    .. math::

        \dot h_1 = h_2, \qquad
        \dot h_2 = \mu (1 - h_1^2) h_2 - h_1 + u

    The unforced oscillator (eq. 39) is the case ``u = 0``. States ``h1``,
    ``h2`` and input ``u`` are dimensionless; time is in seconds.

    Parameters
    ----------
    mu : float, default=1.0
        Damping parameter (the dissertation uses 1; its sec. 5.1.2.3
        perturbs it to test robustness).

    Attributes
    ----------
    state_names : ("h1", "h2")
    input_names : ("u",)
    state_bounds : ndarray of shape (2, 2)
        ``[[-3, -4], [3, 4]]`` (lows, highs): the limit cycle for mu = 1
        (amplitude about 2.01 in h1, 2.67 in h2) and the forced transients
        for u in [0, 2].
    input_bounds : ndarray of shape (2, 1)
        ``[[0], [2]]``, the dissertation's APRBS range.
    default_dt : float
        0.03 s, the forced data set (sec. 5.1.2; the unforced one uses 0.05).
    default_method : str
        ``"euler"``, as in the dissertation.

    Notes
    -----
    For constant ``u`` the equilibrium is ``(u, 0)``; its Jacobian has
    trace :math:`\mu (1 - u^2)`, so it is stable for ``|u| > 1`` and the
    oscillator settles on a limit cycle for ``|u| < 1`` (Hopf bifurcation
    at ``|u| = 1``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import VanDerPol
    >>> plant = VanDerPol(mu=1.0)
    >>> Y = plant.simulate(np.zeros(2000), y0=[2.0, 2.0], dt=0.05, method="LSODA")
    >>> round(float(np.abs(Y[1000:, 0]).max()), 2)  # unforced limit cycle
    2.01
    >>> plant.steady_state(1.5)
    array([1.5, 0. ])
    """

    state_names = ("h1", "h2")
    state_units = ("-", "-")
    input_names = ("u",)
    input_units = ("-",)
    default_dt = 0.03
    default_method = "euler"

    def __init__(self, mu=1.0):
        self.mu = mu

    @property
    def state_bounds(self):
        """Lows ``(-3, -4)`` and highs ``(3, 4)`` of ``(h1, h2)``, around the limit cycle.

        Examples
        --------
        The unforced limit cycle (amplitude about 2.01 in h1, 2.67 in h2)
        stays inside:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> plant = VanDerPol()
        >>> lo, hi = plant.state_bounds
        >>> Y = plant.simulate(np.zeros(1500), y0=[2.0, 0.0], dt=0.05, method="rk4")
        >>> bool(np.all((lo < Y) & (Y < hi)))
        True
        """
        return np.array([[-3.0, -4.0], [3.0, 4.0]])

    @property
    def input_bounds(self):
        """``[[0], [2]]``: the range of the dissertation's APRBS input ``u``.

        Examples
        --------
        >>> from sklearn_piesn.systems import VanDerPol
        >>> VanDerPol().input_bounds.ravel().tolist()
        [0.0, 2.0]
        """
        return np.array([[0.0], [2.0]])

    def rhs(self, y, u):
        r"""Right-hand side of eq. 40, batched, numpy or torch (see :meth:`Plant.rhs`).

        :math:`f(h, u) = (h_2,\ \mu (1 - h_1^2) h_2 - h_1 + u)`.

        Parameters
        ----------
        y : ndarray or torch.Tensor of shape (..., 2)
            Position and velocity ``(h1, h2)``.
        u : ndarray or torch.Tensor of shape (..., 1)
            Forcing ``u``.

        Returns
        -------
        dydt : same type as the inputs, shape (..., 2)
            ``(dh1/dt, dh2/dt)``.

        Examples
        --------
        A batch of three states at once, unforced:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> h = np.array([[0.0, 1.0], [2.0, 0.0], [1.0, 1.0]])
        >>> VanDerPol(mu=1.0).rhs(h, np.zeros((3, 1)))
        array([[ 1.,  1.],
               [ 0., -2.],
               [ 1., -1.]])
        """
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        h1, h2 = y[..., 0], y[..., 1]
        return xp.stack([h2, self.mu * (1.0 - h1 * h1) * h2 - h1 + u[..., 0]])

    def steady_state(self, u=0.0):
        r"""Equilibrium ``(u, 0)`` for a constant input ``u`` (stable for ``|u| > 1``).

        Setting :math:`\dot h_1 = h_2 = 0` in eq. 40 leaves
        :math:`0 = u - h_1`.

        Parameters
        ----------
        u : float, default=0.0
            The constant input.

        Returns
        -------
        y : ndarray of shape (2,)
            ``(h1, h2) = (u, 0)``.

        Examples
        --------
        Above ``u = 1`` the oscillator settles at the equilibrium:

        >>> import numpy as np
        >>> from sklearn_piesn.systems import VanDerPol
        >>> plant = VanDerPol()
        >>> Y = plant.simulate(np.full(1000, 1.5), y0=[0.0, 0.0], dt=0.05, method="rk4")
        >>> bool(np.allclose(Y[-1], plant.steady_state(1.5), atol=1e-6))
        True
        """
        return np.array([float(u), 0.0])
