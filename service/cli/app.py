"""The ``cellseq`` command line. Exit codes: 0 ok, 1 failure, 2 bad usage or bad input.

Each command imports what it uses inside its body: torch, OMPL, matplotlib, trimesh and the
store cost seconds to import, and ``cellseq --help`` or a scripted ``cellseq check`` should
not pay for the planner or the learner (tests/test_cli_startup.py holds this).
"""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer
from rich.console import Console
from rich.table import Table

from robots.issues import FileError
from service.cli import feedback as feedback_cli
from service.cli import operations as operations_cli
from service.cli import serve as serve_cli
from service.cli import store as store_cli
from service.cli import view as view_cli
from service.cli.errors import ReportStoreFailures, fail_input

if TYPE_CHECKING:
    from robots.validation import ValidationReport
    from service.planning.checks import CellCheck, PartCheck

app = typer.Typer(
    cls=ReportStoreFailures,
    help="Learn task orders from demonstrations and plan robot cell motions for them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)


class Policy(StrEnum):
    conservative = "conservative"
    optimistic = "optimistic"


class WorldModel(StrEnum):
    observed = "observed"
    cad = "cad"


# Spelled out rather than read from robots.motion, which imports OMPL; an unknown name's
# error lists robots.motion.PLANNERS.
PLANNER_HELP = "RRTConnect, RRT, PRM, PRMstar, BITstar or InformedRRTstar"

JsonFlag = Annotated[
    bool, typer.Option("--json", help="Print one JSON document instead of tables.")
]


@app.command()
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
        _print_part_check(report)
    else:
        _print_check(report, detail=True)


def _print_part_check(report: PartCheck) -> None:
    out.print(f"[green]valid[/] part {report.part}: {report.tasks} tasks")
    facts = {
        "tools": ", ".join(report.tools),
        "attributes": ", ".join(f"{k} ({n})" for k, n in report.attributes.items()) or "none",
        "categories": ", ".join(f"{k} ({n})" for k, n in report.categories.items()) or "none",
        "neighbours": f"{report.edge_neighbors} edge pairs"
        + (" (weighted)" if report.weighted_edges else "")
        + f", {report.corner_neighbors} corner pairs",
        "precedence": f"{report.precedence} after-edges",
        "geometry": "yes" if report.geometry else "none (sequencing only)",
        "candidate features": str(report.candidate_features),
    }
    for key, value in facts.items():
        out.print(f"  {key}: {value}")


@app.command()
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
    unknown_space: Annotated[
        Policy | None,
        typer.Option(
            help="Unseen space: conservative = obstacle, optimistic = free. Default: the cell's."
        ),
    ] = None,
    world: Annotated[
        WorldModel,
        typer.Option(help="observed: CAD + what the cameras see; cad: the CAD model alone."),
    ] = WorldModel.observed,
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
    from robots.cell import load_cell
    from robots.motion import MotionOptions
    from robots.robot import load_robot
    from service.learning.ordering import OrderError, resolve_order
    from service.learning.training import resolve_model
    from service.planning.cellpart import with_part
    from service.planning.cellplan import PlanningError, PlanOptions, plan_cell
    from service.planning.observed import OBSERVED_NEEDS_BOUNDS, plan_observed
    from service.planning.planfile import write_plan

    try:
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
        options = PlanOptions(motion=motion)
    except (FileError, OrderError, ValueError) as e:
        fail_input(e, as_json)
    observation = observed = None
    try:
        if world is WorldModel.cad:
            result = plan_cell(robot, cell_model, tasks, options)
        else:
            policy = unknown_space.value if unknown_space else None
            observed = plan_observed(
                robot, cell_model, tasks, options, policy, max_rounds=reobserve
            )
            result, observation = observed.plan, observed.summary()
    except PlanningError as e:
        _fail(str(e), as_json)
    write_plan(result, out_file, observation)
    if view_file is not None:
        view_cli.write_plan_view(robot, cell_model, result, observed, view_file)
    summary = {
        "plan": str(out_file),
        "view": str(view_file) if view_file else None,
        "order": result.order,
        "cycle_time": round(result.cycle_time, 3),
        "planning_time": round(result.planning_time, 3),
        "timing_time": round(result.timing_time, 3),
        "segments": len(result.segments),
        "observation": observation,
    }
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    if observation:
        _print_observation(observation)
    out.print(f"order ({len(tasks)} tasks): {' '.join(result.order)}")
    out.print(
        f"{len(result.segments)} segments, cycle time [bold]{result.cycle_time:.1f} s[/], "
        f"planning {result.planning_time:.2f} s, timing {result.timing_time:.2f} s -> {out_file}"
    )
    if view_file is not None:
        out.print(f"3-D view -> {view_file}")


@app.command("plan-motion")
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
    if as_json:
        print(json.dumps(result, indent=2))
    elif result["ok"]:
        out.print(
            f"{result['planner']}: {len(result['path'])} waypoints, planning "
            f"{result['planning_time']:.3f} s, total {result['total_time']:.3f} s"
        )
    if not result["ok"]:
        _fail(result["message"], as_json)


@app.command()
def train(
    demos: Annotated[
        Path | None, typer.Option(help="Demo JSONL file (else: the store's demos).")
    ] = None,
    parts: Annotated[
        Path | None, typer.Option(help="Folder of the demos' part files (with --demos).")
    ] = None,
    out_file: Annotated[Path | None, typer.Option("--out", help="Model JSON to write.")] = None,
    name: Annotated[
        str | None, typer.Option(help="Store the model under this name (a new version).")
    ] = None,
    db: Annotated[
        str | None, typer.Option(help="Store URL (default: $CELLSEQ_DB or the user store).")
    ] = None,
    part_ids: Annotated[
        list[str] | None, typer.Option("--part", help="Train on these stored parts only.")
    ] = None,
    features: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated feature names (docs/sequencing.md). Default: chosen "
            "automatically among every candidate the parts support."
        ),
    ] = None,
    reward: Annotated[str, typer.Option(help="linear or mlp.")] = "linear",
    l2: Annotated[float, typer.Option(help="L2 regularization weight.")] = 1e-3,
    holdout: Annotated[
        float, typer.Option(help="Share of the demos held out for early stopping (0: none).")
    ] = 0.0,
    cv: Annotated[
        bool,
        typer.Option(
            "--cv/--no-cv",
            help="Leave-one-part-out figures of the model and the baselines (retrains per fold).",
        ),
    ] = True,
    preference_weight: Annotated[
        float | None,
        typer.Option(
            help="Worth of one stored preference choice in demo steps (default: chosen by "
            "cross-validation among 0, 2, 8, 32).",
            min=0.0,
        ),
    ] = None,
    judge_rationality: Annotated[
        float | None,
        typer.Option(
            help="How far the reviewers' answers follow the reward, 1 as far as the "
            "demonstrators' choices (default: chosen with the weight among 1, 0.25, 0.0625).",
            min=1e-6,
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed for the held-out split and sampling.")] = 0,
    server: Annotated[
        str | None,
        typer.Option(
            help="Train on this planning server's store instead (HOST:PORT, cellseq serve), "
            "as a long-running operation: its progress, then the same report."
        ),
    ] = None,
    detach: Annotated[
        bool,
        typer.Option(
            help="With --server: print the operation's name and return at once "
            "(cellseq operations wait NAME attaches again)."
        ),
    ] = False,
    as_json: JsonFlag = False,
) -> None:
    """Learn a MaxEnt IRL reward over sequencing features from demonstrated orders.

    From files (--demos and --parts) or from the store's demos (cellseq ingest) and
    preferences (cellseq prefer); the model goes to --out, to the store under --name
    (versioned, never overwritten), or both. One demo per part is enough, and a part with
    preferences needs none; without --features the features are chosen by leave-one-part-
    out cross-validation.

    Example: cellseq train --demos robots/cells/demos/plates.jsonl
    --parts robots/cells/parts/plates --out plates.model.json
    """
    if server is not None:
        from service.cli.operations import remote_train

        local = {"--demos": demos, "--parts": parts, "--out": out_file, "--db": db}
        local |= {
            "--preference-weight": preference_weight,
            "--judge-rationality": judge_rationality,
        }
        local |= {"--l2": l2 != 1e-3 or None, "--holdout": holdout or None}
        given = [flag for flag, value in local.items() if value is not None]
        if given:
            fail_input(ValueError(f"--server trains on the server: not with {given}"), as_json)
        remote_train(server, name, part_ids, features, reward, seed, cv, detach, as_json)
        return
    from sequencing import TrainConfig
    from sequencing.threads import set_torch_threads
    from service.learning.training import (
        data_from_files,
        data_from_store,
        train_model,
        training_report,
    )
    from service.store import StoreError, open_store, save_model

    set_torch_threads()
    try:
        if out_file is None and name is None:
            raise ValueError("give --out MODEL.json, --name NAME, or both")
        if (demos is None) != (parts is None):
            raise ValueError("--demos and --parts go together")
        named = tuple(f.strip() for f in features.split(",") if f.strip()) if features else None
        config = TrainConfig(
            features=named,
            reward=reward,
            l2=l2,
            holdout=holdout,
            preference_weight=preference_weight,
            judge_rationality=judge_rationality,
            seed=seed,
        )
        if demos is not None:
            data = data_from_files(demos, parts)
        else:
            data = data_from_store(db, part_ids or None)
        model = train_model(data, config, cv)
    except (FileError, StoreError, ValueError) as e:
        fail_input(e, as_json)
    report = training_report(model, data.summary)
    if out_file is not None:
        model.save(out_file)
        report["model"] = str(out_file)
    if name is not None:
        report["stored"] = f"{name}@{save_model(open_store(db), model, name, data.summary)}"
    if as_json:
        print(json.dumps(report, indent=2, default=str))
        return
    _print_training(report)


def _print_training(report: dict) -> None:
    from sequencing.evaluation import METRICS as CV_METRICS

    out.print(f"trained -> {report.get('model', '')} {report.get('stored', '')}".rstrip())
    reward = report["reward"]
    if reward["kind"] == "linear":
        table = Table("feature", "weight", title=reward["description"])
        for feature, weight in reward["weights"].items():
            table.add_row(feature, f"{weight:+.3f}")
        out.print(table)
    else:
        out.print(f"{reward['description']}; features: {', '.join(report['features'])}")
    for key, value in report["likelihood"].items():
        if value is not None:
            out.print(f"{key}: {value:.3f}")
    decoding = report.get("decoding")
    if decoding and decoding["demo_accuracy"]:
        accuracy = decoding["demo_accuracy"]
        out.print(
            f"orders: {'step by step' if decoding['policy'] == 'steps' else 'as a plan'} "
            f"(position accuracy on the demos: plan {accuracy['plan']:.2f}, "
            f"steps {accuracy['steps']:.2f}, a part left out)"
        )
    prefs = report.get("preferences")
    if prefs:
        choice = prefs["weight_choice"]
        how = "given" if choice is None else "cross-validated" if choice["scores"] else "default"
        out.print(
            f"preferences: {prefs['count']} ({prefs['factors']} choices), weight "
            f"{prefs['weight']:g} demo steps each ({how}), log-likelihood per choice "
            f"{prefs['train_log_likelihood_per_factor']:.3f}"
        )
    cv = report.get("cross_validation")
    if cv:
        table = Table(
            "held out",
            *(m.replace("_", " ") for m in CV_METRICS),
            title=f"leave-one-part-out: {cv['folds']} folds, {cv['demos']} demos",
        )
        for method, values in cv["methods"].items():
            table.add_row(method.replace("_", " "), *(f"{values[m]:.2f}" for m in CV_METRICS))
        out.print(table)


@app.command()
def sequence(
    part: Annotated[
        str, typer.Option(help="Part file, or the id of a stored part.", show_default=False)
    ],
    model: Annotated[
        str,
        typer.Option(help="Model JSON file, or a stored NAME or NAME@VERSION.", show_default=False),
    ],
    db: Annotated[str | None, typer.Option(help="Store URL, for stored parts and models.")] = None,
    beam: Annotated[int, typer.Option(help="Beam width.")] = 32,
    top_k: Annotated[int, typer.Option(help="How many orders to list.")] = 3,
    as_json: JsonFlag = False,
) -> None:
    """Order a part's tasks with a learned model: the best orders with their rewards.

    The exact optimum of the model's reward when the part's precedence-feasible subsets fit
    in memory (about 16 unconstrained tasks), beam search beyond, with a bound on how far
    below the optimum its order can be (linear rewards). A model trained to follow its demos
    step by step (their demonstrator chose the best next task, not the best whole order)
    gives that greedy order first. The task list's order in the part file never changes the
    answer; exactly tied orders go to the shorter travel.

    Example: cellseq sequence --part robots/cells/parts/plates/plate-a.yaml
    --model plates.model.json --top-k 3
    """
    from sequencing.threads import set_torch_threads
    from service.learning.training import order_part, resolve_model, resolve_part
    from service.store import StoreError

    set_torch_threads()
    try:
        result = order_part(resolve_model(model, db), resolve_part(part, db), beam, top_k)
    except (FileError, StoreError, ValueError) as e:
        fail_input(e, as_json)
    orders = [{"order": list(o.ids), "reward": round(float(o.score), 6)} for o in result.orders]
    search = {"method": result.method, "gap_bound": result.gap_bound}
    if as_json:
        report = {"part": part, **search, "orders": orders, "unreachable": list(result.unreachable)}
        print(json.dumps(report, indent=2))
        return
    gap = "" if result.gap_bound is None else f", optimum at most {result.gap_bound:.3f} higher"
    how = {
        "exact": "exact optimum",
        "beam": f"beam search{gap}",
        "steps": f"step by step, as the demos were made (docs/sequencing.md, Decoding){gap}",
    }[result.method]
    out.print(f"{how}; unreachable: {', '.join(result.unreachable) or 'none'}")
    for k, o in enumerate(orders, start=1):
        out.print(f"{k}. reward {o['reward']:.3f}: {' '.join(o['order'])}")


@app.command()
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
        _print_validation(report)
    raise typer.Exit(0 if report.valid else 1)


@app.command()
def demo(
    out_dir: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("out/demo"),
) -> None:
    """Run the main job end to end on the shipped example families.

    For each family: ingest the shipped simulated demos into a fresh store, train the MaxEnt
    model, order the part of the example cell that no demo covered, plan and time every
    motion on the observed model, validate on the ground-truth cell, and write a report
    folder (plan, validation, summary, plots). The summary compares the learned order's
    agreement with the demonstrator on that unseen part against nearest neighbour.

    Example: cellseq demo --out out/demo
    """
    from service.demo.run import run_demo

    with out.status("starting") as status:
        runs = run_demo(out_dir, lambda msg: status.update(msg))
    table = Table(
        "family",
        "unseen part",
        "next task: learned / NN",
        "Kendall τ: learned / NN",
        "CV τ: learned / NN",
        "cycle s",
        "views (s)",
        "plan s",
        "validation",
    )
    for r in runs:
        a = r.agreement
        if r.result is None:
            verdict, cycle, views = f"[red]no plan: {r.failure}", "-", "-"
        else:
            report = r.result.validation
            verdict = "[green]valid" if report.valid else f"[red]invalid: {_why(report)}"
            cycle = f"{r.result.plan.cycle_time:.1f}"
            views = f"{len(report.views)} ({report.view_time:.1f})"
        table.add_row(
            r.family,
            f"{r.part} ({r.tasks} tasks)",
            f"{a.next_task_learned:.0%} / {a.next_task_nearest:.0%}",
            f"{a.tau_learned:+.2f} / {a.tau_nearest:+.2f}",
            _cv_tau(r.cross_validation),
            cycle,
            views,
            f"{r.seconds['plan_and_validate']:.1f}",
            verdict,
        )
    out.print(table)
    for r in runs:  # the stops to look, which the narrow table's column only counts
        if r.result is not None and r.result.views_taken:
            taken = r.result.views_taken
            seconds = sum(v.duration for v in taken)
            why = "; ".join(f"{v.name} ({v.sensor}) for {v.reason}" for v in taken)
            out.print(
                f"{r.family}: {len(taken)} view{'s' * (len(taken) != 1)} taken, "
                f"{seconds:.1f} s of the "
                f"{r.result.plan.cycle_time:.1f} s cycle: {why}"
            )
    out.print(f"reports: {', '.join(str(r.folder) for r in runs)}")


def _cv_tau(cv: dict | None) -> str:
    """Leave-one-part-out Kendall τ of the learned order and of nearest neighbour."""
    if not cv:
        return "-"
    methods = cv["methods"]
    learned, nearest = methods["learned"], methods["nearest_neighbour"]
    return f"{learned['kendall_tau']:+.2f} / {nearest['kendall_tau']:+.2f}"


def _fail(message: str, as_json: bool) -> NoReturn:
    if as_json:
        print(json.dumps({"ok": False, "error": message}, indent=2))
    print(message, file=sys.stderr)
    raise typer.Exit(1)


def _why(report: ValidationReport) -> str:
    if report.collisions:
        first = report.collisions[0]
        hidden = " (hidden)" if first.hidden else ""
        at = f"{first.a} <-> {first.b}{hidden} at {first.t_start:.2f} s"
        return f"{len(report.collisions)} collisions, first {at}"
    broken = [c.quantity for c in report.limits if not c.holds(report.limit_tolerance)]
    problems = (
        broken
        + report.task_pose_errors
        + report.precedence_violations
        + report.continuity_errors
        + report.order_errors
    )
    problems += [f"missing {t}" for t in report.missing_tasks] + [
        f"repeated {t}" for t in report.repeated_tasks
    ]
    return "; ".join(problems[:3])


def _print_observation(observation: dict) -> None:
    voxels = ", ".join(f"{k.removeprefix('voxels:')} {v}" for k, v in observation["voxels"].items())
    views = len(observation["views"])
    out.print(f"observed model ({observation['policy']}): {views} views, voxels: {voxels}")
    for v in observation.get("views_taken", []):
        seen = f"revealed {v['revealed_voxels']} of {v['region_voxels']} unknown voxels"
        out.print(f"  {v['name']} for {v['reason']}: {v['duration']:.2f} s, {seen}")
    for r in observation["reobservations"]:
        met = f"segment {r['segment']} met {r['obstacle']} at {r['t']:.2f} s"
        did = f"{r['view']} added {r['newly_occupied']} occupied voxels"
        did += f"; replanned the {r['replanned']}"
        out.print(f"  round {r['round']}: {met}; {did}")


def _print_validation(report: ValidationReport) -> None:
    verdict = "[green]VALID" if report.valid else "[red]INVALID"
    step = f"{report.samples} samples at <= {report.step * 1000:g} ms"
    out.print(f"{verdict}[/]  cycle time {report.cycle_time:.2f} s, {step}")
    out.print(f"min clearance {report.min_clearance * 1000:.1f} mm ({report.clearance_pair})")
    if report.views:
        out.print(f"{len(report.views)} views taken, {report.view_time:.2f} s of the cycle")
    if report.collisions:
        table = Table("segment", "from s", "to s", "robot", "obstacle", "hidden")
        for c in report.collisions:
            table.add_row(
                str(c.segment),
                f"{c.t_start:.3f}",
                f"{c.t_end:.3f}",
                c.a,
                c.b,
                "yes" if c.hidden else "",
            )
        out.print(table)
    limits = Table("limit", "worst ratio", "joint", "at s")
    for c in report.limits:
        style = "" if c.holds(report.limit_tolerance) else "[red]"
        limits.add_row(c.quantity, f"{style}{c.worst_ratio:.4f}", c.joint, f"{c.t:.3f}")
    out.print(limits)
    for label, items in (
        ("task pose", report.task_pose_errors),
        ("precedence", report.precedence_violations),
        ("missing task", report.missing_tasks),
        ("repeated task", report.repeated_tasks),
        ("unknown task", report.unknown_tasks),
        ("continuity", report.continuity_errors),
        ("order", report.order_errors),
    ):
        for item in items:
            out.print(f"[red]{label}:[/] {item}")


def _print_check(report: CellCheck, detail: bool) -> None:
    out.print(
        f"cell [bold]{report.cell}[/]: robot {report.robot} ({report.dof} joints), "
        f"part {report.part}, {len(report.tasks)} tasks, "
        f"[bold]{report.reachable}[/] reachable without collision"
    )
    if report.static_contacts:
        out.print(
            f"fixed base contacts (expected, not re-checked): {', '.join(report.static_contacts)}"
        )
    if not detail:
        return
    table = Table(
        "task", "tool", "status", "IK solutions", "clearance mm", "closest / colliding pair"
    )
    for t in report.tasks:
        if t.reachable:
            status, pair = "[green]free", t.closest or ""
            clearance = f"{t.clearance * 1000:.1f}"
        elif t.rejected:
            status, pair, clearance = "[red]collides", "; ".join(t.rejected[0]), "-"
        else:
            status, pair, clearance = "[yellow]no IK", "", "-"
        table.add_row(t.id, t.tool, status, str(t.solutions), clearance, pair)
    out.print(table)


store_cli.register(app)
feedback_cli.register(app)
serve_cli.register(app)
view_cli.register(app)
operations_cli.register(app)
