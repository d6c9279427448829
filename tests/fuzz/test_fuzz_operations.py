"""The google.longrunning.Operations calls, fuzzed: any name, filter, page size, token or
wait time is answered or refused with a documented status (never a crash), quickly."""

from __future__ import annotations

import time

import grpc
import pytest
from google.longrunning import operations_pb2
from hypothesis import given
from hypothesis import strategies as st
from mutations import ODD_TEXT, fuzz_settings

from service.grpc.operations import OperationError, OperationManager
from service.grpc.pool import WorkerPool
from service.store import operations as records
from service.store.db import open_store

DOCUMENTED = {
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.NOT_FOUND,
    grpc.StatusCode.FAILED_PRECONDITION,
}
KNOWN = ["operations/done", "operations/running"]


@pytest.fixture(scope="module")
def manager(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        store = open_store()
        for name in KNOWN:
            records.create(store, name, "Train", "fuzz:1", None, "x")
        records.finish(store, "operations/done", "succeeded", response=b"")
        store.close()
        manager = OperationManager(WorkerPool(1, 0))  # never started: these calls need none
        yield manager
        manager.close()


names = st.one_of(st.sampled_from(KNOWN), st.just(""), ODD_TEXT, st.text(max_size=300))
filters = st.one_of(st.sampled_from(["", "done=true", "done = false", "DONE=TRUE"]), ODD_TEXT)
tokens = st.one_of(st.just(""), st.integers(0, 10**30).map(str), st.just("١٢"), ODD_TEXT)


@pytest.mark.parametrize("call", ["get", "wait", "cancel", "delete", "list"])
@given(
    name=names,
    flt=filters,
    size=st.integers(-(2**31), 2**31 - 1),
    token=tokens,
    timeout=st.one_of(st.none(), st.floats(0, 1e9, allow_nan=False)),
)
@fuzz_settings(short=12, long_share=0.05)
def test_operations_calls_answer_or_refuse(manager, call, name, flt, size, token, timeout):
    began = time.monotonic()
    try:
        if call == "get":
            manager.get(name)
        elif call == "wait":  # the caller leaves at once: Wait must not hold on
            manager.wait(name, timeout, lambda: time.monotonic() - began < 0.2)
        elif call == "cancel":
            manager.cancel(name)
        elif call == "delete":
            manager.delete(name)
        else:
            request = operations_pb2.ListOperationsRequest(
                name="operations", filter=flt, page_size=size, page_token=token
            )
            manager.list(request)
    except OperationError as e:
        assert e.code in DOCUMENTED, f"{e.code}: {e}"
    assert time.monotonic() - began < 5.0
