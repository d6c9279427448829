"""Every Python snippet of docs/api.md runs as written against a real server (its address
swapped for the test server's): the docs' examples are code that works."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from grpctest import running, store_small_plates

from service.grpc.gen import planner_pb2 as pb

API_MD = Path(__file__).resolve().parents[2] / "docs" / "api.md"
SNIPPETS = re.findall(r"```python\n(.*?)```", API_MD.read_text(), re.S)


@pytest.fixture(scope="module")
def address(tmp_path_factory):
    """A server on the shipped cells with the demos of two plates stored and a model
    "plates" trained on them, as the snippets assume (one worker: they call one at a time)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=4) as (server, client):
            # as shipped: with the snippets' preference a fit on the 10-task cuts took
            # longer, not shorter (10 s against 4 s)
            store_small_plates(client, tasks=None)
            client.wait(client.train(pb.TrainRequest(name="plates")).name, timeout=300)
            yield f"127.0.0.1:{server.port}"


def test_the_docs_have_python_snippets() -> None:
    assert len(SNIPPETS) >= 3


@pytest.mark.parametrize("snippet", SNIPPETS, ids=[f"snippet-{k}" for k in range(len(SNIPPETS))])
def test_a_snippet_runs_as_written(snippet: str, address: str) -> None:
    assert "127.0.0.1:50051" in snippet
    exec(compile(snippet.replace("127.0.0.1:50051", address), str(API_MD), "exec"), {})
