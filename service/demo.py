"""The main job on the shipped example cells: check, order, observe, plan, validate, report.

For each example cell: the tasks' reachability, a nearest-neighbour order, the plan on the
observed model (CAD plus what the cameras see, unseen space by the cell's policy), and its
validation against the ground-truth cell (hidden obstacles included), re-observing where it
meets the unseen. Each cell gets a report folder: plan, validation and plots.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from robots.cell import load_cell
from robots.examplegen import CELLS
from robots.plots import plot_joints, plot_observation, plot_top_view
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from service.cellplan import PlanningError, PlanOptions
from service.observed import ObservedPlan, plan_observed
from service.ordering import resolve_order
from service.planfile import write_plan


@dataclass(frozen=True)
class CellDemo:
    cell: str
    robot: str
    part: str
    tasks: int
    reachable: int
    result: ObservedPlan | None
    plan_seconds: float | None
    failure: str  # why there is no plan, when there is none
    folder: Path


def run_demo(out: Path, say: Callable[[str], None]) -> list[CellDemo]:
    return [_one(path, out / path.stem, say) for path in sorted(CELLS.glob("*.yaml"))]


def _one(path: Path, folder: Path, say: Callable[[str], None]) -> CellDemo:
    folder.mkdir(parents=True, exist_ok=True)
    cell = load_cell(path)
    robot = load_robot(cell)
    say(f"{cell.name}: IK and collision checks for {len(cell.part.tasks)} tasks")
    reachable = sum(r.reachable for r in reach_tasks(robot, cell, worlds_for(robot, cell)))
    base = {
        "cell": cell.name,
        "robot": robot.name,
        "part": cell.part.id,
        "tasks": len(cell.part.tasks),
    }
    order = resolve_order("nearest", cell.part)
    say(f"{cell.name}: observing, planning on the observed model, validating on the ground truth")
    began = time.perf_counter()
    try:
        result = plan_observed(robot, cell, order, PlanOptions())
    except PlanningError as e:
        return CellDemo(
            **base,
            reachable=reachable,
            result=None,
            plan_seconds=None,
            failure=str(e),
            folder=folder,
        )
    seconds = time.perf_counter() - began
    write_plan(result.plan, folder / "plan.json", result.summary())
    (folder / "validation.json").write_text(json.dumps(result.validation.to_json(), indent=2))
    segments = [s.segment for s in result.plan.segments]
    plot_joints(robot, segments, folder / "joints.png")
    plot_top_view(robot, cell, segments, order, folder / "top_view.png")
    plot_observation(cell, result.observation, result.model, folder / "observation.png")
    return CellDemo(
        **base, reachable=reachable, result=result, plan_seconds=seconds, failure="", folder=folder
    )
