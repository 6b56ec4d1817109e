"""Solver baselines: time the plants' simulators on the dissertation's data sets.

The ESP case is the dissertation's full ESP input (18,000 steps at dt = 0.01 s,
APRBS on f in [35, 65] Hz and z in [0.1, 1], held 500-800 steps), simulated
with every available integrator; the four-tank and Van der Pol cases are
their data sets' inputs (``make_four_tank``, ``make_van_der_pol``). These are
the numbers a trained PI-ESN's free run is later compared against (the
dissertation reports Gekko at 98.5 s for the ESP).

For each run the table gives the wall time (best of ``--repeat``), steps per
second, and the maximum deviation from a reference solution (DOP853 at
rtol = 1e-12), relative to each state's range over the reference trajectory.

A second table times the physics residual that a PI-ESN evaluates at every
optimizer step (forward and backward on torch tensors, 2,000 transitions):
the fixed-parameter ``StepResidual`` against the ``PlantResidual`` with a
few and with all physical parameters trainable, which evaluates the same rhs
on a copy of the plant whose parameters are tensors.

Usage::

    python benchmarks/bench_simulation.py            # full sizes
    python benchmarks/bench_simulation.py --quick    # a few seconds
"""

import argparse
import time

import numpy as np
import torch

from sklearn_piesn.datasets import aprbs, make_four_tank, make_van_der_pol
from sklearn_piesn.systems import ElectricSubmersiblePump, FourTank, VanDerPol

METHODS = ("Radau", "BDF", "LSODA", "RK45", "DOP853", "euler", "rk4")


def best_time(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_case(name, plant, U, y0, dt, methods, repeat):
    reference = plant.simulate(U, y0, dt, method="DOP853", rtol=1e-12)
    state_range = np.ptp(reference, axis=0)
    state_range = np.where(state_range > 0, state_range, 1.0)
    rows = []
    for method in methods:
        seconds, Y = best_time(lambda m=method: plant.simulate(U, y0, dt, method=m), repeat)
        deviation = np.max(np.abs(Y - reference) / state_range)
        rows.append((name, method, len(U), seconds, len(U) / seconds, deviation))
    return rows


# a few parameters one would estimate per plant (the rest stay known)
FEW = {"VanDerPol": ("mu",), "FourTank": ("a1", "a2", "a3", "a4"), "ElectricSubmersiblePump": ("PI", "mu", "C_c")}


def bench_residuals(plants, n_rows, repeat):
    """Forward + backward time of each residual kind and scheme, in ms."""
    rows = []
    rng = np.random.default_rng(0)
    for plant in plants:
        lo, hi = plant.state_bounds
        y = torch.tensor(rng.uniform(lo, hi, (n_rows, plant.n_states)))
        u = torch.tensor(rng.uniform(*plant.input_bounds, (n_rows, plant.n_inputs)))
        name = type(plant).__name__
        for scheme in ("euler", "rk4"):
            kinds = (
                ("StepResidual", plant.residual(plant.default_dt, scheme)),
                (f"Plant, {len(FEW[name])} trainable", plant.residual(plant.default_dt, scheme, estimate=FEW[name])),
                ("Plant, all trainable", plant.residual(plant.default_dt, scheme, estimate=tuple(plant.get_params()))),
            )
            for kind, residual in kinds:
                y_next = y.clone().requires_grad_(True)

                def step(residual=residual, y_next=y_next):
                    residual(y_next, y, u).pow(2).sum().backward()

                step()  # warm-up
                seconds, _ = best_time(lambda: [step() for _ in range(20)], repeat)
                rows.append((name, scheme, kind, 1e3 * seconds / 20))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="3,000 ESP steps, one repeat")
    parser.add_argument("--repeat", type=int, default=None, help="timing repeats (best is kept); default 3, 1 with --quick")
    parser.add_argument("--seed", type=int, default=0, help="APRBS seed of the ESP input")
    args = parser.parse_args(argv)
    repeat = args.repeat or (1 if args.quick else 3)

    rows = []
    n_esp = 3000 if args.quick else 18000
    U = aprbs(n_esp, [35.0, 0.1], [65.0, 1.0], 500, 800, random_state=args.seed)
    rows += bench_case("ESP", ElectricSubmersiblePump(), U, [70e5, 20e5, 0.01], 0.01, METHODS, repeat)

    tank = make_four_tank()
    vdp = make_van_der_pol()
    small = ("LSODA", "Radau", "euler", "rk4")
    rows += bench_case("four-tank", FourTank(), tank.U, tank.Y[0], tank.dt, small, repeat)
    rows += bench_case("Van der Pol", VanDerPol(), vdp.U, vdp.Y[0], vdp.dt, small, repeat)

    header = f"{'plant':<12} {'method':<7} {'steps':>6} {'wall [s]':>9} {'steps/s':>10} {'max dev / range':>16}"
    print(header)
    print("-" * len(header))
    for name, method, steps, seconds, rate, dev in rows:
        print(f"{name:<12} {method:<7} {steps:>6d} {seconds:>9.3f} {rate:>10.0f} {dev:>16.2e}")
    print(
        "\nmax dev / range: max over time and states of |Y - Y_ref| / (range of the state), "
        "Y_ref = DOP853 at rtol=1e-12. Adaptive integrators use rtol=1e-9 and atol = rtol * state magnitude."
    )

    n_rows = 2000
    rows = bench_residuals((VanDerPol(), FourTank(), ElectricSubmersiblePump()), n_rows, repeat)
    header = f"\n{'plant':<24} {'scheme':<6} {'residual':<24} {'fwd+bwd [ms]':>12} {'ratio':>6}"
    print(header)
    print("-" * (len(header) - 1))
    base = {}
    for name, scheme, kind, ms in rows:
        base.setdefault((name, scheme), ms)
        print(f"{name:<24} {scheme:<6} {kind:<24} {ms:>12.2f} {ms / base[name, scheme]:>6.1f}")
    print(f"\nfwd+bwd: one residual evaluation on {n_rows} transitions (float64, CPU) and the backward pass of "
          "its sum of squares; ratio: against StepResidual of the same plant and scheme.")


if __name__ == "__main__":
    main()
