"""Amplitude-modulated pseudo-random binary sequence (APRBS) inputs."""

import numbers

import numpy as np
from sklearn.utils import check_random_state

__all__ = ["aprbs"]


def _check_int(value, name, minimum):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return int(value)


def aprbs(n_steps, low, high, min_hold, max_hold, n_inputs=1, random_state=None):
    r"""Amplitude-modulated pseudo-random binary sequence, as in the dissertation.

    For each input independently, levels :math:`a_i \sim U(\mathrm{low},
    \mathrm{high})` are held for :math:`b_i \sim \mathrm{randint}(b_{min},
    b_{max})` steps (both ends inclusive); the signal switches at the
    cumulative sums of ``b`` and is cut to ``n_steps``.

    Parameters
    ----------
    n_steps : int
        Length of the signal, >= 1.
    low, high : float or sequence of float
        Level range; a sequence gives per-input bounds (its length sets the
        number of inputs when ``n_inputs`` is left at 1).
    min_hold, max_hold : int
        Inclusive range of the hold lengths, in steps; 1 <= min_hold <= max_hold.
    n_inputs : int, default=1
        Number of independent input channels.
    random_state : int, RandomState instance or None, default=None
        Seed for reproducible signals. The channels are drawn one after the
        other from the same generator.

    Returns
    -------
    U : ndarray of shape (n_steps, n_inputs)
        The signal, column j the input channel j; ``U[n]`` is the level held
        at step n.

    Examples
    --------
    >>> from sklearn_piesn.datasets import aprbs
    >>> U = aprbs(1000, [35.0, 0.1], [65.0, 1.0], 500, 800, random_state=0)
    >>> U.shape
    (1000, 2)
    >>> bool(((U[:, 0] >= 35) & (U[:, 0] <= 65)).all())
    True
    """
    n_steps = _check_int(n_steps, "n_steps", 1)
    min_hold = _check_int(min_hold, "min_hold", 1)
    max_hold = _check_int(max_hold, "max_hold", 1)
    if max_hold < min_hold:
        raise ValueError(f"max_hold must be >= min_hold, got min_hold={min_hold}, max_hold={max_hold}.")
    n_inputs = _check_int(n_inputs, "n_inputs", 1)
    low = np.atleast_1d(np.asarray(low, dtype=float))
    high = np.atleast_1d(np.asarray(high, dtype=float))
    if low.ndim != 1 or high.ndim != 1:
        raise ValueError("low and high must be scalars or 1-D sequences.")
    if n_inputs == 1:
        n_inputs = max(low.size, high.size)
    for name, bound in (("low", low), ("high", high)):
        if bound.size not in (1, n_inputs):
            raise ValueError(f"{name} must be a scalar or have n_inputs={n_inputs} entries, got {bound.size}.")
    low, high = np.broadcast_to(low, (n_inputs,)), np.broadcast_to(high, (n_inputs,))
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))) or np.any(low > high):
        raise ValueError(f"low and high must be finite with low <= high, got low={low}, high={high}.")
    rng = check_random_state(random_state)

    # enough holds to cover n_steps even if every hold is the shortest
    n_holds = -(-n_steps // min_hold)
    U = np.empty((n_steps, n_inputs))
    for j in range(n_inputs):
        levels = rng.uniform(low[j], high[j], size=n_holds)
        holds = rng.randint(min_hold, max_hold + 1, size=n_holds)
        # step n belongs to the first hold whose cumulative end exceeds n
        U[:, j] = levels[np.searchsorted(np.cumsum(holds), np.arange(n_steps), side="right")]
    return U
