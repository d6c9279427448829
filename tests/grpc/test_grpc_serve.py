"""``cellseq serve`` as a process: it serves its data folder, logs JSON lines, and drains on
SIGTERM."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpctest import CELLS, GOAL, HOME, inline_cell, small_part

from service.grpc.client import PlannerClient
from service.grpc.gen import planner_pb2 as pb

CELLSEQ = Path(sys.executable).parent / "cellseq"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_healthy(client: PlannerClient, timeout: float = 90.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if client.healthy(timeout=1.0):
                return
        except grpc.RpcError:
            time.sleep(0.2)
    raise AssertionError("server never became healthy")


def test_sigterm_drains_the_request_in_flight_then_exits(tmp_path):
    port = _free_port()
    log = (tmp_path / "serve.log").open("w")
    shutil.copytree(CELLS, tmp_path / "data" / "cells")  # --data-dir: its cells/ is served
    command = [str(CELLSEQ), "serve", "--port", str(port), "--workers", "1"]
    proc = subprocess.Popen([*command, "--data-dir", str(tmp_path / "data")], stderr=log)
    try:
        with PlannerClient(f"127.0.0.1:{port}") as client:
            _wait_healthy(client)
            cell = pb.CellSource(path="ur5-drill-plate.yaml")
            reply = client.plan_motion(
                pb.PlanMotionRequest(cell=cell, start=HOME, goal=GOAL), timeout=60
            )
            assert reply.result_code == pb.RESULT_CODE_SUCCESS
            call = client.plan_cell(
                pb.PlanCellRequest(cell=inline_cell(small_part(3))), timeout=120
            )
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
    finally:
        proc.kill()
    lines = [json.loads(line) for line in (tmp_path / "serve.log").read_text().splitlines()]
    messages = [entry["msg"] for entry in lines]
    assert messages[0] == "serving" and "draining" in messages and messages[-1] == "stopped"
    rpc = [e for e in lines if e["msg"] == "rpc"][-1]
    assert rpc["method"] == "PlanCell" and rpc["code"] == "OK" and rpc["seconds"] > 0
