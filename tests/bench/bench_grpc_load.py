"""gRPC under sustained load: many clients calling a mixed workload for minutes, through
the shipped client (which retries RESOURCE_EXHAUSTED as the server asks).

The default server (2 workers, queue 8) on loopback; each client calls PlanSequence
(plate-a, beam 32), PlanMotion (the UR5 cell, home to a goal) and PlanCell (a 3-task cut of
plate-a, observed model) in turn until the time is up. Reported: calls and failures (a
call that still failed after its retries) per RPC, p50/p99 latency, how many attempts the
server refused (and the client retried), and the resident memory of the server and its
workers in the first and the last minute. With --train, a long Train (cross-validated, on
the shipped plates' demos) holds one worker from the start, the admission's hard case: the
short calls' p95 should stay within 3× their p50 (issue 31).

Run: .venv/bin/python tests/bench/bench_grpc_load.py [--clients 16] [--minutes 10] [--train]
[--no-write]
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
from grpctest import GOAL, HOME, PARTS, PLATE_A, inline_cell, running, small_part, ur5

from sequencing import Model
from service.grpc.client import metadata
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


def start_train(client) -> tuple[str, float]:
    """The shipped plates' demos stored, then a cross-validated Train started: one worker
    busy for minutes. The operation's name and when it started."""
    demos = (PARTS.parent / "demos" / "plates.jsonl").read_text()
    parts = [p.read_text() for p in sorted((PARTS / "plates").glob("*.yaml"))]
    client.stub.IngestDemos(pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=parts), timeout=600)
    started = client.train(pb.TrainRequest(name="plates", cross_validation=True))
    return started.name, time.monotonic()


def train_state(client, train: tuple[str, float]) -> str:
    """How the Train beside the clients went: its seconds if it ended, else how long it ran."""
    name, began = train
    op = client.operation(name)
    state = pb.OperationState.Name(metadata(op).state).removeprefix("OPERATION_STATE_").lower()
    return f"a cross-validated Train of the plates ({state} after {time.monotonic() - began:.0f} s)"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--train", action="store_true", help="a long Train beside the clients")
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["CELLSEQ_DB"] = str(Path(tmp) / "cellseq.db")  # the workers inherit it
        model = Path(tmp) / "model.json"
        Model.linear({"travel": -5.0, "tool_change": -3.0}).save(model)
        calls = {
            "PlanSequence": pb.PlanSequenceRequest(
                part=pb.PartSource(path=str(PLATE_A.relative_to(PARTS))),
                model=pb.ModelSource(path=model.name),
            ),
            "PlanMotion": pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL),
            "PlanCell": pb.PlanCellRequest(cell=inline_cell(small_part(3))),
        }
        latencies: dict[str, list[float]] = defaultdict(list)
        failures: dict[str, list[str]] = defaultdict(list)
        memory: list[tuple[float, float]] = []
        with running(workers=WORKERS, queue_size=QUEUE, models=Path(tmp)) as (server, client):
            methods = {
                "PlanSequence": lambda r: client.plan_sequence(r, timeout=600),
                "PlanMotion": lambda r: client.plan_motion(r, timeout=600),
                "PlanCell": lambda r: client.final_plan(r, timeout=600),
            }
            train = start_train(client) if args.train else None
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
            trained = train_state(client, train) if train else ""
    first = [m for t, m in memory if t <= 60.0]
    last = [m for t, m in memory if t >= memory[-1][0] - 60.0]
    rows = []
    for name in names:
        lat = np.array(latencies[name])
        p50, p95, p99 = (np.percentile(lat, q) if len(lat) else float("nan") for q in (50, 95, 99))
        within = "yes" if p95 <= 3 * p50 else "no"
        rows.append(
            f"| {name} | {len(lat) + len(failures[name])} | {len(failures[name])} | "
            f"{p50:.2f} | {p95:.2f} | {p99:.2f} | {p95 / p50:.1f}× ({within}) |"
        )
        if failures[name]:
            print(name, "failed:", dict(Counter(failures[name])))
    table = "\n".join(
        [
            "## gRPC under sustained load",
            "",
            stamp(SECTION, MODULES),
            f"Server: {WORKERS} workers, queue {QUEUE}, loopback; {args.clients} clients, "
            "each calling the three RPCs in turn; the shipped client's retries on."
            + (f" Beside them from the start: {trained}." if trained else ""),
            "",
            "| RPC | calls | failed after retries | p50 s | p95 s | p99 s | p95 ÷ p50 (within 3×) |",
            "|---|---|---|---|---|---|---|",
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
