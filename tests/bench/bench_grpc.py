"""gRPC throughput and latency: PlanSequence and PlanCell with 1, 4 and 16 concurrent clients.

A real server on a loopback port (2 worker processes, the queue deep enough for every
client), called through the generated client. PlanSequence orders plate-a (24 tasks, beam
32, top 3) with a linear model; PlanCell plans a 3-task cut of plate-a in the UR5 cell on
the observed model (observe, plan, time, validate), the whole stream read.

Run: .venv/bin/python tests/bench/bench_grpc.py  (docs/benchmarks/grpc.md)
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from report import stamp, write_section

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "grpc"))
from grpctest import PARTS, PLATE_A, inline_cell, running, small_part

from sequencing import Model
from service.grpc.gen import planner_pb2 as pb

SECTION = "grpc"
MODULES = (
    "service/grpc",
    "sequencing/sequencer.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
)
CONCURRENCY = (1, 4, 16)
WORKERS = 2


def measure(call, clients: int, requests: int) -> tuple[float, float, float]:
    """(requests per second, p50 s, p99 s) of ``requests`` calls spread over ``clients``."""

    def one(_: int) -> float:
        began = time.perf_counter()
        call()
        return time.perf_counter() - began

    began = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        latencies = np.array(list(pool.map(one, range(requests))))
    wall = time.perf_counter() - began
    return requests / wall, float(np.percentile(latencies, 50)), float(np.percentile(latencies, 99))


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(tmp) / "model.json"
        Model.linear({"travel": -5.0, "tool_change": -3.0}).save(model)
        sequence = pb.PlanSequenceRequest(
            part=pb.PartSource(path=str(PLATE_A.relative_to(PARTS))),
            model=pb.ModelSource(path=model.name),
        )
        cell = pb.PlanCellRequest(cell=inline_cell(small_part(3)))
        rows = []
        with running(workers=WORKERS, queue_size=max(CONCURRENCY), models=Path(tmp)) as (_, client):
            client.plan_sequence(sequence, timeout=60)  # warm both workers' imports
            for name, call, per_client in (
                ("PlanSequence", lambda: client.plan_sequence(sequence, timeout=120), 8),
                ("PlanCell", lambda: client.final_plan(cell, timeout=300), 2),
            ):
                for clients in CONCURRENCY:
                    n = max(8, per_client * clients)
                    rate, p50, p99 = measure(call, clients, n)
                    rows.append(
                        f"| {name} | {clients} | {n} | {rate:.2f} | {p50:.3f} | {p99:.3f} |"
                    )
                    print(rows[-1], flush=True)
    table = "\n".join(
        [
            "## gRPC service",
            "",
            stamp(SECTION, MODULES),
            f"Server: {WORKERS} worker processes on loopback.",
            "",
            "| RPC | clients | requests | req/s | p50 s | p99 s |",
            "|---|---|---|---|---|---|",
            *rows,
        ]
    )
    print(table)
    write_section(SECTION, table)


if __name__ == "__main__":
    main()
