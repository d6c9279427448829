"""Plans fit the API that makes them: the plan of a 60-task plate, made by PlanCell or by
``cellseq plan``, is accepted by Validate (docs/api.md, "Limits")."""

from __future__ import annotations

import json

import pytest
import yaml
from grpctest import CELLS, UR5_CELL, part_path, ur5
from typer.testing import CliRunner

from service.cli.app import app
from service.grpc.gen import planner_pb2 as pb
from service.grpc.inputs import MAX_DOCUMENT_BYTES, MAX_PLAN_BYTES

PLATE_F = CELLS / "parts" / "plates" / "plate-f.yaml"  # 60 holes, the largest plate


@pytest.fixture(scope="module")
def client(shipped_server):
    return shipped_server[1]


@pytest.fixture(scope="module")
def plate_f_cell() -> pb.CellSource:
    """The UR5 cell with plate-f in plate-a's place, inline."""
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**yaml.safe_load(PLATE_F.read_text()), "pose": doc["part"]["pose"]}
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def _validated(client, cell: pb.CellSource, plan_json: str) -> pb.ValidateResponse:
    assert MAX_DOCUMENT_BYTES < len(plan_json.encode()) < MAX_PLAN_BYTES
    reply = client.validate(pb.ValidateRequest(cell=cell, plan_json=plan_json), timeout=300)
    assert json.loads(reply.report_json)["samples"] > 0
    return reply


def test_a_plan_cell_plan_of_60_tasks_goes_to_validate(client, plate_f_cell):
    request = pb.PlanCellRequest(
        cell=ur5(),
        part=part_path(PLATE_F),
        world=pb.WORLD_MODEL_CAD,
    )
    plan = client.final_plan(request, timeout=600)
    assert len(plan.order) == 60
    reply = _validated(client, plate_f_cell, plan.plan_json)
    assert reply.cycle_time == pytest.approx(plan.cycle_time, abs=1e-3)


def test_a_cellseq_plan_file_of_60_tasks_goes_to_validate(client, plate_f_cell, tmp_path):
    out = tmp_path / "plan.json"
    args = ["plan", "--cell", str(UR5_CELL), "--part", str(PLATE_F), "--world", "cad"]
    result = CliRunner().invoke(app, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    _validated(client, plate_f_cell, out.read_text())
