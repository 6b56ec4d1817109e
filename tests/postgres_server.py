"""A throw-away PostgreSQL server for the tests (initdb, pg_ctl), as a pytest fixture.

It needs only PostgreSQL's server programs, pytest and psycopg2, so that it
can be checked on its own, as root and as an ordinary user.  PostgreSQL
refuses to run as root: as root the server runs as the ``postgres`` account
(or ``nobody``) through ``runuser``.  When it cannot start, the test that
needs it fails with the server's own messages; it is never skipped.
"""

import glob
import os
import pwd
import shlex
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

USER, PASSWORD, DATABASE = "piesn", "pw-not-in-errors", "piesn_search"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _program(name):
    found = shutil.which(name) or (sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
                                   or [None])[-1]
    if found is None:
        pytest.fail(f"PostgreSQL's {name} is neither on PATH nor in /usr/lib/postgresql/*/bin: "
                    "install the PostgreSQL server (15 or later) to run the engine tests.")
    return found


def _server_account():
    """None when not root; else an unprivileged account to run the server as."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            return pwd.getpwnam(name)
        except KeyError:
            continue
    pytest.fail("Running as root, and neither a 'postgres' nor a 'nobody' account exists to "
                "run the PostgreSQL test server as (PostgreSQL refuses to run as root).")


@pytest.fixture(scope="session")
def postgres_url():
    """A running server with an empty database; its URL, password included."""
    account = _server_account()
    as_server = [] if account is None else ["runuser", "-u", account.pw_name, "--"]
    base = Path(tempfile.mkdtemp(prefix="piesn-pg-"))
    data, log, pwfile = base / "data", base / "server.log", base / "pw"
    pwfile.write_text(PASSWORD + "\n")
    if account is not None:
        for path in (base, pwfile):
            os.chown(path, account.pw_uid, account.pw_gid)
    port = free_port()
    env = {**os.environ, "LC_ALL": "C", "LANG": "C"}
    steps = [
        [_program("initdb"), "-D", str(data), "-U", USER, f"--pwfile={pwfile}",
         "--auth-local=trust", "--auth-host=scram-sha-256", "-E", "UTF8", "--locale=C",
         "--no-sync"],
        # Unix socket in the private folder, TCP on loopback only.
        [_program("pg_ctl"), "-D", str(data), "-l", str(log), "-w", "-t", "60", "-o",
         f"-p {port} -k {base} -c listen_addresses=127.0.0.1 -c fsync=off", "start"],
    ]
    try:
        for argv in steps:
            done = subprocess.run(as_server + argv, capture_output=True, text=True, env=env,
                                  timeout=120)
            if done.returncode != 0:
                server_log = log.read_text() if log.exists() else ""
                pytest.fail(f"The PostgreSQL test server could not start: {shlex.join(argv)} "
                            f"exited with {done.returncode}:\n{done.stdout}{done.stderr}"
                            f"{server_log}")
        import psycopg2

        connection = psycopg2.connect(host="127.0.0.1", port=port, user=USER,
                                      password=PASSWORD, dbname="postgres")
        connection.autocommit = True
        with connection.cursor() as cursor:
            cursor.execute(f"CREATE DATABASE {DATABASE}")
        connection.close()
        yield f"postgresql+psycopg2://{USER}:{PASSWORD}@127.0.0.1:{port}/{DATABASE}"
    finally:
        if (data / "postmaster.pid").exists():
            subprocess.run(as_server + [_program("pg_ctl"), "-D", str(data), "-m", "fast",
                                        "-w", "stop"], capture_output=True, env=env, timeout=60)
        shutil.rmtree(base, ignore_errors=True)
