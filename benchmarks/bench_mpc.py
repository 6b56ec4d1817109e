"""Which solver for the MPC of ``reproduce mpc``: per-step time of the candidates.

The same problem for every candidate: the four-tank (FourTank(), dt = 1 s),
the README's ESN (Nx 400, 800 training samples) as the internal model, a
20-step horizon, both pumps in 0-5 V, tracking of h1 and h2 with weight 1 per
cm^2 and moves penalised with weight 1 per V^2, from the steady state of
(2.5, 1.0) V to that of (3.5, 3.0) V; the built-in simulator plays the plant
and the network's reservoir is teacher-forced by its measurements.

- ``torch + L-BFGS-B``: :class:`sklearn_piesn.control.TrackingMPC` (single
  shooting, the gradient by torch's reverse mode through
  ``est.to_torch()``, scipy's L-BFGS-B for the bounds), with torch/BLAS/OpenMP
  limited to 1 thread (``closed_loop(..., n_threads=1)``, as ``reproduce mpc``
  runs it) and with the default
  threads;
- ``do-mpc + IPOPT``: do-mpc's discrete-time MPC on ``est.to_casadi()``
  (multiple shooting: the 404-entry network state at every stage is a
  decision variable), IPOPT (exact Hessian, at most 200 iterations); the same cost, except
  that the first step feeds back the network's own prediction instead of the
  measurement (do-mpc's stages cannot overwrite part of the state);
- ``CasADi single shooting + IPOPT``: TrackingMPC's problem exactly, the
  horizon unrolled from ``est.to_casadi()`` so that only the 40 inputs are
  decision variables, IPOPT (exact Hessian, at most 200 iterations; with the
  limited-memory Hessian it ran into 3000 iterations without converging).

Prints a table of CPU (process) and wall time per MPC step, median and worst,
and the tracking error reached.  The machine is shared: wall times include
other people's load; CPU times are this process's own.

Run: ``python benchmarks/bench_mpc.py [--steps 40] [--casadi-steps 3]`` (about 15 minutes:
do-mpc's setup and each of its steps take minutes).
"""

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor
from sklearn_piesn.control import (NetworkPredictor, TrackingMPC, closed_loop, network_state)
from sklearn_piesn.datasets import make_four_tank

START, TARGET, HORIZON, N_HIST = (2.5, 1.0), (3.5, 3.0), 20, 100
#: IPOPT for both CasADi candidates: exact Hessian (limited-memory ran into 3000
#: iterations without converging), at most 200 iterations per step.
IPOPT = {"ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 200}
#: Whether each IPOPT solve converged, by candidate.
STATS = {"CasADi single shooting + IPOPT": [], "do-mpc (multiple shooting) + IPOPT": []}


def setup():
    data = make_four_tank()
    esn = ESNRegressor(n_reservoir=400, feedback_scaling=0.2, ridge=1e-5,
                       input_range=data.input_range, output_range=data.output_range,
                       random_state=0).fit(data.U[:800], data.Y[:800])
    plant = data.plant
    U0 = np.tile(START, (N_HIST, 1))
    Y0 = np.tile(plant.steady_state(*START), (N_HIST, 1))
    return plant, esn, U0, Y0, plant.steady_state(*TARGET)[:2]


def torch_lbfgsb(plant, esn, U0, Y0, target, steps, n_threads):
    mpc = TrackingMPC(NetworkPredictor(esn.to_torch()), plant.input_bounds, horizon=HORIZON,
                      controlled=(0, 1))
    res = closed_loop(plant, mpc, np.tile(target, (steps, 1)), U0, Y0, n_threads=n_threads)
    return res.cpu_time, res.wall_time, np.abs(res.Y[-1, :2] - target)


def _casadi_loop(plant, esn, U0, Y0, target, steps, solve):
    """Closed loop where ``solve(state, u_prev)`` returns the input of one step."""
    step = esn.to_casadi()
    N = esn.n_reservoir
    s = network_state(esn, U0, Y0)
    y = plant.simulate(np.vstack([U0[-1], U0[-1]]), Y0[-1], 1.0)[1]
    u_prev = U0[-1]
    cpu, wall = [], []
    for _ in range(steps):
        c0, w0 = time.process_time(), time.perf_counter()
        u = np.clip(solve(s, y, u_prev), *plant.input_bounds)
        # the reservoir steps with u[k]; y[k] is fed back (teacher forcing)
        s = np.asarray(step(s, u)[0]).ravel()
        s[N:] = y
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        y = plant.simulate(np.vstack([u, u]), y, 1.0)[1]
        u_prev = u
    return np.array(cpu), np.array(wall), np.abs(y[:2] - target)


def do_mpc_ipopt(plant, esn, U0, Y0, target, steps):
    import do_mpc

    step = esn.to_casadi()
    N = esn.n_reservoir
    model = do_mpc.model.Model("discrete", "MX")
    s = model.set_variable("_x", "s", shape=(step.size1_in(0), 1))
    u = model.set_variable("_u", "u", shape=(2, 1))
    nxt, y_hat = step(s, u)
    model.set_expression("y", y_hat)
    model.set_rhs("s", nxt)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = HORIZON
    mpc.settings.t_step = 1.0
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {**IPOPT, "print_time": 0}
    e = model.aux["y"][:2] - target
    # the terminal cost may not read u: the state's tail is the last output fed back
    e_end = model.x["s"][N:N + 2] - target
    mpc.set_objective(lterm=e.T @ e, mterm=e_end.T @ e_end)
    mpc.set_rterm(u=np.ones(2))
    mpc.bounds["lower", "_u", "u"] = plant.input_bounds[0]
    mpc.bounds["upper", "_u", "u"] = plant.input_bounds[1]
    mpc.setup()
    mpc.u0 = U0[-1]
    first = network_state(esn, U0, Y0)[:, None]
    mpc.x0 = first
    mpc.set_initial_guess()

    def solve(state, y, u_prev):
        u = np.asarray(mpc.make_step(state[:, None])).ravel()
        STATS["do-mpc (multiple shooting) + IPOPT"].append(mpc.solver_stats["success"])
        return u

    return _casadi_loop(plant, esn, U0, Y0, target, steps, solve)


def casadi_single_shooting(plant, esn, U0, Y0, target, steps):
    import casadi as ca

    step = esn.to_casadi()
    U = ca.MX.sym("U", 2, HORIZON)
    s0 = ca.MX.sym("s0", step.size1_in(0))
    y_now = ca.MX.sym("y_now", 4)
    u_prev = ca.MX.sym("u_prev", 2)
    # TrackingMPC's problem: the first step feeds back the measurement y[k],
    # y[k+1..k+H] read u[k+1..k+H-1] and the last input held
    s = ca.vertcat(step(s0, U[:, 0])[0][:esn.n_reservoir], y_now)
    J = 0
    for j in range(HORIZON):
        s, y_hat = step(s, U[:, min(j + 1, HORIZON - 1)])
        e = y_hat[:2] - target
        du = U[:, j] - (u_prev if j == 0 else U[:, j - 1])
        J += ca.sumsqr(e) + ca.sumsqr(du)
    solver = ca.nlpsol("mpc", "ipopt", {"x": ca.vec(U), "p": ca.vertcat(s0, y_now, u_prev),
                                        "f": J}, {**IPOPT, "print_time": 0})
    lo, hi = plant.input_bounds
    guess = np.tile(U0[-1][:, None], (1, HORIZON))

    def solve(state, y, u_last):
        nonlocal guess
        sol = solver(x0=guess.ravel(order="F"), p=np.concatenate([state, y, u_last]),
                     lbx=np.tile(lo, HORIZON), ubx=np.tile(hi, HORIZON))
        STATS["CasADi single shooting + IPOPT"].append(solver.stats()["success"])
        plan = np.asarray(sol["x"]).reshape(2, HORIZON, order="F")
        guess = np.hstack([plan[:, 1:], plan[:, -1:]])
        return plan[:, 0]

    return _casadi_loop(plant, esn, U0, Y0, target, steps, solve)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=40, help="MPC steps of the torch candidates")
    parser.add_argument("--casadi-steps", type=int, default=3,
                        help="MPC steps of the CasADi candidates (do-mpc: minutes each)")
    args = parser.parse_args()
    plant, esn, U0, Y0, target = setup()
    rows = []

    def add(name, out):
        cpu, wall, err = out
        ok = STATS.get(name)
        conv = f"{sum(ok)}/{len(ok)}" if ok else "-"
        rows.append((name, np.median(cpu), cpu.max(), np.median(wall), wall.max(), err.max(),
                     conv))
        print(f"  done: {name}", flush=True)

    add("torch + L-BFGS-B, 1 thread", torch_lbfgsb(plant, esn, U0, Y0, target, args.steps, 1))
    add("torch + L-BFGS-B, default threads",
        torch_lbfgsb(plant, esn, U0, Y0, target, args.steps, None))
    with threadpool_limits(1):
        try:
            add("CasADi single shooting + IPOPT",
                casadi_single_shooting(plant, esn, U0, Y0, target, args.casadi_steps))
            add("do-mpc (multiple shooting) + IPOPT",
                do_mpc_ipopt(plant, esn, U0, Y0, target, args.casadi_steps))
        except ImportError as err:
            print(f"  skipped the CasADi candidates: {err}")
    print(f"\nMPC step time, ESN Nx=400, horizon {HORIZON}; {args.steps} steps (torch), "
          f"{args.casadi_steps} (CasADi); CPU = this process, wall includes the machine's "
          "other load; |h - r| after the steps run")
    head = ("solver", "CPU median [s]", "CPU worst [s]", "wall median [s]", "wall worst [s]",
            "|h - r| at end [cm]", "IPOPT converged")
    w = [max(len(head[0]), *(len(r[0]) for r in rows))] + [len(h) for h in head[1:]]
    print("  ".join(h.ljust(w[0]) if i == 0 else h.rjust(w[i]) for i, h in enumerate(head)))
    for r in rows:
        print("  ".join([r[0].ljust(w[0])] + [f"{v:.3f}".rjust(w[i + 1])
                                             for i, v in enumerate(r[1:-1])]
                        + [r[-1].rjust(w[-1])]))


if __name__ == "__main__":
    main()
