"""PlanMotion as a motion query: a scene of a robot and obstacles, the planner parameters of
PlanningOptions over the scene's planning section, per-request seeds, timings."""

from __future__ import annotations

import grpc
import numpy as np
import pytest
import yaml
from grpctest import GOAL, HOME, ur5

from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb

START = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8]
END = [1.0, 0.3, 0.2, -1.5, 0.3, 2.0, 0.0]


@pytest.fixture(scope="module")
def client(shipped_server):
    return shipped_server[1]


def _scene(**planning) -> pb.CellSource:
    """A Panda, a table and a post in the way: no part, no tools."""
    doc = {
        "name": "motion-only",
        "robot": {"model": "panda"},
        "obstacles": [
            {
                "name": "table",
                "geometry": {"type": "box", "size": [1.0, 1.0, 0.02]},
                "pose": {"xyz": [0.5, 0.0, -0.011]},
            },
            {
                "name": "post",
                "geometry": {"type": "box", "size": [0.05, 0.05, 0.6]},
                "pose": {"xyz": [0.45, 0.3, 0.3]},
            },
        ],
    }
    if planning:
        doc["planning"] = planning
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def _path(reply) -> np.ndarray:
    return np.array([p.positions for p in reply.trajectory.points])


def test_a_scene_without_part_or_tool_plans(client):
    reply = client.plan_motion(pb.PlanMotionRequest(cell=_scene(), start=START, goal=END), 60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS, reply.message
    np.testing.assert_allclose(_path(reply)[[0, -1]], [START, END], atol=1e-9)
    seconds = {t.stage: t.seconds for t in reply.timings}
    assert set(seconds) == {"planning", "simplification", "timing", "total"}
    assert seconds["total"] >= seconds["planning"] + seconds["timing"]


def test_an_unknown_tool_in_a_scene_is_named(client):
    request = pb.PlanMotionRequest(cell=_scene(), tool="gripper", start=START, goal=END)
    with pytest.raises(grpc.RpcError) as caught:
        client.plan_motion(request, timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "unknown tool 'gripper'" in dict(field_violations(caught.value))["tool"]


def test_the_same_seed_gives_the_same_path_in_a_running_server(client):
    options = pb.PlanningOptions(seed=7, planner_id="RRT", range=0.3)
    request = pb.PlanMotionRequest(cell=_scene(), start=START, goal=END, options=options)
    first = _path(client.plan_motion(request, timeout=60))
    other = pb.PlanMotionRequest(
        cell=_scene(),
        start=START,
        goal=END,
        options=pb.PlanningOptions(seed=8, planner_id="RRT", range=0.3),
    )
    second_seed = _path(client.plan_motion(other, timeout=60))
    again = _path(client.plan_motion(request, timeout=60))
    assert np.array_equal(first, again)
    assert first.shape != second_seed.shape or not np.array_equal(first, second_seed)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        (pb.PlanningOptions(range=-1.0), "options.range"),
        (pb.PlanningOptions(goal_bias=1.5), "options.goal_bias"),
        (pb.PlanningOptions(resolution=2.0), "options.resolution"),
        # the fuzz tests' case: 1e16 states to check ran out of memory (std::bad_alloc)
        (pb.PlanningOptions(resolution=2.220446049250313e-16), "options.resolution"),
        (pb.PlanningOptions(simplify_time=float("nan")), "options.simplify_time"),
        (pb.PlanningOptions(time_limit=1e9), "options.time_limit"),
        (pb.PlanningOptions(planner_id="RRTStar"), "options.planner_id"),
    ],
)
def test_out_of_range_planner_parameters_are_named(client, options, field):
    request = pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL, options=options)
    with pytest.raises(grpc.RpcError) as caught:
        client.plan_motion(request, timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT, caught.value.details()
    assert field in dict(field_violations(caught.value))


def test_the_scene_planning_section_is_the_default_and_the_request_overrides_it(client):
    """The post blocks the straight segment, so a planner runs: the scene's, unless the
    request names another."""
    scene = _scene(planner="PRM", goal_bias=0.2)
    reply = client.plan_motion(pb.PlanMotionRequest(cell=scene, start=START, goal=END), 60)
    assert reply.result_code == pb.RESULT_CODE_SUCCESS and reply.planner == "PRM"
    options = pb.PlanningOptions(planner_id="RRTConnect")
    request = pb.PlanMotionRequest(cell=scene, start=START, goal=END, options=options)
    assert client.plan_motion(request, timeout=60).planner == "RRTConnect"
