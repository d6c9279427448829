"""Views from files (`cellseq view`) and from a plan just made (`plan --view`, PlanCell,
`make demo`): inputs checked against each other, the scene built, the page rendered.

A plan for another cell or robot, or a validation file that is broken or of another plan,
raises a FileError naming the file and the field before anything is written.
"""

from __future__ import annotations

from pathlib import Path

from robots.cell import Cell, load_cell
from robots.collision import CollisionWorld
from robots.issues import Issue
from robots.observation import UNKNOWN, Observation, ObservedModel, observed_model
from robots.robot import Robot, load_robot
from robots.sensors import observe
from robots.sensors import robot_meshes as meshes_at
from robots.validation import Segment, ValidationReport, validate_plan
from service.planning.planfile import PlanFileError, PlanRecord, plan_segments, read_plan
from service.web.view3d.page import render_html
from service.web.view3d.scene import VoxelLayer, VoxelView, build_scene, validation_marks
from service.web.view3d.validation import read_validation, validation_from


def voxel_view(observation: Observation, model: ObservedModel, note: str = "") -> VoxelView:
    """The planner's voxel obstacles, one layer per kind; with the optimistic policy the
    unknown space too, shown as not avoided."""
    layers = [VoxelLayer(v.name.removeprefix("voxels:"), v.mask, True) for v in model.voxels]
    if not any(layer.name == "unknown" for layer in layers):
        layers.append(VoxelLayer("unknown", observation.state == UNKNOWN, False))
    return VoxelView(observation.origin, observation.size, layers, note)


def observed_at_home(robot: Robot, cell: Cell, summary: dict | None) -> VoxelView | None:
    """What the cell's cameras see with the robot at home, under the plan's policy (a plan
    file does not carry its voxels). A plan made on CAD alone, or a cell without a voxel
    grid, has none."""
    if cell.unknown_space.bounds is None or not cell.sensors or not cell.part:
        return None
    policy = (summary or {}).get("policy") or cell.unknown_space.policy
    world = CollisionWorld.for_cell(robot, cell, cell.part.tasks[0].tool)
    observation = observe(cell, world, robot.home)
    model = observed_model(cell, observation, meshes_at(world, robot.home), policy)
    views = len(observation.views)
    note = f"Voxels: the cell's cameras, {views} views with the robot at home ({policy})."
    if summary:
        planned = len(summary.get("views", []))
        if planned != views:
            note += (
                f" The plan saw the cell in {planned} views, this model in {views}: views"
                " taken while planning (active views) are not replayed here."
            )
        counts = {v.name: int(v.count) for v in model.voxels}
        recorded = summary.get("voxels") or {}
        if recorded and recorded != counts:
            note += f" The plan's model had {_counts(recorded)} voxels; this one {_counts(counts)}."
    return voxel_view(observation, model, note)


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{n} {name.removeprefix('voxels:')}" for name, n in counts.items())


def page_title(cell: Cell) -> str:
    return f"cellseq view: {cell.name}" + (f", part {cell.part.id}" if cell.part else "")


def view_from_files(
    cell_file: Path,
    plan_file: Path | None = None,
    validation_file: Path | None = None,
    part_file: Path | None = None,
) -> str:
    """The page for a cell file (its part replaced by ``part_file`` as in `cellseq plan
    --part`), optionally a plan file and its validation file."""
    from service.planning.cellpart import (
        with_part,  # the part's tools checked as `plan --part` does
    )

    cell = with_part(load_cell(cell_file), part_file)
    robot = load_robot(cell)
    segments, record = None, None
    if validation_file is not None and plan_file is None:
        message = "needs the plan it validates (--plan)"
        raise PlanFileError([Issue(validation_file.name, None, "", message)])
    if plan_file is not None:
        record = read_plan(plan_file)
        segments = fitted_segments(record, robot, cell, plan_file.name)
    marks = None
    if validation_file is not None:  # checked before the slow steps below
        record_v = read_validation(validation_file)
        marks = validation_marks(robot, cell, segments, record_v, validation_file.name)
    voxels = observed_at_home(robot, cell, record.observation if record else None)
    if record is not None and record.observation is None:
        voxels = None  # planned on CAD alone: the planner saw no voxels
    sources = {"cell": str(cell_file)}
    if part_file is not None:
        sources["part"] = str(part_file)
    if plan_file is not None:
        sources["plan"] = str(plan_file)
    if validation_file is not None:
        sources["validation"] = str(validation_file)
    scene = build_scene(
        cell,
        robot,
        segments,
        record.order if record else None,
        marks,
        voxels,
        [s.planner for s in record.segments] if record else None,
        sources,
    )
    return render_html(scene, page_title(cell))


SEGMENT_ISSUES = 3  # a plan of another cell has a wrong tool in every segment: say a few


def fitted_segments(record: PlanRecord, robot: Robot, cell: Cell, file: str) -> list[Segment]:
    """The plan's segments once it is known to be for this cell and robot."""
    problems = []
    if record.robot != robot.name:
        message = f"plan is for robot {record.robot!r}, not {robot.name!r}"
        problems.append(Issue(file, None, "robot", message))
    try:
        segments = plan_segments(record, robot, cell, file)
    except PlanFileError as e:
        problems += e.issues
    if problems:
        raise PlanFileError(_fewer_segment_issues(problems, file))
    return segments


def _fewer_segment_issues(issues: list[Issue], file: str) -> list[Issue]:
    per_segment = [i for i in issues if i.field.startswith("segments[")]
    if len(per_segment) <= SEGMENT_ISSUES:
        return issues
    rest = len(per_segment) - SEGMENT_ISSUES
    kept = [i for i in issues if i not in per_segment[SEGMENT_ISSUES:]]
    return [*kept, Issue(file, None, "segments", f"and {rest} more segments like these")]


def view_of_plan(
    robot: Robot,
    cell: Cell,
    segments: list[Segment],
    order: list[str],
    report: ValidationReport,
    planners: list[str] | None = None,
    voxels: VoxelView | None = None,
) -> str:
    """The page for a plan just made and validated, without files in between."""
    record = validation_from(report.to_json(), "validation")
    marks = validation_marks(robot, cell, segments, record, "validation")
    scene = build_scene(cell, robot, segments, order, marks, voxels, planners)
    return render_html(scene, page_title(cell))


def view_of_observed(robot: Robot, cell: Cell, observed, report: ValidationReport) -> str:
    """The page for a ``service.planning.observed.ObservedPlan``: its plan, its ``report`` (the
    ground-truth validation, made after the plan) and the voxel model the planner ended with."""
    plan = observed.plan
    voxels = voxel_view(
        observed.observation,
        observed.model,
        f"Voxels: the planner's model after {len(observed.observation.views)} views "
        f"({observed.policy}).",
    )
    return view_of_plan(
        robot,
        cell,
        [s.segment for s in plan.segments],
        plan.order,
        report,
        [s.planner for s in plan.segments],
        voxels,
    )


def view_of_cell_plan(robot: Robot, cell: Cell, plan, report=None, observed=None) -> str:
    """The page of a ``service.planning.cellplan.CellPlan``: of its observed run (``observed``, a
    ``service.planning.observed.ObservedPlan``) where it had one, else of the plan with ``report``
    (validated here on the ground truth when not given)."""
    segments = [s.segment for s in plan.segments]
    if report is None:
        report = validate_plan(robot, cell, segments, order=plan.order)
    if observed is not None:
        return view_of_observed(robot, cell, observed, report)
    planners = [s.planner for s in plan.segments]
    return view_of_plan(robot, cell, segments, plan.order, report, planners)
