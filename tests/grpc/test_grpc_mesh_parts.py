"""Parts whose geometry is a mesh: sent inline, they name a mesh in the operator's parts
folder ($CELLSEQ_PARTS_DIR), are stored by IngestDemos and planned by PlanCell."""

from __future__ import annotations

import json

import pytest
from grpctest import CELLS, running

from service.grpc.gen import planner_pb2 as pb

MOLDS = CELLS / "parts" / "molds"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        mp.setenv("CELLSEQ_PARTS_DIR", str(MOLDS))
        with running(workers=1, queue_size=2) as (_, client):
            yield client


def test_a_mold_is_ingested_with_its_mesh_and_planned_from_the_store(client):
    lines = (CELLS / "demos" / "molds.jsonl").read_text().splitlines()
    demos = "\n".join(x for x in lines if json.loads(x)["part"] == "mold-b") + "\n"
    stored = client.stub.IngestDemos(
        pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=[(MOLDS / "mold-b.yaml").read_text()]),
        timeout=120,
    )
    assert stored.parts_added == ["mold-b"] and stored.stored > 0
    request = pb.PlanCellRequest(
        cell=pb.CellSource(path=str(CELLS / "panda-layup-mold.yaml")),
        part=pb.PartSource(stored_id="mold-b"),
        world=pb.WORLD_MODEL_CAD,
    )
    plan = client.final_plan(request, timeout=300)
    assert plan.part == "mold-b" and len(plan.order) == 12
    # as `cellseq plan --part mold-b.yaml` answers: the stored mesh is what the roller meets
    assert plan.result_code == pb.RESULT_CODE_NO_IK_SOLUTION
    assert plan.message == "task r02: unreachable (tool:roller[1] <-> part:mold-b)"
