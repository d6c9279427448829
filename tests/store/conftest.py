"""Store fixtures: a fresh SQLite file per test, and a real PostgreSQL server for the session.

PostgreSQL refuses to run as root, so when the tests run as root (here and in CI) the
cluster is made and started as the `postgres` system user, in a temporary directory it owns.
Where no server can be started the PostgreSQL cases are skipped with the reason.
"""

from __future__ import annotations

import itertools
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

PG_BIN = Path(os.environ.get("CELLSEQ_PG_BIN", "/usr/lib/postgresql/15/bin"))
_databases = itertools.count()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_postgres() -> list[str]:
    return ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[str]:
    """URL of a PostgreSQL server started for this test session (its `postgres` database)."""
    if not (PG_BIN / "initdb").exists():
        pytest.skip(f"PostgreSQL tests skipped: no server at {PG_BIN} (apt-get install postgresql)")
    if os.geteuid() == 0 and shutil.which("runuser") is None:
        pytest.skip("PostgreSQL tests skipped: running as root and no runuser to drop to postgres")
    base = Path(tempfile.mkdtemp(prefix="cellseq-pg-"))
    data, sockets, log = base / "data", base / "sockets", base / "server.log"
    sockets.mkdir()
    if os.geteuid() == 0:
        shutil.chown(base, "postgres")
        shutil.chown(sockets, "postgres")
    base.chmod(0o755)
    port = _free_port()
    run = _as_postgres()
    try:
        subprocess.run(
            [*run, PG_BIN / "initdb", "-D", data, "-A", "trust", "-U", "cellseq", "--no-sync"],
            check=True,
            capture_output=True,
        )
        options = f"-p {port} -k {sockets} -c listen_addresses=127.0.0.1 -c fsync=off"
        subprocess.run(
            [*run, PG_BIN / "pg_ctl", "-D", data, "-l", log, "-o", options, "-w", "start"],
            check=True,
            capture_output=True,
        )
    except (subprocess.CalledProcessError, OSError) as e:
        detail = getattr(e, "stderr", b"") or b""
        shutil.rmtree(base, ignore_errors=True)
        pytest.skip(f"PostgreSQL tests skipped: server did not start: {e} {detail.decode()[-300:]}")
    try:
        yield f"postgresql://cellseq@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run(
            [*run, PG_BIN / "pg_ctl", "-D", data, "-m", "immediate", "-w", "stop"],
            capture_output=True,
        )
        shutil.rmtree(base, ignore_errors=True)


def _new_pg_database(server: str) -> str:
    import psycopg

    name = f"cellseq_test_{os.getpid()}_{next(_databases)}"
    with psycopg.connect(server, autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return server.rsplit("/", 1)[0] + "/" + name


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """An empty store URL: a SQLite file, then a database on the session's PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'cellseq.db'}"
    return _new_pg_database(request.getfixturevalue("postgres_server"))


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'cellseq.db'}"
