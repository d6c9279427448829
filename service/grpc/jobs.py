"""The work behind each RPC, run inside a worker process.

Each job takes the serialized request, the seconds left before the caller's deadline (or
None) and an ``emit`` callback for streamed messages, and returns the serialized response.
Everything heavy (pinocchio models, OMPL, collision worlds) is built here, in function
scope, and never crosses the process boundary.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from service.grpc import convert, feedbackjobs, storejobs
from service.grpc import inputs as inp
from service.grpc.gen import planner_pb2 as pb
from service.grpc.streamed import Streamed

if TYPE_CHECKING:
    from robots.validation import ValidationReport
    from service.planning.validated import ValidatedPlan

Emit = Callable[[bytes], None]
DEFAULT_BEAM, DEFAULT_TOP_K = 32, 3
POLICIES = {
    pb.UNKNOWN_SPACE_POLICY_CONSERVATIVE: "conservative",
    pb.UNKNOWN_SPACE_POLICY_OPTIMISTIC: "optimistic",
}


def plan_sequence(data: bytes, budget: float | None, emit: Emit) -> bytes:
    from service.learning.training import order_part, ranked, search_explained

    req = pb.PlanSequenceRequest.FromString(data)
    began = time.perf_counter()
    width, top_k = inp.sequencing_options(req.options, DEFAULT_BEAM, DEFAULT_TOP_K)
    decoding = _decoding(req.decoding)
    part = inp.part_from(req.part)
    if part is None:
        raise inp.invalid("part", "required: a part path, yaml or stored id")
    model = inp.model_from(req.model)
    if model is None:
        raise inp.invalid("model", "required: a model path or stored ref")
    with _fitting():
        result = order_part(
            model,
            part,
            inp.beam_for(part, width),
            top_k,
            decoding=decoding,
            allow_missing=req.allow_missing_features,
            model_name=_model_name(req.model),
        )
    listed = ranked(result)
    out = pb.PlanSequenceResponse(
        result_code=pb.RESULT_CODE_SUCCESS if result.orders else pb.RESULT_CODE_PLANNING_FAILED,
        orders=[pb.ScoredOrder(task_ids=list(o.ids), reward=float(o.score)) for o, _ in listed],
        unreachable=list(result.unreachable),
        timings=convert.timings(sequencing=time.perf_counter() - began),
        method=result.method,
        chosen=next((k for k, (_, chosen) in enumerate(listed) if chosen), 0),
        explanation=search_explained(result.method, result.gap_bound),
    )
    if result.gap_bound is not None:
        out.gap_bound = result.gap_bound
    return out.SerializeToString()


def _decoding(value: str) -> str | None:
    if value not in ("", "plan", "steps"):
        raise inp.invalid(
            "decoding", f"'plan' or 'steps' (or empty: the model's own), not {value!r}"
        )
    return value or None


def _model_name(source: pb.ModelSource) -> str:
    """How a refusal names the request's model: its path or stored ref."""
    return getattr(source, source.WhichOneof("source") or "ref") or "the model"


@contextmanager
def _fitting() -> Iterator[None]:
    """A part that lacks what the model's features read is FAILED_PRECONDITION (the request
    is well formed; the model and the part do not go together), naming what it lacks."""
    from service.learning.partfit import MissingFeatures
    from service.learning.training import NoStepModel

    try:
        yield
    except MissingFeatures as e:
        message = str(e).replace("--allow-missing-features", "allow_missing_features")
        raise inp.RequestError("failed_precondition", message) from e
    except NoStepModel as e:
        raise inp.invalid("decoding", str(e)) from e


def plan_motion(data: bytes, budget: float | None, emit: Emit) -> bytes:
    from robots.collision import CollisionWorld
    from robots.motion import plan_motion as motion
    from robots.timing import TimingError, time_parameterize

    req = pb.PlanMotionRequest.FromString(data)
    began = time.perf_counter()
    cell = inp.scaled(inp.cell_from(req.cell, scene=True), req.options)
    options, capped = inp.planning_options(req.options, budget, cell.planning)
    robot = inp.robot_for(cell)
    tools = {t.name for t in cell.tools}
    tool = req.tool or (cell.part.tasks[0].tool if cell.part else None)
    if tool is not None and tool not in tools:
        raise inp.invalid("tool", f"unknown tool {tool!r}; the cell has {sorted(tools)}")
    start = convert.as_array(inp.joints(req.start, robot.nq, "start"))
    goal = convert.as_array(inp.joints(req.goal, robot.nq, "goal"))
    world = CollisionWorld.for_cell(robot, cell, tool)  # any tool of the cell, not only the part's
    result = motion(world, start, goal, options.motion)
    out = pb.PlanMotionResponse(
        result_code=convert.MOTION_CODES[result.status],
        message="" if result.ok else result.describe(),
        planner=result.planner,
    )
    if result.status.value == "no_solution" and capped:
        out.result_code = pb.RESULT_CODE_TIMED_OUT
    if not result.ok:
        return out.SerializeToString()
    timing_began = time.perf_counter()
    try:
        traj = time_parameterize(robot, result.path)
    except TimingError as e:
        out.result_code, out.message = pb.RESULT_CODE_PLANNING_FAILED, f"timing: {e}"
        return out.SerializeToString()
    out.trajectory.CopyFrom(convert.trajectory(robot.joint_names, traj))
    timed = time.perf_counter()
    out.timings.extend(
        convert.timings(
            planning=result.planning_time,
            simplification=result.simplify_time,
            timing=timed - timing_began,
            total=timed - began,
        )
    )
    return out.SerializeToString()


def plan_cell(data: bytes, budget: float | None, emit: Emit) -> bytes:
    from service.learning.ordering import OrderError, resolve_order
    from service.planning.cellplan import PlanningError, TaskUnreachable
    from service.planning.observed import OBSERVED_NEEDS_BOUNDS
    from service.planning.progress import reporting
    from service.planning.validated import plan_and_validate

    req = pb.PlanCellRequest.FromString(data)
    world = (
        "cad"
        if inp.enum_value(req.world, pb.WorldModel, "world") == pb.WORLD_MODEL_CAD
        else "observed"
    )
    policy = POLICIES.get(inp.enum_value(req.unknown_space, pb.UnknownSpacePolicy, "unknown_space"))
    cell = inp.with_part(inp.cell_from(req.cell), inp.part_from(req.part, geometry=True))
    cell = inp.scaled(cell, req.options)
    options, capped = inp.planning_options(req.options, budget, cell.planning)
    if world == "observed" and cell.unknown_space.bounds is None:
        raise inp.invalid("cell", f"unknown_space.bounds: {OBSERVED_NEEDS_BOUNDS}")
    model = inp.model_from(req.model)
    began = time.perf_counter()
    decoding = _decoding(req.decoding)
    try:
        with _fitting():
            order = resolve_order(
                req.order or "nearest", cell.part, model, decoding, req.allow_missing_features
            )
    except OrderError as e:
        raise inp.invalid("order", str(e)) from e
    sequencing = time.perf_counter() - began
    _progress(emit, pb.STAGE_SEQUENCING, f"{len(order)} tasks: {' '.join(order)}", sequencing)
    robot = inp.robot_for(cell)
    plan = pb.CellPlan(
        cell=cell.name, part=cell.part.id, robot=robot.name, joint_names=robot.joint_names
    )
    try:
        with reporting(Streamed(emit, began, PLAN_STAGES, _as_plan_message)):
            run = plan_and_validate(robot, cell, order, options, world, policy)
    except PlanningError as e:
        plan.result_code = (
            pb.RESULT_CODE_NO_IK_SOLUTION
            if isinstance(e, TaskUnreachable)
            else pb.RESULT_CODE_TIMED_OUT
            if capped
            else pb.RESULT_CODE_PLANNING_FAILED
        )
        plan.message, plan.order[:] = str(e), order
        return pb.PlanCellResponse(plan=plan).SerializeToString()
    _report_progress(emit, run)
    _fill_plan(plan, run, robot.joint_names, sequencing)
    if req.view:
        from service.web.view3d.build import view_of_cell_plan

        plan.view_html = view_of_cell_plan(robot, cell, run.plan, run.validation, run.observed)
    return pb.PlanCellResponse(plan=plan).SerializeToString()


def _report_progress(emit: Emit, run: ValidatedPlan) -> None:
    """The planned cell's summary, once it is validated: the cycle, then the verdict."""
    result, n = run.plan, len(run.plan.segments)
    cycle = f"cycle {result.cycle_time:.2f} s, {n} segments"
    _progress(emit, pb.STAGE_TIMING, cycle, result.timing_time)
    _progress(emit, pb.STAGE_VALIDATION, _verdict(run.validation), run.validation_time)


# The stream's stage for each step of a cell plan (service.planning.progress's names).
PLAN_STAGES = {
    "observing": pb.STAGE_PLANNING,
    "IK": pb.STAGE_PLANNING,
    "planning": pb.STAGE_PLANNING,
    "replay": pb.STAGE_VALIDATION,
}


def _as_plan_message(event: pb.Progress) -> bytes:
    if event.step == "replay" and event.done:
        event.segment_index, event.segment_count = event.done - 1, event.total
    return pb.PlanCellResponse(progress=event).SerializeToString()


def _verdict(report: ValidationReport) -> str:
    return "valid" if report.valid else f"invalid: {len(report.collisions)} collisions"


def _fill_plan(plan: pb.CellPlan, run: ValidatedPlan, joints: list[str], sequencing: float) -> None:
    """The response's plan: result code, segments, timings and the JSON records."""
    from service.planning.planfile import plan_record

    result, report, observation = run.plan, run.validation, run.observation()
    plan.result_code = (
        pb.RESULT_CODE_SUCCESS if report.valid else pb.RESULT_CODE_INVALID_MOTION_PLAN
    )
    plan.message = "" if report.valid else _verdict(report)
    plan.order[:] = result.order
    plan.segments.extend(convert.segment(joints, s) for s in result.segments)
    plan.cycle_time = result.cycle_time
    plan.timings.extend(
        convert.timings(
            sequencing=sequencing,
            planning=result.planning_time,
            timing=result.timing_time,
            validation=run.validation_time,
        )
    )
    plan.validation_json = json.dumps(report.to_json())
    plan.observation_json = json.dumps(observation) if observation else ""
    plan.plan_json = json.dumps(plan_record(result, observation))


def validate(data: bytes, budget: float | None, emit: Emit) -> bytes:
    from robots.validation import validate_plan
    from service.planning.planfile import PlanFileError, plan_segments, read_plan

    req = pb.ValidateRequest.FromString(data)
    cell = inp.cell_from(req.cell)
    robot = inp.robot_for(cell)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.json"
        path.write_text(inp.document(req.plan_json, "plan_json", inp.MAX_PLAN_BYTES))
        try:
            record = read_plan(path)
            segments = plan_segments(record, robot, cell, path.name)
        except PlanFileError as e:
            raise inp.file_violations(e, "plan_json") from e
    report = validate_plan(robot, cell, segments, order=record.order)
    return pb.ValidateResponse(
        valid=report.valid,
        cycle_time=sum(s.trajectory.duration for s in segments),
        report_json=json.dumps(report.to_json()),
    ).SerializeToString()


def _progress(emit: Emit, stage: int, message: str, seconds: float) -> None:
    event = pb.Progress(stage=stage, message=message, seconds=seconds)
    emit(pb.PlanCellResponse(progress=event).SerializeToString())


JOBS: dict[str, Callable[[bytes, float | None, Emit], bytes]] = {
    "PlanSequence": plan_sequence,
    "PlanMotion": plan_motion,
    "PlanCell": plan_cell,
    "Validate": validate,
    "IngestDemos": storejobs.ingest_demos,
    "Train": storejobs.train,
    "ListModels": storejobs.list_models,
    "ProposeOrders": feedbackjobs.propose_orders,
    "AskPreference": feedbackjobs.ask_preference,
    "SubmitPreference": feedbackjobs.submit_preference,
}
