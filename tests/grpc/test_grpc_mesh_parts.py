"""Parts whose geometry is a mesh: sent inline, they name a mesh in the operator's parts
folder (--parts-dir) or one sent with them, are stored by IngestDemos (the mesh with them)
and planned by PlanCell."""

from __future__ import annotations

import json

import grpc
import pytest
from grpctest import CELLS, running
from sqlalchemy import select

from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb
from service.store.db import open_store
from service.store.tables import MeshRow, PartRow

MOLDS = CELLS / "parts" / "molds"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=2, parts=MOLDS) as (_, client):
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
        cell=pb.CellSource(path="panda-layup-mold.yaml"),
        part=pb.PartSource(stored_id="mold-b"),
        world=pb.WORLD_MODEL_CAD,
    )
    plan = client.final_plan(request, timeout=300)
    assert plan.part == "mold-b" and len(plan.order) == 12
    # as `cellseq plan --part mold-b.yaml` answers: the stored mesh is what the roller meets
    assert plan.result_code == pb.RESULT_CODE_NO_IK_SOLUTION
    assert plan.message == "task r02: unreachable (tool:roller[1] <-> part:mold-b)"


@pytest.fixture(scope="module")
def uploading(tmp_path_factory):
    """A server without a parts folder: meshes come with the request, or not at all."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("upload-store") / "cellseq.db"))
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
        with running(workers=1, queue_size=2, parts=None) as (_, client):
            yield client


def _mold_b(meshes: list[pb.MeshFile]) -> pb.IngestDemosRequest:
    lines = (CELLS / "demos" / "molds.jsonl").read_text().splitlines()
    demos = "\n".join(x for x in lines if json.loads(x)["part"] == "mold-b") + "\n"
    part = (MOLDS / "mold-b.yaml").read_text()
    return pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=[part], meshes=meshes)


def _refused(client, request) -> list[tuple[str, str]]:
    with pytest.raises(grpc.RpcError) as caught:
        client.stub.IngestDemos(request, timeout=120)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    found = field_violations(caught.value)
    assert not any("/tmp" in d or "/root" in d for _, d in found), found  # no server paths
    return found


STL = (MOLDS / "mold-b.stl").read_bytes()


@pytest.mark.parametrize(
    ("mesh", "field", "words"),
    [
        (pb.MeshFile(name="mold-b.stl", data=b"solid nothing\nendsolid"), "meshes[0].data", "mesh"),
        (pb.MeshFile(name="../mold-b.stl", data=STL), "meshes[0].name", "without folders"),
        (pb.MeshFile(name="mold-b.step", data=STL), "meshes[0].name", "unsupported mesh type"),
        (pb.MeshFile(name="mold-b.stl", data=bytes(6 << 20) + b"x"), "meshes[0].data", "larger"),
        (pb.MeshFile(name="mold-b.stl", data=STL), "meshes[1].name", "no part"),
    ],
)
def test_a_bad_upload_is_refused_naming_the_mesh(uploading, mesh, field, words):
    sent = [mesh] if field.startswith("meshes[0]") else [mesh, pb.MeshFile(name="x.stl", data=STL)]
    [(got, description)] = _refused(uploading, _mold_b(sent))
    assert got == field and words in description


def test_a_part_whose_mesh_was_not_sent_names_its_file(uploading):
    found = _refused(uploading, _mold_b([]))
    missing = "the server serves no parts folder to name files from"
    assert ("part_yamls[0].geometry.file", missing) in [
        (f, d.split(": ", 1)[-1] if d.startswith("line") else d) for f, d in found
    ]


def test_a_mold_uploaded_with_its_mesh_is_stored_and_planned_from_the_store(uploading):
    stored = uploading.stub.IngestDemos(
        _mold_b([pb.MeshFile(name="mold-b.stl", data=STL)]), timeout=120
    )
    assert stored.parts_added == ["mold-b"] and stored.stored > 0
    store = open_store()
    try:
        with store.read() as conn:
            [geometry] = conn.execute(select(PartRow.definition)).scalars().all()
            [data] = conn.execute(select(MeshRow.data)).scalars().all()
    finally:
        store.close()
    assert geometry["geometry"]["file"].startswith("stored-mesh:") and data == STL
    request = pb.PlanCellRequest(
        cell=pb.CellSource(path="panda-layup-mold.yaml"),
        part=pb.PartSource(stored_id="mold-b"),
        world=pb.WORLD_MODEL_CAD,
    )
    plan = uploading.final_plan(request, timeout=300)
    # as from the operator's parts folder above: the stored mesh is what the roller meets
    assert plan.result_code == pb.RESULT_CODE_NO_IK_SOLUTION
    assert plan.message == "task r02: unreachable (tool:roller[1] <-> part:mold-b)"
