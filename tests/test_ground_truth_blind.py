"""The planner never reads the ground truth: hidden obstacles that no camera sees change the
validation of a plan, never the plan."""

from __future__ import annotations

import json
from pathlib import Path

from planpoints import ball, on_the_path

from robots.cell import Cell
from robots.geometry import Pose
from robots.robot import Robot
from service.learning.ordering import resolve_order
from service.planning.planfile import write_plan
from service.planning.validated import ValidatedPlan, plan_and_validate

# Clock fields of a plan file: the only bytes two runs of one request may differ in.
WALL_CLOCK = {"created", "planning_time", "planning_cpu", "timing_time"}


def _without_wall_clock(value):
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [_without_wall_clock(v) for v in value]
    return value


def _plan(robot: Robot, cell: Cell, path: Path) -> tuple[bytes, ValidatedPlan]:
    """The plan file's bytes (wall clocks dropped) and the run."""
    run = plan_and_validate(robot, cell, resolve_order("nearest", cell.part), policy="optimistic")
    write_plan(run.plan, path, run.observation())
    record = _without_wall_clock(json.loads(path.read_text()))
    return json.dumps(record, sort_keys=True).encode(), run


def test_moving_unseen_hidden_obstacles_leaves_the_plan_byte_identical(
    ur5: Robot, ur5_cell: Cell, tmp_path: Path
) -> None:
    """No cameras, so no view of a hidden ball whether it lies far outside the cell or across
    the path the first plan took: the two plans are the same bytes, and only the validation
    (evaluation, after the plan) meets the ball. A planner that re-observed at the
    validation's contacts, as the old re-observation rounds did, replans around the ball and
    fails this test."""
    blind = ur5_cell.model_copy(update={"sensors": []})
    far = ball("unseen-ball", Pose(xyz=(20.0, 20.0, 0.5)))
    elsewhere, run_elsewhere = _plan(
        ur5, blind.model_copy(update={"hidden": [far]}), tmp_path / "a"
    )
    across = far.model_copy(update={"pose": on_the_path(ur5, run_elsewhere.plan)})
    in_the_way, run = _plan(ur5, blind.model_copy(update={"hidden": [across]}), tmp_path / "b")
    assert run_elsewhere.validation.valid
    assert {e.b for e in run.validation.collisions} == {"unseen-ball"}
    assert in_the_way == elsewhere
