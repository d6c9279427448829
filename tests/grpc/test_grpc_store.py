"""IngestDemos, Train and ListModels on a fresh SQLite store; the trained model then orders a
stored part through PlanSequence."""

from __future__ import annotations

import json

import grpc
import pytest
from grpctest import CELLS, part_path, running
from smallplates import PARTS, write_small_plates

from service.grpc.client import field_violations, response
from service.grpc.gen import planner_pb2 as pb

TASKS = 10  # plate-b and plate-h cut to their first holes: the store is tested, not the learner


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=2) as (_, client):  # workers inherit the env
            yield client


def test_ingest_train_list_then_sequence_a_stored_part(client, tmp_path):
    every = len((CELLS / "demos" / "plates.jsonl").read_text().splitlines())
    parts = [p.read_text() for p in write_small_plates(tmp_path, TASKS, demos_each=every)]
    demos = (tmp_path / "demos.jsonl").read_text()
    stored = client.stub.IngestDemos(
        pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=parts), timeout=120
    )
    assert stored.stored == len(demos.splitlines()) > 0 and sorted(stored.parts_added) == sorted(
        PARTS
    )
    again = client.stub.IngestDemos(pb.IngestDemosRequest(demos_jsonl=demos), timeout=120)
    assert again.stored == 0 and again.duplicates == stored.stored

    trained = response(
        client.wait(client.train(pb.TrainRequest(name="plates")).name, 300), pb.TrainResponse
    )
    assert trained.model.ref == "plates@1" and trained.model.train_demos > 0
    assert set(trained.weights) == set(trained.model.features)
    listed = client.stub.ListModels(pb.ListModelsRequest(), timeout=30)
    assert [m.ref for m in listed.models] == ["plates@1"]

    reply = client.plan_sequence(
        pb.PlanSequenceRequest(
            part=pb.PartSource(stored_id="plate-b"),
            model=pb.ModelSource(ref="plates"),
            options=pb.SequencingOptions(top_k=1),
        ),
        timeout=60,
    )
    assert reply.result_code == pb.RESULT_CODE_SUCCESS and len(reply.orders[0].task_ids) == TASKS


def test_a_demo_for_an_unknown_part_names_its_line(client):
    demo = {"part": "plate-zz", "sequence": ["t0"], "demonstrator": "op-1"}
    bad = json.dumps({**demo, "recorded_at": "2026-11-02T10:00:00Z"}) + "\n"
    with pytest.raises(grpc.RpcError) as caught:
        client.stub.IngestDemos(pb.IngestDemosRequest(demos_jsonl=bad), timeout=60)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    [(field, description)] = field_violations(caught.value)
    assert field.startswith("demos_jsonl") and "line 1" in description


def test_an_unknown_stored_model_is_not_found(client):
    request = pb.PlanSequenceRequest(
        part=part_path(CELLS / "parts" / "plates" / "plate-b.yaml"),
        model=pb.ModelSource(ref="nope@3"),
    )
    with pytest.raises(grpc.RpcError) as caught:
        client.plan_sequence(request, timeout=60)
    assert caught.value.code() == grpc.StatusCode.NOT_FOUND
