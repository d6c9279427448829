"""gRPC under sustained load: many clients calling a mixed workload for minutes, through
the shipped client (which retries RESOURCE_EXHAUSTED as the server asks).

The default server (2 workers, queue 8) on loopback; each client calls PlanSequence
(plate-a, beam 32), PlanMotion (the UR5 cell, home to a goal) and PlanCell (a 3-task cut of
plate-a, observed model) in turn until the time is up. Reported: calls and failures (a
call that still failed after its retries) per RPC, p50/p99 latency, how many attempts the
server refused (and the client retried), and the resident memory of the server and its
workers in the first and the last minute.

Run: .venv/bin/python tests/bench/bench_grpc_load.py [--clients 16] [--minutes 10] [--no-write]
(docs/benchmarks/grpc.md, section grpc-load)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

import grpc
import numpy as np
from report import stamp, write_section

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "grpc"))
from grpctest import GOAL, HOME, PLATE_A, inline_cell, running, small_part, ur5

from sequencing import Model
from service.grpc.gen import planner_pb2 as pb

SECTION = "grpc-load"
AREA = "grpc"
MODULES = (
    "service/grpc",
    "sequencing/sequencer.py",
    "robots/motion.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
)
WORKERS, QUEUE = 2, 8  # cellseq serve's defaults
SAMPLE_EVERY = 5.0  # s between memory samples


def resident_mb(pids: list[int]) -> float:
    """Resident memory of these processes, MB (from /proc)."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/statm") as f:
                total += int(f.read().split()[1])
        except OSError:
            continue
    return total * 4096 / 1e6


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(tmp) / "model.json"
        Model.linear({"travel": -5.0, "tool_change": -3.0}).save(model)
        calls = {
            "PlanSequence": pb.PlanSequenceRequest(
                part=pb.PartSource(path=str(PLATE_A)), model=pb.ModelSource(path=str(model))
            ),
            "PlanMotion": pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL),
            "PlanCell": pb.PlanCellRequest(cell=inline_cell(small_part(3))),
        }
        latencies: dict[str, list[float]] = defaultdict(list)
        failures: dict[str, list[str]] = defaultdict(list)
        memory: list[tuple[float, float]] = []
        with running(workers=WORKERS, queue_size=QUEUE) as (server, client):
            methods = {
                "PlanSequence": lambda r: client.plan_sequence(r, timeout=600),
                "PlanMotion": lambda r: client.plan_motion(r, timeout=600),
                "PlanCell": lambda r: client.final_plan(r, timeout=600),
            }
            began = time.monotonic()
            end = began + args.minutes * 60
            names = list(calls)

            def work(k: int) -> None:
                n = k
                while time.monotonic() < end:
                    name = names[n % len(names)]
                    n += 1
                    t0 = time.monotonic()
                    try:
                        methods[name](calls[name])
                        latencies[name].append(time.monotonic() - t0)
                    except grpc.RpcError as e:
                        failures[name].append(e.code().name)

            threads = [threading.Thread(target=work, args=(k,)) for k in range(args.clients)]
            for t in threads:
                t.start()
            while any(t.is_alive() for t in threads):
                memory.append(
                    (
                        time.monotonic() - began,
                        resident_mb([os.getpid(), *server.pool.stats().pids]),
                    )
                )
                time.sleep(SAMPLE_EVERY)
            for t in threads:
                t.join()
            refused = server.pool.stats().rejected
    first = [m for t, m in memory if t <= 60.0]
    last = [m for t, m in memory if t >= memory[-1][0] - 60.0]
    rows = []
    for name in names:
        lat = np.array(latencies[name])
        p50, p99 = (np.percentile(lat, q) if len(lat) else float("nan") for q in (50, 99))
        rows.append(
            f"| {name} | {len(lat) + len(failures[name])} | {len(failures[name])} | "
            f"{p50:.2f} | {p99:.2f} |"
        )
        if failures[name]:
            print(name, "failed:", dict(Counter(failures[name])))
    table = "\n".join(
        [
            "## gRPC under sustained load",
            "",
            stamp(SECTION, MODULES),
            f"Server: {WORKERS} workers, queue {QUEUE}, loopback; {args.clients} clients, "
            "each calling the three RPCs in turn; the shipped client's retries on.",
            "",
            "| RPC | calls | failed after retries | p50 s | p99 s |",
            "|---|---|---|---|---|",
            *rows,
            "",
            f"Attempts refused with RESOURCE_EXHAUSTED and retried: {refused}. Resident memory of "
            f"the server and its workers: {np.mean(first):.0f} MB in the first minute, "
            f"{np.mean(last):.0f} MB in the last.",
        ]
    )
    print(table)
    if not args.no_write:
        write_section(SECTION, table, AREA)


if __name__ == "__main__":
    main()
