"""Each cause of INTERNAL that issue 13 found, now its own status with field violations; a
stored part plans; long errors fit the trailers; deadlines are logged as deadlines."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import grpc
import pytest
import yaml
from google.protobuf import descriptor_pool
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc
from grpctest import (
    CELLS,
    GOAL,
    HOME,
    PLATE_A,
    UR5_CELL,
    eventually,
    long_cell_request,
    part_path,
    running,
    small_part,
    ur5,
)

from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """The server's folders: a copy of the shipped cells that tests add files to, and a
    models folder."""
    data = tmp_path_factory.mktemp("data")
    shutil.copytree(CELLS, data / "cells")
    (data / "models").mkdir()
    return {"cells": data / "cells", "parts": data / "cells" / "parts", "models": data / "models"}


@pytest.fixture(scope="module")
def client(tmp_path_factory, folders):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=4, **folders) as (_, client):
            yield client


def _refused(call, code=grpc.StatusCode.INVALID_ARGUMENT) -> dict[str, str]:
    with pytest.raises(grpc.RpcError) as caught:
        call()
    assert caught.value.code() == code, caught.value.details()
    return dict(field_violations(caught.value))


def _cell_doc() -> dict:
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**small_part(2), "pose": doc["part"]["pose"]}
    return doc


def _plan_cell(client, cell: pb.CellSource, **fields):
    request = pb.PlanCellRequest(cell=cell, world=fields.pop("world", pb.WORLD_MODEL_CAD), **fields)
    return lambda: client.final_plan(request, timeout=60)


def _inline(doc: dict) -> pb.CellSource:
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def test_a_model_path_that_is_no_model_file_is_invalid(client, folders):
    (folders["models"] / "model.json").write_text('{"format": "something else"}')
    request = pb.PlanSequenceRequest(part=part_path(), model=pb.ModelSource(path="model.json"))
    fields = _refused(lambda: client.plan_sequence(request, timeout=30))
    assert "not a usable model file" in fields["model.path"]


def test_a_tiny_velocity_scaling_is_invalid(client):
    options = pb.PlanningOptions(velocity_scaling=1e-300)
    request = pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL, options=options)
    assert "options.velocity_scaling" in _refused(lambda: client.plan_motion(request, timeout=30))


def test_a_home_of_the_wrong_length_in_an_inline_cell_names_robot_home(client):
    doc = _cell_doc()
    doc["robot"]["home"] = [0.0, -1.9, 1.9]
    fields = _refused(_plan_cell(client, _inline(doc)))
    assert "expected 6 joint values" in fields["cell.robot.home"]


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["unknown_space"].update(voxel_size=1e-6), "unknown_space.voxel_size"),
        (lambda d: d["unknown_space"].update(voxel_size=1e308), "unknown_space.voxel_size"),
        (lambda d: d["sensors"][0].update(range=[0.2, 1e300]), "sensors[0].range"),
        (lambda d: d["robot"].update(home=[float("nan")] * 6), "robot.home[0]"),
    ],
)
def test_numbers_past_their_physical_bounds_in_an_inline_cell(client, edit, field):
    doc = _cell_doc()
    edit(doc)
    fields = _refused(_plan_cell(client, _inline(doc), world=pb.WORLD_MODEL_OBSERVED))
    assert f"cell.yaml.{field}" in fields, fields


def test_an_unsupported_mesh_type_names_the_geometry_file(client):
    part = small_part(2)
    part["geometry"] = {"type": "mesh", "file": "part.step"}
    request = pb.PlanCellRequest(cell=ur5(), part=pb.PartSource(yaml=yaml.safe_dump(part)))
    fields = _refused(lambda: client.final_plan(request, timeout=60))
    assert "unsupported mesh type" in fields["part.yaml.geometry.file"]


def test_a_urdf_that_is_no_urdf_names_robot_urdf_without_server_paths(client, folders):
    doc = _cell_doc()
    doc["robot"] = {"urdf": "robot.urdf", "home": [0.0] * 6}
    folder = folders["cells"] / "no-urdf"
    folder.mkdir()
    (folder / "robot.urdf").write_text("<html>not a robot</html>")
    text = yaml.safe_dump(doc)
    (folder / "cell.yaml").write_text(text)
    line = 1 + text.splitlines().index("  urdf: robot.urdf")
    request = pb.PlanMotionRequest(
        cell=pb.CellSource(path="no-urdf/cell.yaml"), start=HOME, goal=GOAL
    )
    fields = _refused(lambda: client.plan_motion(request, timeout=30))
    assert fields["cell.robot.urdf"] == f"line {line}: robot.urdf is not a usable URDF model"


def test_deeply_nested_json_in_a_plan_or_demos_is_invalid(client):
    deep = "[" * 50_000 + "]" * 50_000
    request = pb.ValidateRequest(cell=ur5(), plan_json=deep)
    assert "nested deeper" in _refused(lambda: client.validate(request, timeout=30))["plan_json"]
    ingest = pb.IngestDemosRequest(demos_jsonl='{"part": ' + deep + "}\n", dry_run=True)
    fields = _refused(lambda: client.stub.IngestDemos(ingest, timeout=30))
    assert "nested deeper" in fields["demos_jsonl"]


def test_a_recorded_at_that_overflows_is_invalid(client):
    line = json.loads((CELLS / "demos" / "plates.jsonl").read_text().splitlines()[0])
    line["recorded_at"] = "0001-01-01T00:00:00+05:00"
    parts = [(CELLS / "parts" / "plates" / f"{line['part']}.yaml").read_text()]
    request = pb.IngestDemosRequest(demos_jsonl=json.dumps(line), part_yamls=parts, dry_run=True)
    fields = _refused(lambda: client.stub.IngestDemos(request, timeout=30))
    assert "years 1 to 9999" in fields["demos_jsonl.recorded_at"]


def test_enum_values_the_api_does_not_have_are_invalid(client):
    fields = _refused(_plan_cell(client, ur5(), world=99))
    assert "unknown value 99" in fields["world"]
    fields = _refused(_plan_cell(client, ur5(), unknown_space=7))
    assert "unknown value 7" in fields["unknown_space"]


def test_a_huge_beam_is_invalid(client):
    request = pb.PlanSequenceRequest(
        part=part_path(),
        model=pb.ModelSource(ref="x"),
        options=pb.SequencingOptions(beam_width=10**9),
    )
    assert "options.beam_width" in _refused(lambda: client.plan_sequence(request, timeout=30))


def test_a_very_long_error_fits_the_trailers_and_counts_the_rest(client):
    doc = _cell_doc()
    doc["part"]["tasks"] = [
        {"id": f"t{k}", "kind": "x" * 40, "tool": "t", "position": [0, 0, 0], "normal": [0, 0, 0]}
        for k in range(3000)
    ]
    with pytest.raises(grpc.RpcError) as caught:
        _plan_cell(client, _inline(doc))()
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert len(caught.value.details()) <= 500
    violations = field_violations(caught.value)
    assert violations[0][0].startswith("cell.yaml.part.tasks[0]")
    assert violations[-1][1].endswith("more problems not listed")


def test_plan_cell_with_a_stored_part_plans_it(client):
    part = small_part(2)
    line = {
        "part": part["id"],
        "sequence": [t["id"] for t in part["tasks"]],
        "demonstrator": "test",
        "recorded_at": "2026-12-16T10:00:00Z",
    }
    client.stub.IngestDemos(
        pb.IngestDemosRequest(demos_jsonl=json.dumps(line), part_yamls=[yaml.safe_dump(part)]),
        timeout=60,
    )
    request = pb.PlanCellRequest(cell=ur5(), part=pb.PartSource(stored_id=part["id"]))
    plan = client.final_plan(request, timeout=120)
    assert plan.result_code == pb.RESULT_CODE_SUCCESS and plan.part == part["id"]
    _refused(
        lambda: client.final_plan(
            pb.PlanCellRequest(cell=ur5(), part=pb.PartSource(stored_id="nope")), timeout=60
        ),
        grpc.StatusCode.NOT_FOUND,
    )


def test_bytes_that_are_no_request_message_are_invalid_not_internal(client):
    raw = client.channel.unary_unary("/cellseq.v1.PlannerService/PlanMotion")
    fields = _refused(lambda: raw(b"\x0a\x05abc", timeout=10))  # a field cut short
    assert fields == {"request": "not a valid cellseq.v1.PlanMotionRequest message"}


def test_bytes_that_are_no_message_are_invalid_for_every_method_the_server_hosts(client):
    """grpcio's own health and reflection servicers answered INTERNAL ("Exception
    deserializing request!"); every method the server lists through reflection is tried."""
    pool = descriptor_pool.Default()
    tried = []
    for name in _hosted_services(client):
        for method in pool.FindServiceByName(name).methods:
            path = f"/{name}/{method.name}"
            kind = (
                ("stream" if method.client_streaming else "unary")
                + "_"
                + ("stream" if method.server_streaming else "unary")
            )
            call = getattr(client.channel, kind)(path)
            request = iter([b"\x0a\x05abc"]) if method.client_streaming else b"\x0a\x05abc"
            with pytest.raises(grpc.RpcError) as caught:
                answer = call(request, timeout=10)
                list(answer) if method.server_streaming else answer
            assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, (path, caught.value)
            tried.append(path)
    services = {path.split("/")[1] for path in tried}
    assert {"grpc.health.v1.Health", "grpc.reflection.v1alpha.ServerReflection"} < services
    assert "/grpc.health.v1.Health/Watch" in tried


def _hosted_services(client) -> list[str]:
    stub = reflection_pb2_grpc.ServerReflectionStub(client.channel)
    asked = reflection_pb2.ServerReflectionRequest(list_services="")
    (answer,) = stub.ServerReflectionInfo(iter([asked]), timeout=10)
    return [s.name for s in answer.list_services_response.service]


def test_ingest_errors_name_request_fields_not_server_paths(client):
    part = yaml.safe_load(PLATE_A.read_text())
    other = {**small_part(2), "id": part["id"]}  # the same id, other tasks
    mold = (CELLS / "parts" / "molds" / "mold-a.yaml").read_text()  # its mesh is not sent,
    # and the parts folder has it in molds/, not at its top
    request = pb.IngestDemosRequest(
        demos_jsonl="{}\n",
        part_yamls=[yaml.safe_dump(part), yaml.safe_dump(other), mold],
        dry_run=True,
    )
    fields = _refused(lambda: client.stub.IngestDemos(request, timeout=60))
    assert "differently, in part_yamls[0]" in fields.get("part_yamls[1].id", ""), fields
    missing = "line 4: no such file in the server's parts folder"
    assert fields["part_yamls[2].geometry.file"] == missing
    assert not any("/tmp" in d for d in fields.values())


def test_a_deadline_expiry_is_logged_as_a_deadline(client, caplog):
    request = long_cell_request()  # seconds of work: still running at the deadline
    with caplog.at_level(logging.INFO, logger="cellseq.grpc"):
        _refused(lambda: client.final_plan(request, timeout=1.0), grpc.StatusCode.DEADLINE_EXCEEDED)
        assert eventually(lambda: any(r.getMessage() == "rpc" for r in caplog.records))
    [record] = [r for r in caplog.records if r.getMessage() == "rpc"]
    assert record.fields["code"] == "DEADLINE_EXCEEDED"
    assert record.fields["detail"] == "deadline exceeded"
