"""The search on real engines: a PostgreSQL server and a dask cluster, no mocks.

The PostgreSQL tests start a throw-away server on a free local port
(``postgres_server.py``).  The dask tests start a LocalCluster, and the
scheduler and workers of the user guide's commands.  The commands and
scripts of the user guide's "Many machines" sections are read from the page
and run as they are (with fewer trials), so the page cannot drift.
"""

import ast
import os
import re
import shlex
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.model_selection import ParameterGrid
from threadpoolctl import threadpool_limits

from sklearn_piesn import ESNRegressor
from sklearn_piesn.model_selection import ContiguousSplit, grid_search, optuna_search
from sklearn_piesn.model_selection._storage import open_storage

from conftest import first_order_plant
from postgres_server import PASSWORD, free_port

optuna = pytest.importorskip("optuna")

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "user_guide" / "model_selection.rst"
BIN = Path(sys.executable).parent  # the optuna and dask commands of this environment
W = 20


def small_esn():
    return ESNRegressor(n_reservoir=30, washout=W, random_state=0)


def documented_blocks():
    """The captioned code blocks of the user guide page, by caption."""
    lines = GUIDE.read_text().splitlines()
    blocks, i = {}, 0
    while i < len(lines):
        if not re.match(r"\.\. code-block:: \w+\s*$", lines[i]):
            i += 1
            continue
        i += 1
        caption = None
        while i < len(lines) and re.match(r"\s+:\w+:", lines[i]):
            found = re.match(r"\s+:caption:\s*(.+)", lines[i])
            caption = found.group(1).strip() if found else caption
            i += 1
        body = []
        while i < len(lines) and (not lines[i].strip() or lines[i].startswith(" ")):
            body.append(lines[i])
            i += 1
        if caption is not None:
            assert caption not in blocks, f"two code blocks are captioned {caption!r}"
            blocks[caption] = textwrap.dedent("\n".join(body)).strip() + "\n"
    return blocks


def documented_commands(block, words=None, text=None):
    """The command lines of a console block as argument lists, with the
    documented programs and variables (whole ``words``) and host names
    (``text`` within arguments) replaced by the local ones."""
    commands = []
    for line in block.splitlines():
        argv = shlex.split(line, comments=True)
        if not argv or argv[0] == "export":  # the test sets the variables itself
            continue
        argv = [(words or {}).get(arg, arg) for arg in argv]
        for old, new in (text or {}).items():
            argv = [arg.replace(old, new) for arg in argv]
        commands.append(argv)
    return commands


def run(argv, **kw):
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120, **kw)
    assert done.returncode == 0, f"{shlex.join(map(str, argv))} failed:\n{done.stderr}"
    return done.stdout


# ---------------------------------------------------------------- PostgreSQL
def stored_trials(url, study_name):
    """Trial numbers of a study, read from the server's tables directly."""
    import psycopg2

    connection = psycopg2.connect(url.replace("+psycopg2", ""))
    with connection, connection.cursor() as cursor:
        cursor.execute("SELECT t.number FROM trials t JOIN studies s ON t.study_id = s.study_id"
                       " WHERE s.study_name = %s ORDER BY t.number", (study_name,))
        return [row[0] for row in cursor.fetchall()]


@pytest.mark.postgres
def test_postgres_two_worker_processes_share_one_study(postgres_url):
    """Two processes fill one study on the server: every grid point once, and the
    same trials and best as one process with the study in memory."""
    U, Y = first_order_plant(800)
    grid = {"ridge": [1e-7, 1e-5, 1e-3], "input_scaling": [0.1, 0.3, 0.5]}
    kw = dict(param_space={k: optuna.distributions.CategoricalDistribution(v)
                           for k, v in grid.items()},
              n_trials=9, cv=ContiguousSplit(history=W))
    serial = optuna_search(small_esn(), U, Y, sampler=optuna.samplers.GridSampler(grid, seed=0),
                           **kw)
    shared = optuna_search(small_esn(), U, Y, n_jobs=2, storage=postgres_url,
                           study_name="two-workers",
                           sampler=optuna.samplers.GridSampler(grid, seed=0), **kw)
    # Nine trials, each number once: none lost, none twice.  The workers' shares
    # (5 and 4) add up to nine only if both ran all of theirs.
    assert stored_trials(postgres_url, "two-workers") == list(range(9))
    points = sorted(tuple(sorted(t.params.items())) for t in shared.trials_)
    assert points == sorted(tuple(sorted(p.items())) for p in ParameterGrid(grid))
    serial_by_number = {t.number: t for t in serial.trials_}
    for t in shared.trials_:
        assert t.params == serial_by_number[t.number].params
        assert_allclose(t.value, serial_by_number[t.number].value, rtol=1e-12)
    assert shared.best_trial_.number == serial.best_trial_.number
    assert shared.best_params_ == serial.best_params_
    assert_allclose(shared.best_estimator_.W_out_, serial.best_estimator_.W_out_)


@pytest.mark.postgres
def test_postgres_errors_name_storage_and_hide_password(postgres_url):
    wrong = postgres_url.replace(PASSWORD, "wrong-pw-xyz")
    with pytest.raises(ValueError, match="password authentication failed") as info:
        open_storage(wrong)
    assert "wrong-pw-xyz" not in str(info.value)
    assert "storage='postgresql+psycopg2://piesn:***@" in str(info.value)
    missing = postgres_url.rsplit("/", 1)[0] + "/no_such_db"
    with pytest.raises(ValueError, match=r"(?s)does not exist.*createdb") as info:
        open_storage(missing)
    assert PASSWORD not in str(info.value) and info.value.__cause__ is None


@pytest.mark.postgres
def test_postgres_url_without_driver_name(postgres_url):
    """SQLAlchemy 2.1 reads postgresql:// as psycopg 3; the error says what to write."""
    plain = postgres_url.replace("postgresql+psycopg2://", "postgresql://")
    import importlib.util

    import sqlalchemy
    from packaging.version import Version

    if Version(sqlalchemy.__version__) >= Version("2.1") and \
            importlib.util.find_spec("psycopg") is None:
        with pytest.raises(ValueError, match=r"name the installed psycopg2 driver: "
                                             r"postgresql\+psycopg2://"):
            open_storage(plain)
    else:
        assert open_storage(plain) is not None


# the guide's commands as written (about 20 s: every worker a fresh process
# that imports the package); the real server's sharing of one study is
# test_postgres_two_worker_processes_share_one_study's, in the default run
@pytest.mark.slow
@pytest.mark.postgres
def test_postgres_documented_commands(postgres_url, tmp_path):
    """The user guide's PostgreSQL commands, run as written against the test server."""
    blocks = documented_blocks()
    for name in ("search.py", "refit.py"):
        (tmp_path / name).write_text(blocks[name])
    assert "export STORAGE=postgresql+psycopg2://" in blocks["any machine, once: create the study"]
    local = {"python": sys.executable, "optuna": str(BIN / "optuna"), "$STORAGE": postgres_url}
    env = {**os.environ, "STORAGE": postgres_url}
    for argv in documented_commands(blocks["any machine, once: create the study"], local):
        run(argv, cwd=tmp_path, env=env)
    workers = documented_commands(blocks["workers: one command per core, on machines B, C, ..."],
                                  local)
    assert len(workers) >= 2
    procs = [subprocess.Popen(argv + ["--trials", "2"], cwd=tmp_path, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for argv in workers]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    n = 2 * len(workers)
    assert stored_trials(postgres_url, "four-tank") == list(range(n))
    out = run([sys.executable, "refit.py"], cwd=tmp_path, env=env)
    assert out.startswith(f"{n} trials;"), out


# ---------------------------------------------------------------------- dask
@pytest.mark.dask
def test_dask_local_cluster_grid_search_equals_serial():
    """GridSearchCV through joblib's dask backend on two worker processes scores
    every candidate as one process does, and the work ran on the workers."""
    import joblib
    from distributed import Client, LocalCluster, get_task_stream

    U, Y = first_order_plant(800)
    grid = {"ridge": [1e-7, 1e-5, 1e-3], "input_scaling": [0.1, 0.3, 0.5]}
    kw = dict(param_grid=grid, cv=ContiguousSplit(history=W))
    with threadpool_limits(1):  # as the dask workers (OMP_NUM_THREADS=1): same rounding
        serial = grid_search(small_esn(), U, Y, n_jobs=1, **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster, \
            Client(cluster) as client:
        with get_task_stream(client) as tasks, joblib.parallel_backend("dask"):
            on_dask = grid_search(small_esn(), U, Y, n_jobs=-1, **kw)
        ran_on = {t["worker"] for t in tasks.data}
        workers = set(client.scheduler_info()["workers"])
    assert ran_on and ran_on <= workers
    assert on_dask.cv_results_["params"] == serial.cv_results_["params"]
    assert_array_equal(on_dask.cv_results_["mean_test_score"],
                       serial.cv_results_["mean_test_score"])
    assert on_dask.best_params_ == serial.best_params_
    assert_array_equal(on_dask.best_estimator_.W_out_, serial.best_estimator_.W_out_)


def _wait_for_port(port, process, seconds=60):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()[1]
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    pytest.fail(f"nothing listens on port {port} after {seconds} s")


# the guide's commands as written (about 35 s: a scheduler, a worker per core
# and the search, each a fresh process, then the same search here); a real
# dask cluster is test_dask_local_cluster_grid_search_equals_serial's, in the
# default run
@pytest.mark.slow
@pytest.mark.dask
def test_dask_documented_commands(tmp_path):
    """The user guide's scheduler, worker and search commands, run as written."""
    from dask.system import CPU_COUNT
    from distributed import Client

    blocks = documented_blocks()
    (tmp_path / "grid_dask.py").write_text(blocks["grid_dask.py"])
    port = free_port()
    programs = {"python": sys.executable, "dask": str(BIN / "dask")}
    hosts = {"machine-a": "127.0.0.1", "8786": str(port)}
    (scheduler,) = documented_commands(blocks["machine A: the scheduler"], programs, hosts)
    (worker,) = documented_commands(
        blocks["machines B, C, ...: one single-threaded worker process per core"], programs,
        hosts)
    (search,) = documented_commands(blocks["any machine: the search"], programs, hosts)
    started = []
    try:
        started.append(subprocess.Popen(scheduler, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True))
        _wait_for_port(port, started[0])
        started.append(subprocess.Popen(worker, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL))
        with Client(f"tcp://127.0.0.1:{port}", timeout=60) as client:
            client.wait_for_workers(CPU_COUNT, timeout=90)  # --nworkers -1: one a core
        out = run(search, cwd=tmp_path)
    finally:
        for process in reversed(started):
            process.terminate()
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
    found = re.search(r"^best (\S+) (\{.*\})$", out, flags=re.M)
    assert found, out
    best_score, best_params = float(found.group(1)), ast.literal_eval(found.group(2))
    # The same search in this process, with the names the documented command gave.
    from sklearn_piesn.datasets import make_four_tank
    from sklearn_piesn.model_selection import recommended_grid

    assert search[1:3] == ["grid_dask.py", f"tcp://127.0.0.1:{port}"]
    grid = {name: recommended_grid()[name] for name in search[3:]}
    data = make_four_tank()
    # refit as the documented script does: the refit is probed, and an unstable
    # one gives way to the next candidate, which changes best_params_
    with threadpool_limits(1):  # as the dask workers (OMP_NUM_THREADS=1): same rounding
        serial = grid_search(ESNRegressor(n_reservoir=400, washout=50, random_state=0),
                             data.U[:800], data.Y[:800], param_grid=grid,
                             cv=ContiguousSplit(500, 300, history=50), n_jobs=1)
    assert best_params == serial.best_params_
    assert best_score == serial.best_score_
