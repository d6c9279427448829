"""Training time where users wait (issue 30 item 3, issue 27 item 5): `cellseq train` with its
defaults (features chosen, the model family chosen by leave-one-part-out CV, then the
cross-validation report of the model and the baselines) on

- the shipped plates family, 9 parts × 20 demos: the command itself (target ≤ 30 s);
- 7 parts × 1 demo, a PROXY for the held-out human molds (7 molds of ≤ 12 regions, one demo
  each, kept from us): 7 generated molds of 6–12 regions, and, larger than the real ones, the
  7 smallest shipped molds (12–30 regions) with their first demo (target ≤ 20 s);
- 10 generated molds of 60 regions × 1 demo (target ≤ 60 s).

Each case runs in a process of its own, so its wall time includes the learner's imports as
the command's does (torch only where MaxEnt runs: the plan family, preferences, an MLP),
and its peak resident set (os.wait4) is its own. The generated
cases run what the command runs after reading its files (`service.learning.training
.train_model` with cross-validation): their "train" column is that call alone. Generated demos
are a rule's orders with swap noise 0.1 (`sequencing.simulate.rules`). The load average is
recorded at the start and end of each case: the machine is shared.

Run: .venv/bin/python tests/bench/bench_training.py [--cases A,B] [--no-write]
     .venv/bin/python tests/bench/bench_training.py --profile CASE   (cProfile of CPU time, top 30)
(docs/benchmarks/training.md)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from report import stamp, verdict, write_section

ROOT = Path(__file__).resolve().parents[2]
CELLS = ROOT / "robots" / "cells"
PLATES = CELLS / "parts" / "plates"
PLATE_DEMOS = CELLS / "demos" / "plates.jsonl"
SECTION = "training"
MODULES = ("sequencing", "service/learning")
NOISE = 0.1


def _load() -> str:
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


# --- the training sets (built in the child process) ------------------------------------------


def _generated(count: int, n_range: tuple[int, int], seed: int, name: str):  # -> TrainingData
    import numpy as np

    from sequencing.simulate import partgen, rules
    from service.store import TrainingData

    parts = [
        partgen.layup_mold(np.random.default_rng(seed + k), f"{name}-{k}", n_range=n_range)
        for k in range(count)
    ]
    rule = rules.greedy_attribute("curvature")
    demos = {
        ts.part_id: [rules.demonstrate(ts, rule, np.random.default_rng(seed + k), NOISE)]
        for k, ts in enumerate(parts)
    }
    return TrainingData(parts, demos, {"demos": count})


def _shipped_molds():  # -> TrainingData
    from service.learning.training import data_from_files

    data = data_from_files(CELLS / "demos" / "molds.jsonl", CELLS / "parts" / "molds")
    smallest = sorted(data.tasksets, key=lambda ts: ts.n)[:7]
    demos = {ts.part_id: data.demos[ts.part_id][:1] for ts in smallest}
    return type(data)(smallest, demos, {"demos": 7})


def _plates():  # -> TrainingData (for --profile; the timed case runs the command)
    from service.learning.training import data_from_files

    return data_from_files(PLATE_DEMOS, PLATES)


@dataclass(frozen=True)
class Case:
    title: str
    shape: str  # parts × demos
    target: float  # seconds
    data: Callable[[], object]
    command: bool = False  # timed as the `cellseq train` command itself


CASES: dict[str, Case] = {
    "plates": Case("shipped plates: `cellseq train`", "9 × 20", 30.0, _plates, command=True),
    "small-molds": Case(
        "proxy: generated molds of 6–12 regions",
        "7 × 1",
        20.0,
        lambda: _generated(7, (6, 12), 4000, "small"),
    ),
    "shipped-molds": Case(
        "proxy: the 7 smallest shipped molds (12–30 regions)", "7 × 1", 20.0, _shipped_molds
    ),
    "big-molds": Case(
        "generated molds of 60 regions",
        "10 × 1",
        60.0,
        lambda: _generated(10, (60, 60), 3000, "big"),
    ),
}


# --- one case, in its own process ------------------------------------------------------------


def _family(decoding: dict | None) -> str:
    decoding = decoding or {}
    accuracy = decoding.get("demo_accuracy") or {}
    cv = " / ".join(f"{k} {v:.2f}" for k, v in accuracy.items()) or "no CV"
    return f"{decoding.get('policy', 'plan')} ({cv})"


def child(name: str) -> None:
    """Build the case's data, import the learner, train as `cellseq train` does; print JSON."""
    from sequencing import TrainConfig
    from sequencing.threads import set_torch_threads
    from service.learning.training import train_model

    set_torch_threads()
    data = CASES[name].data()
    start = time.perf_counter()
    import sequencing.evaluation  # noqa: F401  (the learner, as train_model imports it)

    imported = time.perf_counter()
    model = train_model(data, TrainConfig(), cross_validation=True)
    done = time.perf_counter()
    out = {
        "import_s": imported - start,
        "train_s": done - imported,
        "family": _family(model.training.get("decoding")),
    }
    print(json.dumps(out))


def _run(args: list[str]) -> tuple[float, float, float, str]:
    """Wall seconds, CPU seconds (user + system), peak resident MB and stdout of a child
    process."""
    with tempfile.TemporaryFile("w+") as out:
        start = time.perf_counter()
        proc = subprocess.Popen(args, cwd=ROOT, stdout=out, stderr=subprocess.PIPE, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        stderr = proc.stderr.read() if proc.stderr else ""
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"{args} failed: {stderr[-2000:]}")
        out.seek(0)
        return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, out.read()


def measure(name: str) -> dict:
    case = CASES[name]
    load_start = _load()
    if case.command:
        with tempfile.TemporaryDirectory() as tmp:
            model = Path(tmp) / "model.json"
            cli = [str(Path(sys.executable).parent / "cellseq"), "train", "--demos",
                   str(PLATE_DEMOS), "--parts", str(PLATES), "--out", str(model), "--quiet"]  # fmt: skip
            wall, cpu, rss, _ = _run(cli)
            decoding = json.loads(model.read_text())["training"].get("decoding")
        result = {"import_s": None, "train_s": None, "family": _family(decoding)}
    else:
        wall, cpu, rss, text = _run([sys.executable, __file__, "--child", name])
        result = json.loads(text.strip().splitlines()[-1])
    load = f"{load_start} → {_load()}"
    return {**result, "wall_s": wall, "cpu_s": cpu, "rss_mb": rss, "load": load}


def profile(name: str) -> None:
    """The case's training under cProfile, in this process: the top 30 by cumulative time."""
    import cProfile
    import pstats

    from sequencing import TrainConfig
    from sequencing.threads import set_torch_threads
    from service.learning.training import train_model

    set_torch_threads()
    data = CASES[name].data()
    print(f"load {_load()}")
    profiler = cProfile.Profile(time.process_time)  # CPU time: steadier on a busy machine
    profiler.enable()
    train_model(data, TrainConfig(), cross_validation=True)
    profiler.disable()
    path = Path(tempfile.gettempdir()) / f"bench_training-{name}.prof"
    profiler.dump_stats(path)
    print(f"load {_load()}; stats in {path}")
    pstats.Stats(profiler).sort_stats("cumulative").print_stats(30)


# --- the report ------------------------------------------------------------------------------


def _seconds(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f} s"


def render(results: dict[str, dict]) -> str:
    lines = [
        "| training data | parts × demos | wall (process) | CPU (user + system) | of which "
        "train_model | imports | peak RSS | load (1, 5, 15 min) start → end | family chosen (CV "
        "position accuracy) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        case = CASES[name]
        lines.append(
            f"| {case.title} | {case.shape} | {r['wall_s']:.1f} s | {r['cpu_s']:.1f} s | "
            f"{_seconds(r['train_s'])} | "
            f"{_seconds(r['import_s'])} | {r['rss_mb']:.0f} MB | {r['load']} | {r['family']} |"
        )
    lines.append("")
    for name, r in results.items():
        case = CASES[name]
        ok = r["wall_s"] <= case.target
        lines.append(
            f"- {case.title} ({case.shape}) ≤ {case.target:.0f} s: {r['wall_s']:.1f} s, "
            f"{verdict(ok)}."
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", help=f"comma-separated, from {', '.join(CASES)} (default all)")
    parser.add_argument("--no-write", action="store_true", help="print, leave docs alone")
    parser.add_argument("--profile", metavar="CASE", help="profile one case in this process")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    if args.profile:
        profile(args.profile)
        return
    names = args.cases.split(",") if args.cases else list(CASES)
    if unknown := [n for n in names if n not in CASES]:
        sys.exit(f"unknown case {unknown}; cases: {list(CASES)}")
    results = {}
    for name in names:
        results[name] = measure(name)
        print(name, json.dumps(results[name]), flush=True)
    section = (
        f"## Training time\n\n{stamp(SECTION, MODULES)} Each case in a process of its own "
        "(module doc of the script); the load column is the machine's load average at the "
        "case's start and end (2 cores).\n\n" + render(results)
    )
    print(section)
    if not args.no_write:
        write_section(SECTION, section, "training")


if __name__ == "__main__":
    main()
