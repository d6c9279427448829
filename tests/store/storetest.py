"""Helpers shared by the store tests and the ingest benchmark: part files and demo files.

Named storetest (not conftest) so it cannot clash with tests/conftest.py; the benchmark
imports it too.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from robots.cell import Part, load_part
from robots.examplegen import CELLS
from sequencing.demonstrator import Demonstrator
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
