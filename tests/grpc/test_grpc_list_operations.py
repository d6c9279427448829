"""ListOperations shows what each operation is, not its result: finished plans are megabytes
each, and a page of them must stay inside a client's receive limit (docs/api.md)."""

from __future__ import annotations

import pytest
from google.rpc import status_pb2
from grpctest import running

from service.grpc.client import metadata, response
from service.grpc.gen import planner_pb2 as pb
from service.grpc.operations import MAX_PAGE_BYTES
from service.store import operations as records
from service.store.db import open_store

PLANS = 12  # finished StartPlanCell operations, each with a 3 MB response
PLAN_BYTES = 3 << 20
FAILURES = 12  # failed ones whose errors are 200 kB each: listed, but not all on one page
ERROR_BYTES = 200_000


@pytest.fixture(scope="module")
def listed(tmp_path_factory):
    db = tmp_path_factory.mktemp("store") / "cellseq.db"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(db))
        store = open_store(str(db))
        plan = pb.CellPlan(cell="big", message="x" * PLAN_BYTES).SerializeToString()
        for k in range(PLANS):
            name = f"operations/plan-{k:02d}"
            records.create(store, name, "PlanCell", "test", None, f"hash-{k}")
            records.finish(store, name, "succeeded", response=plan)
        error = status_pb2.Status(code=13, message="e" * ERROR_BYTES).SerializeToString()
        for k in range(FAILURES):
            name = f"operations/failed-{k:02d}"
            records.create(store, name, "PlanCell", "test", None, f"failed-{k}")
            records.finish(store, name, "failed", error=error)
        with running(workers=1, queue_size=2) as (_, client):
            yield client


def test_pages_list_every_operation_once_without_responses_under_the_size(listed) -> None:
    seen, pages, token = [], 0, ""
    while True:
        page = listed.list_operations(page_token=token)
        pages += 1
        assert page.ByteSize() < MAX_PAGE_BYTES and page.operations
        seen += [op.name for op in page.operations]
        for op in page.operations:
            if metadata(op).state == pb.OPERATION_STATE_SUCCEEDED:
                assert op.WhichOneof("result") is None  # the response is for Get and Wait
            else:
                assert len(op.error.message) == ERROR_BYTES
        token = page.next_page_token
        if not token:
            break
    assert sorted(seen) == sorted(set(seen)) and len(seen) == PLANS + FAILURES
    assert pages >= 3  # 12 errors of 200 kB do not fit one 1 MiB page


def test_get_returns_the_response_the_listing_leaves_out(listed) -> None:
    op = listed.operation("operations/plan-00")
    assert op.ByteSize() > PLAN_BYTES and len(response(op, pb.CellPlan).message) == PLAN_BYTES
