"""Plan an order, then validate the plan in the ground-truth cell: the one path that the CLI's
``plan``, gRPC PlanCell and the demo take, on the CAD model or on the observed one.

The plan is final before the replay starts: the validation is evaluation (what the real cell
would have met), and nothing it finds goes back into the plan."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from robots.cell import Cell
from robots.robot import Robot
from robots.validation import ValidationReport, validate_plan
from service.planning.cellplan import CellPlan, PlanOptions, plan_cell
from service.planning.observed import ObservedPlan, plan_observed
from service.planning.progress import counter
from service.planning.progress import report as report_stage

World = Literal["cad", "observed"]


@dataclass(frozen=True)
class ValidatedPlan:
    plan: CellPlan
    validation: ValidationReport
    observed: ObservedPlan | None  # how the plan saw the cell; None on the CAD model
    validation_time: float  # s spent replaying in the ground truth

    def observation(self) -> dict | None:
        """What the plan file records of the observation (None on the CAD model)."""
        return self.observed.summary() if self.observed else None


def plan_and_validate(
    robot: Robot,
    cell: Cell,
    order: list[str],
    options: PlanOptions | None = None,
    world: World = "observed",
    policy: str | None = None,
) -> ValidatedPlan:
    """Plan ``order`` on the ``world`` model, then replay it in the ground-truth cell.

    Raises PlanningError (TaskUnreachable for a task no IK solution reaches) when the order
    cannot be planned."""
    observed = None
    if world == "cad":
        plan = plan_cell(robot, cell, order, options)
    else:
        report_stage("observing", 0, 0)  # the cameras, before the cell plan's stages
        observed = plan_observed(robot, cell, order, options, policy)
        plan = observed.plan
    began = time.perf_counter()
    segments = [s.segment for s in plan.segments]
    report = validate_plan(robot, cell, segments, progress=counter("replay"))
    return ValidatedPlan(plan, report, observed, time.perf_counter() - began)
