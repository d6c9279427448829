"""PlanCell's 3-D view (issue 15): asked for, the final plan carries the page of the cell
and the plan, with the planner's own voxel model when it planned on the observed cell."""

from __future__ import annotations

import json

import pytest
from grpctest import inline_cell, small_part

from service.grpc.gen import planner_pb2 as pb
from service.web.view3d.page import scene_of


@pytest.fixture(scope="module")
def client(shipped_server):
    return shipped_server[1]


def test_plan_cell_returns_the_view_when_asked(client):
    cell = inline_cell(small_part(3))
    plain = client.final_plan(pb.PlanCellRequest(cell=cell, world=pb.WORLD_MODEL_CAD), 120)
    assert plain.view_html == ""
    plan = client.final_plan(
        pb.PlanCellRequest(cell=cell, world=pb.WORLD_MODEL_CAD, view=True), 120
    )
    assert plan.view_html.startswith("<!doctype html>")
    doc = scene_of(plan.view_html).doc
    assert doc["cell"] == plan.cell and doc["part"] == plan.part
    planned = json.loads(plan.plan_json)["segments"]
    assert [s["kind"] for s in doc["plan"]["segments"]] == [s["kind"] for s in planned]
    report = json.loads(plan.validation_json)
    assert doc["validation"]["valid"] == report["valid"]
    assert doc["voxels"] is None  # CAD alone: no voxels


def test_observed_plan_view_shows_the_planners_voxels(client):
    cell = inline_cell(small_part(2))
    plan = client.final_plan(pb.PlanCellRequest(cell=cell, view=True), 300)
    doc = scene_of(plan.view_html).doc
    counts = {
        layer["name"]: layer["count"] for layer in doc["voxels"]["layers"] if layer["avoided"]
    }
    recorded = json.loads(plan.observation_json)["voxels"]
    assert counts == {name.removeprefix("voxels:"): n for name, n in recorded.items()}
