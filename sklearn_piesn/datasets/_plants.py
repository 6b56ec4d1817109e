"""The dissertation's data sets: simulated plants split in time."""

import numbers
import warnings
from typing import NamedTuple

import numpy as np
from sklearn.utils import Bunch, check_random_state

from ..systems import ElectricSubmersiblePump, FourTank, VanDerPol
from .._warn import user_stacklevel
from ..systems._base import _FIXED_STEP
from ._aprbs import aprbs

__all__ = ["make_van_der_pol", "make_four_tank", "make_esp", "operating_envelope"]

_SPLITS = ("train", "validation", "collocation", "test")
_SHORT = {"train": "train", "validation": "val", "collocation": "colloc", "test": "test"}


def _check_size(value, name, minimum=0):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return int(value)


#: Constant-input responses used for the operating envelope: first chunk of
#: steps, most steps in all, levels per input, the margin added on each side
#: (fraction of the span), and the growth below which a response has settled.
_ENVELOPE_CHUNK, _ENVELOPE_MAX_STEPS = 500, 64000
_ENVELOPE_LEVELS, _ENVELOPE_MARGIN, _ENVELOPE_SETTLED = 3, 0.1, 0.01


def _response_range(plant, levels, y0, dt, method):
    """Min and max of the response to constant inputs, run until it settles.

    After a first 500 steps the response is continued by chunks as long as
    everything simulated so far (so a chunk spans any period shorter than
    the time already run), until a chunk widens the range by less than 1% of
    its span -- a steady state or a limit cycle -- or 64,000 steps have run.
    A fixed number of steps would make the envelope depend on ``dt``.
    """
    n = _ENVELOPE_CHUNK
    Y = plant.simulate(np.tile(levels, (n, 1)), y0, dt, method=method)
    lo, hi = Y.min(axis=0), Y.max(axis=0)
    while 2 * n <= _ENVELOPE_MAX_STEPS:
        Y = plant.simulate(np.tile(levels, (n + 1, 1)), Y[-1], dt, method=method)
        new_lo, new_hi = np.minimum(lo, Y.min(axis=0)), np.maximum(hi, Y.max(axis=0))
        lo, hi, grown = new_lo, new_hi, _growth(lo, hi, new_lo, new_hi)
        n = 2 * n
        if grown < _ENVELOPE_SETTLED:
            break
    return lo, hi


def _growth(lo, hi, new_lo, new_hi):
    """How much a chunk widened a range, as a fraction of the new span (per row)."""
    span = np.where(new_hi > new_lo, new_hi - new_lo, 1.0)
    return np.max(((lo - new_lo) + (new_hi - hi)) / span, axis=-1)


def _response_ranges(plant, level_rows, y0, dt, method):
    """:func:`_response_range` of every row of ``level_rows``, stepped together.

    With a fixed-step method every response takes the same steps
    (:meth:`~sklearn_piesn.systems.Plant.advance`, row-wise), so the rows
    still running advance as one batch, and a row's range is frozen once it
    has settled: the same chunks and ranges as one response after the other,
    in a fraction of the Python calls (the envelope was two thirds of
    ``make_four_tank``'s time).  The responses run one after the other
    instead where a response leaves the valid domain (so that the
    simulator's own error names the step), where the batch's first step is
    not each response's own to the last bit (an rhs written for a single
    state vector, or one whose rounding depends on the batch), and with the
    adaptive scipy integrators.
    """
    u = np.asarray(level_rows, dtype=float)
    y = _batch_start(plant, u, y0, dt, method) if method in _FIXED_STEP else None
    if y is None:
        return _one_by_one(plant, u, y0, dt, method)
    dt = plant.default_dt if dt is None else dt
    lo, hi = y.copy(), y.copy()
    running, n, first = np.arange(len(u)), _ENVELOPE_CHUNK, True
    while True:
        steps = n - 1 if first else n
        chunk = _advance_rows(plant, u[running], y[running], lo[running], hi[running], steps,
                              dt, method)
        if chunk is None:
            return _one_by_one(plant, u, y0, dt, method)
        settled = np.zeros(running.size, dtype=bool)
        if not first:
            settled = _growth(lo[running], hi[running], chunk[1], chunk[2]) < _ENVELOPE_SETTLED
            n = 2 * n
        y[running], lo[running], hi[running] = chunk
        running, first = running[~settled], False
        if not running.size or 2 * n > _ENVELOPE_MAX_STEPS:
            return list(zip(lo, hi))


def _one_by_one(plant, level_rows, y0, dt, method):
    return [_response_range(plant, levels, y0, dt, method) for levels in level_rows]


def _batch_start(plant, u, y0, dt, method):
    """The batch's starting states, or None where a batch would not step as each row alone.

    The simulator's own checks of ``dt``, ``y0`` and the bounds run first,
    with its first step of each response: an rhs that does not treat every
    row alike (written for one state vector, not broadcast over leading
    axes) steps the batch differently, and the responses then run one by one.
    """
    alone = np.array([plant.simulate(np.tile(levels, (2, 1)), y0, dt, method=method)[1]
                      for levels in u])
    y = np.tile(plant._check_U_y0(u[:1], y0)[1], (len(u), 1))
    try:
        with np.errstate(all="ignore"):
            batched = plant.advance(y, u, plant.default_dt if dt is None else dt, method)
    except (ValueError, IndexError, TypeError):
        return None
    return y if np.shape(batched) == alone.shape and np.array_equal(batched, alone) else None


def _advance_rows(plant, u, y, lo, hi, n_steps, dt, method):
    """Step every row ``n_steps`` times, widening its range; None if one left the valid domain."""
    with np.errstate(all="ignore"):
        for _ in range(n_steps):
            y = plant.advance(y, u, dt, method)
            lo, hi = np.minimum(lo, y), np.maximum(hi, y)
            if not np.isfinite(y).all():
                return None
    try:  # the simulator's own test of a trajectory, on its extremes
        plant._check_trajectory(np.vstack([lo, hi]), method, dt)
    except RuntimeError:
        return None
    return y, lo, hi


def operating_envelope(plant, y0, dt, input_low, input_high, method=None):
    r"""Approximate output range of a plant over a box of constant inputs.

    Every combination of 3 levels per input (low, middle, high) is held from
    ``y0`` (fixed-step methods step these responses together, row by row)
    until the response settles (a steady state or a limit cycle; at
    most 64,000 steps); the envelope is the minimum and maximum over these
    responses, widened by 10% of its span on each side (switching transients
    can overshoot the constant-input responses, so the data may still stray
    slightly beyond it).  It is what an engineer knows of a plant before any
    experiment -- the range of levels, pressures or amplitudes it can reach
    -- and serves as ``output_range`` of the estimators.

    With :math:`y^{(l)}[n]` the response to the constant input level
    :math:`u^{(l)} \in \{u_{lo}, (u_{lo} + u_{hi})/2, u_{hi}\}^{n_u}` and
    :math:`m_j = \min_{l, n} y^{(l)}_j[n]`, :math:`M_j = \max_{l, n}
    y^{(l)}_j[n]`, the envelope of state ``j`` is

    .. math::

        [\, m_j - 0.1 c_j,\; M_j + 0.1 c_j \,], \qquad
        c_j = M_j - m_j \ \text{(or } |M_j| + 1 \text{ where } M_j = m_j).

    Parameters
    ----------
    plant : Plant
        The plant, simulated with :meth:`~sklearn_piesn.systems.Plant.simulate`
        (or stepped with :meth:`~sklearn_piesn.systems.Plant.advance`, as
        ``simulate`` steps it).
    y0 : array-like of shape (n_states,)
        Initial state of every response.
    dt : float
        Sampling time.
    input_low, input_high : float or array-like of shape (n_inputs,)
        The input box.
    method : str, optional
        Integrator, see :meth:`sklearn_piesn.systems.Plant.simulate`.

    Returns
    -------
    envelope : ndarray of shape (2, n_states)
        Row 0 the lows, row 1 the highs (``lo, hi = operating_envelope(...)``).

    Examples
    --------
    The four-tank levels reach the steady state of full pump voltage, about
    34 cm in the bottom tank 1:

    >>> from sklearn_piesn.datasets import operating_envelope
    >>> from sklearn_piesn.systems import FourTank
    >>> lo, hi = operating_envelope(FourTank(), (2, 2, 2, 2), 1.0, 0.0, 5.0,
    ...                             method="euler")
    >>> bool(FourTank().steady_state(5.0, 5.0)[0] < hi[0])
    True
    """
    n_in = plant.n_inputs
    lo_u = np.broadcast_to(np.asarray(input_low, dtype=float), (n_in,))
    hi_u = np.broadcast_to(np.asarray(input_high, dtype=float), (n_in,))
    grids = [np.unique(g) for g in np.linspace(lo_u, hi_u, _ENVELOPE_LEVELS).T]
    level_rows = np.stack(np.meshgrid(*grids, indexing="ij"), -1).reshape(-1, len(grids))
    method = plant.default_method if method is None else method
    ranges = _response_ranges(plant, level_rows, y0, dt, method)
    lo, hi = np.min([r[0] for r in ranges], axis=0), np.max([r[1] for r in ranges], axis=0)
    pad = _ENVELOPE_MARGIN * np.where(hi > lo, hi - lo, np.abs(hi) + 1.0)
    return np.stack([lo - pad, hi + pad])


def _check_observed(observed, plant):
    """State indices measured, in the order given (None: all states)."""
    names = plant.state_names
    if observed is None:
        return tuple(range(len(names)))
    if isinstance(observed, (str, numbers.Integral)):
        observed = (observed,)
    try:
        observed = tuple(observed)
    except TypeError:
        raise ValueError(f"observed must be None or a sequence of state names or indices, got {observed!r}.") from None
    if not observed:
        raise ValueError(f"observed must name at least one of the states {names}, got {observed!r}.")
    if all(isinstance(k, str) for k in observed):
        unknown = [k for k in observed if k not in names]
        if unknown:
            raise ValueError(f"observed has unknown state names {unknown}; the states are {names}.")
        indices = tuple(names.index(k) for k in observed)
    elif all(isinstance(k, numbers.Integral) and not isinstance(k, bool) for k in observed):
        bad = [k for k in observed if not 0 <= k < len(names)]
        if bad:
            raise ValueError(
                f"observed has indices {bad} out of range: the {len(names)} states {names} have indices "
                f"0..{len(names) - 1}."
            )
        indices = tuple(int(k) for k in observed)
    else:
        raise ValueError(f"observed must hold only state names or only integer indices, got {observed!r}.")
    if len(set(indices)) < len(indices):
        raise ValueError(f"observed must name each state once, got {observed!r}.")
    return indices


def _check_noise(noise):
    if isinstance(noise, bool) or not isinstance(noise, numbers.Real) or not np.isfinite(noise) or noise < 0:
        raise ValueError(
            f"noise must be a finite number >= 0 (the standard deviation as a fraction of each "
            f"output's range), got {noise!r}."
        )
    if noise > 1:
        # 2 for "2 %" is the likely mistake: noise larger than the signal
        warnings.warn(
            f"noise={noise:g} is a standard deviation of {100 * noise:g} % of each output's "
            f"range, larger than the signal; noise is a fraction, so 2 % is noise=0.02.",
            UserWarning, stacklevel=user_stacklevel())
    return float(noise)


def _measure(states, observed, noise, rng):
    """Observed columns of ``states`` with Gaussian noise, and the noise std.

    The std of column j is ``noise * (max - min)`` of the noise-free column
    over the whole record. The noise comes from its own generator, seeded by
    one draw from ``rng`` (after the input signal was drawn from it), and is
    drawn for every state before the observed columns are taken, so the noise
    of a state does not depend on which others are measured.
    """
    Y_true = states[:, list(observed)]
    std = noise * (Y_true.max(axis=0) - Y_true.min(axis=0))
    if noise == 0:
        return Y_true, Y_true.copy(), std  # no draw: bit-for-bit the simulation
    noise_rng = np.random.default_rng(rng.randint(0, 2**32, size=4, dtype=np.uint64))
    draws = noise_rng.standard_normal(states.shape)[:, list(observed)]
    return Y_true, Y_true + std * draws, std


def _build(plant, U, y0, dt, method, splits, title, input_range, observed, noise, rng):
    """Simulate, measure and cut into contiguous splits, in the dissertation's order."""
    sizes, washout = splits
    states = plant.simulate(U, y0, dt, method=method)
    method = plant.default_method if method is None else method
    Y_true, Y, noise_std = _measure(states, observed, noise, rng)
    n_in = U.shape[1]
    box = np.stack([np.broadcast_to(np.asarray(v, dtype=float), (n_in,)) for v in input_range])
    state_range = operating_envelope(plant, y0, dt, *box, method=method)
    slices, start = {}, 0
    for name, size in zip(_SPLITS, sizes):
        slices[name] = slice(start, start + size)
        start += size
    cols = list(observed)
    data = Bunch(
        plant=plant,
        dt=dt,
        U=U,
        Y=Y,
        Y_true=Y_true,
        states=states,
        t=dt * np.arange(U.shape[0]),
        washout=washout,
        slices=slices,
        method=method,
        observed_states=observed,
        output_names=tuple(plant.state_names[j] for j in observed),
        output_units=tuple(plant.state_units[j] for j in observed),
        state_names=plant.state_names,
        state_units=plant.state_units,
        noise=noise,
        noise_std=noise_std,
        # a constant input (unforced Van der Pol) has no range to scale by
        input_range=box if np.all(box[1] > box[0]) else None,
        output_range=state_range[:, cols],
        state_range=state_range,
    )
    for name in _SPLITS:
        # the collocation inputs carry the estimator's name for them, u_colloc
        data["u_colloc" if name == "collocation" else f"U_{_SHORT[name]}"] = U[slices[name]]
        data[f"Y_{_SHORT[name]}"] = Y[slices[name]]
    sizes_txt = ", ".join(f"{name} {size}" for name, size in zip(_SPLITS, sizes))
    measured = ", ".join(data.output_names)
    noise_txt = (
        f"Gaussian measurement noise with a std of {noise:g} times each output's range (max - min of the "
        "noise-free output over the record); Y_true holds the noise-free outputs"
        if noise > 0
        else "no measurement noise (Y equals Y_true)"
    )
    data["DESCR"] = (
        f"{title}\n\nPlant: {plant!r}; dt = {dt} s; simulated with method={method!r}; "
        f"y0 = {np.asarray(y0, float).tolist()}.\n"
        f"Measured outputs Y: the states {measured} (of {', '.join(plant.state_names)}), "
        f"with {noise_txt}; states holds the noise-free trajectory of every state.\n"
        f"Contiguous splits in time order: {sizes_txt} steps (total {U.shape[0]}); "
        f"washout {washout} steps at the start of train.\n"
        "Y_colloc holds the measured outputs of the collocation region, for evaluation only: "
        "physics-informed training uses only u_colloc there.\n"
        "Time convention: U[n] is held over [n dt, (n+1) dt) and Y[n+1] follows from Y[n] and U[n].\n"
        "Ranges are arrays (lo, hi) of shape (2, n_columns). input_range: the input signal's bounds; "
        "output_range: the plant's approximate operating envelope of the measured outputs (responses to "
        "constant inputs over the input box, see operating_envelope), prior knowledge to pass as "
        "input_range / output_range of the estimators; state_range: the same envelope of every state."
    )
    return data


class _Splits(NamedTuple):
    """Checked sizes of the contiguous splits (train, validation, collocation, test) and the washout."""

    sizes: tuple
    washout: int

    @classmethod
    def checked(cls, n_train, n_val, n_colloc, n_test, washout):
        """The splits, each size and the washout checked (the washout shorter than train)."""
        sizes = (
            _check_size(n_train, "n_train", 1),
            _check_size(n_val, "n_val"),
            _check_size(n_colloc, "n_colloc"),
            _check_size(n_test, "n_test"),
        )
        washout = _check_size(washout, "washout")
        if washout >= sizes[0]:
            raise ValueError(f"washout must be smaller than n_train, got washout={washout}, n_train={sizes[0]}.")
        return cls(sizes, washout)


class _APRBS(NamedTuple):
    """The :func:`aprbs` arguments of a data set's input signal, but its length and seed."""

    low: object
    high: object
    min_hold: int
    max_hold: int
    n_inputs: int


def _resolve_plant(plant, default):
    """``plant`` if it is of the class of ``default``; ``default`` if it is None."""
    if plant is None:
        return default
    if not isinstance(plant, type(default)):
        raise ValueError(f"plant must be a {type(default).__name__} instance, got {type(plant).__name__}.")
    return plant


def _make(title, plant, default_plant, splits, signal, dt, y0, method, observed, noise, random_state):
    """The data set of a plant (``plant``, or ``default_plant`` when None), inputs by ``signal``.

    ``signal`` is an :class:`_APRBS`, or None for u = 0. The arguments are
    checked before anything is simulated.
    """
    plant = _resolve_plant(plant, default_plant)
    observed = _check_observed(observed, plant)
    noise = _check_noise(noise)
    rng = check_random_state(random_state)
    n_steps = sum(splits.sizes)
    if signal is None:
        U = np.zeros((n_steps, plant.n_inputs))
        input_range = (0.0, 0.0)
    else:
        # the same draws as aprbs(random_state=random_state): the inputs of a
        # seed do not depend on the noise, which is drawn after them
        U = aprbs(n_steps, random_state=rng, **signal._asdict())
        input_range = (signal.low, signal.high)
    return _build(plant, U, y0, dt, method, splits, title, input_range, observed, noise, rng)


def make_van_der_pol(
    forced=True,
    *,
    n_train=None,
    n_val=None,
    n_colloc=None,
    n_test=None,
    washout=None,
    dt=None,
    y0=(2.0, 2.0),
    mu=1.0,
    plant=None,
    input_low=0.0,
    input_high=2.0,
    min_hold=500,
    max_hold=800,
    method="euler",
    observed=None,
    noise=0.0,
    random_state=0,
):
    """Van der Pol data set of the dissertation (sec. 5.1, eq. 39-40).

    Defaults reproduce the dissertation: explicit Euler from y0 = (2, 2)
    with mu = 1, both states measured without noise, and

    - ``forced=True`` (sec. 5.1.2): dt = 0.03 s, APRBS input with levels
      U(0, 2) held 500-800 steps; 500 train + 300 validation (washout 50),
      2000 collocation, 3000 test steps;
    - ``forced=False`` (sec. 5.1.1): dt = 0.05 s, u = 0; 90 train (washout
      5, the dissertation's warm-up), no validation, 1000 collocation, and
      1000 test steps (the dissertation does not state its test length).

    Parameters
    ----------
    forced : bool, default=True
        APRBS-forced (eq. 40) or unforced (eq. 39, u = 0).
    n_train, n_val, n_colloc, n_test : int, default=None
        Split sizes in steps; None takes the dissertation's value above.
    washout : int, default=None
        Initial train steps a reservoir should discard; None: 50 forced, 5
        unforced.
    dt : float, default=None
        Sampling time, s; None: 0.03 forced, 0.05 unforced.
    y0 : array-like of shape (2,), default=(2.0, 2.0)
        Initial state ``(h1, h2)``.
    mu : float, default=1.0
        Damping parameter, used when ``plant`` is None.
    plant : VanDerPol, default=None
        A configured plant instead of ``VanDerPol(mu)``.
    input_low, input_high : float, default=0.0, 2.0
        APRBS level range (forced only).
    min_hold, max_hold : int, default=500, 800
        APRBS hold lengths in steps, inclusive (forced only).
    method : str, default="euler"
        Integrator, see :meth:`sklearn_piesn.systems.Plant.simulate`.
    observed : sequence of str or int, default=None
        The measured states, by name or index, in the order of the columns of
        ``Y``; None measures every state.
    noise : float, default=0.0
        Measurement noise: Gaussian with a standard deviation of ``noise``
        times each measured output's range (max - min of the noise-free
        output over the whole record), independent over time and outputs.
        It is drawn from its own generator, seeded by one draw from
        ``random_state``'s generator after the inputs, so the inputs do not
        change with ``noise`` and the same ``random_state`` gives the same
        noise; the noise of a state does not depend on which others are
        observed.
    random_state : int, RandomState instance or None, default=0
        Seed of the APRBS and of the noise; the default makes the data set
        reproducible.

    Returns
    -------
    data : sklearn.utils.Bunch
        - ``plant, dt, method, t, washout``;
        - ``U`` (n_steps, n_inputs), the inputs;
        - ``Y`` (n_steps, n_observed), the measured outputs (observed
          states, with noise), ``Y_true`` the same without noise, and
          ``states`` (n_steps, n_states) the noise-free trajectory of every
          state;
        - ``slices``: dict "train", "validation", "collocation", "test" ->
          slice, contiguous and in that time order, and the split arrays
          ``U_train, Y_train, U_val, Y_val, u_colloc, Y_colloc, U_test,
          Y_test`` of ``U`` and ``Y`` (``Y_colloc`` for evaluation only);
        - ``observed_states`` (tuple of state indices, the columns of ``Y``
          in order), ``output_names``, ``output_units`` (of the columns of
          ``Y``), ``state_names``, ``state_units`` (of all states);
        - ``noise`` and ``noise_std`` (n_observed,), the noise's standard
          deviation per output in its units;
        - ``input_range`` (2, n_inputs), the input bounds, None for a
          constant input; ``output_range`` (2, n_observed), the plant's
          :func:`operating_envelope` of the measured outputs, to pass as
          the estimators' ``input_range`` / ``output_range``;
          ``state_range`` (2, n_states), the envelope of every state (to
          scale hidden states); each row 0 the lows, row 1 the highs;
        - ``DESCR``.

    Examples
    --------
    >>> from sklearn_piesn.datasets import make_van_der_pol
    >>> data = make_van_der_pol()
    >>> data.U.shape, data.Y.shape, data.dt
    ((5800, 1), (5800, 2), 0.03)
    >>> data.slices["collocation"]
    slice(800, 2800, None)

    Only the position ``h1`` measured, with noise of 1% of its range:

    >>> data = make_van_der_pol(observed=["h1"], noise=0.01)
    >>> data.Y.shape, data.states.shape, data.output_names
    ((5800, 1), (5800, 2), ('h1',))
    >>> float(abs((data.Y - data.Y_true).std() / data.noise_std[0] - 1)) < 0.05
    True
    """
    if forced:
        defaults = dict(n_train=500, n_val=300, n_colloc=2000, n_test=3000, washout=50, dt=0.03)
    else:
        defaults = dict(n_train=90, n_val=0, n_colloc=1000, n_test=1000, washout=5, dt=0.05)
    given = dict(n_train=n_train, n_val=n_val, n_colloc=n_colloc, n_test=n_test, washout=washout, dt=dt)
    p = {k: defaults[k] if v is None else v for k, v in given.items()}
    splits = _Splits.checked(p["n_train"], p["n_val"], p["n_colloc"], p["n_test"], p["washout"])
    if plant is not None and mu != 1.0:
        raise ValueError("Give either mu or plant, not both.")
    if forced:
        signal = _APRBS(input_low, input_high, min_hold, max_hold, n_inputs=1)
        title = "Forced Van der Pol oscillator (dissertation sec. 5.1.2, eq. 40), APRBS input u."
    else:
        signal = None
        title = "Unforced Van der Pol oscillator (dissertation sec. 5.1.1, eq. 39), u = 0."
    return _make(title, plant, VanDerPol(mu=mu), splits, signal, p["dt"], y0, method, observed, noise, random_state)


def make_four_tank(
    *,
    n_train=500,
    n_val=300,
    n_colloc=2000,
    n_test=2000,
    washout=50,
    dt=1.0,
    y0=(2.0, 2.0, 2.0, 2.0),
    plant=None,
    input_low=0.0,
    input_high=5.0,
    min_hold=100,
    max_hold=200,
    method="euler",
    observed=None,
    noise=0.0,
    random_state=0,
):
    """Four-tank data set of the dissertation (sec. 5.2.1, eq. 41).

    Defaults reproduce the dissertation: explicit Euler at dt = 1 s from
    h = (2, 2, 2, 2) cm, two independent APRBS voltages with levels
    U(0, 5) V held 100-200 steps; 500 train + 300 validation (washout 50),
    2000 collocation, 2000 test steps (its reservoir-size study uses
    ``n_test=4000``); all four levels measured without noise.

    Parameters
    ----------
    n_train, n_val, n_colloc, n_test : int, default=500, 300, 2000, 2000
        Split sizes in steps.
    washout : int, default=50
        Initial train steps a reservoir should discard.
    dt : float, default=1.0
        Sampling time, s.
    y0 : array-like of shape (4,), default=(2, 2, 2, 2)
        Initial levels, cm.
    plant : FourTank, default=None
        None uses ``FourTank()`` (a2 = a4 = 0.071 as in the dissertation;
        ``FourTank.johansson()`` gives Johansson's 0.057).
    input_low, input_high : float or sequence of 2 floats, default=0.0, 5.0
        APRBS level range, V.
    min_hold, max_hold : int, default=100, 200
        APRBS hold lengths in steps, inclusive.
    method : str, default="euler"
        Integrator, see :meth:`sklearn_piesn.systems.Plant.simulate`; explicit
        Euler as in the dissertation.
    observed : sequence of str or int, default=None
        The measured levels, by name (``"h1"`` to ``"h4"``) or index, in the
        order of the columns of ``Y``; None measures all four (Johansson's
        experiment measures ``("h1", "h2")``).
    noise : float, default=0.0
        Gaussian measurement noise on each measured level, its standard
        deviation a fraction ``noise`` of that level's range in cm (drawn
        as described in :func:`make_van_der_pol`).
    random_state : int, RandomState instance or None, default=0
        Seed of the two pump voltages and of the noise.

    Returns
    -------
    data : sklearn.utils.Bunch
        The keys of :func:`make_van_der_pol`; levels in cm, voltages in V.

    Examples
    --------
    >>> from sklearn_piesn.datasets import make_four_tank
    >>> data = make_four_tank()
    >>> data.U_train.shape, data.Y_test.shape
    ((500, 2), (2000, 4))

    Johansson's experiment measures the two lower tanks only:

    >>> data = make_four_tank(observed=("h1", "h2"))
    >>> data.Y.shape, data.observed_states, data.output_range.shape
    ((4800, 2), (0, 1), (2, 2))
    """
    splits = _Splits.checked(n_train, n_val, n_colloc, n_test, washout)
    signal = _APRBS(input_low, input_high, min_hold, max_hold, n_inputs=2)
    title = "Four-tank process (dissertation sec. 5.2, eq. 41), APRBS pump voltages V1, V2."
    return _make(title, plant, FourTank(), splits, signal, dt, y0, method, observed, noise, random_state)


def make_esp(
    *,
    n_train=4000,
    n_val=2000,
    n_colloc=2000,
    n_test=4000,
    washout=50,
    dt=0.01,
    y0=(70e5, 20e5, 0.01),
    plant=None,
    input_low=(35.0, 0.1),
    input_high=(65.0, 1.0),
    min_hold=500,
    max_hold=800,
    method=None,
    observed=None,
    noise=0.0,
    random_state=0,
):
    """ESP-lifted well data set of the dissertation (sec. 5.3.1, eq. 42-44).

    Defaults reproduce the dissertation: dt = 0.01 s from p_bh = 70e5 Pa
    (the text's 70e6 is a typo, far above the reservoir pressure), p_wh =
    20e5 Pa, q = 0.01 m^3/s; independent APRBS inputs f in [35, 65] Hz and
    z in [0.1, 1] held 500-800 steps; 4000 train + 2000 validation (washout
    50), 2000 collocation, 4000 test steps; all three states measured
    without noise. The dissertation simulated the DAE with Gekko; here the
    plant's accurate default integrator is used.

    Parameters
    ----------
    n_train, n_val, n_colloc, n_test : int, default=4000, 2000, 2000, 4000
        Split sizes in steps.
    washout : int, default=50
        Initial train steps a reservoir should discard (0.5 s).
    dt : float, default=0.01
        Sampling time, s.
    y0 : array-like of shape (3,), default=(70e5, 20e5, 0.01)
        Initial ``(p_bh, p_wh, q)`` in Pa, Pa, m^3/s.
    plant : ElectricSubmersiblePump, default=None
        None uses the default parameters (corrected, see the class).
    input_low, input_high : sequence of 2 floats, default=(35, 0.1), (65, 1)
        APRBS level ranges of f (Hz) and z (-).
    min_hold, max_hold : int, default=500, 800
        APRBS hold lengths in steps, inclusive.
    method : str, default=None
        None uses the plant's default (``"LSODA"``).
    observed : sequence of str or int, default=None
        Which of ``"p_bh"``, ``"p_wh"`` and ``"q"`` (or indices 0-2) are
        measured, in the order of the columns of ``Y``; None: all three.
    noise : float, default=0.0
        Standard deviation of the Gaussian measurement noise relative to each
        measured state's range (max - min over the noise-free record); see
        :func:`make_van_der_pol`.
    random_state : int, RandomState instance or None, default=0
        Seed of the APRBS pump frequency and choke opening, then of the noise.

    Returns
    -------
    data : sklearn.utils.Bunch
        The keys of :func:`make_van_der_pol`; pressures in Pa, flow in
        m^3/s, frequency in Hz.

    Examples
    --------
    >>> from sklearn_piesn.datasets import make_esp
    >>> data = make_esp(n_train=600, n_val=0, n_colloc=200, n_test=200)
    >>> data.Y.shape, data.output_names
    ((1000, 3), ('p_bh', 'p_wh', 'q'))
    """
    splits = _Splits.checked(n_train, n_val, n_colloc, n_test, washout)
    signal = _APRBS(input_low, input_high, min_hold, max_hold, n_inputs=2)
    title = "ESP-lifted oil well (dissertation sec. 5.3, eq. 42-44), APRBS pump frequency f and choke opening z."
    return _make(title, plant, ElectricSubmersiblePump(), splits, signal, dt, y0, method, observed, noise, random_state)

