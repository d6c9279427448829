"""``cellseq serve`` as a process: it uses the store named and its start-up log says which
(issue 29, item 8, its password hidden), it serves its data folder, logs JSON lines, and
drains on SIGTERM. One process for the module: each start imports the planning stack."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpctest import CELLS, GOAL, HOME, inline_cell, small_part

from service.grpc.client import PlannerClient
from service.grpc.gen import planner_pb2 as pb

CELLSEQ = Path(sys.executable).parent / "cellseq"
START_SECONDS = 180.0  # for the planning stack's imports on a loaded machine


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _first_line(path: Path, proc: subprocess.Popen) -> dict:
    """The server's first log line, "serving", which it writes once it listens (its
    workers ready): read as it comes, not found by health checks that a client's reconnect
    backoff would space out."""
    end = time.monotonic() + START_SECONDS
    while time.monotonic() < end and proc.poll() is None:
        text = path.read_text()
        if "\n" in text:
            return json.loads(text.splitlines()[0])
        time.sleep(0.05)
    raise AssertionError(f"no log line; exit {proc.poll()}: {path.read_text()}")


class Served:
    """The ``cellseq serve`` process, its port, log and store file."""

    def __init__(self, folder: Path):
        self.port, self.log, self.db = _free_port(), folder / "serve.log", folder / "served.db"
        shutil.copytree(CELLS, folder / "data" / "cells")  # --data-dir: its cells/ is served
        command = [str(CELLSEQ), "serve", "--port", str(self.port), "--workers", "1"]
        command += ["--data-dir", str(folder / "data"), "--db", str(self.db)]
        with self.log.open("w") as sink:
            self.proc = subprocess.Popen(command, stderr=sink)
        self.first: dict = {}


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[Served]:
    server = Served(tmp_path_factory.mktemp("serve"))
    try:
        server.first = _first_line(server.log, server.proc)
        yield server
    finally:
        server.proc.kill()
        server.proc.wait(30)


def test_serve_uses_the_store_given_and_logs_it(served: Served) -> None:
    first = served.first
    assert first["msg"] == "serving" and first["store"] == f"sqlite:///{served.db}", first


def test_sigterm_drains_the_request_in_flight_then_exits(served: Served):
    proc = served.proc
    with PlannerClient(f"127.0.0.1:{served.port}") as client:
        assert client.healthy(timeout=10.0)
        cell = pb.CellSource(path="ur5-drill-plate.yaml")
        reply = client.plan_motion(pb.PlanMotionRequest(cell=cell, start=HOME, goal=GOAL), 60)
        assert reply.result_code == pb.RESULT_CODE_SUCCESS
        call = client.plan_cell(pb.PlanCellRequest(cell=inline_cell(small_part(3))), timeout=120)
        assert next(call).progress.stage == pb.STAGE_SEQUENCING
        watch = health_pb2_grpc.HealthStub(client.channel).Watch(
            health_pb2.HealthCheckRequest(service="cellseq.v1.PlannerService"), timeout=60
        )
        assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
        proc.send_signal(signal.SIGTERM)
        assert next(watch).status == health_pb2.HealthCheckResponse.NOT_SERVING
        *_, last = call  # the plan in flight still arrives
        assert last.plan.result_code == pb.RESULT_CODE_SUCCESS
    assert proc.wait(timeout=60) == 0
    lines = [json.loads(line) for line in served.log.read_text().splitlines()]
    messages = [entry["msg"] for entry in lines]
    assert messages[0] == "serving" and "draining" in messages and messages[-1] == "stopped"
    rpc = [e for e in lines if e["msg"] == "rpc"][-1]
    assert rpc["method"] == "PlanCell" and rpc["code"] == "OK" and rpc["seconds"] > 0
