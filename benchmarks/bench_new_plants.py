"""The hybrid on plants that are not in the package, as a user would write them.

Issue 19 judges the hybrid on plants and rigs outside this repository, so
this script defines four of its own, each with a term its user's equations
miss and one parameter marked uncertain (``estimate=``), and compares the
default :class:`~sklearn_piesn.HybridESNRegressor` with its two baselines on
the same reservoir: the plain ESN, and the physics alone (the user's and the
estimated parameters, the better over the test taken, as in
``bench_hybrid.py``).  Data come from an accurate integrator (LSODA), inputs
are amplitude-modulated random steps (:func:`~sklearn_piesn.datasets.aprbs`),
noise is Gaussian with the given fraction of each output's span, and test
MSEs are against the noise-free measurements.

- ``pendulum``: a torque-driven pendulum, ``theta'' = (tau - m g l sin
  theta - c theta') / (m l^2)``; the user's equations miss the friction
  ``c`` and guess the length 20% long (estimated).
- ``tank``: a tank with a pump and an outlet valve, ``A h' = k V - s a
  sqrt(2 g h) - leak h``; the user's miss the leak and guess the outlet
  area 30% large (estimated).
- ``spring``: a mass, spring and damper with only the position measured,
  ``m x'' = F - k x - k3 x^3 - c x'``; the user's miss the cubic hardening
  ``k3`` and guess the stiffness 25% low (estimated).
- ``saturating``: the tank, its level sensor clipped at 12 cm; the user's
  equations know nothing of the clip.
- ``saturating-known``: the same, the user passing the sensor's range
  (``sensor_range=(None, 12.0)``, from its data sheet), so the physics steps
  the level above the sensor's top and every physics output is read through
  it, the physics alone's included.

A run counts as worse when the hybrid ends above 1.1 x the better of its ESN
and the physics alone
(:func:`~sklearn_piesn._experiments._hybrid_targets.worse_than_baselines`).

Run: ``python benchmarks/bench_new_plants.py --runs 5 --n-jobs 2`` (about 6
minutes on 2 cores), ``--plants pendulum,tank`` for some of them.
"""

import argparse
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor, HybridESNRegressor
from sklearn_piesn._experiments._core import run_tasks
from sklearn_piesn._experiments._hybrid_targets import worse_than_baselines
from sklearn_piesn.datasets import aprbs
from sklearn_piesn.systems import Plant, namespace


class Pendulum(Plant):
    """A pendulum driven by a torque, with viscous friction ``c``."""

    state_names, state_units = ("theta", "omega"), ("rad", "rad/s")
    input_names, input_units = ("torque",), ("N m",)
    state_bounds = np.array([[-1.0, -4.0], [1.0, 4.0]])
    input_bounds = np.array([[-3.0], [3.0]])
    default_dt = 0.05

    def __init__(self, m=1.0, length=1.0, c=0.3, g=9.81):
        self.m, self.length, self.c, self.g = m, length, c, g

    def rhs(self, y, u):
        xp = namespace(y, u)
        theta, omega = y[..., 0], y[..., 1]
        ml2 = self.m * self.length ** 2
        torque = u[..., 0] - self.m * self.g * self.length * xp.sin(theta) - self.c * omega
        return xp.stack([omega, torque / ml2])


class ValveTank(Plant):
    """A tank filled by a pump and drained through a valve, with a leak ``leak h``."""

    state_names, state_units = ("h",), ("cm",)
    input_names, input_units = ("pump", "valve"), ("V", "-")
    state_bounds = np.array([[0.0], [40.0]])
    input_bounds = np.array([[0.5, 0.2], [5.0, 1.0]])
    default_dt = 2.0

    def __init__(self, A=30.0, k=3.0, a=0.12, leak=0.0, g=981.0):
        self.A, self.k, self.a, self.leak, self.g = A, k, a, leak, g

    def rhs(self, y, u):
        xp = namespace(y, u)
        h = xp.relu(y[..., 0])
        out = u[..., 1] * self.a * xp.sqrt(2 * self.g * h + 1e-9)
        return xp.stack([(self.k * u[..., 0] - out - self.leak * h) / self.A])

    def project(self, y):
        return namespace(y).relu(y)


class SpringMass(Plant):
    """A mass on a spring with a cubic hardening ``k3 x^3``, and a damper."""

    state_names, state_units = ("x", "v"), ("m", "m/s")
    input_names, input_units = ("force",), ("N",)
    state_bounds = np.array([[-1.5, -3.0], [1.5, 3.0]])
    input_bounds = np.array([[-4.0], [4.0]])
    default_dt = 0.05

    def __init__(self, m=1.0, k=4.0, c=0.8, k3=0.0):
        self.m, self.k, self.c, self.k3 = m, k, c, k3

    def rhs(self, y, u):
        xp = namespace(y, u)
        x, v = y[..., 0], y[..., 1]
        return xp.stack([v, (u[..., 0] - self.k * x - self.k3 * x ** 3 - self.c * v) / self.m])


def _tank_inputs(n, seed):
    return np.hstack([aprbs(n, 0.5, 5.0, 15, 60, random_state=seed),
                      aprbs(n, 0.2, 1.0, 20, 80, random_state=seed + 100)])


#: Per plant: the true plant, the user's, the uncertain parameter, the input
#: signal, the start, the record's and the test's lengths, the measured states
#: the sensor's clip, and the sensor range the user passes (None: not known).
PLANTS = {
    "pendulum": dict(true=Pendulum(c=0.3), user=Pendulum(length=1.2, c=0.0),
                     estimate=("length",), dt=0.05, y0=[0.0, 0.0], n_train=1200, n_test=800,
                     inputs=lambda n, s: aprbs(n, -3.0, 3.0, 20, 80, random_state=s),
                     observed=None, clip=None, spectral_radius=0.9),
    "tank": dict(true=ValveTank(leak=0.15), user=ValveTank(a=0.156), estimate=("a",), dt=2.0,
                 y0=[5.0], n_train=800, n_test=800, inputs=_tank_inputs, observed=None,
                 clip=None, spectral_radius=0.8),
    "spring": dict(true=SpringMass(k3=3.0), user=SpringMass(k=3.0), estimate=("k",), dt=0.05,
                   y0=[0.0, 0.0], n_train=1200, n_test=800,
                   inputs=lambda n, s: aprbs(n, -4.0, 4.0, 15, 60, random_state=s),
                   observed=[0], clip=None, spectral_radius=0.9),
    "saturating": dict(true=ValveTank(leak=0.15), user=ValveTank(a=0.156), estimate=("a",),
                       dt=2.0, y0=[5.0], n_train=800, n_test=800, inputs=_tank_inputs,
                       observed=None, clip=12.0, spectral_radius=0.8),
}
PLANTS["saturating-known"] = dict(PLANTS["saturating"], sensor_range=(None, 12.0))


def _mse(P, T):
    return float(np.mean((P - T) ** 2))


def new_plant_run(task):
    """One plant, seed and noise level: ESN, physics alone (both) and hybrid."""
    cfg = PLANTS[task["plant"]]
    seed, noise = task["seed"], task["noise"]
    nt, n = cfg["n_train"], cfg["n_train"] + cfg["n_test"]
    U = cfg["inputs"](n, seed)
    S = cfg["true"].simulate(U, y0=cfg["y0"], dt=cfg["dt"], method="LSODA")
    obs = cfg["observed"] if cfg["observed"] is not None else list(range(S.shape[1]))
    rng = np.random.default_rng(seed)
    truth = S[:, obs]
    Y = truth + rng.normal(0.0, noise * np.ptp(truth, axis=0), truth.shape)
    if cfg["clip"] is not None:
        truth, Y = np.minimum(truth, cfg["clip"]), np.minimum(Y, cfg["clip"])
    user = cfg["user"]
    kw = dict(n_reservoir=task["n_reservoir"], spectral_radius=cfg["spectral_radius"],
              input_scaling=0.3, feedback_scaling=0.2, ridge=1e-6, washout=50,
              random_state=seed, input_range=user.input_bounds,
              output_range=user.state_bounds[:, obs])
    hist = dict(U_past=U[:nt], Y_past=Y[:nt])
    T = truth[nt:]
    out = dict(plant=task["plant"], seed=seed, noise=noise)
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        esn = ESNRegressor(**kw).fit(U[:nt], Y[:nt])
        out["ESN"] = _mse(esn.predict(U[nt:], **hist), T)
        extra = {} if cfg["observed"] is None else dict(observed_states=cfg["observed"])
        extra["sensor_range"] = cfg.get("sensor_range")
        hyb = HybridESNRegressor(**kw, **extra,
                                 residual=user.residual(cfg["dt"], scheme="rk4",
                                                        estimate=cfg["estimate"]))
        hyb.fit(U[:nt], Y[:nt])
        P = hyb.predict(U[nt:], **hist)
        out["hybrid"] = _mse(P, T)
        out["winner"] = hyb.model_choice_.winner.label
        phys = [hyb.predict_physics(U[nt:], **hist, estimated=e) for e in (False, True)]
        out["physics_user"], out["physics_estimated"] = (_mse(p, T) for p in phys)
        best = min(phys, key=lambda p: _mse(p, T))
    out["physics"] = _mse(best, T)
    var = T.var(axis=0)
    out["hybrid_nmse"] = float(np.mean((P - T) ** 2 / var))
    out["physics_nmse"] = float(np.mean((best - T) ** 2 / var))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--n-reservoir", type=int, default=150)
    parser.add_argument("--plants", default=",".join(PLANTS))
    parser.add_argument("--noise", default="0,0.02",
                        help="noise levels, fractions of each output's span")
    args = parser.parse_args()
    plants = args.plants.split(",")
    levels = [float(x) for x in args.noise.split(",")]
    tasks = [dict(plant=p, seed=k, noise=z, n_reservoir=args.n_reservoir)
             for p in plants for z in levels for k in range(args.runs)]
    rows = run_tasks(new_plant_run, tasks, args.n_jobs, "new plants", True)
    print(f"\nMean test MSE over {args.runs} runs (N_x {args.n_reservoir}) against the noise-free "
          "measurements, and the hybrid runs above 1.1 x the better baseline")
    head = (f"{'plant':<17} {'noise':>5} {'ESN':>10} {'phys user':>10} {'phys est':>10} "
            f"{'hybrid':>10} {'worse':>6}  winners")
    print(head)
    print("-" * len(head))
    total = 0
    for p in plants:
        for z in levels:
            rs = [r for r in rows if r["plant"] == p and r["noise"] == z]
            worse = [r for r in rs if worse_than_baselines(
                r["hybrid"], r["ESN"], r["physics"], r["hybrid_nmse"], r["physics_nmse"])]
            total += len(worse)
            kinds = {}
            for r in rs:
                key = r["winner"].split(" (")[0]
                kinds[key] = kinds.get(key, 0) + 1
            mean = {k: np.mean([r[k] for r in rs]) for k in
                    ("ESN", "physics_user", "physics_estimated", "hybrid")}
            print(f"{p:<17} {z:>5.2f} {mean['ESN']:>10.3g} {mean['physics_user']:>10.3g} "
                  f"{mean['physics_estimated']:>10.3g} {mean['hybrid']:>10.3g} "
                  f"{len(worse):>6}  " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
            for r in worse:
                base = min(r["ESN"], r["physics"])
                print(f"    seed {r['seed']}: hybrid {r['hybrid']:.3g} ({r['winner']}), "
                      f"{r['hybrid'] / base:.2f} x the better baseline {base:.3g}")
    print(f"\n{total} of {len(rows)} runs end more than 1.1 x the better baseline.")


if __name__ == "__main__":
    main()
