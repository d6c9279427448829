"""Views far from where the robot stands: the known-free tree grows toward the blocked goal,
and scouts are drawn over the whole joint range wherever the world given allows them."""

from __future__ import annotations

import numpy as np
from test_views import WRIST as WRIST_RECORD

from robots.cell import DepthSensor
from robots.nbv import draw_scouts, explore
from robots.observation import observed_model, unseen
from robots.sensors import observe, robot_meshes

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


def test_scouts_are_free_in_the_world_given_and_spread_over_the_joint_range(
    ur5, ur5_cell, ur5_world
) -> None:
    """Drawn for the unseen space two fixed cameras leave behind the arm at home: each free in
    the optimistic model, some far from home in joint space; none without a mounted camera."""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    cell = ur5_cell.model_copy(update={"sensors": [*fixed, WRIST]})
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    region = unseen(cell, observation, at_home)
    world = observed_model(cell, observation, at_home, "optimistic").world(ur5, cell, "drill-5")
    drawn = draw_scouts(ur5, cell, world, observation, region, np.random.default_rng(0))
    assert len(drawn.configs) > 10 and all(p is None for p in drawn.paths)
    assert world.valid_mask(drawn.configs).all()
    assert np.max(np.abs(drawn.configs - ur5.home), axis=1).max() > 2.0
    bare = cell.model_copy(update={"sensors": fixed})
    assert (
        len(draw_scouts(ur5, bare, world, observation, region, np.random.default_rng(0)).configs)
        == 0
    )
