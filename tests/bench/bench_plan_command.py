"""The plan command as users run it: `cellseq plan` of the shipped UR5 plate (24 tasks), with
its ground-truth validation, on the observed model (the default) and on the CAD model alone;
today's code beside an earlier revision in the same run.

Each run is the installed command's harness in a fresh process (`--quiet --json
--validation`), so a figure includes the interpreter, the imports and the file writing: the
wall time a user waits, and the CPU time (user + sys of the child, from the kernel) that
bounds it from below on an idle machine. Runs alternate between the worlds and revisions, so
a change in the machine's load falls on all alike; the 1-minute load average is recorded
before each run. TOPPRA's time per segment is the plan's own timing time over the segments
TOPPRA timed (tool changes are dwells; today a retreat is its approach reversed in time, in
the earlier revision it was timed). The command replays the plan in the ground truth in a
second process as the plan is made (service.planning.alongside): 'validation' is the wait
for its report after the plan, and the CPU figure includes that process.

Targets (issue 30, item 2): median wall of 5 runs ≤ 5 s observed, ≤ 3 s CAD-only, on an idle
2-core machine; TOPPRA ≤ 15 ms a segment. The verdicts below are this run's figures against
them; on a loaded machine the wall figures are inflated by the load recorded beside them.

    .venv/bin/python tests/bench/bench_plan_command.py [--runs 5] [--before REV] [--quick]
        [--no-write]
(docs/benchmarks/motion.md, section plan-command)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

from report import stamp, verdict, write_section

SECTION = "plan-command"
AREA = "motion"
MODULES = (
    "service/cli/cell.py",
    "service/planning/validated.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
    "service/planning/planfile.py",
    "service/planning/alongside.py",
    "robots/deferred.py",
    "robots/validation.py",
    "robots/timing.py",
    "robots/kinematics.py",
    "robots/reachability.py",
    "robots/cartesian.py",
    "robots/motion.py",
    "robots/observation.py",
    "robots/sensors.py",
    "robots/collision.py",
    "robots/native/statecheck.cpp",
)
ROOT = Path(__file__).resolve().parents[2]
CELL = "robots/cells/ur5-drill-plate.yaml"
BEFORE = "421d482"  # main before this work on the plan command (issue 30, item 2)
WALL_TARGET = {"observed": 5.0, "cad": 3.0}  # s, median of 5 runs, idle 2-core machine
TOPPRA_TARGET_MS = 15.0  # a segment
STAMPS = ("BEGAN", "EXITING")
# The command's own laps start inside `plan`; the harness also stamps the wall clock on its
# first line and at exit (its atexit hook, registered first, runs after the libraries'), so
# that the interpreter's start, the CLI's import and the teardown are figures too.
HARNESS = (
    "import atexit, sys, time; print('BEGAN', time.time(), file=sys.stderr); "
    "atexit.register(lambda: print('EXITING', time.time(), file=sys.stderr)); "
    "sys.path.insert(0, sys.argv[1]); sys.argv = ['cellseq', *sys.argv[2:]]; "
    "import service.cli.app as cli; getattr(cli, 'main', cli.app)()"  # as the console script runs (main, where the revision has one)
)


def checkout(rev: str, into: Path) -> Path:
    """The tree of ``rev`` (git archive), with this tree's compiled checker: the extension is
    built by `pip install`, not tracked, so both revisions run the same compiled code."""
    data = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True)
    with tarfile.open(fileobj=BytesIO(data.stdout)) as tar:
        tar.extractall(into, filter="data")
    for built in (ROOT / "robots").glob("_statecheck*.so"):
        shutil.copy2(built, into / "robots" / built.name)
    return into


def run_once(tree: Path, world: str, folder: Path, retraced: bool) -> dict:
    """One `cellseq plan` in a fresh process: wall and CPU seconds, load, and its summary;
    ``retraced``: the revision's retreats are their approaches reversed, not timed."""
    args = ["plan", "--cell", CELL, "--out", str(folder / "plan.json")]
    args += ["--validation", str(folder / "validation.json"), "--quiet", "--json"]
    if world == "cad":
        args += ["--world", "cad"]
    load = os.getloadavg()[0]
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    began, spawned = time.perf_counter(), time.time()
    proc = subprocess.run(
        [sys.executable, "-c", HARNESS, str(tree), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    wall, ended = time.perf_counter() - began, time.time()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{tree} {world}: exit {proc.returncode}: {proc.stderr[-600:]}")
    summary = json.loads(proc.stdout)
    stamps = dict(line.split() for line in proc.stderr.splitlines() if line.startswith(STAMPS))
    interpreter = float(stamps["BEGAN"]) - spawned
    teardown = ended - float(stamps["EXITING"])
    laps = {
        "interpreter": interpreter,  # python's own start, to the harness's first line
        "CLI": wall - interpreter - summary["wall_time"] - teardown,  # its import, arguments
        **summary["seconds"],
        "exit": teardown,  # the interpreter's teardown: modules freed, the last collections
    }
    timed = summary["segments"] - summary["tool_changes"]
    if retraced:  # a retreat per task, its approach reversed (service.planning.cellplan)
        timed -= len(summary["order"])
    return {
        "wall": wall,
        "cpu": (after.ru_utime - used.ru_utime) + (after.ru_stime - used.ru_stime),
        "load": load,
        "toppra_ms": summary["timing_time"] / timed * 1000,
        "validation": summary["validation_time"],
        "laps": laps,
        "valid": summary["valid"],
        "clearance": summary.get("clearance"),
        "cycle": summary["cycle_time"],
    }


def median(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def render(results: dict, args: argparse.Namespace, trees: list[str]) -> str:
    lines = [
        "## The plan command: `cellseq plan` of a 24-task part with its validation",
        "",
        stamp(SECTION, MODULES),
        "",
        f"The shipped UR5 plate ({CELL}, 24 tasks, nearest order), `cellseq plan --quiet --json "
        f"--validation FILE` in a fresh process each run, median of {args.runs} runs after one "
        "unmeasured run each; runs alternate between the worlds and revisions. "
        + (
            f"'before' is {args.before} (main before this work) with today's compiled checker. "
            if args.before
            else ""
        )
        + "CPU is the child's user + sys time, with the process that replays the plan alongside "
        "(its 'validation' is the wait for that replay's report after the plan). Load: the "
        "1-minute load average before each run, median (the targets are for an idle machine: "
        "2 cores, load below 1).",
        "",
        "| world | revision | wall s median | min | CPU s median | load | TOPPRA ms/segment "
        "| validation s | cycle s | valid |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for world in ("observed", "cad"):
        for tree in trees:
            runs = results[world, tree]
            lines.append(
                f"| {world} | {tree} | {median(runs, 'wall'):.2f} "
                f"| {min(r['wall'] for r in runs):.2f} | {median(runs, 'cpu'):.2f} "
                f"| {median(runs, 'load'):.1f} | {median(runs, 'toppra_ms'):.1f} "
                f"| {median(runs, 'validation'):.2f} | {median(runs, 'cycle'):.1f} "
                f"| {sum(r['valid'] for r in runs)}/{len(runs)} |"
            )
    if "before" in trees:
        lines += ["", "Today over before (lower is faster):", ""]
        for world in ("observed", "cad"):
            now, was = results[world, "now"], results[world, "before"]
            lines.append(
                f"- {world}: wall {median(now, 'wall') / median(was, 'wall'):.2f}×, "
                f"CPU {median(now, 'cpu') / median(was, 'cpu'):.2f}×"
            )
    lines += [
        "",
        "Where today's wall time goes (medians, s): the interpreter's start and the CLI's "
        "import before the command (from the harness's first-line stamp), the command's own "
        "laps, and the interpreter's teardown after it ('exit', from its atexit stamp):",
        "",
    ]
    names = list(results["observed", "now"][0]["laps"])
    lines.append("| world | " + " | ".join(names) + " |")
    lines.append("|---|" + "---|" * len(names))
    for world in ("observed", "cad"):
        runs = results[world, "now"]
        cells = [f"{statistics.median(r['laps'].get(n, 0.0) for r in runs):.2f}" for n in names]
        lines.append(f"| {world} | " + " | ".join(cells) + " |")
    lines += ["", "Targets (issue 30, item 2), today's figures:", ""]
    for world in ("observed", "cad"):
        runs = results[world, "now"]
        wall, target = median(runs, "wall"), WALL_TARGET[world]
        load = median(runs, "load")
        lines.append(
            f"- {world}: median wall {wall:.2f} s against ≤ {target:g} s: "
            f"**{verdict(wall <= target)}** (load {load:.1f}; CPU {median(runs, 'cpu'):.2f} s)"
        )
    toppra = max(median(results[w, "now"], "toppra_ms") for w in ("observed", "cad"))
    lines.append(
        f"- TOPPRA: {toppra:.1f} ms a segment (the larger median of the two worlds) against "
        f"≤ {TOPPRA_TARGET_MS:g} ms: **{verdict(toppra <= TOPPRA_TARGET_MS)}**"
    )
    clearance = results["observed", "now"][0]["clearance"]
    if clearance:
        lines.append(
            f"- Clearance in the ground truth (observed plan, first run): transits "
            f"{clearance['transit'] * 1000:.1f} mm, at tasks {clearance['task'] * 1000:.1f} mm."
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--before", default=BEFORE, help="Revision to compare with ('' for none).")
    ap.add_argument("--quick", action="store_true", help="1 run, no earlier revision.")
    ap.add_argument("--no-write", action="store_true", help="Print only.")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.before = 1, ""
    with tempfile.TemporaryDirectory() as raw:
        tmp = Path(raw)
        trees = {"now": ROOT}
        if args.before:
            trees["before"] = checkout(args.before, tmp / "before")
        for tree in trees.values():  # neither pays bytecode compilation in a run
            packages = [str(tree / p) for p in ("robots", "sequencing", "service")]
            subprocess.run([sys.executable, "-m", "compileall", "-q", *packages], check=False)
        results: dict[tuple[str, str], list[dict]] = {}
        for k in range(args.runs + 1):
            for name, tree in trees.items():
                for world in ("observed", "cad"):
                    folder = tmp / f"{name}-{world}"
                    folder.mkdir(exist_ok=True)
                    run = run_once(tree, world, folder, retraced=name == "now")
                    print(name, world, k, {x: run[x] for x in ("wall", "cpu", "load")}, flush=True)
                    if k > 0:  # the first is unmeasured: the page cache warm for both
                        results.setdefault((world, name), []).append(run)
    text = render(results, args, list(trees))
    print(text)
    if not args.no_write:
        write_section(SECTION, text, AREA)


if __name__ == "__main__":
    main()
