"""The planner never reads the ground truth: hidden obstacles that no camera sees change the
validation of a plan, never the plan."""

from __future__ import annotations

import json
from pathlib import Path

from robots.cell import Cell
from robots.geometry import Pose
from robots.robot import Robot
from service.learning.ordering import resolve_order
from service.planning.planfile import write_plan
from service.planning.validated import plan_and_validate

# Wall-clock fields of a plan file: the only bytes two runs of one request may differ in.
WALL_CLOCK = {"created", "planning_time", "timing_time"}


def _without_wall_clock(value):
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [_without_wall_clock(v) for v in value]
    return value


def _plan_bytes(robot: Robot, cell: Cell, path: Path) -> tuple[bytes, list[str]]:
    """The plan file's bytes (wall clocks dropped) and the obstacles its validation met."""
    run = plan_and_validate(robot, cell, resolve_order("nearest", cell.part), policy="optimistic")
    write_plan(run.plan, path, run.observation())
    record = _without_wall_clock(json.loads(path.read_text()))
    met = sorted({e.b for e in run.validation.collisions})
    return json.dumps(record, sort_keys=True).encode(), met


def test_moving_unseen_hidden_obstacles_leaves_the_plan_byte_identical(
    ur5: Robot, ur5_cell: Cell, tmp_path: Path
) -> None:
    """No cameras, so no view of the hidden cable whether it hangs across the plan's path or far
    outside the cell: the two plans are the same bytes, and only the validation (evaluation, after
    the plan) meets the cable. A planner that re-observed at the validation's contacts, as the old
    re-observation rounds did, replans the first cell and fails this test."""
    cable = next(h for h in ur5_cell.hidden if h.name == "cable")
    far = cable.model_copy(update={"pose": Pose(xyz=(20.0, 20.0, 0.5))})
    in_the_way = ur5_cell.model_copy(update={"sensors": [], "hidden": [cable]})
    elsewhere = ur5_cell.model_copy(update={"sensors": [], "hidden": [far]})
    plan_in_the_way, met = _plan_bytes(ur5, in_the_way, tmp_path / "in-the-way.json")
    plan_elsewhere, met_elsewhere = _plan_bytes(ur5, elsewhere, tmp_path / "elsewhere.json")
    assert met == ["cable"], f"the cable must be in the way for the test to mean anything: {met}"
    assert met_elsewhere == []
    assert plan_in_the_way == plan_elsewhere
