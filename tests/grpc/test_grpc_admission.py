"""Admission that serves its clients: first come first served, a refusal that says when to
retry and a client that does (also a call a draining server dropped), and replacement workers
that are ready before they work."""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import grpc
import pytest
from grpctest import (
    GOAL,
    HOME,
    eventually,
    inline_cell,
    long_cell_request,
    running,
    small_part,
    ur5,
)

from service.grpc.client import PlannerClient
from service.grpc.gen import planner_pb2 as pb
from service.grpc.pool import RETRY_BOUNDS, PoolFull, WorkerPool

FLOOD_SECONDS = 3.0


def _motion() -> pb.PlanMotionRequest:
    return pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL)


def test_waiting_requests_are_served_in_the_order_they_came():
    with running(workers=1, queue_size=4) as (server, client):
        busy = client.plan_cell(long_cell_request(), timeout=120)
        next(busy)  # the worker is taken
        finished: list[int] = []

        def call(k: int) -> None:
            client.plan_motion(_motion(), timeout=120)
            finished.append(k)

        threads = []
        for k in range(3):
            threads.append(threading.Thread(target=call, args=(k,)))
            threads[-1].start()
            assert eventually(lambda k=k: server.pool.stats().admitted == k + 2)
        busy.cancel()
        for t in threads:
            t.join(120)
        assert finished == [0, 1, 2]


def test_a_refused_request_is_retried_by_the_client_until_served():
    """The refusal says when the busy worker should be free (from the time the same job
    took before: without it the client would give up after 2 s of 0.5 s retries, on a
    loaded machine before the job ends) and the client comes back then."""
    request = pb.PlanCellRequest(cell=inline_cell(small_part(3)), world=pb.WORLD_MODEL_CAD)
    with running(workers=1, queue_size=0) as (server, client):
        list(client.plan_cell(request, timeout=120))  # the pool learns how long it takes
        busy = client.plan_cell(request, timeout=120)
        next(busy)
        reply = client.plan_motion(_motion(), timeout=120)  # refused first, then served
        assert reply.result_code == pb.RESULT_CODE_SUCCESS
        assert server.pool.stats().rejected >= 1
        with PlannerClient(f"127.0.0.1:{server.port}", retries=False) as once:
            assert once.plan_motion(_motion(), timeout=60).result_code == pb.RESULT_CODE_SUCCESS


def test_a_request_refused_while_no_admitted_job_has_a_worker_yet_gets_a_delay():
    """Every place taken by jobs still waiting (none running): the refusal says when to come
    back (it was a TypeError, UNKNOWN to the client)."""
    pool = WorkerPool(1, 1)  # not started: admission needs no worker
    pool.reserve("PlanMotion")
    pool.reserve("PlanMotion")
    with pytest.raises(PoolFull) as refused:
        pool.reserve("PlanMotion")
    assert RETRY_BOUNDS[0] <= refused.value.retry_after <= RETRY_BOUNDS[1]


def test_a_flood_of_calls_then_a_drain_gets_answers_and_refusals_only():
    """Six clients without retries call one worker as fast as they can, a new connection a
    call (as nginx's), and the server then drains: each call is answered, refused with a
    delay, refused by a closed port, or dropped unstarted by the drain; never UNKNOWN. (How
    many are refused depends on the machine's load; the refusal with no job running, which
    raised, has its own test above.)"""
    answers: list[str] = []  # list.append is atomic: no lock between the clients
    stop = threading.Event()
    with running(workers=1, queue_size=2) as (server, _):

        def flood() -> None:
            while not stop.is_set():
                with PlannerClient(f"127.0.0.1:{server.port}", retries=False) as client:
                    try:
                        client.stub.ListModels(pb.ListModelsRequest(), timeout=10)
                        answers.append("OK")
                    except grpc.RpcError as e:
                        answers.append(e.code().name)

        clients = [threading.Thread(target=flood) for _ in range(6)]
        for t in clients:
            t.start()
        time.sleep(FLOOD_SECONDS)
        server.stop(grace=2.0)
    stop.set()
    for t in clients:
        t.join(30)
    codes = collections.Counter(answers)
    assert codes["OK"] > 0, codes
    assert set(codes) <= {"OK", "RESOURCE_EXHAUSTED", "UNAVAILABLE", "CANCELLED"}, codes


def test_a_call_ended_cancelled_before_any_answer_is_sent_again():
    """A server shutting down ends the calls it received but had not started with CANCELLED
    (grpc/grpc#41785; the scaled deployment test met it behind nginx), which a test cannot
    time: here a real gRPC server ends the first attempt CANCELLED itself, before any
    answer, which the client's retry policy treats the same way."""
    attempts: list[str] = []

    def list_models(request: bytes, context: grpc.ServicerContext) -> bytes:
        attempts.append(dict(context.invocation_metadata()).get("grpc-previous-rpc-attempts"))
        if len(attempts) == 1:
            context.abort(grpc.StatusCode.CANCELLED, "CANCELLED")
        return pb.ListModelsResponse().SerializeToString()

    with _list_models_server(list_models) as port:
        with PlannerClient(f"127.0.0.1:{port}") as client:
            client.stub.ListModels(pb.ListModelsRequest(), timeout=30)
        assert attempts == [None, "1"]
        attempts.clear()
        with (
            PlannerClient(f"127.0.0.1:{port}", retries=False) as once,
            pytest.raises(grpc.RpcError) as caught,
        ):
            once.stub.ListModels(pb.ListModelsRequest(), timeout=30)
        assert caught.value.code() == grpc.StatusCode.CANCELLED


def test_a_call_the_client_cancels_is_not_sent_again():
    """Retrying CANCELLED is for the server's: a cancel of the client's own ends the call."""
    attempts: list[int] = []
    release = threading.Event()

    def list_models(request: bytes, context: grpc.ServicerContext) -> bytes:
        attempts.append(1)
        release.wait(10)
        return pb.ListModelsResponse().SerializeToString()

    with _list_models_server(list_models) as port:
        with PlannerClient(f"127.0.0.1:{port}") as client:
            call = client.stub.ListModels.future(pb.ListModelsRequest(), timeout=30)
            assert eventually(lambda: attempts == [1])
            call.cancel()
            release.set()
            with pytest.raises(grpc.FutureCancelledError):
                call.result()
            time.sleep(1.0)  # the retry policy's first backoff is 0.5 s at most
        assert attempts == [1]


@contextmanager
def _list_models_server(list_models) -> Iterator[int]:
    """A real gRPC server whose PlannerService has ListModels alone, answered by
    ``list_models``; its port."""
    methods = {"ListModels": grpc.unary_unary_rpc_method_handler(list_models)}
    handler = grpc.method_handlers_generic_handler("cellseq.v1.PlannerService", methods)
    server = grpc.server(ThreadPoolExecutor(max_workers=4), handlers=[handler])
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        yield port
    finally:
        server.stop(0)


def test_a_replaced_worker_takes_work_only_when_ready():
    with running(workers=2, queue_size=2) as (server, client):
        with pytest.raises(grpc.RpcError) as caught:
            client.final_plan(long_cell_request(), timeout=0.5)
        assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
        assert eventually(lambda: server.pool.stats().terminated == 1)
        began = time.monotonic()
        client.plan_motion(_motion(), timeout=60)  # the other, warm worker serves it
        assert time.monotonic() - began < 3.0
        assert eventually(lambda: server.pool.stats().idle == 2, timeout=60)
