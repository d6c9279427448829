"""Work is bounded by a request's size before it starts (docs/api.md, "Limits"): a part over
the task limit, a beam too wide for its part, too many part files in one IngestDemos are
INVALID_ARGUMENT at once, naming the field and the limit."""

from __future__ import annotations

import copy
import time

import grpc
import pytest
import yaml
from grpctest import running, small_part

from sequencing.model import Model
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb
from service.grpc.inputs import MAX_BEAM_WORK, MAX_INGEST_PARTS, MAX_TASKS


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    models = tmp_path_factory.mktemp("models")
    Model.linear(HIDDEN_WEIGHTS).save(models / "plates.model.json")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=2, models=models) as (_, client):
            yield client


def part_of(tasks: int) -> str:
    """plate-a's first task repeated under new ids along a row: a part of ``tasks`` tasks."""
    doc = small_part(1)
    first = doc["tasks"][0]
    x, y, z = first["position"]
    doc["tasks"] = [
        {**copy.deepcopy(first), "id": f"h{k}", "position": [x + 0.001 * k, y, z]}
        for k in range(tasks)
    ]
    return yaml.safe_dump(doc)


def refused(call) -> tuple[str, list[tuple[str, str]], float]:
    began = time.perf_counter()
    with pytest.raises(grpc.RpcError) as caught:
        call()
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    return caught.value.details(), field_violations(caught.value), time.perf_counter() - began


def sequence(part_yaml: str, width: int = 0) -> pb.PlanSequenceRequest:
    return pb.PlanSequenceRequest(
        part=pb.PartSource(yaml=part_yaml),
        model=pb.ModelSource(path="plates.model.json"),
        options=pb.SequencingOptions(beam_width=width),
    )


def test_a_part_over_the_task_limit_is_refused_before_any_work(served) -> None:
    _, violations, took = refused(
        lambda: served.stub.PlanSequence(sequence(part_of(MAX_TASKS + 1)), timeout=30)
    )
    assert violations == [
        ("part.yaml", f"{MAX_TASKS + 1} tasks; this server takes parts of at most {MAX_TASKS}")
    ]
    assert took < 5.0  # a 1000-task part used to hold the worker for the whole deadline
    ask = pb.AskPreferenceRequest(
        part=pb.PartSource(yaml=part_of(MAX_TASKS + 1)),
        model=pb.ModelSource(path="plates.model.json"),
    )
    _, violations, _ = refused(lambda: served.stub.AskPreference(ask, timeout=30))
    assert [f for f, _ in violations] == ["part.yaml"]


def test_a_part_at_the_limit_is_sequenced(served) -> None:
    reply = served.stub.PlanSequence(sequence(part_of(MAX_TASKS)), timeout=60)
    assert (
        reply.result_code == pb.RESULT_CODE_SUCCESS and len(reply.orders[0].task_ids) == MAX_TASKS
    )


def test_a_beam_too_wide_for_its_part_is_refused_with_the_widest_allowed(served) -> None:
    tasks = 100
    most = MAX_BEAM_WORK // tasks
    _, violations, _ = refused(
        lambda: served.stub.PlanSequence(sequence(part_of(tasks), most + 1), timeout=30)
    )
    assert violations == [
        ("options.beam_width", f"{most + 1} over {tasks} tasks; at most {most} for this part")
    ]
    reply = served.stub.PlanSequence(sequence(part_of(tasks), most), timeout=60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS


def test_too_many_part_files_in_one_ingest_are_refused(served) -> None:
    part = yaml.safe_dump(small_part(3))
    request = pb.IngestDemosRequest(
        demos_jsonl='{"part": "plate-a-cut"}\n',
        part_yamls=[part] * (MAX_INGEST_PARTS + 1),
        dry_run=True,
    )
    _, violations, took = refused(lambda: served.stub.IngestDemos(request, timeout=30))
    assert violations == [
        ("part_yamls", f"{MAX_INGEST_PARTS + 1} part files; at most {MAX_INGEST_PARTS}")
    ]
    assert took < 5.0
