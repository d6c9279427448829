"""Each RPC's normal path, through the generated client, against a real server."""

from __future__ import annotations

import itertools
import json
import time

import grpc
import numpy as np
import pytest
import yaml
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
    ProtoReflectionDescriptorDatabase,
)
from grpctest import (
    GOAL,
    HOME,
    IN_TABLE,
    PARTS,
    PLATE_A,
    inline_cell,
    long_cell_request,
    part_path,
    running,
    small_part,
    ur5,
)

from sequencing import Model
from service.grpc.gen import planner_pb2 as pb


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return tmp_path_factory.mktemp("models")


@pytest.fixture(scope="module")
def api(models):
    with running(workers=2, queue_size=4, models=models) as (server, client):
        yield server, client


@pytest.fixture(scope="module")
def client(api):
    return api[1]


def test_health_and_reflection_name_the_planner(client):
    assert client.healthy("") and client.healthy("cellseq.v1.PlannerService")
    services = ProtoReflectionDescriptorDatabase(client.channel).get_services()
    assert "cellseq.v1.PlannerService" in services and "grpc.health.v1.Health" in services


def test_plan_motion_returns_a_timed_trajectory_from_start_to_goal(client):
    reply = client.plan_motion(pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL), timeout=60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS
    traj = reply.trajectory
    assert next(iter(traj.joint_names)) == "shoulder_pan_joint" and len(traj.joint_names) == 6
    q = np.array([p.positions for p in traj.points])
    np.testing.assert_allclose(q[0], HOME, atol=1e-9)
    np.testing.assert_allclose(q[-1], GOAL, atol=1e-9)
    t = np.array([p.time_from_start.ToNanoseconds() for p in traj.points]) * 1e-9
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    assert np.allclose(traj.points[-1].velocities, 0, atol=1e-6)
    assert {s.stage for s in reply.timings} == {"planning", "simplification", "timing", "total"}


def test_plan_motion_into_the_table_is_goal_in_collision(client):
    reply = client.plan_motion(
        pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=IN_TABLE), timeout=60
    )
    assert reply.result_code == pb.RESULT_CODE_GOAL_IN_COLLISION
    assert "table" in reply.message and not reply.trajectory.points


def test_plan_cell_streams_each_stage_then_a_valid_plan_that_validate_accepts(client):
    cell = inline_cell(small_part(3))
    request = pb.PlanCellRequest(cell=cell, order="given:t2,t0,t1")
    messages = list(client.plan_cell(request, timeout=120))
    *progress, last = messages
    stages = [m.progress.stage for m in progress]
    assert stages[0] == pb.STAGE_SEQUENCING and stages[-2:] == [
        pb.STAGE_TIMING,
        pb.STAGE_VALIDATION,
    ]
    planning = [m.progress for m in progress if m.progress.stage == pb.STAGE_PLANNING]
    plan = last.plan
    assert plan.result_code == pb.RESULT_CODE_SUCCESS, plan.message
    assert list(plan.order) == ["t2", "t0", "t1"]
    # each step as it went: observing, IK per task, planning per task, the replay per segment
    assert {p.step for p in planning} == {"observing", "IK", "planning"}
    assert (planning[-1].step, planning[-1].done, planning[-1].total) == ("planning", 3, 3)
    replay = [m.progress for m in progress if m.progress.step == "replay"]
    assert replay[-1].done == replay[-1].total == len(plan.segments)
    assert replay[-1].segment_count == len(plan.segments)
    # contiguous: each segment starts where the one before ended, at home at both ends
    ends = [
        (s.trajectory.points[0].positions, s.trajectory.points[-1].positions) for s in plan.segments
    ]
    np.testing.assert_allclose(ends[0][0], HOME, atol=1e-6)
    np.testing.assert_allclose(ends[-1][1], HOME, atol=1e-6)
    for (_, end), (start, _) in itertools.pairwise(ends):
        np.testing.assert_allclose(start, end, atol=1e-6)
    assert plan.cycle_time > 0 and json.loads(plan.validation_json)["valid"] is True
    assert {t.stage for t in plan.timings} == {"sequencing", "planning", "timing", "validation"}
    check = client.validate(pb.ValidateRequest(cell=cell, plan_json=plan.plan_json), timeout=60)
    assert check.valid and check.cycle_time == pytest.approx(plan.cycle_time)


def test_plan_cell_reports_its_stages_as_they_happen(client):
    """Issue 29, item 1: the stream's messages come over the call, not all at its end.
    Plate-f's 60 tasks: a step sends at most one message each 0.25 s between its first and
    last, and plate-a's 24 plan in about 0.25 s on an idle machine (two messages)."""
    request = long_cell_request()
    began, arrived = time.perf_counter(), []
    for message in client.plan_cell(request, timeout=600):
        arrived.append((time.perf_counter() - began, message))
    wall, (_, last) = arrived[-1][0], arrived[-1]
    # a plan of every task; its ground-truth verdict is not this test's: the CAD world does
    # not know the cell's hidden cable, which a transit of plate-f's may meet
    valid_or_not = (pb.RESULT_CODE_SUCCESS, pb.RESULT_CODE_INVALID_MOTION_PLAN)
    assert last.plan.part == "plate-f" and last.plan.result_code in valid_or_not, last.plan.message
    steps = [(t, m.progress) for t, m in arrived[:-1] if m.progress.step]
    planned = [t for t, p in steps if p.step == "planning"]
    replayed = [t for t, p in steps if p.step == "replay"]
    # the replay is one compiled call a segment (well under a second for the plate): it may
    # send a single message, at most one each 0.25 s
    assert len(planned) >= 3 and replayed, [(t, p.step) for t, p in steps]
    # the first task planned well before the end, the tasks' messages spread over the
    # planning (from its first message to the replay's first), the replay after it, its last
    # message before the plan itself
    assert planned[0] < 0.6 * wall and planned[-1] <= replayed[0] <= replayed[-1] <= wall
    assert planned[-1] - planned[0] > 0.5 * (replayed[0] - planned[0]), [t for t, _ in steps]


def test_plan_sequence_returns_the_top_orders_best_first(client, models):
    Model.linear({"travel": -5.0, "tool_change": -3.0}).save(models / "model.json")
    request = pb.PlanSequenceRequest(
        part=part_path(PLATE_A),
        model=pb.ModelSource(path="model.json"),
        options=pb.SequencingOptions(beam_width=16, top_k=2),
    )
    reply = client.plan_sequence(request, timeout=60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS and len(reply.orders) == 2
    tasks = yaml.safe_load(PLATE_A.read_text())["tasks"]
    for order in reply.orders:
        assert sorted(order.task_ids) == sorted(t["id"] for t in tasks)
        at = {tid: k for k, tid in enumerate(order.task_ids)}
        assert all(at[before] < at[t["id"]] for t in tasks for before in t.get("after", []))
    assert reply.orders[0].reward >= reply.orders[1].reward
    assert reply.method in ("exact", "beam") and reply.orders[reply.chosen] == reply.orders[0]
    assert reply.HasField("gap_bound") and "beam search" in reply.explanation


def test_plan_sequence_refuses_a_part_lacking_what_the_model_reads(client, models):
    """Issue 29, item 4: a model over `diameter` asked to order a mold (none has it)."""
    Model.linear({"travel": -5.0, "rank:diameter": 2.0}).save(models / "plates.json")
    mold = part_path(PARTS / "molds" / "mold-a.yaml")
    request = pb.PlanSequenceRequest(part=mold, model=pb.ModelSource(path="plates.json"))
    with pytest.raises(grpc.RpcError) as refused:
        client.plan_sequence(request, timeout=60)
    assert refused.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    assert "attribute 'diameter' (rank:diameter)" in refused.value.details()
    request.allow_missing_features = True
    assert client.plan_sequence(request, timeout=60).result_code == pb.RESULT_CODE_SUCCESS
