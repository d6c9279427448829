"""Plan an order, then validate the plan in the ground-truth cell: the one path that the CLI's
``plan``, gRPC PlanCell and the demo take, on the CAD model or on the observed one.

The validation is evaluation (what the real cell would have met), and nothing it finds goes
back into the plan. In process, the replay starts when the plan is final; ``alongside``, a
forked process replays each segment as the plan appends it (``service.planning.alongside``:
for a command's own process, as the CLI's ``plan``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from robots.cell import Cell
from robots.robot import Robot
from robots.validation import ValidationReport, validate_plan
from service.planning.alongside import ReplayAlongside
from service.planning.cellplan import CellPlan, PlanOptions, plan_cell
from service.planning.observed import ObservedPlan, plan_observed
from service.planning.progress import counter, watching
from service.planning.progress import report as report_stage

World = Literal["cad", "observed"]


@dataclass(frozen=True)
class ValidatedPlan:
    plan: CellPlan
    validation: ValidationReport
    observed: ObservedPlan | None  # how the plan saw the cell; None on the CAD model
    validation_time: float  # s the replay took once the plan was final (alongside: the rest)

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
    alongside: bool = False,
) -> ValidatedPlan:
    """Plan ``order`` on the ``world`` model, then replay it in the ground-truth cell
    (``alongside``: in a forked process, each segment as it is planned).

    Raises PlanningError (TaskUnreachable for a task no IK solution reaches) when the order
    cannot be planned."""
    if not alongside:
        plan, observed = _plan(robot, cell, order, options, world, policy)
        began = time.perf_counter()
        segments = [s.segment for s in plan.segments]
        report = validate_plan(robot, cell, segments, progress=counter("replay"))
        return ValidatedPlan(plan, report, observed, time.perf_counter() - began)
    with ReplayAlongside(robot, cell) as replay:
        with watching(replay.send):
            plan, observed = _plan(robot, cell, order, options, world, policy)
        began = time.perf_counter()
        report_stage("replay", 0, len(plan.segments))
        report = replay.report(plan.segments)
        report_stage("replay", len(plan.segments), len(plan.segments))
        return ValidatedPlan(plan, report, observed, time.perf_counter() - began)


def _plan(
    robot: Robot,
    cell: Cell,
    order: list[str],
    options: PlanOptions | None,
    world: World,
    policy: str | None,
) -> tuple[CellPlan, ObservedPlan | None]:
    if world == "cad":
        return plan_cell(robot, cell, order, options), None
    report_stage("observing", 0, 0)  # the cameras, before the cell plan's stages
    observed = plan_observed(robot, cell, order, options, policy)
    return observed.plan, observed
