"""Views far from where the robot stands: the known-free tree grows toward the blocked goal,
far configurations are drawn over the whole joint range wherever the world given allows
them (each joint on the turn nearest the robot's), the camera is aimed with the base and
shoulder held, and a robot caged by its own shadow is shown the voxels that hold it."""

from __future__ import annotations

import numpy as np
from test_views import WRIST as WRIST_RECORD

from robots.cell import DepthSensor
from robots.kinematics import frame_pose
from robots.nbv import HELD, draw_far, explore, look_at, nearest_turn
from robots.observation import observed_model, unseen
from robots.sensors import Scene, observe, robot_meshes, sensor_pose
from service.planning.activeviews import ActiveViews
from service.planning.cellplan import PlanOptions

WRIST = DepthSensor.model_validate(WRIST_RECORD)  # test_views' wrist camera


def test_the_explored_tree_grows_toward_the_goal_it_is_given(ur5, ur5_world) -> None:
    """The same draws with a goal reach nearer it than without (and every node is free)."""
    goal = ur5.home + np.array([2.0, 0.3, -0.5, 0.0, 0.0, 0.0])
    gaps = []
    for toward in (None, goal[None]):
        nodes, _ = explore(
            ur5_world, ur5.home, np.random.default_rng(0), 0.02, draws=80, toward=toward
        )
        assert ur5_world.valid_mask(nodes).all()
        gaps.append(float(np.min(np.linalg.norm(nodes - goal, axis=1))))
    assert gaps[1] < gaps[0] - 0.3


def test_far_draws_are_free_in_the_world_given_and_spread_over_the_joint_range(
    ur5, ur5_cell, ur5_world
) -> None:
    """Drawn for the unseen space two fixed cameras leave behind the arm at home: each free in
    the optimistic model, some far from home in joint space, each joint on its turn nearest
    home; none without a mounted camera."""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    cell = ur5_cell.model_copy(update={"sensors": [*fixed, WRIST]})
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    region = unseen(cell, observation, at_home)
    world = observed_model(cell, observation, at_home, "optimistic").world(ur5, cell, "drill-5")
    drawn = draw_far(ur5, cell, world, observation, region, ur5.home, np.random.default_rng(0))
    assert len(drawn.configs) > 10 and all(p is None for p in drawn.paths)
    assert world.valid_mask(drawn.configs).all()
    assert np.max(np.abs(drawn.configs - ur5.home), axis=1).max() > 2.0
    assert np.array_equal(nearest_turn(ur5, drawn.configs, ur5.home), drawn.configs)
    bare = cell.model_copy(update={"sensors": fixed})
    assert (
        len(
            draw_far(
                ur5, bare, world, observation, region, ur5.home, np.random.default_rng(0)
            ).configs
        )
        == 0
    )


def test_a_joint_is_moved_by_whole_turns_toward_the_robot_within_its_limits(ur5) -> None:
    """The same pose (the flange where it was), each joint within its limits, and no whole
    turn of any joint within its limits nearer the robot's configuration."""
    rng = np.random.default_rng(0)
    configs = rng.uniform(ur5.lower, ur5.upper, (50, ur5.nq))
    moved = nearest_turn(ur5, configs, ur5.home)
    turns = (moved - configs) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    assert np.all((moved >= ur5.lower) & (moved <= ur5.upper))
    for q, m in zip(configs[:5], moved[:5], strict=True):
        np.testing.assert_allclose(
            frame_pose(ur5, q, "tool0").homogeneous,
            frame_pose(ur5, m, "tool0").homogeneous,
            atol=1e-9,
        )
    for shift in (-2 * np.pi, 2 * np.pi):
        other = moved + shift
        inside = (other >= ur5.lower) & (other <= ur5.upper)
        nearer = np.abs(other - ur5.home) < np.abs(moved - ur5.home) - 1e-9
        assert not (inside & nearer).any()


def test_the_camera_is_aimed_with_the_base_and_shoulder_held(ur5) -> None:
    """Held, they stay as they start, and the camera still has the target on its axis."""
    camera = DepthSensor.model_validate(WRIST_RECORD)
    target = np.array([0.45, 0.15, 0.85])
    q = look_at(ur5, camera, target, 0.3, ur5.home, held=HELD)
    assert q is not None
    np.testing.assert_array_equal(q[list(HELD)], ur5.home[list(HELD)])
    pose = sensor_pose(camera, ur5, q)
    assert np.linalg.norm(pose[:3, 3] + 0.3 * pose[:3, 2] - target) < 0.01


def test_a_robot_in_its_own_shadow_is_shown_what_holds_it(ur5, ur5_cell, ur5_world) -> None:
    """The arm at home: the joint moves unseen space alone refuses each give unseen voxels
    near the robot; two fixed cameras leave more of them than all five."""
    counts = []
    for names in (("cam-front", "cam-top"), None):
        fixed = [s for s in ur5_cell.sensors if s.pose is not None]
        fixed = [s for s in fixed if names is None or s.name in names]
        cell = ur5_cell.model_copy(update={"sensors": [*fixed, WRIST]})
        at_home = robot_meshes(ur5_world, ur5.home)
        observation = observe(cell, ur5_world, ur5.home)
        views = ActiveViews(ur5, cell, observation, Scene(cell, at_home), at_home, PlanOptions())
        exits = views._exits("drill-5", ur5.home)
        reach = views._samples["drill-5"].voxels(ur5.home, observation, slack=12)
        for region in exits:
            assert region.any() and not (region & ~views.unseen).any()
            assert not (region & ~reach).any(), "a move of EXIT meets what is near the robot"
        counts.append(int(np.logical_or.reduce(exits).sum()) if exits else 0)
    assert counts[0] > counts[1]
