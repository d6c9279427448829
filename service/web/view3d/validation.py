"""A validation report as the view reads it: the JSON `cellseq validate --json` prints (and
`make demo` and PlanCell write), checked, then checked against the plan and cell it is shown
with, so a report of another plan is refused rather than drawn in the wrong places.

Keys the view does not use are allowed: the report may grow without breaking the view.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from robots.issues import FileError, Issue, validation_issues
from robots.safejson import BadDocument, load_json

MAX_VALIDATION_BYTES = 16 << 20  # a report lists events, not samples: far below this
# s per segment: the report's cycle time against the plan's. A plan file rounds its time
# stamps (to 1e-7 s), a report made before writing it did not: `make demo` writes both.
CYCLE_TOLERANCE = 1e-6


class ViewInputError(FileError):
    """An input of the view that cannot be used (a broken file, or one of another plan)."""


Finite = Annotated[float, Field(allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=500)]


class _Record(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, strict=True)


class CollisionRecord(_Record):
    segment: Annotated[int, Field(ge=0)]
    t_start: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    t_end: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    a: Name
    b: Name
    hidden: bool


class LimitRecord(_Record):
    quantity: Name
    worst_ratio: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    joint: Name
    t: Finite


class ValidationRecord(_Record):
    valid: bool
    step: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
    cycle_time: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    collisions: list[CollisionRecord]
    min_clearance: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None
    clearance_pair: str
    limits: list[LimitRecord]
    limit_tolerance: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1.01
    task_pose_errors: list[str] = []
    precedence_violations: list[str] = []
    missing_tasks: list[str] = []
    repeated_tasks: list[str] = []
    unknown_tasks: list[str] = []
    continuity_errors: list[str] = []
    order_errors: list[str] = []

    def pair(self) -> tuple[str, str] | None:
        """The closest pair's two names, or None when the report names none."""
        if not self.clearance_pair:
            return None
        a, sep, b = self.clearance_pair.partition(" <-> ")
        return (a, b) if sep and a and b else None

    def problems(self) -> list[str]:
        """Everything the report finds wrong, one line each, collisions aside."""
        lines = [
            f"{c.quantity} limit: {c.worst_ratio:.3f} of it on {c.joint} at t = {c.t:.2f} s"
            for c in self.limits
            if c.worst_ratio > self.limit_tolerance
        ]
        for name in (
            "task_pose_errors",
            "precedence_violations",
            "continuity_errors",
            "order_errors",
        ):
            lines += getattr(self, name)
        lines += [f"missing task {t}" for t in self.missing_tasks]
        lines += [f"task {t} done twice" for t in self.repeated_tasks]
        lines += [f"unknown task {t}" for t in self.unknown_tasks]
        return lines


def read_validation(path: str | Path) -> ValidationRecord:
    """Parse and check a validation file on its own (not yet against a plan)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_VALIDATION_BYTES:
            raise ViewInputError(
                [Issue(path.name, None, "", f"{size} bytes; at most {MAX_VALIDATION_BYTES}")]
            )
        data = load_json(path.read_bytes())
    except OSError as e:
        raise ViewInputError([Issue(str(path), None, "", f"cannot read file: {e.strerror}")]) from e
    except BadDocument as e:
        raise ViewInputError([Issue(path.name, None, "", str(e))]) from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        line = getattr(e, "lineno", None)
        message = f"invalid JSON: {getattr(e, 'msg', e)}"
        raise ViewInputError([Issue(path.name, line, "", message)]) from e
    return validation_from(data, path.name)


def validation_from(data: object, file: str) -> ValidationRecord:
    """A report from its JSON value (a file's, or ``ValidationReport.to_json()``)."""
    if not isinstance(data, dict):
        raise ViewInputError([Issue(file, None, "", "expected a JSON object at the top level")])
    try:
        record = ValidationRecord.model_validate(data)
    except ValidationError as e:
        raise ViewInputError(validation_issues(e, data, file)) from e
    issues = []
    if record.clearance_pair and record.pair() is None:
        message = "expected two body names as 'A <-> B'"
        issues.append(Issue(file, None, "clearance_pair", message))
    for k, c in enumerate(record.collisions):
        if c.t_end < c.t_start:
            issues.append(Issue(file, None, f"collisions[{k}].t_end", "before t_start"))
    if issues:
        raise ViewInputError(issues)
    return record


def fit_issues(record: ValidationRecord, file: str, durations: list[float]) -> list[Issue]:
    """Where a report cannot be of the plan whose segments last ``durations``."""
    issues = []
    cycle = sum(durations)
    tolerance = CYCLE_TOLERANCE * max(1, len(durations))
    if not math.isclose(record.cycle_time, cycle, abs_tol=tolerance):
        message = (
            f"{record.cycle_time:.6g} s, but the plan lasts {cycle:.6g} s "
            "(a validation of another plan?)"
        )
        issues.append(Issue(file, None, "cycle_time", message))
    for k, c in enumerate(record.collisions):
        if c.segment >= len(durations):
            message = f"segment {c.segment}, but the plan has {len(durations)} segments"
            issues.append(Issue(file, None, f"collisions[{k}].segment", message))
        elif c.t_end > cycle + tolerance:
            message = f"{c.t_end:.6g} s is past the plan's end ({cycle:.6g} s)"
            issues.append(Issue(file, None, f"collisions[{k}].t_end", message))
    return issues
