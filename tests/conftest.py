import os

import numpy as np
import pytest

# the session's PostgreSQL server, a fixture for every test module that asks for it
from postgres_server import postgres_url  # noqa: F401


def first_order_plant(n_steps, seed=0, a=0.9, b=0.1, hold=20):
    """y[n+1] = a y[n] + b u[n] under a piecewise-constant random input."""
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(0, 1, n_steps // hold + 1), hold)[:n_steps, None]
    Y = np.zeros(n_steps)
    for n in range(n_steps - 1):
        Y[n + 1] = a * Y[n] + b * U[n, 0]
    return U, Y


def nonlinear_plant(n_steps, seed=0, hold=15):
    """A saturating two-output plant with two inputs (cheap to simulate)."""
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(0, 1, (n_steps // hold + 1, 2)), hold, axis=0)[:n_steps]
    Y = np.zeros((n_steps, 2))
    for n in range(n_steps - 1):
        y1, y2 = Y[n]
        Y[n + 1, 0] = 0.8 * y1 + 0.3 * np.tanh(U[n, 0] + 0.5 * y2)
        Y[n + 1, 1] = 0.7 * y2 + 0.2 * U[n, 1] * (1 - y1)
    return U, Y


@pytest.fixture
def linear_data():
    return first_order_plant(1200)


@pytest.fixture
def mimo_data():
    return nonlinear_plant(1500)


def pytest_configure(config):
    """One BLAS and one torch thread in each pytest-xdist worker.

    The default run spreads the tests over one worker process per core
    (``-n auto`` in pyproject.toml).  Each worker's libraries would start a
    thread per core as well, so that two workers on two cores ran four busy
    threads: the run took 397 s that way against 506 s in one process.  The
    environment variables reach the subprocesses the tests start (the CLI,
    dask's workers, PostgreSQL's clients); threadpoolctl and torch limit the
    libraries this worker has already loaded.
    """
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    import torch

    torch.set_num_threads(1)


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: the cores this process may run on, within a CPU quota.

    xdist would count the host's physical cores (psutil), which in a
    container limited to two cores can be dozens: as many workers, each with
    torch loaded, would crowd the two cores and the memory.
    ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides where it is set.
    """
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:  # cgroup v2: "<quota> <period>" or "max <period>"
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()
        if quota != "max":
            cores = min(cores, max(1, int(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cores or 1)
