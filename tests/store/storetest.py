"""Helpers shared by the store tests and the ingest benchmark: part files and demo files.

Named storetest (not conftest) so it cannot clash with tests/conftest.py; the benchmark
imports it too.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import Part, load_part
from sequencing.simulate.demonstrator import Demonstrator
from service.tasksets import part_taskset

PLATES = sorted((CELLS / "parts" / "plates").glob("*.yaml"))
MOLDS = sorted((CELLS / "parts" / "molds").glob("*.yaml"))
WEIGHTS = {"travel": -6.0, "tool_change": -2.0, "approach_change": -1.0, "dist_to_done": -2.0}
T0 = datetime(2026, 11, 2, 10, 0, tzinfo=UTC)


def sample_orders(part: Part, count: int, seed: int, weights: dict[str, float] = WEIGHTS):
    """`count` precedence-feasible orders (task ids) from a Boltzmann demonstrator."""
    ts = part_taskset(part)
    orders = Demonstrator(weights, temperature=0.5).sample(ts, count, np.random.default_rng(seed))
    return [[ts.ids[i] for i in order] for order in orders]


def demo_lines(
    parts: list[Part], per_part: int, demonstrators: tuple[str, ...] = ("op-1", "op-2"), seed=0
) -> list[dict]:
    """Demo records: per part, `per_part` orders spread over the demonstrators, each at its own
    minute (so every record is a distinct demo)."""
    lines, minute = [], 0
    for k, part in enumerate(parts):
        for j, order in enumerate(sample_orders(part, per_part, seed + k)):
            when = (T0 + timedelta(minutes=minute)).isoformat().replace("+00:00", "Z")
            lines.append(
                {
                    "part": part.id,
                    "sequence": order,
                    "demonstrator": demonstrators[j % len(demonstrators)],
                    "recorded_at": when,
                }
            )
            minute += 1
    return lines


def write_jsonl(path: Path, records: list[dict]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def plates(count: int = 3) -> list[Part]:
    return [load_part(p) for p in PLATES[:count]]


def write_csv(path: Path, records: list[dict]) -> Path:
    """The CSV form of demo records (docs/store.md): sequence ids separated by ';'."""
    rows = ["part,demonstrator,recorded_at,sequence"]
    rows += [
        f"{r['part']},{r['demonstrator']},{r['recorded_at']},{';'.join(r['sequence'])}"
        for r in records
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


def counts(url: str) -> dict[str, int]:
    """Rows per table, read through a fresh engine (what another process would see)."""
    from sqlalchemy import create_engine, text

    from service.store.db import resolve_url

    engine = create_engine(resolve_url(url))
    with engine.connect() as conn:
        tables = ("parts", "demos", "models", "plans")
        out = {t: conn.execute(text(f"SELECT count(*) FROM {t}")).scalar_one() for t in tables}
    engine.dispose()
    return out


def snapshot(url: str) -> list[tuple]:
    """Every demo and part row's identity, to compare a store before and after."""
    from sqlalchemy import create_engine, text

    from service.store.db import resolve_url

    engine = create_engine(resolve_url(url))
    with engine.connect() as conn:
        demos = conn.execute(text("SELECT id, content_hash FROM demos ORDER BY id")).all()
        parts = conn.execute(text("SELECT id, part_id, content_hash FROM parts ORDER BY id")).all()
    engine.dispose()
    return [tuple(r) for r in parts] + [tuple(r) for r in demos]


def many_records(parts: list[Part], count: int, start: int = 0, per_part: int = 20) -> list[dict]:
    """`count` distinct demos (records start .. start + count - 1 of one fixed series): sampled
    orders reused, each record at its own second, so overlapping ranges share demos."""
    base = demo_lines(parts, per_part, demonstrators=("op-1", "op-2", "op-3"))
    out = []
    for i in range(start, start + count):
        when = (T0 + timedelta(seconds=i)).isoformat().replace("+00:00", "Z")
        out.append({**base[i % len(base)], "recorded_at": when})
    return out


PG_BIN = Path(os.environ.get("CELLSEQ_PG_BIN", "/usr/lib/postgresql/15/bin"))


_databases = itertools.count()


def new_database(server: str) -> str:
    """A fresh, empty database on the PostgreSQL ``server`` (the session's cluster, which
    tests share: each takes a database of its own); its URL."""
    import psycopg

    name = f"cellseq_test_{os.getpid()}_{next(_databases)}"
    with psycopg.connect(server, autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return server.rsplit("/", 1)[0] + "/" + name


class PostgresUnavailable(RuntimeError):
    """No PostgreSQL server could be started here; the message says why."""


@contextmanager
def postgres_cluster(durable: bool = False) -> Iterator[str]:
    """A PostgreSQL cluster in a temporary directory, on 127.0.0.1 at a free port (and a unix
    socket in that directory); yields the URL of its `postgres` database, stops it after.
    Not `durable`: fsync off, as tests need no crash safety of the server itself.

    PostgreSQL refuses to run as root, so as root the cluster is made and run as the
    `postgres` system user (runuser), in a directory it owns.
    """
    if not (PG_BIN / "initdb").exists():
        raise PostgresUnavailable(f"no server at {PG_BIN} (apt-get install postgresql)")
    root = os.geteuid() == 0
    if root and shutil.which("runuser") is None:
        raise PostgresUnavailable("running as root and no runuser to drop to postgres")
    run = ["runuser", "-u", "postgres", "--"] if root else []
    base = Path(tempfile.mkdtemp(prefix="cellseq-pg-"))
    data, sockets, log = base / "data", base / "sockets", base / "server.log"
    sockets.mkdir()
    if root:
        shutil.chown(base, "postgres")
        shutil.chown(sockets, "postgres")
    base.chmod(0o755)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    options = f"-p {port} -k {sockets} -c listen_addresses=127.0.0.1"
    options += "" if durable else " -c fsync=off"
    try:
        for command in (
            [PG_BIN / "initdb", "-D", data, "-A", "trust", "-U", "cellseq", "--no-sync"],
            [PG_BIN / "pg_ctl", "-D", data, "-l", log, "-o", options, "-w", "start"],
        ):
            subprocess.run([*run, *command], check=True, capture_output=True)
    except (subprocess.CalledProcessError, OSError) as e:
        detail = (getattr(e, "stderr", b"") or b"").decode()[-300:]
        shutil.rmtree(base, ignore_errors=True)
        raise PostgresUnavailable(f"server did not start: {e} {detail}") from e
    try:
        yield f"postgresql://cellseq@127.0.0.1:{port}/postgres"
    finally:
        stop = [PG_BIN / "pg_ctl", "-D", data, "-m", "immediate", "-w", "stop"]
        subprocess.run([*run, *stop], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)
