"""Set points a plant can reach, and how long it takes to settle, from its steady states."""

import numpy as np

__all__ = ["steady_staircase", "slowest_time_constant"]


def steady_staircase(plant, inputs, hold, controlled=(0,)):
    r"""Make a staircase of set points that the plant can hold: steady states of constant inputs.

    Set point ``i`` is ``plant.steady_state(*inputs[i])[controlled]``, the
    controlled part of the state :math:`y_i` with :math:`f(y_i, u_i) = 0`
    for :math:`u_i` = ``inputs[i]``, so that input holds it, and it is
    reachable with inputs inside any bounds that contain ``inputs[i]``.

    Parameters
    ----------
    plant : Plant
        With a ``steady_state(*u)`` method (every built-in plant has one).
    inputs : array-like of shape (n_set_points, n_inputs)
        The constant inputs whose steady states are the set points.
    hold : int
        Steps each set point is held.
    controlled : sequence of int, default=(0,)
        The states the set points are for.

    Returns
    -------
    set_points : ndarray of shape (n_set_points * hold, n_controlled)
        Row ``i * hold + n`` (``n < hold``) is set point ``i``, in the
        plant's state units (cm for the four-tank levels).

    Examples
    --------
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.control import steady_staircase
    >>> R = steady_staircase(FourTank(), [(3.0, 2.0), (3.5, 3.0)], 100, controlled=(0, 1))
    >>> R.shape, R[0].round(2).tolist(), R[-1].round(2).tolist()
    ((200, 2), [9.46, 4.98], [15.0, 9.18])
    """
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    lo, hi = np.asarray(plant.input_bounds, dtype=float)
    if inputs.shape[1] != plant.n_inputs or np.any(inputs < lo) or np.any(inputs > hi):
        raise ValueError(f"inputs must be rows of {plant.n_inputs} values inside the plant's "
                         f"input_bounds {lo.tolist()}..{hi.tolist()}; got {inputs.tolist()}.")
    if not hasattr(plant, "steady_state"):
        raise TypeError(
            f"{type(plant).__name__} has no steady_state(*u) method, the steady state the "
            "plant settles at under constant inputs: write one on the plant (FourTank's is "
            "closed-form), or simulate it to rest and pass the levels as set points.")
    levels = np.array([plant.steady_state(*u)[list(controlled)] for u in inputs])
    return np.repeat(levels, int(hold), axis=0)


def slowest_time_constant(plant, u, rel_step=1e-6):
    r"""Compute the slowest time constant of the plant linearised at the steady state of ``u``.

    With :math:`J = \partial f / \partial y` at :math:`(y_{ss}(u), u)` (central
    differences of :meth:`~sklearn_piesn.systems.Plant.rhs`), the time
    constant of a stable mode :math:`\lambda` is :math:`-1 / \mathrm{Re}\,\lambda`;
    the largest one says how long the plant takes to settle (about four of
    them to 2%).

    Parameters
    ----------
    plant : Plant
        With ``steady_state(*u)``.
    u : array-like of shape (n_inputs,)
        The constant input whose steady state is the operating point, in the
        plant's input units.
    rel_step : float, default=1e-6
        Difference step, relative to each state's magnitude (at least 1e-8).

    Returns
    -------
    tau : float
        In the plant's time unit; ``inf`` if a mode is not stable.

    Examples
    --------
    >>> from sklearn_piesn.systems import FourTank
    >>> from sklearn_piesn.control import slowest_time_constant
    >>> round(slowest_time_constant(FourTank(), (3.5, 3.0)))
    69
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(plant.steady_state(*u), dtype=float)
    J = np.empty((len(y), len(y)))
    for i in range(len(y)):
        h = max(rel_step * abs(y[i]), 1e-8)
        e = np.zeros_like(y)
        e[i] = h
        J[:, i] = (plant.rhs(y + e, u) - plant.rhs(y - e, u)) / (2 * h)
    re = np.linalg.eigvals(J).real
    return float(np.inf) if np.any(re >= 0) else float(np.max(-1.0 / re))
