"""The operations table at its retention size: what a status poll costs when a week of ended
operations is kept.

Every GetOperation and ListOperations first ends the operations whose server stopped
renewing them (`records.expire`: active and not renewed for 30 s), and the server purges
the ended ones older than the retention (7 days) now and then. Under the sustained-load
run's rate (576 calls in 10 min, docs/benchmarks/grpc.md) a week keeps about 580 000 ended
operations. This fills a store with that many ended rows and 20 running ones, then times
`expire`, `get` by name and `purge` (nothing old enough to go), on SQLite and on a
PostgreSQL 15 cluster of its own, after ANALYZE (the statistics autovacuum keeps).

    .venv/bin/python tests/bench/bench_operations.py [--rows 580000] [--no-write]
(docs/benchmarks/operations.md)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import timedelta
from pathlib import Path

from report import stamp, write_section
from sqlalchemy import text

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "store"))
from storetest import PostgresUnavailable, postgres_cluster

from service.store import operations as records
from service.store.db import Store, open_store

SECTION = "operations"
MODULES = (
    "service/store/operations.py",
    "service/store/migrations/versions",
    "service/store/db.py",
    "service/store/sql.py",
)
ACTIVE = 20
REPEATS = 50


def fill(store: Store, rows: int) -> None:
    """``rows`` ended operations spread over the last week, then ACTIVE running ones."""
    at = records.now()
    base = {
        "method": "PlanCell", "request_hash": "0" * 64, "runner": "bench:1",
        "cancel_requested": False, "request_id": None,
    }  # fmt: skip
    batch = []
    for k in range(rows):
        when = at - timedelta(seconds=k)
        batch.append({**base, "name": f"operations/e{k}", "state": "succeeded",
                      "created_at": when, "updated_at": when, "ended_at": when})  # fmt: skip
        if len(batch) == 20_000 or k == rows - 1:
            with store.write() as conn:
                conn.execute(records.TABLE.insert(), batch)
            batch = []
    for k in range(ACTIVE):
        records.create(store, f"operations/a{k}", "PlanCell", "bench:1", None, "0" * 64)
    with store.write() as conn:  # the statistics a week-old table has (autovacuum's analyse)
        conn.execute(text("ANALYZE operations"))


def per_call_ms(call: Callable[[], object]) -> float:
    """Median milliseconds of REPEATS calls."""
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1000 * sorted(times)[len(times) // 2]


def measure(url: str, rows: int) -> dict[str, float]:
    store = open_store(url)
    fill(store, rows)
    name = f"operations/e{rows // 2}"
    return {
        "expire": per_call_ms(lambda: records.expire(store, timedelta(seconds=30), b"")),
        "get": per_call_ms(lambda: records.get(store, name)),
        "purge": per_call_ms(lambda: records.purge(store, records.now() - timedelta(days=7))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=580_000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    results: dict[str, dict[str, float] | str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        results["SQLite"] = measure(f"sqlite:///{tmp}/ops.db", args.rows)
    try:
        with postgres_cluster() as url:
            results["PostgreSQL 15"] = measure(url, args.rows)
    except PostgresUnavailable as e:
        results["PostgreSQL 15"] = str(e)
    lines = [
        "## The operations table at retention size",
        "",
        stamp(SECTION, MODULES),
        "",
        f"{args.rows} ended operations and {ACTIVE} running ones; median of {REPEATS} calls.",
        "`expire` runs before every GetOperation and ListOperations.",
        "",
        "| store | expire ms | get by name ms | purge (none due) ms |",
        "| --- | --- | --- | --- |",
    ]
    for store, figures in results.items():
        if isinstance(figures, str):
            lines.append(f"| {store} | not run: {figures} | | |")
        else:
            lines.append(
                f"| {store} | {figures['expire']:.2f} | {figures['get']:.2f} "
                f"| {figures['purge']:.2f} |"
            )
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section(SECTION, text)


if __name__ == "__main__":
    main()
