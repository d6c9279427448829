"""Real `cellseq ingest` processes: killed mid-ingest, and two at once on overlapping files."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sqlalchemy.engine import make_url
from storetest import PLATES, counts, many_records, plates, snapshot, write_jsonl

from service.store import open_store
from service.store.ingest import BATCH, ingest

CELLSEQ = str(Path(sys.executable).with_name("cellseq"))
PARTS = [a for p in PLATES[:3] for a in ("--part", str(p))]


def _ingest(path: Path, db_url: str) -> subprocess.Popen:
    return subprocess.Popen(
        [CELLSEQ, "ingest", str(path), *PARTS, "--db", db_url, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@contextmanager
def _writing(db_url: str) -> Iterator[Callable[[], bool]]:
    """A probe: True while another process holds an open write transaction on the store. One
    connection for every probe (asked each 10 ms): a PostgreSQL connection a probe was a
    server process forked each time, beside the ingest being watched."""
    url = make_url(db_url)
    if url.get_backend_name() == "sqlite":
        conn = sqlite3.connect(url.database, timeout=0, isolation_level=None)

        def probe() -> bool:
            try:
                conn.execute("BEGIN IMMEDIATE")
                conn.execute("ROLLBACK")
                return False
            except sqlite3.OperationalError:
                return True

        try:
            yield probe
        finally:
            conn.close()
        return
    import psycopg

    with psycopg.connect(db_url, autocommit=True) as pg:  # a statement, a fresh snapshot
        yield lambda: bool(
            pg.execute(
                "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() "
                "AND pid <> pg_backend_pid() AND xact_start IS NOT NULL "
                "AND query ILIKE 'INSERT INTO demos%'"
            ).fetchone()[0]
        )


@pytest.fixture(scope="module")
def parts():
    return plates(3)


def test_killed_ingest_leaves_the_store_as_it_was(db_url: str, tmp_path: Path, parts):
    small = write_jsonl(tmp_path / "small.jsonl", many_records(parts, 50))
    records = many_records(parts, 40_000, start=50)
    big = write_jsonl(tmp_path / "big.jsonl", records)
    store = open_store(db_url)
    assert ingest(store, small, PLATES[:3]).stored == 50
    before = snapshot(db_url)
    with _writing(db_url) as writing:
        proc = _ingest(big, db_url)
        deadline = time.monotonic() + 60
        while not writing():
            assert proc.poll() is None, (
                f"ingest ended before it was seen writing: {proc.stderr.read()}"
            )
            assert time.monotonic() < deadline, "ingest never started writing"
            time.sleep(0.01)
    time.sleep(0.1)  # inside the write phase (0.5 s or more for this file)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=30) == -signal.SIGKILL
    assert snapshot(db_url) == before
    # the store is usable, and nothing of the killed run is left to count as a duplicate: the
    # first batches of its file, those it was writing when it was killed, are new (the rest
    # of the file would be validated for seconds to show what the snapshot has shown)
    first = write_jsonl(tmp_path / "first.jsonl", records[: 2 * BATCH])
    assert ingest(store, first).stored == 2 * BATCH
    store.close()
    assert counts(db_url)["demos"] == 50 + 2 * BATCH


def test_two_ingests_at_once_store_each_demo_once(db_url: str, tmp_path: Path, parts):
    a = write_jsonl(tmp_path / "a.jsonl", many_records(parts, 12_000))
    b = write_jsonl(tmp_path / "b.jsonl", many_records(parts, 12_000, start=6_000))
    procs = [_ingest(a, db_url), _ingest(b, db_url)]
    results = [p.communicate(timeout=120) for p in procs]
    for p, (_, errors) in zip(procs, results, strict=True):
        assert p.returncode == 0, errors
    reports = [json.loads(out) for out, _ in results]
    assert sum(r["stored"] for r in reports) == 18_000
    assert sum(r["duplicates"]["in_store"] for r in reports) == 6_000
    assert sorted(p for r in reports for p in r["parts_added"]) == sorted(p.id for p in parts)
    assert counts(db_url)["demos"] == 18_000 and counts(db_url)["parts"] == 3
