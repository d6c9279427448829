"""Planning between configurations (the compiled RRT-Connect, OMPL's planners) and the
straight approach to a task."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from robots.cartesian import approach_path
from robots.cell import Obstacle
from robots.collision import CollisionWorld
from robots.geometry import Box, Sphere
from robots.kinematics import IKSolver, frame_pose, task_target
from robots.motion import (
    MotionOptions,
    MotionStatus,
    densify,
    path_is_certified,
    path_is_free,
    plan_motion,
)


@pytest.fixture(scope="module")
def blocked(ur5, ur5_cell):
    """Two task configurations with a ball on the straight joint-space path between them."""
    solver = IKSolver(ur5, "drill-5")
    tasks = [t for t in ur5_cell.part.tasks if t.tool == "drill-5"]
    a = min(tasks, key=lambda t: t.position[1])
    b = max(tasks, key=lambda t: t.position[1])
    qa = solver.solve(task_target(ur5_cell, a))[0]
    qb = solver.solve(task_target(ur5_cell, b), reference=qa)[0]
    middle = frame_pose(ur5, (qa + qb) / 2, "tool0").translation
    ball = Obstacle(
        name="ball", geometry=Sphere(type="sphere", radius=0.06), pose={"xyz": middle.tolist()}
    )
    cell = ur5_cell.model_copy(update={"obstacles": [*ur5_cell.obstacles, ball]})
    world = CollisionWorld.for_cell(ur5, cell, "drill-5")
    assert world.is_valid(qa) and world.is_valid(qb)
    assert not path_is_free(world, np.array([qa, qb]), 0.01)
    return cell, world, qa, qb


@pytest.mark.parametrize("planner", ["RRTConnect", "PRM", "BITstar"])
def test_planners_go_around_the_obstacle(
    ur5, blocked, coal_oracle, coal_free, planner: str
) -> None:
    cell, world, qa, qb = blocked
    result = plan_motion(world, qa, qb, MotionOptions(planner=planner, time_limit=1.0))
    assert result.ok and result.planner == planner, result.describe()
    assert np.allclose(result.path[0], qa) and np.allclose(result.path[-1], qb)
    dense = densify(result.path, 0.002)
    gm = coal_oracle(ur5, cell, "drill-5", False)
    assert coal_free(ur5, gm, dense).all(), "independent dense re-check found a collision"


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_the_compiled_rrt_connect_returns_certified_paths(ur5, blocked, seed: int) -> None:
    """RRT-Connect in the compiled checker: from start to goal within the joint limits, every
    segment certified and free at 0.001 rad, the same path for the same seed; a world without
    the compiled checker plans with OMPL's RRT-Connect instead, and finds a way too."""
    cell, world, qa, qb = blocked
    options = MotionOptions(seed=seed, try_direct=False)
    result = plan_motion(world, qa, qb, options)
    assert result.ok and result.planner == "RRTConnect", result.describe()
    path = result.path
    assert np.array_equal(path[0], qa) and np.array_equal(path[-1], qb)
    assert all(ur5.within_limits(q) for q in path)
    assert path_is_certified(world, path, options.resolution)
    assert world.valid_mask(densify(path, 0.001)).all()
    assert np.array_equal(plan_motion(world, qa, qb, options).path, path)
    python = CollisionWorld.for_cell(ur5, cell, "drill-5", native=False)
    other = plan_motion(python, qa, qb, MotionOptions(seed=seed, try_direct=False, time_limit=5.0))
    assert other.ok and path_is_certified(python, other.path, options.resolution)


def test_compiled_searches_in_threads_share_a_world(blocked) -> None:
    """The compiled RRT-Connect plans without the GIL, the world's checker taken by one call
    at a time: searches in threads on one world give the paths each gives alone, and state
    checks from another thread meanwhile the answers they give alone."""
    _, world, qa, qb = blocked
    options = [MotionOptions(seed=seed, try_direct=False) for seed in (1, 2, 3, 4)]
    alone = [plan_motion(world, qa, qb, o).path for o in options]
    with ThreadPoolExecutor(4) as pool:
        futures = [pool.submit(plan_motion, world, qa, qb, o) for o in options]
        checks = [world.is_valid(qa) and world.is_valid(qb) for _ in range(100)]
        together = [f.result().path for f in futures]
    assert all(checks)
    assert all(np.array_equal(a, b) for a, b in zip(alone, together, strict=True))


def test_the_compiled_planner_refuses_bad_arguments(ur5, blocked) -> None:
    _, world, qa, qb = blocked
    good = (qa, qb, ur5.lower, ur5.upper, 1.0, 0.02, 8, 1, 400, 1.0, 0.1, 10)
    for k, bad in ((4, -1.0), (5, 0.0), (9, 0.0), (2, ur5.lower[:3])):
        args = list(good)
        args[k] = bad
        with pytest.raises(ValueError):
            world.native.plan(*args)


def test_free_straight_segment_needs_no_planner(ur5_world, ur5) -> None:
    goal = ur5.home + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.5])
    result = plan_motion(ur5_world, ur5.home, goal, MotionOptions())
    assert result.ok and result.planner == "direct" and len(result.path) == 2


def test_start_in_collision_names_the_pair(ur5, ur5_world) -> None:
    start = ur5.home.copy()
    start[1] = 0.6  # the upper arm in the table
    result = plan_motion(ur5_world, start, ur5.home, MotionOptions())
    assert result.status is MotionStatus.START_IN_COLLISION
    assert any(c.b == "table" for c in result.contacts) and "table" in result.describe()


def test_goal_in_collision_names_the_pair(ur5, ur5_world) -> None:
    goal = ur5.home.copy()
    goal[1] = 0.6
    result = plan_motion(ur5_world, ur5.home, goal, MotionOptions())
    assert result.status is MotionStatus.GOAL_IN_COLLISION and "table" in result.describe()


def test_no_solution_within_the_time_limit(blocked) -> None:
    _, world, qa, qb = blocked
    result = plan_motion(world, qa, qb, MotionOptions(time_limit=1e-4, try_direct=False))
    assert result.status is MotionStatus.NO_SOLUTION and result.path is None
    assert result.describe() == "no solution"


def test_unknown_planner_is_rejected() -> None:
    with pytest.raises(ValueError, match="planner: unknown 'RRTsharp'"):
        MotionOptions(planner="RRTsharp")


SEEDED_RUN = """
import numpy as np
from robots.cell import load_cell, Obstacle
from robots.collision import CollisionWorld
from robots import EXAMPLE_CELLS as CELLS
from robots.geometry import Sphere
from robots.motion import MotionOptions, plan_motion
from robots.robot import load_robot
cell = load_cell(CELLS / "ur5-drill-plate.yaml")
ball = Obstacle(name="ball", geometry=Sphere(type="sphere", radius=0.06), pose={{"xyz": {ball}}})
cell = cell.model_copy(update={{"obstacles": [*cell.obstacles, ball]}})
world = CollisionWorld.for_cell(load_robot(cell), cell, "drill-5")
r = plan_motion(world, np.array({qa}), np.array({qb}), MotionOptions(seed=7, try_direct=False))
print(r.status.value, np.round(r.path, 9).tolist())
"""


def test_same_seed_same_path(blocked) -> None:
    cell, _, qa, qb = blocked
    ball = next(o for o in cell.obstacles if o.name == "ball").pose.xyz
    script = SEEDED_RUN.format(ball=list(ball), qa=qa.tolist(), qb=qb.tolist())
    runs = [
        subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
        for _ in range(2)
    ]
    assert runs[0].stdout.startswith("success") and runs[0].stdout == runs[1].stdout


def test_approach_is_a_straight_line_along_the_normal(ur5, ur5_cell, ur5_world) -> None:
    task = ur5_cell.part.tasks[3]
    target = task_target(ur5_cell, task)
    q = IKSolver(ur5, task.tool).solve(target)[0]
    move = approach_path(ur5_world, q, standoff=0.05)
    assert move.ok, move.reason
    frame = ur5.tool_frames[task.tool]
    tips = np.array([frame_pose(ur5, p, frame).translation for p in densify(move.path, 0.002)])
    offsets = tips - target.position
    along = offsets @ -target.axis
    assert np.allclose(offsets, np.outer(along, -target.axis), atol=5e-4), "leaves the line"
    assert along[0] == pytest.approx(0.05, abs=1e-4) and along[-1] == pytest.approx(0.0, abs=1e-4)
    assert np.allclose(move.path[-1], q)


def test_approach_blocked_above_the_task_says_so(ur5, ur5_cell, ur5_world) -> None:
    """A box 1 cm above the wrist at the task: the task is free, the way up is not."""
    task = ur5_cell.part.tasks[3]
    q = IKSolver(ur5, task.tool).solve(task_target(ur5_cell, task))[0]
    rot, pos = ur5_world.body_poses(q)
    k = next(i for i, b in enumerate(ur5_world.robot_bodies) if b.link == "wrist_1_link")
    points = ur5_world.robot_bodies[k].mesh.vertices @ rot[k].T + pos[k]
    top = points[np.argmax(points[:, 2])] + [0.0, 0.0, 0.02]
    lid = Obstacle(
        name="lid", geometry=Box(type="box", size=(0.04, 0.04, 0.02)), pose={"xyz": top.tolist()}
    )
    cell = ur5_cell.model_copy(update={"obstacles": [*ur5_cell.obstacles, lid]})
    world = CollisionWorld.for_cell(ur5, cell, task.tool)
    assert world.is_valid(q)
    move = approach_path(world, q, standoff=0.05)
    assert not move.ok and move.reason == "the straight line collides"
    assert any(c.b == "lid" for c in move.contacts)


def test_same_seed_same_path_in_one_process(blocked) -> None:
    """Per-request seeding: a long-running process plans a repeated request identically."""
    _, world, qa, qb = blocked

    def path(seed: int) -> np.ndarray:
        result = plan_motion(world, qa, qb, MotionOptions(seed=seed, try_direct=False))
        assert result.ok, result.describe()
        return result.path

    first = path(7)
    assert np.array_equal(path(3), path(3))
    assert np.array_equal(path(7), first)
