"""Plan an order, then validate the plan in the ground-truth cell: the one path that the CLI's
``plan``, gRPC PlanCell and the demo take, on the CAD model or on the observed one."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from robots.cell import Cell
from robots.robot import Robot
from robots.validation import ValidationReport, validate_plan
from service.planning.cellplan import CellPlan, PlanOptions, plan_cell
from service.planning.observed import ObservedPlan, plan_observed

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
    max_rounds: int = 3,
) -> ValidatedPlan:
    """Plan ``order`` on the ``world`` model and replay it in the ground-truth cell.

    Raises PlanningError (TaskUnreachable for a task no IK solution reaches) when the order
    cannot be planned."""
    if world == "cad":
        plan = plan_cell(robot, cell, order, options)
        began = time.perf_counter()
        report = validate_plan(robot, cell, [s.segment for s in plan.segments])
        return ValidatedPlan(plan, report, None, time.perf_counter() - began)
    began = time.perf_counter()
    observed = plan_observed(robot, cell, order, options, policy, max_rounds=max_rounds)
    wall = time.perf_counter() - began
    plan = observed.plan  # plan_observed validated (and re-observed) inside: the rest of its time
    return ValidatedPlan(
        plan, observed.validation, observed, wall - plan.planning_time - plan.timing_time
    )
