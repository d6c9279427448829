"""The commands on cells and plans: ``check``, ``plan``, ``plan-motion``, ``validate``.

Each imports what it uses inside its body: the planner (OMPL, pinocchio) costs seconds to
import, and ``cellseq --help`` or a scripted ``cellseq check`` should not pay for it
(tests/test_cli_startup.py holds this).
"""

from __future__ import annotations

import json
import time
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from robots.issues import FileError
from service.cli import preflight, progress, render
from service.cli.errors import fail, fail_input
from service.cli.learn import AllowMissingFlag, Decoding, DecodingOption
from service.cli.options import JsonFlag, QuietFlag
from service.cli.render import out, plural

if TYPE_CHECKING:
    from robots.cell import Cell
    from robots.robot import Robot
    from sequencing import Model
    from service.planning.cellplan import PlanOptions
    from service.planning.validated import ValidatedPlan


class Policy(StrEnum):
    conservative = "conservative"
    optimistic = "optimistic"


class WorldModel(StrEnum):
    observed = "observed"
    cad = "cad"


PLANNER_HELP = ", ".join(preflight.PLANNERS)


UnknownSpaceOption = Annotated[
    Policy | None,
    typer.Option(
        help="Unseen space: conservative = obstacle, optimistic = free. Default: the cell's."
    ),
]
WorldOption = Annotated[
    WorldModel,
    typer.Option(help="observed: CAD + what the cameras see; cad: the CAD model alone."),
]


def register(app: typer.Typer) -> None:
    """Add ``check``, ``plan``, ``plan-motion`` and ``validate`` to ``app``."""
    app.command()(check)
    app.command()(plan)
    app.command("plan-motion")(plan_motion_command)
    app.command()(validate)


def check(
    cell: Annotated[
        Path,
        typer.Argument(metavar="CELL", help="Cell YAML file, or a part file.", show_default=False),
    ],
    as_json: JsonFlag = False,
) -> None:
    """Validate a cell file and report, per task, whether the robot reaches it without collision.

    A part file on its own (tasks, no robot) is validated for sequencing: every problem as
    FILE:LINE: field: message, then what sequencing sees (attributes, neighbours, precedence,
    candidate features). Geometry is needed only where the part is planned in a cell.
    Exits 0 when the file is valid (whatever the reachability), 2 when it is not.

    Example: cellseq check robots/cells/ur5-drill-plate.yaml --json
    """
    try:
        preflight.existing_file(cell, "CELL")
    except preflight.ArgumentError as e:
        fail_input(e, as_json)
    from robots.cell import CellError, is_part_file
    from service.planning.checks import PartCheck, check_cell, check_part

    try:
        report = check_part(cell) if is_part_file(cell) else check_cell(cell)
    except CellError as e:
        fail_input(e, as_json)
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
    elif isinstance(report, PartCheck):
        render.print_part_check(report)
    else:
        render.print_check(report, detail=True)


def plan(
    cell: Annotated[Path, typer.Option("--cell", help="Cell YAML file.", show_default=False)],
    out_file: Annotated[
        Path, typer.Option("--out", help="Plan JSON to write.", show_default=False)
    ],
    order: Annotated[
        str,
        typer.Option(
            help="nearest (one tool at a time, the nearest task next), learned (needs "
            "--model), or given:ID,ID,... (a prefix is completed by the model, else nearest)."
        ),
    ] = "nearest",
    model: Annotated[
        str | None,
        typer.Option(help="Model JSON file or stored NAME or NAME@VERSION, for --order learned."),
    ] = None,
    part: Annotated[
        Path | None,
        typer.Option(help="Plan this part file in the cell instead of the cell's part."),
    ] = None,
    planner: Annotated[
        str | None,
        typer.Option(help=f"OMPL planner: {PLANNER_HELP}. Default: the cell's planning section."),
    ] = None,
    time_limit: Annotated[
        float | None, typer.Option(help="Seconds per motion for the planner (default 1).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="OMPL random seed (>= 1; default 1).")] = None,
    unknown_space: UnknownSpaceOption = None,
    world: WorldOption = WorldModel.observed,
    view_file: Annotated[
        Path | None,
        typer.Option("--view", help="Also write the 3-D view of the plan (HTML) here."),
    ] = None,
    validation_file: Annotated[
        Path | None,
        typer.Option(
            "--validation",
            help="Also write the ground-truth validation here (as cellseq validate --json).",
        ),
    ] = None,
    decoding: DecodingOption = None,
    allow_missing_features: AllowMissingFlag = False,
    quiet: QuietFlag = False,
    as_json: JsonFlag = False,
) -> None:
    """Plan and time every motion for a task order, and write the plan JSON.

    Home, each task (a straight approach and retreat along its normal), home. The plan is
    made on the observed model (CAD geometry plus the cameras' voxels, unseen space by
    policy); the finished plan is then validated on the simulated ground-truth cell, which
    the planner never sees. The verdict is printed, and with --validation written, from
    that one replay. Exits 1 when the order cannot be planned.

    Example: cellseq plan --cell robots/cells/ur5-drill-plate.yaml --order nearest --out plan.json

    Learned: cellseq plan --cell CELL.yaml --order learned --model model.json --out plan.json
    """
    began = time.perf_counter()
    try:  # every path and option before the planner (OMPL, pinocchio) or torch is imported
        preflight.existing_file(cell, "--cell")
        if part is not None:
            preflight.existing_file(part, "--part")
        kind = preflight.order_kind(order, model is not None)
        if model is not None:
            _model_exists(model, kind)
        for given, flag in (
            (out_file, "--out"),
            (view_file, "--view"),
            (validation_file, "--validation"),
        ):
            if given is not None:
                preflight.writable_at(given, flag)
        preflight.planner(planner)
        preflight.positive(time_limit, "--time-limit")
        preflight.at_least(seed, 1, "--seed")
    except preflight.ArgumentError as e:
        fail_input(e, as_json)
    from service.planning.cellplan import PlanningError
    from service.planning.planfile import write_plan
    from service.planning.progress import reporting
    from service.planning.validated import plan_and_validate

    clock = _Clock(began)
    with progress.shown(quiet) as listener, reporting(listener):
        clock.lap("imports")
        try:
            cell_model, robot, learned, options = _plan_inputs(
                cell, part, world, model, planner, time_limit, seed
            )
            clock.lap("loading")
            tasks = _order(order, cell_model, learned, decoding, allow_missing_features)
            clock.lap("ordering")
        except (FileError, ValueError) as e:
            fail_input(e, as_json)
        policy = unknown_space.value if unknown_space else None
        try:
            run = plan_and_validate(  # the replay in a second process, as the plan is made
                robot, cell_model, tasks, options, world.value, policy, alongside=True
            )
        except PlanningError as e:
            fail(str(e), as_json)
        clock.split_plan(run)
        write_plan(run.plan, out_file, run.observation())
        if validation_file is not None:
            _write_json(validation_file, run.validation.to_json())
        if view_file is not None:
            from service.cli.view import write_plan_view

            write_plan_view(robot, cell_model, run, view_file)
        clock.lap("writing")
    summary = _plan_summary(run, out_file, view_file, validation_file, clock.laps)
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        render.print_plan(summary, run.validation)


class _Clock:
    """Where a command's wall time went, lap by lap: the laps add up to the whole."""

    def __init__(self, began: float):
        self.began = self.last = began
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + now - self.last
        self.last = now

    def split_plan(self, run: ValidatedPlan) -> None:
        """The plan-and-validate lap in its parts: OMPL's planning, TOPPRA's timing and the
        replay's wait after the plan (it runs alongside) as the plan measured them, and the
        rest: IK and approaches, the cameras and the observed model, the checks of the timed
        motions."""
        now = time.perf_counter()
        plan = run.plan
        known = {
            "motion planning": plan.planning_time,
            "timing": plan.timing_time,
            "validation": run.validation_time,
        }
        self.laps["IK and sensing"] = max(now - self.last - sum(known.values()), 0.0)
        self.laps.update(known)
        self.last = now


def _model_exists(model: str, order_kind: str) -> None:
    """A --model given as a path must be a file; one given as an id must be in the store."""
    if order_kind == "nearest":
        raise preflight.ArgumentError("--model is for --order learned or a given: prefix")
    if preflight.file_or_id(model, "--model", "a stored model, NAME or NAME@VERSION") is None:
        from service.learning.storeids import StoreError, check_ids

        try:
            check_ids(None, None, model)
        except StoreError as e:
            raise preflight.ArgumentError(f"--model: {e}") from None


def _write_json(path: Path, document: dict) -> None:
    """Write atomically: a file on disk is never half a document."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(json.dumps(document, indent=2))
    partial.replace(path)


def _plan_inputs(
    cell: Path,
    part: Path | None,
    world: WorldModel,
    model: str | None,
    planner: str | None,
    time_limit: float | None,
    seed: int | None,
) -> tuple[Cell, Robot, Model | None, PlanOptions]:
    """The cell (with ``--part``), its robot, the model and the options of ``cellseq plan``;
    ValueError or FileError for any that is unusable, before anything is planned."""
    from robots.cell import load_cell
    from robots.motion import MotionOptions
    from robots.robot import load_robot
    from service.planning.cellpart import with_part
    from service.planning.cellplan import PlanOptions
    from service.planning.observed import OBSERVED_NEEDS_BOUNDS

    cell_model = with_part(load_cell(cell), part)
    if world is WorldModel.observed and cell_model.unknown_space.bounds is None:
        raise ValueError(f"{cell}: unknown_space.bounds: {OBSERVED_NEEDS_BOUNDS}")
    robot = load_robot(cell_model)
    learned = None
    if model is not None:
        from service.learning.training import resolve_model

        learned = resolve_model(model, None)
    chosen = {"planner": planner, "time_limit": time_limit, "seed": seed}
    motion = MotionOptions.from_planning(
        cell_model.planning, **{k: v for k, v in chosen.items() if v is not None}
    )
    return cell_model, robot, learned, PlanOptions(motion=motion)


def _order(
    spec: str, cell: Cell, model: Model | None, decoding: Decoding | None, allow_missing: bool
) -> list[str]:
    from service.learning.ordering import resolve_order

    how = decoding.value if decoding else None
    return resolve_order(spec, cell.require_part(), model, how, allow_missing)


def _plan_summary(
    run: ValidatedPlan,
    out_file: Path,
    view_file: Path | None,
    validation_file: Path | None,
    laps: dict[str, float],
) -> dict:
    """What ``cellseq plan`` reports of the plan it wrote (its --json document)."""
    result, report = run.plan, run.validation
    return {
        "plan": str(out_file),
        "view": str(view_file) if view_file else None,
        "validation": str(validation_file) if validation_file else None,
        "order": result.order,
        "cycle_time": round(result.cycle_time, 3),
        "planning_time": round(result.planning_time, 3),
        "timing_time": round(result.timing_time, 3),
        "validation_time": round(run.validation_time, 3),
        "seconds": {k: round(v, 3) for k, v in laps.items()},
        "wall_time": round(sum(laps.values()), 3),
        "segments": len(result.segments),
        "tool_changes": sum(s.segment.kind == "tool_change" for s in result.segments),
        "valid": report.valid,
        "clearance": {  # m in the ground truth, as the validation file's (None: no such motion)
            "transit": _finite(report.transit_clearance),
            "task": _finite(report.task_clearance),
        },
        "observation": run.observation(),
    }


def _finite(value: float) -> float | None:
    return round(value, 6) if value != float("inf") else None


def plan_motion_command(
    scene: Annotated[
        Path,
        typer.Argument(metavar="SCENE", help="Scene YAML: a cell file; part and tools optional."),
    ],
    start: Annotated[
        str, typer.Option(help="Start joint values, comma-separated.", show_default=False)
    ],
    goal: Annotated[
        str, typer.Option(help="Goal joint values, comma-separated.", show_default=False)
    ],
    tool: Annotated[str | None, typer.Option(help="Mount this tool of the scene.")] = None,
    planner: Annotated[str | None, typer.Option(help=f"OMPL planner: {PLANNER_HELP}.")] = None,
    time_limit: Annotated[float | None, typer.Option(help="Seconds for the search.")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed (>= 1).")] = None,
    range_: Annotated[float | None, typer.Option("--range", help="Longest tree step, rad.")] = None,
    goal_bias: Annotated[
        float | None, typer.Option(help="Share of samples at the goal (RRT), [0, 1].")
    ] = None,
    intermediate_states: Annotated[
        bool | None, typer.Option(help="Keep the states inside each tree step (RRT family).")
    ] = None,
    simplify_time: Annotated[
        float | None, typer.Option(help="Seconds for simplifying the path found.")
    ] = None,
    resolution: Annotated[
        float | None, typer.Option(help="Largest joint step between checked states, rad.")
    ] = None,
    timed: Annotated[
        bool,
        typer.Option(
            "--time/--no-time",
            help="Also time the path (TOPPRA, the robot's limits), as gRPC PlanMotion does.",
        ),
    ] = False,
    out_file: Annotated[
        Path | None, typer.Option("--out", help="Write the result JSON here.")
    ] = None,
    as_json: JsonFlag = False,
) -> None:
    """Plan one collision-free joint motion in a scene of a robot and obstacles.

    Options not given come from the scene's planning section, then the defaults
    (docs/formats.md). The path is certified collision-free between its waypoints. Exits 1
    when there is no motion (an end in collision or out of limits, or none found in time).

    Example: cellseq plan-motion scene.yaml --start 0,-1.9,1.9,-1.57,-1.57,0
    --goal 1,-1.5,1.5,-1.57,-1.57,0
    """
    try:
        preflight.existing_file(scene, "SCENE")
        preflight.planner(planner)
        preflight.positive(time_limit, "--time-limit")
        preflight.at_least(seed, 1, "--seed")
        if out_file is not None:
            preflight.writable_at(out_file, "--out")
        ends = preflight.joints(start, "--start"), preflight.joints(goal, "--goal")
    except preflight.ArgumentError as e:
        fail_input(e, as_json)
    from service.planning.motionquery import run_query

    overrides = {
        "planner": planner,
        "time_limit": time_limit,
        "seed": seed,
        "range": range_,
        "goal_bias": goal_bias,
        "intermediate_states": intermediate_states,
        "simplify_time": simplify_time,
        "resolution": resolution,
    }
    try:
        result = run_query(scene, *ends, tool, overrides, timed)
    except (FileError, ValueError) as e:
        fail_input(e, as_json)
    if out_file is not None:
        out_file.write_text(json.dumps(result, indent=2))
    if not result["ok"]:  # the failure document; the whole result is in --out
        fail(result["message"], as_json)
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        timing = ""
        if result.get("trajectory"):
            timing = (
                f"; timed: {result['trajectory']['duration']:.3f} s of motion "
                f"(timing {result['timing_time']:.3f} s)"
            )
        out.print(
            f"{result['planner']}: {plural(len(result['path']), 'waypoint')}, planning "
            f"{result['planning_time']:.3f} s, total {result['total_time']:.3f} s{timing}",
            highlight=False,
            soft_wrap=True,
        )


def validate(
    plan_file: Annotated[
        Path, typer.Argument(metavar="PLAN_FILE", help="Plan JSON file.", show_default=False)
    ],
    cell: Annotated[Path, typer.Option("--cell", help="Cell YAML file.", show_default=False)],
    part: Annotated[
        Path | None,
        typer.Option(help="The part file the plan was made for (as `cellseq plan --part`)."),
    ] = None,
    plots: Annotated[Path | None, typer.Option(help="Folder for PNG plots.")] = None,
    quiet: QuietFlag = False,
    as_json: JsonFlag = False,
) -> None:
    """Replay a plan in the ground-truth cell at 1 ms and report what is wrong.

    The truth includes the hidden obstacles. The report: collisions, clearance, limit
    ratios, task poses, precedence, completeness and cycle time. A plan made with
    `cellseq plan --part P` is validated with the same `--part P`.

    Exits 0 for a valid plan, 1 for an invalid one, 2 for an unreadable plan or cell.

    Example: cellseq validate plan.json --cell robots/cells/ur5-drill-plate.yaml --plots plots/
    """
    try:  # before the cell's loader (pinocchio, trimesh) is imported
        preflight.existing_file(plan_file, "PLAN_FILE")
        preflight.existing_file(cell, "--cell")
        if part is not None:
            preflight.existing_file(part, "--part")
    except preflight.ArgumentError as e:
        fail_input(e, as_json)
    from robots.cell import CellError, load_cell
    from robots.robot import load_robot
    from robots.validation import validate_plan
    from service.planning.cellpart import with_part
    from service.planning.planfile import PlanFileError, plan_segments, read_plan
    from service.planning.progress import counter, reporting

    try:
        model = with_part(load_cell(cell), part)
        robot = load_robot(model)
        record = read_plan(plan_file)
        segments = plan_segments(record, robot, model, plan_file.name)
    except (CellError, PlanFileError) as e:
        fail_input(e, as_json)
    with progress.shown(quiet) as listener, reporting(listener):
        report = validate_plan(
            robot, model, segments, order=record.order, progress=counter("replay")
        )
    if plots is not None:
        from robots.plots import plot_joints, plot_top_view

        plots.mkdir(parents=True, exist_ok=True)
        plot_joints(robot, segments, plots / "joints.png")
        plot_top_view(robot, model, segments, record.order, plots / "top_view.png")
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        render.print_validation(report)
    raise typer.Exit(0 if report.valid else 1)
