"""Tests of sklearn_piesn.datasets: APRBS inputs and the dissertation's data sets."""

import warnings

import numpy as np
import pytest

from sklearn_piesn.datasets import aprbs, make_esp, make_four_tank, make_van_der_pol, operating_envelope
from sklearn_piesn.systems import ElectricSubmersiblePump, FourTank, ODEPlant, VanDerPol, namespace

SPLITS = ("train", "validation", "collocation", "test")


def run_lengths(x):
    """Lengths of the runs of equal consecutive values of a 1-D array."""
    edges = np.flatnonzero(np.diff(x) != 0) + 1
    return np.diff(np.concatenate(([0], edges, [len(x)])))


# -------------------------------------------------------------------- aprbs


def test_aprbs_levels_and_holds_within_bounds():
    U = aprbs(20000, 35.0, 65.0, 500, 800, random_state=0)
    assert U.shape == (20000, 1)
    assert U.min() >= 35.0 and U.max() <= 65.0
    runs = run_lengths(U[:, 0])
    # every hold but the last (cut at n_steps) lies in [min_hold, max_hold]
    assert runs[:-1].min() >= 500 and runs[:-1].max() <= 800 and runs[-1] <= 800
    assert len(runs) > 20
    # levels uniform over the range: spread, not clumped
    levels = U[np.concatenate(([0], np.cumsum(runs)[:-1])), 0]
    assert levels.min() < 40 and levels.max() > 60


def test_aprbs_inclusive_hold_bounds():
    U = aprbs(50000, 0.0, 1.0, 3, 5, random_state=1)
    runs = run_lengths(U[:, 0])[:-1]
    assert set(np.unique(runs)) == {3, 4, 5}
    U = aprbs(100, 0.0, 1.0, 10, 10, random_state=1)
    assert np.all(run_lengths(U[:, 0]) == 10)


def test_aprbs_per_input_bounds_and_independence():
    U = aprbs(5000, [35.0, 0.1], [65.0, 1.0], 100, 200, random_state=2)
    assert U.shape == (5000, 2)
    assert U[:, 0].min() >= 35 and U[:, 0].max() <= 65
    assert U[:, 1].min() >= 0.1 and U[:, 1].max() <= 1.0
    switches = [set(np.flatnonzero(np.diff(U[:, j]))) for j in range(2)]
    assert switches[0] != switches[1]
    U3 = aprbs(100, 0.0, [1.0, 2.0, 3.0], 10, 20, random_state=0)
    assert U3.shape == (100, 3) and U3[:, 2].max() <= 3.0
    U3 = aprbs(100, 0.0, 5.0, 10, 20, n_inputs=3, random_state=0)
    assert U3.shape == (100, 3)


def test_aprbs_deterministic():
    a = aprbs(3000, 0, 5, 100, 200, n_inputs=2, random_state=7)
    np.testing.assert_array_equal(a, aprbs(3000, 0, 5, 100, 200, n_inputs=2, random_state=7))
    rng = np.random.RandomState(7)
    np.testing.assert_array_equal(a, aprbs(3000, 0, 5, 100, 200, n_inputs=2, random_state=rng))
    assert not np.array_equal(a, aprbs(3000, 0, 5, 100, 200, n_inputs=2, random_state=8))


def test_aprbs_constant_when_low_equals_high():
    np.testing.assert_array_equal(aprbs(50, 1.5, 1.5, 5, 10), 1.5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_steps=0), "n_steps"),
        (dict(n_steps=10.5), "n_steps"),
        (dict(min_hold=0), "min_hold"),
        (dict(min_hold=20, max_hold=10), "max_hold must be >= min_hold"),
        (dict(low=5.0, high=1.0), "low <= high"),
        (dict(low=np.nan), "finite"),
        (dict(n_inputs=0), "n_inputs"),
        (dict(low=[0, 0, 0], n_inputs=2), "n_inputs=2"),
        (dict(low=[[0.0]]), "1-D"),
    ],
)
def test_aprbs_rejects_bad_arguments(kwargs, match):
    args = dict(n_steps=100, low=0.0, high=1.0, min_hold=5, max_hold=10)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        aprbs(**args)


# ----------------------------------------------------------------- datasets


def check_bunch(data, sizes, n_states, n_inputs, washout, dt, y0):
    n = sum(sizes)
    assert data.U.shape == (n, n_inputs) and data.Y.shape == (n, n_states)
    assert data.Y.flags.c_contiguous and data.dt == dt and data.washout == washout
    np.testing.assert_allclose(data.t, dt * np.arange(n))
    np.testing.assert_array_equal(data.Y[0], y0)
    assert tuple(data.slices) == SPLITS
    start = 0
    for name, size in zip(SPLITS, sizes):
        s = data.slices[name]
        assert (s.start, s.stop) == (start, start + size)  # contiguous, in time order
        start += size
    assert start == n
    for name, short in zip(SPLITS, ("train", "val", "colloc", "test")):
        u_key = "u_colloc" if short == "colloc" else f"U_{short}"
        np.testing.assert_array_equal(data[u_key], data.U[data.slices[name]])
        np.testing.assert_array_equal(data[f"Y_{short}"], data.Y[data.slices[name]])
    assert np.isfinite(data.Y).all()
    assert isinstance(data.DESCR, str) and "dissertation" in data.DESCR
    # defaults: every state measured, no noise
    assert data.observed_states == tuple(range(n_states)) and data.noise == 0.0
    assert data.output_names == data.state_names == data.plant.state_names
    assert data.output_units == data.state_units == data.plant.state_units
    np.testing.assert_array_equal(data.noise_std, np.zeros(n_states))
    for key in ("Y_true", "states"):
        assert data[key] is not data.Y and data[key].shape == data.Y.shape
        np.testing.assert_array_equal(data[key], data.Y)
    assert data.output_range.shape == data.state_range.shape == (2, n_states)
    np.testing.assert_array_equal(data.output_range, data.state_range)
    if data.input_range is not None:
        assert data.input_range.shape == (2, n_inputs)


def test_make_van_der_pol_forced_defaults():
    data = make_van_der_pol()
    check_bunch(data, (500, 300, 2000, 3000), 2, 1, 50, 0.03, [2.0, 2.0])
    assert isinstance(data.plant, VanDerPol) and data.plant.mu == 1.0 and data.method == "euler"
    assert data.U.min() >= 0 and data.U.max() <= 2
    runs = run_lengths(data.U[:, 0])
    assert runs[:-1].min() >= 500 and runs.max() <= 800
    # the data are the plant's own explicit-Euler trajectory
    r = data.plant.residual(data.dt)(data.Y[1:], data.Y[:-1], data.U[:-1])
    assert np.abs(r).max() < 1e-13


def test_make_van_der_pol_unforced_defaults():
    data = make_van_der_pol(forced=False)
    check_bunch(data, (90, 0, 1000, 1000), 2, 1, 5, 0.05, [2.0, 2.0])
    np.testing.assert_array_equal(data.U, 0.0)
    assert data.U_val.shape == (0, 1)


def test_make_four_tank_defaults():
    data = make_four_tank()
    check_bunch(data, (500, 300, 2000, 2000), 4, 2, 50, 1.0, [2.0] * 4)
    assert isinstance(data.plant, FourTank) and data.plant.a2 == 0.071
    assert data.U.min() >= 0 and data.U.max() <= 5 and data.Y.min() >= 0
    for j in range(2):
        runs = run_lengths(data.U[:, j])
        assert runs[:-1].min() >= 100 and runs.max() <= 200


def test_make_esp_defaults():
    data = make_esp()
    check_bunch(data, (4000, 2000, 2000, 4000), 3, 2, 50, 0.01, [70e5, 20e5, 0.01])
    assert isinstance(data.plant, ElectricSubmersiblePump) and data.method == data.plant.default_method
    assert data.U[:, 0].min() >= 35 and data.U[:, 0].max() <= 65
    assert data.U[:, 1].min() >= 0.1 and data.U[:, 1].max() <= 1
    lo, hi = data.plant.state_bounds
    assert np.all((data.Y >= lo) & (data.Y <= hi))


@pytest.mark.parametrize(
    "make, kwargs",
    [
        (make_van_der_pol, dict(n_train=100, n_val=20, n_colloc=50, n_test=30, min_hold=10, max_hold=20)),
        (make_four_tank, dict(n_train=100, n_val=20, n_colloc=50, n_test=30)),
        (make_esp, dict(n_train=300, n_val=100, n_colloc=100, n_test=100, min_hold=50, max_hold=80)),
    ],
)
def test_datasets_sizes_and_determinism(make, kwargs):
    a, b = make(**kwargs), make(**kwargs)
    np.testing.assert_array_equal(a.U, b.U)
    np.testing.assert_array_equal(a.Y, b.Y)
    c = make(**kwargs, random_state=123)
    assert not np.array_equal(a.U, c.U)
    assert [a.slices[s].stop - a.slices[s].start for s in SPLITS] == [
        kwargs["n_train"], kwargs["n_val"], kwargs["n_colloc"], kwargs["n_test"]
    ]


def test_datasets_plant_and_method_arguments():
    small = dict(n_train=100, n_val=0, n_colloc=50, n_test=50)
    data = make_four_tank(plant=FourTank.johansson(), method="LSODA", **small)
    assert data.plant.a2 == 0.057 and data.method == "LSODA"
    np.testing.assert_allclose(data.Y, FourTank.johansson().simulate(data.U, [2] * 4, 1.0, "LSODA"))
    data = make_van_der_pol(mu=2.0, min_hold=10, max_hold=20, **small)
    assert data.plant.mu == 2.0
    data = make_esp(method="euler", dt=0.02, min_hold=20, max_hold=40, **small)
    assert data.method == "euler" and data.dt == 0.02
    with pytest.raises(ValueError, match="either mu or plant"):
        make_van_der_pol(mu=2.0, plant=VanDerPol())
    with pytest.raises(ValueError, match="FourTank instance"):
        make_four_tank(plant=VanDerPol())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_train=0), "n_train"),
        (dict(n_test=-1), "n_test"),
        (dict(n_val=2.5), "n_val"),
        (dict(washout=500), "washout must be smaller"),
        (dict(dt=0.0), "dt"),
        (dict(y0=[1.0, 2.0]), "y0"),
    ],
)
def test_datasets_reject_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_four_tank(**kwargs)


def test_docstring_examples():
    import doctest

    from sklearn_piesn.datasets import _aprbs, _plants

    for module in (_aprbs, _plants):
        assert doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


def test_operating_envelope_bounds_four_tank_steady_state_and_data():
    # The four-tank is monotone in its inputs: the levels at full voltage bound
    # every trajectory from below-full levels, so the envelope must contain the
    # closed-form steady state at (5, 5) V and the whole simulated data set.
    data = make_four_tank()
    lo, hi = data.output_range
    h_max = np.asarray(data.plant.steady_state(5.0, 5.0))
    assert np.all(hi >= h_max) and np.all(hi <= 1.25 * h_max)
    assert np.all(lo <= 0.0)
    assert np.all(data.Y >= lo) and np.all(data.Y <= hi)
    np.testing.assert_allclose(data.input_range[0], [0.0, 0.0])
    np.testing.assert_allclose(data.input_range[1], [5.0, 5.0])


def test_operating_envelope_van_der_pol_contains_limit_cycle():
    # Unforced, mu = 1: the limit cycle reaches |h1| ~ 2.0 and |h2| ~ 2.7.
    data = make_van_der_pol(forced=False)
    lo, hi = data.output_range
    assert data.input_range is None
    assert np.all(lo < [-2.0, -2.6]) and np.all(hi > [2.0, 2.6])
    assert np.all(hi - lo < [7.0, 8.0])


def test_operating_envelope_direct_call_matches_data_set():
    data = make_van_der_pol()
    lo, hi = operating_envelope(data.plant, (2.0, 2.0), data.dt, 0.0, 2.0)
    np.testing.assert_allclose(lo, data.output_range[0])
    np.testing.assert_allclose(hi, data.output_range[1])


def test_operating_envelope_does_not_depend_on_the_sampling_time():
    # The responses run until they settle, not for a fixed number of steps:
    # at dt = 0.1 s the four-tank needs ten times the steps to reach the same
    # full-voltage levels, and the unforced Van der Pol cycle (period ~6.6 s)
    # spans 2200 steps at dt = 0.003.
    tank = FourTank()
    coarse = operating_envelope(tank, (2, 2, 2, 2), 1.0, 0.0, 5.0, method="euler")
    fine = operating_envelope(tank, (2, 2, 2, 2), 0.1, 0.0, 5.0, method="euler")
    np.testing.assert_allclose(fine[1], coarse[1], rtol=0.01)
    vdp = VanDerPol()
    coarse = operating_envelope(vdp, (2, 2), 0.03, 0.0, 0.0, method="rk4")
    fine = operating_envelope(vdp, (2, 2), 0.003, 0.0, 0.0, method="rk4")
    np.testing.assert_allclose(fine[0], coarse[0], rtol=0.02)
    np.testing.assert_allclose(fine[1], coarse[1], rtol=0.02)


def test_operating_envelope_steps_its_responses_together_as_each_alone():
    # Fixed-step responses advance as one batch, each frozen once settled;
    # one response after the other (the scipy integrators' path) must give
    # the same ranges: the same steps, row by row.  At dt = 0.2 s these
    # responses settle after 2, 4 and 5 chunks (the empty tanks at once, the
    # full ones last).
    from sklearn_piesn.datasets._plants import _response_range, _response_ranges

    tank = FourTank()
    rows = np.array([[0.0, 0.0], [5.0, 0.5], [0.2, 5.0], [5.0, 5.0]])
    together = _response_ranges(tank, rows, (2, 2, 2, 2), 0.2, "rk4")
    for levels, (lo, hi) in zip(rows, together):
        alone = _response_range(tank, levels, (2, 2, 2, 2), 0.2, "rk4")
        np.testing.assert_allclose(lo, alone[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(hi, alone[1], rtol=1e-12, atol=1e-12)


def _integrator(y, u):
    return namespace(y, u).stack([u[..., 0] + 0.0 * y[..., 0]])


def test_operating_envelope_of_a_response_that_never_settles_stops_at_the_cap():
    # x' = u grows by u dt a step and never settles: the first 499 steps and
    # the chunks of 500 to 32000 (63,999 in all), as one response alone runs
    plant = ODEPlant(_integrator, ("x",), ("u",), default_dt=0.1)
    lo, hi = operating_envelope(plant, [0.0], 0.1, -1.0, 1.0, method="euler")
    span = 2 * 0.1 * 63999
    np.testing.assert_allclose([lo[0], hi[0]], [-0.6 * span, 0.6 * span], rtol=1e-9)


def test_operating_envelope_names_the_step_where_a_response_diverges():
    # x' = u x^2 - x leaves every finite number from x = 2 at u = 1 (Euler)
    # and settles at u = 0: the simulator's own error, as for that response
    def rhs(y, u):
        return namespace(y, u).stack([u[..., 0] * y[..., 0] ** 2 - y[..., 0]])

    plant = ODEPlant(rhs, ("x",), ("u",), default_dt=0.1)
    with pytest.raises(RuntimeError) as alone:
        plant.simulate(np.ones((500, 1)), [2.0], 0.1, method="euler")
    with pytest.raises(RuntimeError) as envelope:
        operating_envelope(plant, [2.0], 0.1, 0.0, 1.0, method="euler")
    assert str(envelope.value) == str(alone.value) and "at step" in str(alone.value)
    # finite but far outside the declared state bounds (x above 1001): the
    # simulator's check, and the message of the first response that fails
    # it when each runs alone (u = 0.5; u = 0 stays, u = 1 fails later in line)
    from sklearn_piesn.datasets._plants import _response_range

    bounded = ODEPlant(_integrator, ("x",), ("u",), bounds={"x": (0.0, 1.0)})
    with pytest.raises(RuntimeError, match="diverged far outside state_bounds") as alone:
        _response_range(bounded, np.array([0.5]), [0.0], 0.1, "euler")
    with pytest.raises(RuntimeError) as envelope:
        operating_envelope(bounded, [0.0], 0.1, 0.0, 1.0, method="euler")
    assert str(envelope.value) == str(alone.value)


def test_operating_envelope_of_an_rhs_for_one_state_vector_takes_one_response_at_a_time():
    # y[0], not y[..., 0]: on a batch of three rows of three states this
    # indexes rows, and a batch would give a wrong envelope without an error
    def rhs(y, u):
        return namespace(y, u).stack([u[0] - y[0], u[0] - y[1], -y[2]])

    plant = ODEPlant(rhs, ("a", "b", "c"), ("u",), default_dt=0.1)
    lo, hi = operating_envelope(plant, [1.0, 1.0, 1.0], 0.1, 0.0, 2.0, method="euler")
    pad = 0.1 * 2.0
    np.testing.assert_allclose(lo, [-pad, -pad, -0.1], atol=1e-6)
    np.testing.assert_allclose(hi, [2 + pad, 2 + pad, 1.1], atol=1e-6)


# ------------------------------------------------ measured outputs and noise

SMALL_TANK = dict(n_train=1500, n_val=500, n_colloc=1000, n_test=1000)


@pytest.mark.parametrize(
    "make, kwargs, signal, y0, dt, method, U_sum, Y_sum",
    [
        # the sums are those of the data sets before observed/noise existed
        (make_van_der_pol, {}, (0.0, 2.0, 500, 800, 1), (2.0, 2.0), 0.03, "euler",
         7367.12356645205, 7485.365570089605),
        (make_van_der_pol, dict(forced=False), None, (2.0, 2.0), 0.05, "euler", 0.0, 22.228788018119147),
        (make_four_tank, {}, (0.0, 5.0, 100, 200, 2), (2.0,) * 4, 1.0, "euler",
         24031.412260696146, 85942.50992085788),
        (make_esp, dict(n_train=600, n_val=0, n_colloc=200, n_test=200), ((35.0, 0.1), (65.0, 1.0), 500, 800, 2),
         (70e5, 20e5, 0.01), 0.01, "LSODA", 53517.81901183835, 10184200360.331924),
    ],
)
def test_noise_free_data_sets_are_the_plain_simulation(make, kwargs, signal, y0, dt, method, U_sum, Y_sum):
    data = make(**kwargs, noise=0.0, observed=None)
    n = data.U.shape[0]
    U = np.zeros((n, 1)) if signal is None else aprbs(n, *signal[:4], n_inputs=signal[4], random_state=0)
    np.testing.assert_array_equal(data.U, U)
    Y = data.plant.simulate(U, y0, dt, method=method)
    # bit for bit: also the sign of zeros and every last digit
    assert data.Y.tobytes() == Y.tobytes() == data.Y_true.tobytes() == data.states.tobytes()
    # The stored sums pin the data sets to those of an earlier release, made on
    # another CPU.  The inputs are drawn exactly; the outputs pass through libm
    # (exp, sqrt, tanh), whose last bit may differ between CPUs and vector
    # kernels, and a stable plant keeps such ulps from growing: 1e-9 leaves
    # them room, while a changed step, parameter or input is off by far more.
    # LSODA adapts its steps to those ulps, so it is held to its own tolerance.
    rtol = 1e-6 if method == "LSODA" else 1e-9
    np.testing.assert_allclose(data.U.sum(), U_sum, rtol=1e-12)
    np.testing.assert_allclose(data.Y.sum(), Y_sum, rtol=rtol)


def test_noise_has_the_requested_std_and_is_reproducible():
    data = make_four_tank(**SMALL_TANK, noise=0.02)
    n = data.Y.shape[0]
    np.testing.assert_array_equal(data.Y_true, data.states)
    np.testing.assert_allclose(data.noise_std, 0.02 * np.ptp(data.Y_true, axis=0), rtol=1e-15)
    e = data.Y - data.Y_true
    # sample std of n Gaussian draws: relative standard error 1 / sqrt(2 n) (0.8%)
    np.testing.assert_allclose(e.std(axis=0) / data.noise_std, 1.0, atol=5 / np.sqrt(2 * n))
    assert np.all(np.abs(e.mean(axis=0)) < 5 * data.noise_std / np.sqrt(n))
    # white: no correlation between consecutive steps or between outputs
    z = e / data.noise_std
    assert np.all(np.abs(np.mean(z[1:] * z[:-1], axis=0)) < 5 / np.sqrt(n))
    assert np.abs(np.corrcoef(z.T) - np.eye(4)).max() < 5 / np.sqrt(n)
    np.testing.assert_array_equal(data.Y_train, data.Y[data.slices["train"]])
    np.testing.assert_array_equal(data.Y_colloc, data.Y[data.slices["collocation"]])
    assert "std of 0.02 times each output's range" in data.DESCR
    assert "no measurement noise" in make_four_tank(**SMALL_TANK).DESCR
    # same seed, same noise (an int or an equally seeded generator); another seed, other noise
    for random_state in (0, np.random.RandomState(0)):
        again = make_four_tank(**SMALL_TANK, noise=0.02, random_state=random_state)
        np.testing.assert_array_equal(again.Y, data.Y)
    other = make_four_tank(**SMALL_TANK, noise=0.02, random_state=1)
    assert not np.array_equal(other.Y - other.Y_true, e)


def test_a_noise_given_in_percent_is_said():
    with pytest.warns(UserWarning, match=r"noise=2 is a standard deviation of 200 % .*noise=0.02"):
        make_four_tank(**SMALL_TANK, noise=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_four_tank(**SMALL_TANK, noise=0.02)


def test_noise_level_changes_neither_inputs_nor_draws():
    base = make_four_tank(**SMALL_TANK)
    low, high = (make_four_tank(**SMALL_TANK, noise=level) for level in (0.01, 0.05))
    for data in (low, high):
        np.testing.assert_array_equal(data.U, base.U)
        np.testing.assert_array_equal(data.Y_true, base.Y)
        np.testing.assert_array_equal(data.output_range, base.output_range)
    # one stream of standard normal draws, scaled by the level
    np.testing.assert_allclose(high.Y - high.Y_true, 5 * (low.Y - low.Y_true), rtol=1e-9, atol=1e-12)


def test_observed_states_select_columns():
    full = make_four_tank(**SMALL_TANK, noise=0.01)
    for observed in (("h2", "h4"), [1, 3]):
        data = make_four_tank(**SMALL_TANK, observed=observed, noise=0.01)
        assert data.observed_states == (1, 3) and data.output_names == ("h2", "h4")
        assert data.state_names == ("h1", "h2", "h3", "h4") and data.output_units == ("cm", "cm")
        assert data.Y.shape == data.Y_true.shape == (full.Y.shape[0], 2) and data.states.shape == full.Y.shape
        np.testing.assert_array_equal(data.Y_true, data.states[:, [1, 3]])
        np.testing.assert_array_equal(data.states, full.states)
        np.testing.assert_array_equal(data.output_range, data.state_range[:, [1, 3]])
        np.testing.assert_array_equal(data.state_range, full.state_range)
        np.testing.assert_array_equal(data.noise_std, full.noise_std[[1, 3]])
        # the noise of a state does not depend on which others are measured
        np.testing.assert_array_equal(data.Y, full.Y[:, [1, 3]])
        for short in ("train", "val", "colloc", "test"):
            assert data[f"Y_{short}"].shape[1] == 2
    # the columns follow the order asked for
    data = make_four_tank(**SMALL_TANK, observed=["h3", "h1"])
    np.testing.assert_array_equal(data.Y, full.Y_true[:, [2, 0]])
    assert data.output_names == ("h3", "h1") and data.observed_states == (2, 0)
    assert make_esp(n_train=300, n_val=0, n_colloc=50, n_test=50, min_hold=50, max_hold=80,
                    observed="q").output_names == ("q",)
    assert make_van_der_pol(forced=False, observed=0).output_names == ("h1",)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(observed=["h5"]), r"observed has unknown state names \['h5'\].*h1"),
        (dict(observed=["h1", "h1"]), "observed must name each state once"),
        (dict(observed=[0, 4]), r"observed has indices \[4\] out of range"),
        (dict(observed=[-1]), r"observed has indices \[-1\] out of range"),
        (dict(observed=["h1", 2]), "only state names or only integer indices"),
        (dict(observed=[True]), "only state names or only integer indices"),
        (dict(observed=[]), "observed must name at least one"),
        (dict(observed=1.5), "observed must be None or a sequence"),
        (dict(noise=-0.1), "noise must be a finite number >= 0"),
        (dict(noise=np.nan), "noise must be a finite number >= 0"),
        (dict(noise="0.1"), "noise must be a finite number >= 0"),
        (dict(noise=True), "noise must be a finite number >= 0"),
    ],
)
def test_measurement_arguments_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_four_tank(**kwargs)
