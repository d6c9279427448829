"""The main job on the shipped example cells: check, order, plan, validate, report.

For each example cell: the tasks' reachability, a nearest-neighbour order, the plan on the
CAD model, and its validation against the ground-truth cell (hidden obstacles included).
Each cell gets a report folder with the plan, the validation and the plots.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from robots.cell import load_cell
from robots.examplegen import CELLS
from robots.plots import plot_joints, plot_top_view
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from robots.sim import ValidationReport, validate_plan
from service.cellplan import PlanningError, PlanOptions, plan_cell
from service.ordering import resolve_order
from service.planfile import write_plan


@dataclass(frozen=True)
class CellDemo:
    cell: str
    robot: str
    part: str
    tasks: int
    reachable: int
    cycle_time: float | None
    plan_seconds: float | None
    validation: ValidationReport | None
    failure: str  # why there is no plan, when there is none
    folder: Path


def run_demo(out: Path, say: Callable[[str], None]) -> list[CellDemo]:
    return [_one(path, out / path.stem, say) for path in sorted(CELLS.glob("*.yaml"))]


def _one(path: Path, folder: Path, say: Callable[[str], None]) -> CellDemo:
    folder.mkdir(parents=True, exist_ok=True)
    cell = load_cell(path)
    robot = load_robot(cell)
    say(f"{cell.name}: IK and collision checks for {len(cell.part.tasks)} tasks")
    worlds = worlds_for(robot, cell)
    reachable = sum(r.reachable for r in reach_tasks(robot, cell, worlds))
    base = dict(
        cell=cell.name,
        robot=robot.name,
        part=cell.part.id,
        tasks=len(cell.part.tasks),
        reachable=reachable,
    )
    order = resolve_order("nearest", cell.part)
    say(f"{cell.name}: planning and timing every motion (nearest-neighbour order)")
    began = time.perf_counter()
    try:
        plan = plan_cell(robot, cell, order, PlanOptions(), worlds)
    except PlanningError as e:
        return CellDemo(
            **base,
            cycle_time=None,
            plan_seconds=None,
            validation=None,
            failure=str(e),
            folder=folder,
        )
    seconds = time.perf_counter() - began
    write_plan(plan, folder / "plan.json")
    say(f"{cell.name}: validating against the ground-truth cell")
    segments = [s.segment for s in plan.segments]
    report = validate_plan(robot, cell, segments)
    (folder / "validation.json").write_text(json.dumps(report.to_json(), indent=2))
    plot_joints(robot, segments, folder / "joints.png")
    plot_top_view(robot, cell, segments, order, folder / "top_view.png")
    return CellDemo(
        **base,
        cycle_time=plan.cycle_time,
        plan_seconds=seconds,
        validation=report,
        failure="",
        folder=folder,
    )
