"""Training and ordering time where users wait (issue 30 item 3, issue 27 item 5): `train` with
its cross-validated family choice on the shipped plates family (180 demos) and on 7 small
generated molds × 1 demo, and `sequence_part` of the trained models on parts of up to 60
tasks. The machine's load is recorded beside the figures: this machine is shared.

Run: .venv/bin/python tests/bench/bench_training.py [--no-write]
(docs/benchmarks/sequencing.md, section training)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from report import stamp, verdict, write_section

import sequencing
from robots.cell import load_part
from sequencing.simulate import partgen, rules
from sequencing.threads import set_torch_threads
from service.tasksets import part_taskset

SECTION = "training"
MODULES = ("sequencing",)
ROOT = Path(__file__).resolve().parents[2]
PLATES = ROOT / "robots" / "cells" / "parts" / "plates"
DEMOS = ROOT / "robots" / "cells" / "demos" / "plates.jsonl"


def _load() -> str:
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


def _timed_train(parts: list, demos: dict) -> tuple[sequencing.Model, float, str]:
    load = _load()
    start = time.perf_counter()
    model = sequencing.train(parts, demos)
    return model, time.perf_counter() - start, load


def _sequence_seconds(model: sequencing.Model, parts: list) -> tuple[float, int]:
    """The longest `sequence_part` over the parts, and the largest part's task count."""
    worst = 0.0
    for ts in parts:
        start = time.perf_counter()
        sequencing.sequence_part(model, ts)
        worst = max(worst, time.perf_counter() - start)
    return worst, max(ts.n for ts in parts)


def plates() -> tuple[str, float, float]:
    parts = {}
    for path in sorted(PLATES.glob("*.yaml")):
        ts = part_taskset(load_part(path))
        parts[ts.part_id] = ts
    demos: dict[str, list[np.ndarray]] = {}
    for line in DEMOS.read_text().splitlines():
        record = json.loads(line)
        if record["part"] in parts:
            order = parts[record["part"]].index_of(record["sequence"])
            demos.setdefault(record["part"], []).append(order)
    shown = [parts[p] for p in demos]
    model, seconds, load = _timed_train(shown, demos)
    worst, n = _sequence_seconds(model, list(parts.values()))
    return _row("shipped plates", len(shown), sum(map(len, demos.values())), model, seconds,
                load, worst, n), seconds, worst  # fmt: skip


def small_molds() -> tuple[str, float, float]:
    parts = [
        partgen.layup_mold(np.random.default_rng(4000 + k), f"small-{k}", n_range=(6, 12))
        for k in range(7)
    ]
    rule = rules.greedy_attribute("curvature")
    demos = {ts.part_id: [rules.rule_order(ts, rule)] for ts in parts}
    model, seconds, load = _timed_train(parts, demos)
    big = [partgen.layup_mold(np.random.default_rng(5000 + k), f"big-{k}", n_range=(58, 60))
           for k in range(3)]  # fmt: skip
    worst, n = _sequence_seconds(model, big)
    return _row("generated molds of 6–12 regions, greedy rule", 7, 7, model, seconds, load,
                worst, n), seconds, worst  # fmt: skip


def _row(name: str, parts: int, demos: int, model: sequencing.Model, seconds: float, load: str,
         worst: float, n: int) -> str:  # fmt: skip
    decoding = model.training.get("decoding") or {}
    accuracy = decoding.get("demo_accuracy") or {}
    cv = " / ".join(f"{k} {v:.2f}" for k, v in accuracy.items()) or "none"
    return (
        f"| {name} | {parts} × {demos // parts} | {seconds:.1f} s | {load} | "
        f"{decoding.get('policy', 'plan')} ({cv}) | {worst:.2f} s ({n} tasks) |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true", help="print, leave docs alone")
    args = parser.parse_args()
    threads = set_torch_threads()
    plate_row, plate_s, plate_seq = plates()
    mold_row, mold_s, mold_seq = small_molds()
    lines = [
        "| training data | parts × demos | train | load (1, 5, 15 min) | family (CV position "
        "accuracy) | slowest sequence_part |",
        "| --- | --- | --- | --- | --- | --- |",
        plate_row,
        mold_row,
        "",
        f"- plates family ≤ 30 s: {plate_s:.1f} s, {verdict(plate_s <= 30)}.",
        f"- 7 parts × 1 demo ≤ 20 s: {mold_s:.1f} s, {verdict(mold_s <= 20)}.",
        f"- sequence_part ≤ 1 s at 60 tasks: {max(plate_seq, mold_seq):.2f} s, "
        f"{verdict(max(plate_seq, mold_seq) <= 1.0)} (the library call; the CLI adds its "
        "imports).",
    ]
    section = (
        f"## Training time\n\n{stamp(SECTION, MODULES)} Torch threads: {threads}. The load "
        "column is the machine's load average when each training started (2 cores).\n\n"
        + "\n".join(lines)
    )
    print(section)
    if not args.no_write:
        write_section(SECTION, section, "sequencing")


if __name__ == "__main__":
    main()
