"""The commands on cells and plans: ``check``, ``plan``, ``plan-motion``, ``validate``.

Each imports what it uses inside its body: the planner (OMPL, pinocchio) costs seconds to
import, and ``cellseq --help`` or a scripted ``cellseq check`` should not pay for it
(tests/test_cli_startup.py holds this).
"""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from robots.issues import FileError
from service.cli import render
from service.cli.errors import fail, fail_input
from service.cli.options import JsonFlag
from service.cli.render import out

if TYPE_CHECKING:
    from robots.cell import Cell
    from robots.robot import Robot
    from service.planning.cellplan import PlanOptions
    from service.planning.validated import ValidatedPlan


class Policy(StrEnum):
    conservative = "conservative"
    optimistic = "optimistic"


class WorldModel(StrEnum):
    observed = "observed"
    cad = "cad"


# Spelled out rather than read from robots.motion, which imports OMPL; an unknown name's
# error lists robots.motion.PLANNERS.
PLANNER_HELP = "RRTConnect, RRT, PRM, PRMstar, BITstar or InformedRRTstar"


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
        Path, typer.Argument(help="Cell YAML file, or a part file.", show_default=False)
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
        str, typer.Option(help="nearest, learned (needs --model), or given:ID,ID,...")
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
    reobserve: Annotated[
        int, typer.Option(help="Re-observation rounds when validation meets the unseen.")
    ] = 3,
    view_file: Annotated[
        Path | None,
        typer.Option("--view", help="Also write the 3-D view of the plan (HTML) here."),
    ] = None,
    as_json: JsonFlag = False,
) -> None:
    """Plan and time every motion for a task order, and write the plan JSON.

    Home, each task (a straight approach and retreat along its normal), home. The plan is
    made on the observed model (CAD geometry plus the cameras' voxels, unseen space by
    policy), validated on the ground truth, and where it meets something unseen the cell is
    looked at again and the motion replanned. Exits 1 when the order cannot be planned.

    Example: cellseq plan --cell robots/cells/ur5-drill-plate.yaml --order nearest --out plan.json

    Learned: cellseq plan --cell CELL.yaml --order learned --model model.json --out plan.json
    """
    from service.planning.cellplan import PlanningError
    from service.planning.planfile import write_plan
    from service.planning.validated import plan_and_validate

    try:
        cell_model, robot, tasks, options = _plan_inputs(
            cell, part, world, model, order, planner, time_limit, seed
        )
    except (FileError, ValueError) as e:
        fail_input(e, as_json)
    policy = unknown_space.value if unknown_space else None
    try:
        run = plan_and_validate(
            robot, cell_model, tasks, options, world.value, policy, max_rounds=reobserve
        )
    except PlanningError as e:
        fail(str(e), as_json)
    write_plan(run.plan, out_file, run.observation())
    if view_file is not None:
        from service.cli.view import write_plan_view

        write_plan_view(robot, cell_model, run, view_file)
    summary = _plan_summary(run, out_file, view_file)
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        render.print_plan(summary, run.validation)


def _plan_inputs(
    cell: Path,
    part: Path | None,
    world: WorldModel,
    model: str | None,
    order: str,
    planner: str | None,
    time_limit: float | None,
    seed: int | None,
) -> tuple[Cell, Robot, list[str], PlanOptions]:
    """The cell (with ``--part``), its robot, the order and the options of ``cellseq plan``;
    ValueError or FileError for any that is unusable, before anything is planned."""
    from robots.cell import load_cell
    from robots.motion import MotionOptions
    from robots.robot import load_robot
    from service.learning.ordering import resolve_order
    from service.learning.training import resolve_model
    from service.planning.cellpart import with_part
    from service.planning.cellplan import PlanOptions
    from service.planning.observed import OBSERVED_NEEDS_BOUNDS

    cell_model = with_part(load_cell(cell), part)
    if world is WorldModel.observed and cell_model.unknown_space.bounds is None:
        raise ValueError(f"{cell.name}: unknown_space.bounds: {OBSERVED_NEEDS_BOUNDS}")
    robot = load_robot(cell_model)
    learned = resolve_model(model, None) if model else None
    tasks = resolve_order(order, cell_model.part, learned)
    chosen = {"planner": planner, "time_limit": time_limit, "seed": seed}
    motion = MotionOptions.from_planning(
        cell_model.planning, **{k: v for k, v in chosen.items() if v is not None}
    )
    return cell_model, robot, tasks, PlanOptions(motion=motion)


def _plan_summary(run: ValidatedPlan, out_file: Path, view_file: Path | None) -> dict:
    """What ``cellseq plan`` reports of the plan it wrote (its --json document)."""
    result, report = run.plan, run.validation
    return {
        "plan": str(out_file),
        "view": str(view_file) if view_file else None,
        "order": result.order,
        "cycle_time": round(result.cycle_time, 3),
        "planning_time": round(result.planning_time, 3),
        "timing_time": round(result.timing_time, 3),
        "validation_time": round(run.validation_time, 3),
        "segments": len(result.segments),
        "valid": report.valid,
        "observation": run.observation(),
    }


def plan_motion_command(
    scene: Annotated[
        Path, typer.Argument(help="Scene YAML: a cell file; part and tools optional.")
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
    from service.planning.motionquery import parse_joints, run_query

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
        ends = parse_joints(start, "--start"), parse_joints(goal, "--goal")
        result = run_query(scene, *ends, tool, overrides)
    except (FileError, ValueError) as e:
        fail_input(e, as_json)
    if out_file is not None:
        out_file.write_text(json.dumps(result, indent=2))
    if not result["ok"]:  # the failure document; the whole result is in --out
        fail(result["message"], as_json)
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        out.print(
            f"{result['planner']}: {len(result['path'])} waypoints, planning "
            f"{result['planning_time']:.3f} s, total {result['total_time']:.3f} s"
        )


def validate(
    plan_file: Annotated[Path, typer.Argument(help="Plan JSON file.", show_default=False)],
    cell: Annotated[Path, typer.Option("--cell", help="Cell YAML file.", show_default=False)],
    part: Annotated[
        Path | None,
        typer.Option(help="The part file the plan was made for (as `cellseq plan --part`)."),
    ] = None,
    plots: Annotated[Path | None, typer.Option(help="Folder for PNG plots.")] = None,
    as_json: JsonFlag = False,
) -> None:
    """Replay a plan in the ground-truth cell at 1 ms and report what is wrong.

    The truth includes the hidden obstacles. The report: collisions, clearance, limit
    ratios, task poses, precedence, completeness and cycle time. A plan made with
    `cellseq plan --part P` is validated with the same `--part P`.

    Exits 0 for a valid plan, 1 for an invalid one, 2 for an unreadable plan or cell.

    Example: cellseq validate plan.json --cell robots/cells/ur5-drill-plate.yaml --plots plots/
    """
    from robots.cell import CellError, load_cell
    from robots.robot import load_robot
    from robots.validation import validate_plan
    from service.planning.cellpart import with_part
    from service.planning.planfile import PlanFileError, plan_segments, read_plan

    try:
        model = with_part(load_cell(cell), part)
        robot = load_robot(model)
        record = read_plan(plan_file)
        segments = plan_segments(record, robot, model, plan_file.name)
    except (CellError, PlanFileError) as e:
        fail_input(e, as_json)
    report = validate_plan(robot, model, segments, order=record.order)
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
