"""Planned motions in random clutter, re-checked densely and by an independent checker."""

from __future__ import annotations

import pytest

from robots.collision import CollisionWorld
from robots.examples.clutter import TOOL, problems
from robots.motion import MotionOptions, densify, plan_motion
from robots.robot import load_robot


@pytest.mark.parametrize(("robot", "kind", "layout"), [("panda", "shelf", 3), ("ur5", "cage", 5)])
def test_clutter_paths_are_free_at_any_resolution(
    robot: str, kind: str, layout: int, coal_oracle, coal_free
) -> None:
    found = list(problems(robot, kind, layout, per_layout=3))
    assert len(found) == 3
    cell = found[0].cell
    arm = load_robot(cell)
    world = CollisionWorld.for_cell(arm, cell, TOOL)
    oracle = coal_oracle(arm, cell, TOOL, False)
    for p in found:
        result = plan_motion(world, p.start, p.goal, MotionOptions(time_limit=10.0))
        assert result.ok, result.describe()
        dense = densify(result.path, 0.001)
        assert world.valid_mask(dense).all()
        assert coal_free(arm, oracle, dense).all(), "the independent checker found a contact"
