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
from collections.abc import Callable
from pathlib import Path

from service.grpc import convert, feedbackjobs, storejobs
from service.grpc import inputs as inp
from service.grpc.gen import planner_pb2 as pb

Emit = Callable[[bytes], None]
DEFAULT_BEAM, DEFAULT_TOP_K, DEFAULT_ROUNDS = 32, 3, 3
IK_FAILURES = ("unreachable", "no straight approach")


def plan_sequence(data: bytes, budget: float | None, emit: Emit) -> bytes:
    from service.learning.training import order_part

    req = pb.PlanSequenceRequest.FromString(data)
    began = time.perf_counter()
    width, top_k = inp.sequencing_options(req.options, DEFAULT_BEAM, DEFAULT_TOP_K)
    part = inp.part_from(req.part)
    if part is None:
        raise inp.invalid("part", "required: a part path, yaml or stored id")
    model = inp.model_from(req.model)
    if model is None:
        raise inp.invalid("model", "required: a model path or stored ref")
    result = order_part(model, part, width, top_k)
    return pb.PlanSequenceResponse(
        result_code=pb.RESULT_CODE_SUCCESS if result.orders else pb.RESULT_CODE_PLANNING_FAILED,
        orders=[pb.ScoredOrder(task_ids=list(o.ids), reward=float(o.score)) for o in result.orders],
        unreachable=list(result.unreachable),
        timings=convert.timings(sequencing=time.perf_counter() - began),
    ).SerializeToString()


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
    from robots.validation import validate_plan
    from service.learning.ordering import OrderError, resolve_order
    from service.planning.cellplan import PlanningError
    from service.planning.cellplan import plan_cell as plan_on_cad
    from service.planning.observed import OBSERVED_NEEDS_BOUNDS, plan_observed
    from service.planning.planfile import plan_record

    req = pb.PlanCellRequest.FromString(data)
    world = inp.enum_value(req.world, pb.WorldModel, "world")
    unknown = inp.enum_value(req.unknown_space, pb.UnknownSpacePolicy, "unknown_space")
    rounds = inp.reobservations(req.max_reobservations, DEFAULT_ROUNDS)
    cell = inp.with_part(inp.cell_from(req.cell), inp.part_from(req.part, geometry=True))
    cell = inp.scaled(cell, req.options)
    options, capped = inp.planning_options(req.options, budget, cell.planning)
    if world != pb.WORLD_MODEL_CAD and cell.unknown_space.bounds is None:
        raise inp.invalid("cell", f"unknown_space.bounds: {OBSERVED_NEEDS_BOUNDS}")
    model = inp.model_from(req.model)
    began = time.perf_counter()
    try:
        order = resolve_order(req.order or "nearest", cell.part, model)
    except OrderError as e:
        raise inp.invalid("order", str(e)) from e
    sequencing = time.perf_counter() - began
    _progress(emit, pb.STAGE_SEQUENCING, f"{len(order)} tasks: {' '.join(order)}", sequencing)
    robot = inp.robot_for(cell)
    plan = pb.CellPlan(
        cell=cell.name, part=cell.part.id, robot=robot.name, joint_names=robot.joint_names
    )
    began = time.perf_counter()
    observation = observed = None
    try:
        if world == pb.WORLD_MODEL_CAD:
            result = plan_on_cad(robot, cell, order, options)
            checked = time.perf_counter()
            report = validate_plan(robot, cell, [s.segment for s in result.segments])
            validation = time.perf_counter() - checked
        else:
            policy = {
                pb.UNKNOWN_SPACE_POLICY_CONSERVATIVE: "conservative",
                pb.UNKNOWN_SPACE_POLICY_OPTIMISTIC: "optimistic",
            }.get(unknown)
            observed = plan_observed(robot, cell, order, options, policy, max_rounds=rounds)
            result, report, observation = observed.plan, observed.validation, observed.summary()
            validation = None
    except PlanningError as e:
        failed = any(w in str(e) for w in IK_FAILURES)
        plan.result_code = (
            pb.RESULT_CODE_NO_IK_SOLUTION if failed else pb.RESULT_CODE_PLANNING_FAILED
        )
        if capped and not failed:
            plan.result_code = pb.RESULT_CODE_TIMED_OUT
        plan.message, plan.order[:] = str(e), order
        return pb.PlanCellResponse(plan=plan).SerializeToString()
    wall = time.perf_counter() - began
    n = len(result.segments)
    for k, s in enumerate(result.segments):
        what = f"{s.segment.kind} {s.segment.start} -> {s.segment.end} ({s.planner})"
        _progress(emit, pb.STAGE_PLANNING, what, s.planning_time, k, n)
    _progress(
        emit, pb.STAGE_TIMING, f"cycle {result.cycle_time:.2f} s", result.timing_time, n - 1, n
    )
    if validation is None:  # plan_observed validated (and re-observed) inside
        validation = wall - result.planning_time - result.timing_time
    verdict = "valid" if report.valid else f"invalid: {len(report.collisions)} collisions"
    _progress(emit, pb.STAGE_VALIDATION, verdict, validation)
    plan.result_code = (
        pb.RESULT_CODE_SUCCESS if report.valid else pb.RESULT_CODE_INVALID_MOTION_PLAN
    )
    plan.message = "" if report.valid else verdict
    plan.order[:] = result.order
    plan.segments.extend(convert.segment(robot.joint_names, s) for s in result.segments)
    plan.cycle_time = result.cycle_time
    plan.timings.extend(
        convert.timings(
            sequencing=sequencing,
            planning=result.planning_time,
            timing=result.timing_time,
            validation=validation,
        )
    )
    plan.validation_json = json.dumps(report.to_json())
    plan.observation_json = json.dumps(observation) if observation else ""
    plan.plan_json = json.dumps(plan_record(result, observation))
    if req.view:
        from service.web.view3d.build import view_of_cell_plan

        plan.view_html = view_of_cell_plan(robot, cell, result, report, observed)
    return pb.PlanCellResponse(plan=plan).SerializeToString()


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


def _progress(
    emit: Emit, stage: int, message: str, seconds: float, index: int = 0, count: int = 0
) -> None:
    event = pb.Progress(
        stage=stage, message=message, seconds=seconds, segment_index=index, segment_count=count
    )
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
