"""Malformed requests get INVALID_ARGUMENT with field violations; the server keeps serving."""

from __future__ import annotations

import grpc
import pytest
from grpctest import GOAL, HOME, inline_cell, running, small_part, ur5

from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb
from service.grpc.inputs import MAX_DOCUMENT_BYTES
from service.grpc.server import MAX_RECEIVE_BYTES


@pytest.fixture(scope="module")
def client():
    with running(workers=1, queue_size=4) as (_, client):
        yield client


def _refused(call, code=grpc.StatusCode.INVALID_ARGUMENT) -> dict[str, str]:
    with pytest.raises(grpc.RpcError) as caught:
        call()
    assert caught.value.code() == code, caught.value.details()
    return dict(field_violations(caught.value))


def test_a_plan_without_a_cell_names_the_cell_field(client):
    fields = _refused(lambda: client.final_plan(pb.PlanCellRequest(order="nearest"), timeout=30))
    assert list(fields) == ["cell"]


def test_unknown_task_ids_in_a_given_order_name_the_order_field(client):
    request = pb.PlanCellRequest(cell=ur5(), order="given:t0,t1,nope")
    fields = _refused(lambda: client.final_plan(request, timeout=30))
    assert "nope" in fields["order"]


def test_nan_joint_positions_name_each_bad_index(client):
    goal = [*GOAL[:4], float("nan"), float("inf")]
    request = pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=goal)
    fields = _refused(lambda: client.plan_motion(request, timeout=30))
    assert set(fields) == {"goal[4]", "goal[5]"}


def test_a_nan_task_position_in_an_inline_cell_names_its_path_and_line(client):
    part = small_part(2)
    part["tasks"][1]["position"] = [0.1, float("nan"), 0.0]
    request = pb.PlanCellRequest(cell=inline_cell(part))
    fields = _refused(lambda: client.final_plan(request, timeout=30))
    [(field, description)] = fields.items()
    assert field.startswith("cell.yaml.part.tasks[1].position") and "line" in description


def test_bad_options_are_all_reported_at_once(client):
    options = pb.PlanningOptions(planner_id="Dijkstra", velocity_scaling=1.5, time_limit=-1)
    request = pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL, options=options)
    fields = _refused(lambda: client.plan_motion(request, timeout=30))
    assert set(fields) == {"options.planner_id", "options.velocity_scaling", "options.time_limit"}


def test_an_oversized_inline_document_is_invalid_and_a_huge_message_is_refused(client):
    padding = "#" * (MAX_DOCUMENT_BYTES + 10)
    big = pb.CellSource(yaml=inline_cell(small_part(2)).yaml + "\n" + padding)
    fields = _refused(lambda: client.final_plan(pb.PlanCellRequest(cell=big), timeout=30))
    assert "bytes" in fields["cell.yaml"]
    huge = pb.CellSource(yaml="#" * (MAX_RECEIVE_BYTES + 10))
    _refused(
        lambda: client.final_plan(pb.PlanCellRequest(cell=huge), timeout=30),
        grpc.StatusCode.RESOURCE_EXHAUSTED,
    )


def test_a_missing_file_in_the_cells_folder_is_not_found_an_absolute_path_invalid(client):
    request = pb.PlanMotionRequest(cell=pb.CellSource(path="no-such-cell.yaml"))
    _refused(lambda: client.plan_motion(request, timeout=30), grpc.StatusCode.NOT_FOUND)
    request = pb.PlanMotionRequest(cell=pb.CellSource(path="/no/such/cell.yaml"))
    assert list(_refused(lambda: client.plan_motion(request, timeout=30))) == ["cell.path"]


def test_the_server_still_serves_after_every_refusal(client):
    test_unknown_task_ids_in_a_given_order_name_the_order_field(client)
    test_nan_joint_positions_name_each_bad_index(client)
    assert client.healthy("cellseq.v1.PlannerService")
    reply = client.plan_motion(pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL), timeout=60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS
