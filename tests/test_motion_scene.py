"""Motion queries on a scene of a robot and obstacles only, and the inputs they refuse."""

from __future__ import annotations

import re
import time
import typing
from pathlib import Path

import numpy as np
import pytest

from robots.cell import Cell, CellError, Obstacle, Planning, RobotSpec, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box
from robots.motion import PLANNERS, MotionOptions, MotionStatus, plan_motion
from robots.robot import load_robot

FORMATS = Path(__file__).resolve().parent.parent / "docs" / "formats.md"


def scene(**robot) -> Cell:
    spec = RobotSpec(model="panda", **robot)
    table = Obstacle(
        name="table",
        geometry=Box(type="box", size=(1.0, 1.0, 0.02)),
        pose={"xyz": (0.5, 0, -0.011)},
    )
    return Cell(name="motion-only", robot=spec, obstacles=[table])


@pytest.fixture(scope="module")
def panda_only():
    cell = scene()
    arm = load_robot(cell)
    return arm, CollisionWorld.for_cell(arm, cell, None)


def test_a_robot_and_obstacles_are_enough_to_plan(panda_only) -> None:
    _, world = panda_only
    start = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8])
    goal = np.array([1.0, 0.3, 0.2, -1.5, 0.3, 2.0, 0.0])
    result = plan_motion(world, start, goal, MotionOptions())
    assert result.ok, result.describe()
    assert result.total_time >= result.planning_time > 0


def test_a_locked_joint_outside_its_limits_is_an_error_naming_it() -> None:
    cell = scene(locked_joints={"panda_finger_joint1": 0.5, "panda_finger_joint2": 0.02})
    with pytest.raises(CellError, match=r"robot\.locked_joints\.panda_finger_joint1: 0\.5 is"):
        load_robot(cell)


def test_joint_limits_narrow_per_joint_and_bind_the_planner() -> None:
    cell = scene(joint_limits={"panda_joint1": {"lower": -0.5, "upper": 0.5}})
    arm = load_robot(cell)
    assert (arm.lower[0], arm.upper[0]) == (-0.5, 0.5)
    world = CollisionWorld.for_cell(arm, cell, None)
    start = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8])
    result = plan_motion(world, start, start + np.eye(7)[0], MotionOptions())
    assert result.status is MotionStatus.GOAL_OUT_OF_BOUNDS
    assert result.describe() == "goal out of bounds: goal[0] (panda_joint1) = 1 outside [-0.5, 0.5]"


@pytest.mark.parametrize(
    ("limits", "field"),
    [
        ({"panda_joint1": {"upper": 4.0}}, "robot.joint_limits.panda_joint1: [-2.8973, 4] must"),
        ({"panda_finger_joint1": {"upper": 0.01}}, "panda_finger_joint1: no such moving joint"),
    ],
)
def test_joint_limits_may_not_widen_or_name_a_locked_joint(limits, field: str) -> None:
    with pytest.raises(CellError, match=field.replace("[", r"\[").replace(".", r"\.")):
        load_robot(scene(joint_limits=limits))


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_ends_that_are_not_finite_are_refused_by_name(panda_only, value: float) -> None:
    arm, world = panda_only
    bad = arm.home.copy()
    bad[2] = value
    with pytest.raises(ValueError, match=r"goal\[2\]: must be a finite number"):
        plan_motion(world, arm.home, bad, MotionOptions())
    with pytest.raises(ValueError, match=r"start: expected 7 joint positions"):
        plan_motion(world, arm.home[:6], arm.home, MotionOptions())


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"time_limit": 0.0}, "time_limit: must be in"),
        ({"time_limit": 1e9}, "time_limit: must be in"),
        ({"time_limit": float("nan")}, "time_limit: must be in"),
        ({"range": 0.0}, "range: must be a positive"),
        ({"goal_bias": 1.5}, "goal_bias: must be in"),
        ({"seed": 0}, "seed: must be in"),
        ({"resolution": float("inf")}, "resolution: must be in"),
    ],
)
def test_bad_options_name_their_field(options: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        MotionOptions(**options)


def test_no_solution_returns_within_the_time_limit() -> None:
    """A wall in the plane y = 0 ahead of the robot, the joints limited to forward reaches:
    every path from y < 0 to y > 0 crosses the wall, so none exists."""
    limits = {"panda_joint2": {"lower": 0.3, "upper": 0.7}, "panda_joint4": {"upper": -1.2}}
    wall = Obstacle(
        name="wall", geometry=Box(type="box", size=(1.0, 0.01, 2.0)), pose={"xyz": (0.75, 0, 0.5)}
    )
    cell = scene(joint_limits=limits).model_copy(update={"obstacles": [wall]})
    arm = load_robot(cell)
    world = CollisionWorld.for_cell(arm, cell, None)
    start = np.array([-0.8, 0.5, 0.0, -1.5, 0.0, 1.8, 0.8])
    goal = start * [-1, 1, 1, 1, 1, 1, 1]
    assert world.is_valid(start) and world.is_valid(goal)
    began = time.perf_counter()
    result = plan_motion(world, start, goal, MotionOptions(time_limit=0.5))
    assert result.status is MotionStatus.NO_SOLUTION
    assert time.perf_counter() - began < 0.5 + 0.5


def test_the_cell_planning_section_sets_the_options(tmp_path) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text(
        "name: s\nrobot: {model: ur5}\nplanning: {range: 0.5, goal_bias: 0.1, seed: 4}\n"
    )
    options = MotionOptions.from_planning(load_cell(path, scene=True).planning, seed=9)
    assert (options.range, options.goal_bias, options.seed) == (0.5, 0.1, 9)
    assert options.time_limit == MotionOptions().time_limit
    assert set(typing.get_args(Planning.model_fields["planner"].annotation)[0].__args__) == set(
        PLANNERS
    )


def test_a_typo_in_the_planning_section_names_its_line(tmp_path) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text("name: s\nrobot: {model: ur5}\nplanning:\n  time_limit: 1e9\n")
    with pytest.raises(CellError, match=r"scene.yaml:4: planning.time_limit"):
        load_cell(path, scene=True)


def test_only_a_motion_query_takes_a_file_without_a_part(tmp_path) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text("name: s\nrobot: {model: ur5}\n")
    assert load_cell(path, scene=True).part is None
    with pytest.raises(CellError, match=r"scene.yaml: part: required"):
        load_cell(path)


def test_the_documented_planning_section_loads_with_the_defaults(tmp_path) -> None:
    blocks = re.findall(r"```yaml\n(.*?)```", FORMATS.read_text(), re.S)
    path = tmp_path / "scene.yaml"
    path.write_text(
        "name: s\nrobot: {model: ur5}\n" + next(b for b in blocks if b.startswith("planning:"))
    )
    assert MotionOptions.from_planning(load_cell(path, scene=True).planning) == MotionOptions()


def test_a_robot_alone_is_a_scene_its_own_links_bound() -> None:
    """No obstacles at all: only self-collision limits the motion, and it still does."""
    cell = Cell(name="robot-alone", robot=RobotSpec(model="panda"))
    arm = load_robot(cell)
    world = CollisionWorld.for_cell(arm, cell, None)
    rng = np.random.default_rng(2)
    qs = rng.uniform(arm.lower, arm.upper, size=(2000, arm.nq))
    valid = world.valid_mask(qs)
    assert 0.5 < valid.mean() < 1.0, "self-collisions are checked, and most states are free"
    start, goal = qs[valid][:2]
    result = plan_motion(world, start, goal, MotionOptions(time_limit=5.0))
    assert result.ok, result.describe()
    bad = qs[~valid][0]
    refused = plan_motion(world, start, bad, MotionOptions())
    assert refused.status is MotionStatus.GOAL_IN_COLLISION and refused.contacts


def test_a_zero_size_obstacle_names_its_field_and_line(tmp_path) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text(
        "name: s\nrobot: {model: panda}\nobstacles:\n  - name: flat\n"
        "    geometry: {type: box, size: [0.0, 1.0, 1.0]}\n"
    )
    with pytest.raises(
        CellError,
        match=r"scene\.yaml:5: obstacles\[0\]\.geometry\.size: box sides must be at least 0\.0001",
    ):
        load_cell(path, scene=True)
