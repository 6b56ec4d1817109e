"""Batched free runs, the plant's own physics beside them, and input gradients.

1. **Batched predict.**  An ESN with N = 300 units (the dissertation's ESP
   setting) free-runs many input scenarios after one measured history: one
   ``predict`` call for all of them (one matrix-matrix product per step)
   against one call per scenario.  Beside it, the plant's physics integrated
   by vectorised explicit Euler over the same scenarios (all scenarios in one
   array operation per step; ``_experiments._runtime.euler_rollout``, the
   scheme of the physics loss).  For the ESP (dt = 0.01 s, 4,000 steps) and
   the four-tank (dt = 1 s, 50 to 2,000 steps).  More than 100 scenarios run
   as batched calls of 100 (``predict`` itself keeps only the outputs, in
   time blocks, so one call of 1,000 would fit in memory too; the calls of
   100 keep the rows comparable with earlier runs).
2. **Input gradients.**  The fitted network as ``est.to_torch()`` (the
   four-tank MPC's ESN, N = 400): a 50-step rollout from a measured history,
   and the gradient of a horizon cost ``sum (y - r)^2`` with respect to the 50
   inputs (forward and backward); the ratio is the target (at most 5x).

Everything runs with BLAS, OpenMP and torch limited to one thread
(``threadpoolctl.threadpool_limits(1)``, ``torch.set_num_threads(1)``): the
machine has two cores shared with other work, and threads then oversubscribe.
Times are medians of ``--repeats`` runs (wall clock).

Run: ``python benchmarks/bench_rollout.py [--repeats 3]`` (about 10 minutes).
"""

import argparse
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor
from sklearn_piesn._experiments._runtime import euler_rollout, input_scenarios
from sklearn_piesn.datasets import make_esp, make_four_tank

ESP_ESN = dict(n_reservoir=300, spectral_radius=0.8, leak_rate=0.15, input_scaling=0.1,
               feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599)
FOUR_TANK_ESN = dict(n_reservoir=300, feedback_scaling=0.2, ridge=1e-5)
#: Most scenarios per batched predict call (memory, see plant_case).
CHUNK = 100
#: Single calls are timed up to this many scenario-steps (beyond, they take minutes).
SINGLE_MAX = 400_000
#: (scenarios, steps) per plant.
FOUR_TANK_CASES = ((1, 300), (100, 50), (100, 300), (100, 2000), (1000, 300), (1000, 2000))
ESP_CASES = ((1, 4000), (100, 4000), (1000, 4000))


def median_time(func, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def plant_case(name, data, params, cases, repeats):
    """Rows of the batched-predict table for one plant, one per (scenarios, steps) case."""
    n_fit = len(data.U) - max(T for _, T in cases)
    esn = ESNRegressor(**params, input_range=data.input_range, output_range=data.output_range,
                       random_state=0).fit(data.U[:n_fit], data.Y[:n_fit])
    hist = (data.U[n_fit - 50:n_fit], data.Y[n_fit - 50:n_fit])
    y0 = data.states[n_fit]
    U_all = input_scenarios(data.U[n_fit:], data.input_range, max(n for n, _ in cases), seed=0)
    rows = []
    for n, T in cases:
        U = U_all[:n, :T]
        # predict keeps every state of a batch, T x n x N floats (4000 x 1000 x 300: 9.6 GB,
        # and the drive as much again): more than CHUNK scenarios go CHUNK per call
        batched = median_time(lambda: [esn.predict(U[i:i + CHUNK], U_past=hist[0],
                                                   Y_past=hist[1])
                                       for i in range(0, n, CHUNK)], repeats)
        single = (median_time(lambda: [esn.predict(u, U_past=hist[0], Y_past=hist[1])
                                       for u in U], repeats) if n * T <= SINGLE_MAX else np.nan)
        euler = median_time(lambda: euler_rollout(data.plant, U, y0, data.dt), repeats)
        rows.append((name, n, T, single, batched, single / batched, euler, batched / euler))
    # the batched run is the single runs, to rounding
    one = esn.predict(U_all[1], U_past=hist[0], Y_past=hist[1])
    both = esn.predict(U_all[:2], U_past=hist[0], Y_past=hist[1])
    assert np.allclose(both[1], one, rtol=0, atol=1e-8 * np.abs(one).max())
    return rows


def gradient_case(repeats, horizon=50):
    data = make_four_tank()
    esn = ESNRegressor(n_reservoir=400, feedback_scaling=0.2, ridge=1e-5,
                       input_range=data.input_range, output_range=data.output_range,
                       random_state=0).fit(data.U[:800], data.Y[:800])
    net = esn.to_torch()
    state = net.initial_state(data.U[:800], data.Y[:800])
    U = torch.tensor(data.U[800:800 + horizon][None])
    target = torch.tensor(data.Y[800 + horizon, :2])

    def rollout():
        with torch.no_grad():
            return net.rollout(U, state=state)

    def gradient():
        V = U.clone().requires_grad_(True)
        cost = ((net.rollout(V, state=state)[..., :2] - target) ** 2).sum()
        return torch.autograd.grad(cost, V)[0]

    def predict():
        return esn.predict(data.U[800:800 + horizon], U_past=data.U[:800], Y_past=data.Y[:800])

    for f in (rollout, gradient):  # first calls allocate
        f()
    t_roll = median_time(rollout, 20 * repeats)
    t_grad = median_time(gradient, 20 * repeats)
    t_pred = median_time(predict, 5 * repeats)
    return t_roll, t_grad, t_pred


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            rows = plant_case("four-tank", make_four_tank(n_train=800, n_val=0, n_colloc=0,
                                                           n_test=2000),
                              FOUR_TANK_ESN, FOUR_TANK_CASES, args.repeats)
            rows += plant_case("ESP", make_esp(n_train=2000, n_val=0, n_colloc=0, n_test=4000),
                               ESP_ESN, ESP_CASES, args.repeats)
            t_roll, t_grad, t_pred = gradient_case(args.repeats)
    finally:
        torch.set_num_threads(before)
    print("Batched free runs (ESN N=300, one 50-step history shared) against the plant's "
          "physics by vectorised explicit Euler; wall time, median of "
          f"{args.repeats}, 1 thread")
    head = ("plant", "scenarios", "steps", "single calls [s]", "batched [s]",
            "batched speed-up", "physics Euler [s]", "network / physics")
    w = [len(h) for h in head]
    print("  ".join(h.rjust(x) for h, x in zip(head, w)))
    for r in rows:
        cells = [r[0], str(r[1]), str(r[2])] + [
            "-" if not np.isfinite(v) else f"{v:.3f}" if i != 2 and i != 4 else f"{v:.1f}x"
            for i, v in enumerate(r[3:])]
        print("  ".join(c.rjust(x) for c, x in zip(cells, w)))
    print(f"network / physics above 1: the physics is the faster model. More than {CHUNK} "
          f"scenarios: {CHUNK} per batched call (memory); single calls timed up to "
          f"{SINGLE_MAX:,} scenario-steps.")
    print(f"\nInput gradient (ESN N=400 via est.to_torch(), 50-step horizon, batch 1, "
          f"float64, 1 thread; median of {20 * args.repeats})")
    print(f"  rollout (no grad)                     {1e3 * t_roll:8.2f} ms")
    print(f"  cost + gradient w.r.t. the 50 inputs  {1e3 * t_grad:8.2f} ms  "
          f"({t_grad / t_roll:.1f}x the rollout; target at most 5x: "
          f"{'met' if t_grad <= 5 * t_roll else 'MISSED'})")
    print(f"  for reference: numpy predict, history included  {1e3 * t_pred:8.2f} ms")


if __name__ == "__main__":
    main()
