"""Deadlines, cancellation and the bounded queue: the work stops and the worker is freed."""

from __future__ import annotations

import os
import time

import grpc
import pytest
from grpctest import GOAL, HOME, eventually, long_cell_request, running, ur5

from service.grpc.client import PlannerClient, retry_delay
from service.grpc.gen import planner_pb2 as pb


@pytest.fixture(scope="module")
def one_worker():
    with running(workers=1, queue_size=1) as (server, client):
        yield server, client


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a terminated child stays a zombie until joined; the pool joins it
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


def test_a_short_deadline_is_deadline_exceeded_and_frees_the_worker(one_worker):
    server, client = one_worker
    [pid] = server.pool.stats().pids
    began = time.monotonic()
    with pytest.raises(grpc.RpcError) as caught:
        client.final_plan(long_cell_request(), timeout=1.0)
    assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert eventually(lambda: not _alive(pid), timeout=5)
    reply = client.plan_motion(pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL), timeout=60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS
    stats = server.pool.stats()
    assert stats.running == 0 and stats.admitted == 0 and pid not in stats.pids
    assert time.monotonic() - began < 30


def test_cancelling_plan_cell_midway_stops_its_work(one_worker):
    server, client = one_worker
    [pid] = server.pool.stats().pids
    before = server.pool.stats().terminated
    call = client.plan_cell(long_cell_request(), timeout=120)
    first = next(call)
    assert first.progress.stage == pb.STAGE_SEQUENCING
    assert server.pool.stats().running == 1
    call.cancel()
    assert eventually(lambda: not _alive(pid), timeout=5)
    assert server.pool.stats().terminated == before + 1
    assert eventually(lambda: server.pool.stats().admitted == 0, timeout=5)
    with pytest.raises(grpc.RpcError) as caught:
        next(call)
    assert caught.value.code() == grpc.StatusCode.CANCELLED


def test_a_full_queue_answers_resource_exhausted(one_worker):
    server, client = one_worker
    running_call = client.plan_cell(long_cell_request(), timeout=120)
    next(running_call)  # on the worker
    queued = client.plan_cell(long_cell_request(), timeout=120)
    assert eventually(lambda: server.pool.stats().admitted == 2)
    with (
        PlannerClient(f"127.0.0.1:{server.port}", retries=False) as once,
        pytest.raises(grpc.RpcError) as caught,
    ):
        once.final_plan(long_cell_request(), timeout=30)
    assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert 0.5 <= retry_delay(caught.value) <= 30
    pushback = dict(caught.value.trailing_metadata())["grpc-retry-pushback-ms"]
    assert int(pushback) == round(retry_delay(caught.value) * 1000)
    assert server.pool.stats().rejected >= 1
    running_call.cancel()
    queued.cancel()
    assert eventually(lambda: server.pool.stats().admitted == 0, timeout=10)
    assert client.healthy()
