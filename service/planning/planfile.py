"""The plan file: a versioned JSON document of a cell plan (see docs/formats.md).

Reading checks the whole document (schema, shapes, time stamps, finite numbers) and its fit
to the cell it is validated against (cell name, joints, tools), reporting every problem as
``FILE: field.path: message``; writing is atomic, so a plan file on disk is never half a plan.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from robots.cell import Cell
from robots.issues import FileError, Issue, validation_issues
from robots.robot import Robot
from robots.safejson import BadDocument, load_json
from robots.trajectory import Trajectory
from robots.validation import SEGMENT_KINDS, Segment

if TYPE_CHECKING:  # planning imports OMPL; reading a plan must not
    from service.planning.cellplan import CellPlan

SCHEMA = "cellseq.plan/v1"
DECIMALS = 7  # rad, rad/s, rad/s²: far below every tolerance the validation applies

# Bounds on what a plan may ask of the replay (docs/formats.md): the replay's work grows
# with the plan's duration, so a small file must not claim hours of motion.
MAX_SEGMENT_SECONDS = 300.0  # one motion or dwell; a tool change takes seconds
MAX_CYCLE_SECONDS = 1800.0  # the whole plan; a 60-task plate takes about three minutes
MAX_JOINT = 100.0  # rad (or m): far past any joint's limits, which validation then checks
MAX_VELOCITY = 1e3  # rad/s
MAX_ACCELERATION = 1e5  # rad/s²
MAX_SECONDS = 1e6  # reported planning and timing times

Finite = Annotated[float, Field(allow_inf_nan=False)]
Seconds = Annotated[float, Field(ge=0, le=MAX_SECONDS, allow_inf_nan=False)]
Row = list[Annotated[float, Field(ge=-MAX_JOINT, le=MAX_JOINT, allow_inf_nan=False)]]
VelocityRow = list[Annotated[float, Field(ge=-MAX_VELOCITY, le=MAX_VELOCITY, allow_inf_nan=False)]]
AccelerationRow = list[
    Annotated[float, Field(ge=-MAX_ACCELERATION, le=MAX_ACCELERATION, allow_inf_nan=False)]
]


class PlanFileError(FileError):
    """A plan file that cannot be read, or that does not fit the cell it is checked against."""


class SegmentRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: Literal[SEGMENT_KINDS]  # type: ignore[valid-type]
    start: str
    end: str
    tool: str
    planner: str = ""
    planning_time: Seconds = 0.0
    timing_time: Seconds = 0.0
    retimes: Annotated[int, Field(ge=0, le=1000)] = 0
    duration: Annotated[float, Field(ge=0, le=MAX_SEGMENT_SECONDS, allow_inf_nan=False)]
    t: Annotated[list[Finite], Field(min_length=1)]
    q: list[Row]
    qd: list[VelocityRow]
    qdd: list[AccelerationRow]

    @model_validator(mode="after")
    def _consistent(self) -> SegmentRecord:
        if self.t[0] != 0.0:
            raise ValueError(f"t must start at 0, starts at {self.t[0]}")
        if any(b <= a for a, b in zip(self.t, self.t[1:], strict=False)):
            raise ValueError("t must increase strictly")
        if not math.isclose(self.t[-1], self.duration, abs_tol=1e-6):
            raise ValueError(
                f"duration {self.duration} differs from the last time stamp {self.t[-1]}"
            )
        for name in ("q", "qd", "qdd"):
            rows = getattr(self, name)
            if len(rows) != len(self.t):
                raise ValueError(f"{name} has {len(rows)} rows for {len(self.t)} time stamps")
        return self


class PlanRecord(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    schema_: Literal[SCHEMA] = Field(alias="schema")
    cell: str
    part: str
    robot: str
    joints: Annotated[list[str], Field(min_length=1)]
    order: list[str]
    created: dt.datetime
    cycle_time: Annotated[float, Field(ge=0, le=MAX_CYCLE_SECONDS, allow_inf_nan=False)]
    planning_time: Seconds
    timing_time: Seconds
    observation: dict | None = None  # how the planner saw the cell (service.planning.observed)
    segments: Annotated[list[SegmentRecord], Field(min_length=1)]

    @model_validator(mode="after")
    def _bounded(self) -> PlanRecord:
        total = sum(s.duration for s in self.segments)
        if total > MAX_CYCLE_SECONDS:
            raise ValueError(f"segments last {total:.1f} s in all; at most {MAX_CYCLE_SECONDS} s")
        return self


def plan_record(plan: CellPlan, observation: dict | None = None) -> dict:
    """The JSON document of a plan."""
    return {
        "schema": SCHEMA,
        "cell": plan.cell,
        "part": plan.part,
        "robot": plan.robot,
        "joints": plan.joints,
        "order": plan.order,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "cycle_time": round(plan.cycle_time, 6),
        "planning_time": round(plan.planning_time, 6),
        "timing_time": round(plan.timing_time, 6),
        "observation": observation,
        "segments": [_segment_record(s) for s in plan.segments],
    }


def _segment_record(planned) -> dict:
    seg, traj = planned.segment, planned.segment.trajectory
    return {
        "kind": seg.kind,
        "start": seg.start,
        "end": seg.end,
        "tool": seg.tool,
        "planner": planned.planner,
        "planning_time": round(planned.planning_time, 6),
        "timing_time": round(planned.timing_time, 6),
        "retimes": planned.retimes,
        "duration": round(traj.duration, DECIMALS),
        "t": np.round(traj.t, DECIMALS).tolist(),
        "q": np.round(traj.q, DECIMALS).tolist(),
        "qd": np.round(traj.qd, DECIMALS).tolist(),
        "qdd": np.round(traj.qdd, DECIMALS).tolist(),
    }


def write_plan(plan: CellPlan, path: str | Path, observation: dict | None = None) -> None:
    """Write atomically: a temporary file in the same folder, renamed over the target."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes it private; a plan is an ordinary file
    try:
        with os.fdopen(fd, "w") as f:  # dumps: json's C encoder; dump would run the Python one
            f.write(json.dumps(plan_record(plan, observation), separators=(",", ":")))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_plan(path: str | Path) -> PlanRecord:
    """Parse and check a plan file on its own (not yet against a cell)."""
    path = Path(path)
    try:
        data = load_json(path.read_bytes())
    except OSError as e:
        raise PlanFileError([Issue(str(path), None, "", f"cannot read file: {e.strerror}")]) from e
    except BadDocument as e:
        raise PlanFileError([Issue(path.name, None, "", str(e))]) from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        line = getattr(e, "lineno", None)
        raise PlanFileError(
            [Issue(path.name, line, "", f"invalid JSON: {getattr(e, 'msg', e)}")]
        ) from e
    if not isinstance(data, dict):
        raise PlanFileError([Issue(path.name, None, "", "expected a JSON object at the top level")])
    try:
        record = PlanRecord.model_validate(data)
    except ValidationError as e:
        raise PlanFileError(validation_issues(e, data, path.name)) from e
    problems = list(_row_issues(record, path.name))
    if problems:
        raise PlanFileError(problems)
    return record


def _row_issues(record: PlanRecord, file: str):
    """Every trajectory row has one number per joint."""
    n = len(record.joints)
    for k, seg in enumerate(record.segments):
        for name in ("q", "qd", "qdd"):
            for i, row in enumerate(getattr(seg, name)):
                if len(row) != n:
                    field = f"segments[{k}].{name}[{i}]"
                    yield Issue(
                        file, None, field, f"expected {n} numbers (one per joint), got {len(row)}"
                    )


def plan_segments(record: PlanRecord, robot: Robot, cell: Cell, file: str) -> list[Segment]:
    """The plan's segments, once the plan is known to be for this cell and robot."""
    problems = []
    if record.cell != cell.name:
        problems.append(
            Issue(file, None, "cell", f"plan is for cell {record.cell!r}, not {cell.name!r}")
        )
    if record.part != cell.part.id:
        problems.append(
            Issue(file, None, "part", f"plan is for part {record.part!r}, not {cell.part.id!r}")
        )
    if record.joints != robot.joint_names:
        problems.append(
            Issue(file, None, "joints", f"expected the robot's joints {robot.joint_names}")
        )
    tools = {t.name for t in cell.tools}
    for k, seg in enumerate(record.segments):
        if seg.tool not in tools:
            problems.append(Issue(file, None, f"segments[{k}].tool", f"unknown tool {seg.tool!r}"))
    if problems:
        raise PlanFileError(problems)
    return [
        Segment(
            s.kind,
            s.start,
            s.end,
            s.tool,
            Trajectory(np.array(s.t), np.array(s.q), np.array(s.qd), np.array(s.qdd)),
        )
        for s in record.segments
    ]
