"""A store the server cannot use (a database that refuses connections, a file that is not
a database) makes every call that needs it UNAVAILABLE, naming the store and not its URL,
never INTERNAL or UNKNOWN; calls that do not need it are served. A PostgreSQL database that
drops its connections and refuses new ones for a while is UNAVAILABLE meanwhile and used
again after, with no restart of the server."""

from __future__ import annotations

import os

import grpc
import pytest
from google.longrunning import operations_pb2
from grpctest import CELLS, GOAL, HOME, running, ur5

from service.grpc.client import PlannerClient
from service.grpc.gen import planner_pb2 as pb

PLATE_B = (CELLS / "parts" / "plates" / "plate-b.yaml").read_text()


@pytest.fixture(scope="module")
def broken(unusable_store):
    url = unusable_store
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", url)
        with (
            running(workers=1, queue_size=2) as (server, _),
            PlannerClient(f"127.0.0.1:{server.port}", retries=False) as client,
        ):
            yield client, url


def _calls(client: PlannerClient | None) -> dict:
    stored_part = pb.PartSource(stored_id="plate-b")
    linear = pb.ModelSource(ref="plates")
    order = pb.TaskOrder(task_ids=["a", "b"])
    return {
        "ListModels": lambda: client.stub.ListModels(pb.ListModelsRequest(), timeout=30),
        "IngestDemos": lambda: client.stub.IngestDemos(
            pb.IngestDemosRequest(
                demos_jsonl='{"part": "plate-b", "order": ["h00"]}\n', part_yamls=[PLATE_B]
            ),
            timeout=30,
        ),
        "Train": lambda: client.train(pb.TrainRequest(name="plates")),
        "GetOperation": lambda: client.operation("operations/0123"),
        "ListOperations": lambda: client.operations.ListOperations(
            operations_pb2.ListOperationsRequest(), timeout=30
        ),
        "PlanSequence, stored part": lambda: client.plan_sequence(
            pb.PlanSequenceRequest(part=stored_part), timeout=30
        ),
        "PlanSequence, stored model": lambda: client.plan_sequence(
            pb.PlanSequenceRequest(part=pb.PartSource(yaml=PLATE_B), model=linear),
            timeout=30,
        ),
        "ProposeOrders": lambda: client.stub.ProposeOrders(
            pb.ProposeOrdersRequest(part=stored_part), timeout=30
        ),
        "SubmitPreference": lambda: client.stub.SubmitPreference(
            pb.SubmitPreferenceRequest(
                part_id="plate-b", orders=[order, pb.TaskOrder(task_ids=["b", "a"])], ranking=[0]
            ),
            timeout=30,
        ),
    }


@pytest.mark.parametrize("call", list(_calls(None)))  # names only: no call is made here
def test_a_call_that_needs_the_store_is_unavailable(broken, call):
    client, url = broken
    with pytest.raises(grpc.RpcError) as caught:
        _calls(client)[call]()
    error = caught.value
    assert error.code() == grpc.StatusCode.UNAVAILABLE, (error.code(), error.details())
    assert "store" in error.details() and url not in error.details()
    assert "secret" not in error.details()


def test_a_call_without_the_store_is_served(broken):
    client, _ = broken
    reply = client.plan_motion(pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL), 60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS


def test_a_database_that_goes_away_and_comes_back_is_used_again(postgres_server, monkeypatch):
    import psycopg

    name = f"gone_{os.getpid()}"  # the session's server may serve other tests' databases
    with psycopg.connect(postgres_server, autocommit=True) as admin:
        admin.execute(f"CREATE DATABASE {name}")
        monkeypatch.setenv("CELLSEQ_DB", postgres_server.rsplit("/", 1)[0] + f"/{name}")
        try:
            with (
                running(workers=1, queue_size=2) as (server, _),
                PlannerClient(f"127.0.0.1:{server.port}", retries=False) as client,
            ):
                calls = _calls(client)
                store_calls = ("ListModels", "ListOperations")  # a job's store, the server's
                for call in store_calls:
                    calls[call]()
                admin.execute(f"ALTER DATABASE {name} ALLOW_CONNECTIONS false")
                # each backend waited for (up to 5 s): gone before the calls below
                admin.execute(
                    "SELECT pg_terminate_backend(pid, 5000) FROM pg_stat_activity"
                    " WHERE datname = %s",
                    (name,),
                )
                for call in store_calls:
                    with pytest.raises(grpc.RpcError) as caught:
                        calls[call]()
                    assert caught.value.code() == grpc.StatusCode.UNAVAILABLE, call
                admin.execute(f"ALTER DATABASE {name} ALLOW_CONNECTIONS true")
                for call in store_calls:
                    calls[call]()
        finally:
            admin.execute(f"ALTER DATABASE {name} ALLOW_CONNECTIONS true")
            admin.execute(f"DROP DATABASE {name} WITH (FORCE)")
