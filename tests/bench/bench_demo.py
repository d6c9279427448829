"""`make demo`'s figures as a section: `cellseq demo` run in a fresh process, its summaries read.

The demo prints learned beside nearest neighbour (NN) and the conditional logit (CL) on each
family's unseen part and in cross-validation; this script runs the installed command once
(`--runs` for more: the learning is deterministic, the wall time is not), reads every
family's `summary.json`, and writes those figures, the leads against issue 27's +0.15, the
plan's verdict and the wall time. The demos are the shipped rule demonstrators'
(service.demo.demogen), not drawn from the learner's model.

    .venv/bin/python tests/bench/bench_demo.py [--runs 1] [--no-write]
(docs/benchmarks/demo.md)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import stamp, verdict, write_section

SECTION = "demo"
MODULES = ("sequencing", "service/demo", "service/learning", "robots/cells/demos")
ROOT = Path(__file__).resolve().parents[2]
METHODS = {"learned": "learned", "nearest_neighbour": "NN", "conditional_logit": "CL"}


def run_once(out: Path) -> tuple[float, float, list[dict]]:
    """One `cellseq demo --out OUT` in a fresh process: wall seconds, the load before it,
    and each family's summary."""
    load = os.getloadavg()[0]
    began = time.perf_counter()
    proc = subprocess.run(
        [str(Path(sys.executable).with_name("cellseq")), "demo", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    wall = time.perf_counter() - began
    if proc.returncode != 0:
        raise RuntimeError(f"cellseq demo: exit {proc.returncode}: {proc.stderr[-800:]}")
    summaries = [json.loads(p.read_text()) for p in sorted(out.glob("*/summary.json"))]
    if not summaries:
        raise RuntimeError(f"cellseq demo wrote no summary.json under {out}")
    return wall, load, summaries


def scopes(summary: dict) -> dict[str, dict[str, dict[str, float]]]:
    """The demo's scope ("unseen part", "cross-validation") -> method -> metric."""
    found = {"unseen part": summary["agreement"]["methods"]}
    if summary["cross_validation"]:
        found["cross-validation"] = summary["cross_validation"]["methods"]
    return found


def render(walls: list[float], loads: list[float], summaries: list[dict]) -> str:
    methods_head = " | ".join(f"{name} pos. acc." for name in METHODS.values())
    lines = [
        "## `make demo`: learned vs nearest neighbour vs conditional logit",
        "",
        stamp(SECTION, MODULES),
        "",
        f"`cellseq demo` in a fresh process, {len(walls)} run(s); median wall "
        f"{statistics.median(walls):.0f} s (runs {', '.join(f'{w:.0f}' for w in walls)} s; "
        f"1-minute load before each {', '.join(f'{x:.1f}' for x in loads)}). Demos from the "
        "shipped rule demonstrators (`*.meta.json`); figures from the last run's summaries "
        "(the learning is deterministic).",
        "",
        f"| family | scope | {methods_head} | learned τ | learned first task "
        "| lead over NN | lead over CL | +0.15 over both |",
        "|---|---|" + "---|" * (len(METHODS) + 5),
    ]
    for summary in summaries:
        for scope, methods in scopes(summary).items():
            mine = [x for x in summary["leads"] if x["scope"] == scope]
            gaps = {x["baseline"]: x["lead"] for x in mine}
            where = f"unseen part {summary['unseen_part']}" if scope == "unseen part" else scope
            row = [summary["family"], where]
            row += [f"{methods[m]['position_accuracy']:.2f}" for m in METHODS]
            row += [
                f"{methods['learned']['kendall_tau']:.2f}",
                f"{methods['learned']['first_task']:.2f}",
                f"{gaps['nearest_neighbour']:+.2f}",
                f"{gaps['conditional_logit']:+.2f}",
                verdict(all(x["met"] for x in mine)),
            ]
            lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "| family | plan valid on the ground truth | cycle time | views taken | seconds |",
        "|---|---|---|---|---|",
    ]
    for s in summaries:
        laps = ", ".join(f"{k} {v:.1f}" for k, v in s["seconds"].items())
        cycle = f"{s['cycle_time']:.1f} s" if s["cycle_time"] is not None else "-"
        valid = "yes" if s["valid"] else f"no ({s['failure'] or 'invalid'})"
        lines.append(f"| {s['family']} | {valid} | {cycle} | {s['views_taken']} | {laps} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--no-write", action="store_true", help="print the section only")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    walls, loads = [], []
    summaries: list[dict] = []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            wall, load, summaries = run_once(Path(tmp))
        walls.append(wall)
        loads.append(load)
    markdown = render(walls, loads, summaries)
    print(markdown)
    if not args.no_write:
        write_section(SECTION, markdown)


if __name__ == "__main__":
    main()
