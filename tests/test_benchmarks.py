"""The benchmark scripts' own plants and runs, on one small case each (they print what they measure)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
bench_new_plants = pytest.importorskip("bench_new_plants")


def test_the_default_corrects_a_pendulums_missing_friction_far_below_both_baselines():
    # a plant that is not in the package, written as the docs tell a user:
    # the friction missing, the length guessed 20% long and estimated; the
    # friction is linear in the velocity, so the physics with its linear
    # error term wins the rule
    r = bench_new_plants.new_plant_run(dict(plant="pendulum", seed=0, noise=0.0,
                                            n_reservoir=150))
    assert r["winner"] == "physics (linear error term)"
    assert r["hybrid"] < 1e-3 * min(r["ESN"], r["physics"])


def test_every_new_plant_integrates_and_its_user_equations_differ_from_the_truth():
    for name, cfg in bench_new_plants.PLANTS.items():
        U = cfg["inputs"](200, 0)
        true = cfg["true"].simulate(U, y0=cfg["y0"], dt=cfg["dt"], method="LSODA")
        user = cfg["user"].simulate(U, y0=cfg["y0"], dt=cfg["dt"], method="LSODA")
        assert np.all(np.isfinite(true)), name
        assert np.max(np.abs(true - user)) > 1e-3 * np.ptp(true), name


def test_a_sensor_range_given_turns_the_saturating_tank_into_a_hybrid_win():
    # the level sensor clips at 12 cm: read as the level, the clip defeats the
    # physics; with sensor_range the physics steps the level above it
    task = dict(seed=0, noise=0.0, n_reservoir=150)
    known = bench_new_plants.new_plant_run(dict(task, plant="saturating-known"))
    unknown = bench_new_plants.new_plant_run(dict(task, plant="saturating"))
    assert known["hybrid"] < 0.5 * min(known["ESN"], known["physics"])
    assert known["hybrid"] < 0.2 * unknown["hybrid"]


def test_the_pump_curve_four_tank_loses_its_closed_form_flow_and_no_more():
    # the benchmark's truth with a term the linear error term cannot hold:
    # each pump delivers c (V - 2.5)^2 less, split between its two tanks as
    # its flow is, so the volume balance loses exactly the two pumps' losses
    bench_linear_error = pytest.importorskip("bench_linear_error")
    truth = bench_linear_error.FourTankWithPumpCurve(curve=0.3)
    plant = bench_linear_error.FourTank()
    rng = np.random.default_rng(0)
    h, V = rng.uniform(1, 20, (8, 4)), rng.uniform(0, 5, (8, 2))
    areas = np.array([plant.A1, plant.A2, plant.A3, plant.A4])
    lost = ((plant.rhs(h, V) - truth.rhs(h, V)) * areas).sum(axis=1)
    np.testing.assert_allclose(lost, 0.3 * ((V - 2.5) ** 2).sum(axis=1), rtol=1e-12)
    mid = np.full((8, 2), 2.5)
    np.testing.assert_allclose(truth.rhs(h, mid), plant.rhs(h, mid), rtol=0, atol=0)
