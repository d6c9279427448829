"""Request fields to library objects, every problem collected as a field violation.

Runs inside the worker processes. Inline documents are written to a private temporary
folder and read with the same loaders as the CLI, so a cell sent inline is validated
exactly like a cell file (line numbers included).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterable
from pathlib import Path

from robots.cell import Cell, CellError, Part, load_cell, load_part
from robots.issues import FileError, Issue
from robots.motion import PLANNERS, MotionOptions
from sequencing import Model
from service.cellplan import PlanOptions
from service.grpc.gen import planner_pb2 as pb

MAX_DOCUMENT_BYTES = 1 << 20  # an inline cell, part, plan or demo file; larger is refused


class RequestError(Exception):
    """A request the worker cannot serve; the servicer maps ``code`` to a gRPC status."""

    def __init__(self, code: str, message: str, violations: Iterable[tuple[str, str]] = ()):
        super().__init__(message)
        self.code = code  # "invalid_argument" or "not_found"
        self.violations = list(violations)


def invalid(field: str, description: str) -> RequestError:
    return RequestError("invalid_argument", f"{field}: {description}", [(field, description)])


def file_violations(error: FileError, prefix: str) -> RequestError:
    """A loader's issues as violations: ``prefix.path.in.document`` and the line where known."""
    violations = [(_join(prefix, i.field), _described(i)) for i in error.issues]
    return RequestError("invalid_argument", f"{prefix}: {error}", violations)


def document(text: str, field: str) -> str:
    if len(text.encode()) > MAX_DOCUMENT_BYTES:
        raise invalid(field, f"larger than {MAX_DOCUMENT_BYTES} bytes")
    return text


def server_file(path: str, field: str) -> Path:
    found = Path(path)
    if not found.is_file():
        raise RequestError("not_found", f"{field}: no file {path!r} on the server")
    return found


def cell_from(source: pb.CellSource, field: str = "cell") -> Cell:
    which = source.WhichOneof("source")
    try:
        if which == "path":
            return load_cell(server_file(source.path, f"{field}.path"))
        if which == "yaml":
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "cell.yaml"
                path.write_text(document(source.yaml, f"{field}.yaml"))
                return load_cell(path)
    except CellError as e:
        raise file_violations(e, f"{field}.{which}") from e
    raise invalid(field, "required: a cell path on the server or the cell's yaml")


def part_from(source: pb.PartSource, field: str = "part") -> Part | None:
    """The part the request names, or None when it names none."""
    which = source.WhichOneof("source")
    try:
        if which == "path":
            return load_part(server_file(source.path, f"{field}.path"))
        if which == "yaml":
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "part.yaml"
                path.write_text(document(source.yaml, f"{field}.yaml"))
                return load_part(path)
    except CellError as e:
        raise file_violations(e, f"{field}.{which}") from e
    if which == "stored_id":
        return _stored_part(source.stored_id, f"{field}.stored_id")
    return None


def with_part(cell: Cell, part: Part | None, field: str = "part") -> Cell:
    """The cell with the request's part in the cell part's place (as ``cellseq plan --part``)."""
    if part is None:
        return cell
    missing = sorted({t.tool for t in part.tasks} - {t.name for t in cell.tools})
    if missing:
        raise invalid(f"{field}.tasks", f"tools {missing} are not in cell {cell.name}")
    return cell.model_copy(update={"part": part.model_copy(update={"pose": cell.part.pose})})


def model_from(source: pb.ModelSource, field: str = "model") -> Model | None:
    from service.learning import load_model

    which = source.WhichOneof("source")
    if which == "path":
        try:
            return load_model(server_file(source.path, f"{field}.path"))
        except FileError as e:
            raise file_violations(e, f"{field}.path") from e
    if which == "ref":
        from service.store import modelstore
        from service.store.db import StoreError, open_store

        try:
            store = open_store()
            try:
                return modelstore.load_model(store, source.ref)
            finally:
                store.close()
        except StoreError as e:
            raise RequestError("not_found", f"{field}.ref: {e}") from e
    return None


def planning_options(opts: pb.PlanningOptions, budget: float | None) -> tuple[PlanOptions, bool]:
    """The plan options, and whether the deadline (``budget`` seconds) capped the time limit."""
    problems = []
    planner = opts.planner_id or "RRTConnect"
    if planner not in PLANNERS:
        problems.append(
            ("options.planner_id", f"unknown {planner!r}; known: {', '.join(PLANNERS)}")
        )
    limit = opts.time_limit or 1.0
    if not math.isfinite(limit) or limit <= 0:
        problems.append(("options.time_limit", "must be a positive number of seconds"))
    for name in ("velocity_scaling", "acceleration_scaling"):
        value = getattr(opts, name)
        if value and not (math.isfinite(value) and 0 < value <= 1):
            problems.append((f"options.{name}", "must be in (0, 1]"))
    if problems:
        raise RequestError(
            "invalid_argument", "; ".join(f"{f}: {d}" for f, d in problems), problems
        )
    capped = budget is not None and budget < limit
    motion = MotionOptions(
        planner=planner, time_limit=min(limit, budget) if capped else limit, seed=opts.seed or 1
    )
    return PlanOptions(motion=motion), capped


def scaled(cell: Cell, opts: pb.PlanningOptions) -> Cell:
    """The cell with the request's velocity and acceleration scaling on its robot."""
    update = {
        k: getattr(opts, k)
        for k in ("velocity_scaling", "acceleration_scaling")
        if getattr(opts, k)
    }
    return (
        cell.model_copy(update={"robot": cell.robot.model_copy(update=update)}) if update else cell
    )


def joints(values: Iterable[float], nq: int, field: str) -> list[float]:
    values = list(values)
    if len(values) != nq:
        raise invalid(
            field, f"expected {nq} joint positions (one per moving joint), got {len(values)}"
        )
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    if bad:
        raise RequestError(
            "invalid_argument",
            f"{field}: not finite at {bad}",
            [(f"{field}[{i}]", "must be a finite number") for i in bad],
        )
    return values


def _stored_part(part_id: str, field: str) -> Part:
    from service.store.db import StoreError, open_store
    from service.store.parts import get_part

    try:
        store = open_store()
        try:
            return get_part(store, part_id)
        finally:
            store.close()
    except StoreError as e:
        raise RequestError("not_found", f"{field}: {e}") from e


def _join(prefix: str, field: str) -> str:
    return f"{prefix}.{field}" if field else prefix


def _described(issue: Issue) -> str:
    return f"line {issue.line}: {issue.message}" if issue.line else issue.message
