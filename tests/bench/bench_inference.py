"""Inference with a linear model: seconds and peak memory of `cellseq sequence` on a 60-task
part, today's code beside the revision before it stopped importing torch (issue 29, item 2).

The model is a real fit: `cellseq train` on the shipped plate demos (the shop-habit
demonstrators, not this model's own orders) of plate-b and plate-h cut to their first 10
tasks, as the feedback tests' model is; it orders plate-f (60 holes: beam search, its window
refinement, the gap bound), with the model's own decoding and with `--decoding plan`. Both
revisions run from the same virtual environment through the same harness (the source tree
first on sys.path). Each figure is the median of N runs after one unmeasured run: wall
seconds, CPU seconds (user + system, less sensitive to a busy machine) and the peak resident
set of the process (os.wait4), and whether torch was imported.

    .venv/bin/python tests/bench/bench_inference.py [--before REV] [--runs 5] [--no-write]
(docs/benchmarks/inference.md)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

from report import stamp, verdict, write_section
from smallplates import write_small_plates

SECTION = "inference"
MODULES = (
    "sequencing/rewards.py",
    "sequencing/softdp.py",
    "sequencing/rollout.py",
    "sequencing/beam.py",
    "sequencing/sequencer.py",
    "sequencing/model.py",
    "service/learning/training.py",
    "service/cli/learn.py",
)
ROOT = Path(__file__).resolve().parents[2]
CELLS = ROOT / "robots" / "cells"
PART = CELLS / "parts" / "plates" / "plate-f.yaml"
BEFORE = "9d0d65f^"  # the last revision whose linear inference imported torch
WALL_S, RSS_MB = 1.0, 300.0  # issue 29, item 2 (on an idle machine)
HARNESS = (
    "import atexit, sys; sys.path.insert(0, sys.argv[1]); sys.argv = ['cellseq', *sys.argv[2:]]; "
    "atexit.register(lambda: print('TORCH=%s' % ('torch' in sys.modules), file=sys.stderr)); "
    "import service.cli.app as cli; getattr(cli, 'main', cli.app)()"  # as the console script runs (main, where the revision has one)
)


def checkout(rev: str, into: Path) -> Path:
    """The tree of `rev` (git archive: no work tree, no git metadata touched)."""
    data = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True)
    with tarfile.open(fileobj=BytesIO(data.stdout)) as tar:
        tar.extractall(into, filter="data")
    return into


def train_model(folder: Path, tree: Path) -> Path:
    """A linear model trained on plate-b and plate-h cut to 10 tasks, two demos each, by
    ``tree``'s code (the earlier revision's, whose model files today's code reads too)."""
    write_small_plates(folder)
    model = folder / "linear.model.json"
    train = ["train", "--demos", str(folder / "demos.jsonl"), "--parts", str(folder)]
    subprocess.run(
        [sys.executable, "-c", HARNESS, str(tree), *train, "--out", str(model), "--quiet"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    assert json.loads(model.read_text())["reward"]["kind"] == "linear"
    return model


def run_once(tree: Path, args: list[str]) -> tuple[float, float, float, bool]:
    """(wall s, CPU s, peak RSS MB, torch imported) of one run."""
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-c", HARNESS, str(tree), *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    err = proc.stderr.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise RuntimeError(f"{args}: exit {proc.returncode}: {err[-600:]}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, "TORCH=True" in err


def measure(tree: Path, args: list[str], runs: int) -> dict[str, float | bool]:
    run_once(tree, args)
    figures = [run_once(tree, args) for _ in range(runs)]
    wall, cpu, rss, torch = zip(*figures, strict=True)
    return {
        "wall": statistics.median(wall),
        "cpu": statistics.median(cpu),
        "rss": statistics.median(rss),
        "torch": any(torch),
    }


def render(rows: list, args: argparse.Namespace, load: tuple[float, float]) -> str:
    lines = [
        "## Inference without torch",
        "",
        stamp(SECTION, MODULES),
        f"`cellseq sequence --part plate-f.yaml` (60 tasks) with a linear model trained by "
        f"`{args.before}`'s `cellseq train` on the shipped demos of plate-b and plate-h cut to 10 tasks (two "
        f"each). Median of {args.runs} runs after one unmeasured: wall and CPU (user + system) "
        f"seconds and the process's peak resident set; `{args.before}` is the code before "
        "linear inference stopped importing torch, run from the same environment. Load average "
        f"(1 min) before and after the runs: {load[0]:.2f}, {load[1]:.2f} on a 2-core machine "
        "(the targets are for an idle one).",
        "",
        f"| command | {args.before} wall s | now wall s | ratio | {args.before} CPU s | now CPU s "
        f"| {args.before} peak MB | now peak MB | ratio | torch {args.before} / now |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, b, n in rows:
        torch = f"{'yes' if b['torch'] else 'no'} / {'yes' if n['torch'] else 'no'}"
        lines.append(
            f"| `{label}` | {b['wall']:.2f} | {n['wall']:.2f} | {b['wall'] / n['wall']:.1f}× "
            f"| {b['cpu']:.2f} | {n['cpu']:.2f} | {b['rss']:.0f} | {n['rss']:.0f} "
            f"| {b['rss'] / n['rss']:.1f}× | {torch} |"
        )
    wall = max(n["wall"] for _, _, n in rows)
    cpu = max(n["cpu"] for _, _, n in rows)
    rss = max(n["rss"] for _, _, n in rows)
    torch_free = not any(n["torch"] for _, _, n in rows)
    lines += [
        "",
        f"Targets (issue 29, item 2): no torch: {verdict(torch_free)}; ≤ {WALL_S:g} s: "
        f"{verdict(wall <= WALL_S)} (slowest median {wall:.2f} s wall, {cpu:.2f} s CPU, at the "
        f"load above); ≤ {RSS_MB:g} MB resident: {verdict(rss <= RSS_MB)} (largest median "
        f"{rss:.0f} MB).",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default=BEFORE, help="Revision to compare with.")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-write", action="store_true", help="Print only.")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as raw:
        tmp = Path(raw)
        before = checkout(args.before, tmp / "before")
        for tree in (ROOT, before):  # bytecode compiled once, so that no run pays for it
            packages = [str(tree / p) for p in ("robots", "sequencing", "service")]
            subprocess.run([sys.executable, "-m", "compileall", "-q", *packages], check=False)
        (tmp / "train").mkdir()
        model = train_model(tmp / "train", before)
        load_before = os.getloadavg()[0]
        rows = []
        base = ["sequence", "--part", str(PART), "--model", str(model), "--json"]
        for label, extra in (
            ("sequence (the model's decoding)", []),
            ("sequence --decoding plan", ["--decoding", "plan"]),
        ):
            b = measure(before, [*base, *extra], args.runs)
            n = measure(ROOT, [*base, *extra], args.runs)
            rows.append((label, b, n))
            print(label, b, n, flush=True)
        load = (load_before, os.getloadavg()[0])
    text = render(rows, args, load)
    print(text)
    if not args.no_write:
        write_section(SECTION, text)


if __name__ == "__main__":
    main()
