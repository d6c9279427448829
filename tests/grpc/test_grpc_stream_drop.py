"""A PlanCell stream gRPC drops at a yield after the caller's deadline is logged as the
caller saw it (DEADLINE_EXCEEDED), not OK: the race commit 603a783 fixed, forced.

A real job's message seldom comes at the instant the deadline passes: the pool checks the
deadline between messages and ends the call itself (`Abandoned`). Here the real pool runs a
real job, but each of its messages is held until gRPC has ended the call past its deadline,
and only then handed to the servicer: the servicer yields it into a dead call, gRPC stops
iterating, and the generator gets GeneratorExit at that yield, every run."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator

import grpc
import pytest
from grpctest import eventually, inline_cell, running, small_part

from service.grpc.gen import planner_pb2 as pb
from service.grpc.pool import WorkerPool

WAIT = 30.0  # seconds the held message waits for gRPC to end the call, at most
DEADLINE = 0.5  # the caller's, in seconds


class HeldPool(WorkerPool):
    """The real pool, its job run without the caller's deadline, each message held until
    the caller is gone (`run`); records whether gRPC dropped the stream at that yield."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.dropped = threading.Event()  # GeneratorExit at a yield once the caller was gone
        self.held_past_deadline = False

    def run(
        self,
        job: str,
        request: bytes,
        deadline: float | None,
        is_active: Callable[[], bool],
        attempt: int = 0,
    ) -> Iterator[bytes]:
        for data in super().run(job, request, None, lambda: True, attempt):
            end = time.monotonic() + WAIT
            while is_active() and time.monotonic() < end:
                time.sleep(0.01)
            gone = not is_active()
            self.held_past_deadline = gone and deadline is not None and time.monotonic() > deadline
            try:
                yield data
            except GeneratorExit:
                if gone:
                    self.dropped.set()
                raise


def test_a_stream_dropped_at_a_yield_after_the_deadline_is_logged_as_a_deadline(
    monkeypatch, caplog
):
    monkeypatch.setattr("service.grpc.server.WorkerPool", HeldPool)
    request = pb.PlanCellRequest(cell=inline_cell(small_part(3)), world=pb.WORLD_MODEL_CAD)
    with running(workers=1, queue_size=1) as (server, client):
        assert isinstance(server.pool, HeldPool)
        with caplog.at_level(logging.INFO, logger="cellseq.grpc"):
            with pytest.raises(grpc.RpcError) as caught:
                client.final_plan(request, timeout=DEADLINE)
            assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
            assert server.pool.dropped.wait(WAIT), "gRPC never dropped the stream at the yield"
            assert server.pool.held_past_deadline
            assert eventually(lambda: any(r.getMessage() == "rpc" for r in caplog.records))
    [record] = [r for r in caplog.records if r.getMessage() == "rpc"]
    assert record.fields["method"] == "PlanCell"
    assert record.fields["code"] == "DEADLINE_EXCEEDED", record.fields
    assert record.fields["detail"] == "deadline exceeded"
