"""Ingest benchmark: a 100,000-demo JSONL file validated and stored in a fresh SQLite store.

Demos come from the simulated Boltzmann demonstrator on the shipped plates and molds (12–60
tasks), the sampled orders reused with a distinct time stamp per line so every line is a
distinct demo. Timed: `service.store.ingest` as `cellseq ingest` calls it (part files read,
every line validated, one transaction, commit), the same file again (all duplicates), and
`--dry-run`. Target (design.md): at least 20,000 demos/s validated and stored.

Run: .venv/bin/python tests/bench/bench_ingest.py  (docs/benchmarks/ingest.md)
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
from report import stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_part
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.threads import set_torch_threads
from service.store import open_store
from service.store.ingest import ingest
from service.tasksets import part_taskset

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "store"))
from storetest import PostgresUnavailable, postgres_cluster

SECTION = "ingest"
MODULES = (
    "service/store/ingest.py",
    "service/store/demofile.py",
    "service/store/parts.py",
    "service/store/db.py",
    "service/store/tables.py",
    "service/store/sql.py",
    "robots/cell.py",
    "robots/safejson.py",
    "robots/safeyaml.py",
)
DEMOS = 100_000
PER_PART = 25
REPEATS = 3
TARGET = 20_000
WEIGHTS = {"travel": -6.0, "tool_change": -2.0, "approach_change": -1.0, "dist_to_done": -2.0}
PART_FILES = sorted((CELLS / "parts").glob("*/*.yaml"))


def write_demo_file(path: Path) -> None:
    rng = np.random.default_rng(0)
    orders = []
    for part in map(load_part, PART_FILES):
        ts = part_taskset(part)
        for order in Demonstrator(WEIGHTS, temperature=0.5).sample(ts, PER_PART, rng):
            orders.append((part.id, [ts.ids[i] for i in order]))
    t0 = datetime(2026, 11, 2, tzinfo=UTC)
    with path.open("w") as f:
        for i in range(DEMOS):
            part, seq = orders[i % len(orders)]
            when = (t0 + timedelta(seconds=i)).isoformat().replace("+00:00", "Z")
            line = {
                "part": part,
                "sequence": seq,
                "demonstrator": f"op-{i % 7}",
                "recorded_at": when,
            }
            f.write(json.dumps(line) + "\n")


def run(folder: Path, demos: Path, k: int) -> dict[str, float]:
    """One round of every case, each new store its own SQLite file."""
    store = open_store(str(folder / f"bench-{k}.db"))
    times = {}
    for case, kwargs in (("dry run", {"dry_run": True}), ("new store", {}), ("again", {})):
        start = time.perf_counter()
        report = ingest(store, demos, PART_FILES, **kwargs)
        times[case] = time.perf_counter() - start
        expected = {"dry run": 0, "new store": DEMOS, "again": 0}[case]
        assert report.valid == DEMOS and report.stored == expected, (case, report.to_json())
    store.close()
    store = open_store(str(folder / f"bench-{k}-parts.db"))
    empty = folder / "empty.jsonl"
    empty.write_text("")
    ingest(store, empty, PART_FILES)
    start = time.perf_counter()
    assert ingest(store, demos).stored == DEMOS
    times["parts stored"] = time.perf_counter() - start
    store.close()
    return times


def run_postgres(demos: Path) -> float | str:
    """Median seconds for the fresh-store ingest on a local PostgreSQL, or why not measured."""
    import psycopg

    try:
        with postgres_cluster(durable=True) as server:
            times = []
            for k in range(REPEATS):
                with psycopg.connect(server, autocommit=True) as conn:
                    conn.execute(f"CREATE DATABASE bench_{k}")
                store = open_store(server.rsplit("/", 1)[0] + f"/bench_{k}")
                start = time.perf_counter()
                assert ingest(store, demos, PART_FILES).stored == DEMOS
                times.append(time.perf_counter() - start)
                store.close()
            return statistics.median(times)
    except PostgresUnavailable as e:
        return str(e)


def main() -> None:
    set_torch_threads()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        demos = folder / "demos.jsonl"
        write_demo_file(demos)
        size_mb = demos.stat().st_size / 1e6
        runs = [run(folder, demos, k) for k in range(REPEATS)]
        postgres = run_postgres(demos)
    median = {case: statistics.median(r[case] for r in runs) for case in runs[0]}
    rows = []
    for case, what in (
        ("new store", "validated and stored (fresh SQLite file, one transaction)"),
        ("parts stored", "the same, parts already in the store (no `--part` files to parse)"),
        ("again", "validated, every demo found already stored"),
        ("dry run", "validated only (`--dry-run`)"),
    ):
        secs = median[case]
        rows.append(f"| {what} | {DEMOS:,} | {secs:.2f} | {DEMOS / secs:,.0f} |")
        print(f"{case}: {secs:.2f} s, {DEMOS / secs:,.0f} demos/s")
    if isinstance(postgres, float):
        what = "validated and stored in PostgreSQL 15 (local server, fsync on)"
        rows.append(f"| {what} | {DEMOS:,} | {postgres:.2f} | {DEMOS / postgres:,.0f} |")
        print(f"postgresql: {postgres:.2f} s, {DEMOS / postgres:,.0f} demos/s")
    else:
        print(f"postgresql not measured: {postgres}")
    rate = DEMOS / median["new store"]
    spread = max((max(r[c] for r in runs) - min(r[c] for r in runs)) / median[c] for c in median)
    body = (
        f"## Demo ingest\n\n{stamp(SECTION, MODULES)}\n\n"
        f"A {DEMOS:,}-line JSONL file ({size_mb:.0f} MB) over the {len(PART_FILES)} shipped parts "
        f"(12–60 tasks), parts given with `--part` unless said otherwise; median of {REPEATS} "
        "runs, each on a new SQLite store; times include reading the part files (the first two "
        f"rows differ by {median['new store'] - median['parts stored']:.1f} s, mostly parsing "
        f"the {len(PART_FILES)} files) and the commit. The runs of a case differed by up to "
        f"{100 * spread:.0f} % of its median.\n\n"
        "| ingest | demos | s | demos/s |\n| --- | ---: | ---: | ---: |\n"
        + "\n".join(rows)
        + f"\n\nTarget ≥ {TARGET:,} demos/s validated and stored: {verdict(rate >= TARGET)} "
        f"({rate:,.0f}/s)."
    )
    write_section(SECTION, body)


if __name__ == "__main__":
    main()
