"""Request fields to library objects, every problem collected as a field violation.

Runs inside the worker processes. Inline documents are written to a private temporary
folder and read with the same loaders as the CLI, so a cell sent inline is validated
exactly like a cell file (line numbers included).

Files on the server are read only inside the folders its operator named (``Roots``): a
request's path field and every file a document refers to go through one check
(``inside``), which refuses with the same words whatever lies outside them, so that
nothing there can be read or even probed for existence (docs/api.md, "Files on the
server").
"""

from __future__ import annotations

import logging
import math
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from pydantic import ValidationError

from robots.cell import Cell, CellError, Part, Planning, load_cell, load_part
from robots.geometry import MESH_SUFFIXES, Mesh, resolving
from robots.issues import FileError, Issue
from robots.motion import PLANNERS, MotionOptions
from robots.robot import Robot, load_robot
from sequencing import Model, ModelFileError
from service.grpc.gen import planner_pb2 as pb
from service.planning import cellpart
from service.planning.cellplan import PlanOptions

if TYPE_CHECKING:
    from service.store.db import Store

T = TypeVar("T")

# The folders a server reads files from (`cellseq serve --data-dir` and the rest set them
# for the workers): each named alone, or else the subfolder of that name of the data folder.
DATA_DIR_ENV = "CELLSEQ_DATA_DIR"
FOLDER_ENV = {
    "cells": "CELLSEQ_CELLS_DIR",
    "parts": "CELLSEQ_PARTS_DIR",
    "models": "CELLSEQ_MODELS_DIR",
}
# The folder each kind of file is named from: a request's path fields ("cell", "part",
# "model") and the references inside documents (robots.geometry.Resolver's kinds).
FOLDER_OF = {
    "cell": "cells",
    "urdf": "cells",
    "srdf": "cells",
    "package_dir": "cells",
    "part": "parts",
    "mesh": "parts",
    "model": "models",
}
# A field path or description that quotes a document (a key, a value) is cut to this.
MAX_FIELD_CHARS, MAX_QUOTE_CHARS = 120, 200
MAX_DOCUMENT_BYTES = 1 << 20  # an inline cell, part or demo file; larger is refused
# Meshes sent with IngestDemos: each at most 6 MiB, as many as fit the 8 MiB request.
MAX_MESH_UPLOAD_BYTES = 6 << 20
# A plan: what PlanCell and `cellseq plan` make for a 60-task plate is 3.4 MB (4 ms samples);
# with a 1 MiB cell beside it a Validate request stays within the 8 MiB a server receives.
MAX_PLAN_BYTES = 6 << 20
# Bounds on request options (docs/api.md): past them a request asks for unbounded work.
MIN_SCALING = 0.01  # velocity and acceleration scaling: 1 % of the robot's limits
MAX_TIME_LIMIT = 60.0  # s of planner time per motion
MAX_BEAM, MAX_TOP_K = 1024, 100
# Work bounded by a request's size before it starts (docs/api.md, "Limits"): a part of at
# most MAX_TASKS tasks (the shipped families go to 60; a beam of 32 over 250 tasks takes 1–2 s
# on two cores, and a 1000-task part held a worker for its whole deadline); a beam whose
# width times the part's tasks is at most MAX_BEAM_WORK (250 tasks at width 64, 60 at 256);
# at most MAX_INGEST_PARTS part files in one IngestDemos (500 copies of one took 18.5 s).
MAX_TASKS = 250
MAX_BEAM_WORK = 16_000
MAX_INGEST_PARTS = 50


class RequestError(Exception):
    """A request the worker cannot serve; the servicer maps ``code`` to a gRPC status."""

    def __init__(self, code: str, message: str, violations: Iterable[tuple[str, str]] = ()):
        super().__init__(message)
        self.code = code  # "invalid_argument", "not_found", "failed_precondition", "unavailable"
        self.violations = list(violations)


def invalid(field: str, description: str) -> RequestError:
    return RequestError("invalid_argument", f"{field}: {description}", [(field, description)])


def file_violations(error: FileError, prefix: str) -> RequestError:
    """A loader's issues as violations: ``prefix.path.in.document`` and the line where known.
    Never the file's name (a server path, or a temporary one), and each cut and escaped:
    a field path or a message may quote the document."""
    violations = [
        (bounded(_join(prefix, i.field), MAX_FIELD_CHARS), bounded(_described(i), MAX_QUOTE_CHARS))
        for i in error.issues
    ]
    return RequestError(
        "invalid_argument", "; ".join(f"{f}: {d}" for f, d in violations), violations
    )


def bounded(text: str, limit: int) -> str:
    """``text`` with what does not print escaped (as repr does), cut to ``limit``."""
    escaped = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return escaped if len(escaped) <= limit else escaped[: limit - 1] + "…"


def document(text: str, field: str, limit: int = MAX_DOCUMENT_BYTES) -> str:
    if len(text.encode()) > limit:
        raise invalid(field, f"larger than {limit} bytes")
    return text


# ------------------------------------------------------------------- files on the server


@dataclass(frozen=True)
class Roots:
    """The folders the server reads files from, resolved (None: that kind is not served)."""

    cells: Path | None = None
    parts: Path | None = None
    models: Path | None = None

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> Roots:
        """The folders the environment names; one it names that is not there is UNAVAILABLE
        (the operator's mount is gone), a subfolder the data folder lacks is not served."""
        data = environ.get(DATA_DIR_ENV)
        if data and not Path(data).is_dir():
            raise RequestError("unavailable", "the server's data folder is missing")
        found: dict[str, Path | None] = {}
        for name, variable in FOLDER_ENV.items():
            folder = environ.get(variable)
            if folder and not Path(folder).is_dir():
                raise RequestError("unavailable", f"the server's {name} folder is missing")
            if not folder and data and (Path(data) / name).is_dir():
                folder = str(Path(data) / name)
            found[name] = Path(os.path.realpath(folder)) if folder else None
        return cls(**found)

    def served(self) -> list[Path]:
        return [r for r in (self.cells, self.parts, self.models) if r is not None]


class OutOfBounds(ValueError):
    """A reference the server does not read: outside its folders, or not a regular file."""


class NotThere(ValueError):
    """Inside the server's folders, no file of that name (or none it can open)."""


def inside(start: Path, reference: str, roots: Sequence[Path], folder: bool = False) -> Path:
    """The regular file (with ``folder``: the folder) ``reference`` names relative to
    ``start``, symlinks followed, when it lies in one of ``roots`` (resolved folders).

    OutOfBounds for an absolute path, a ``..`` out of the roots (checked on the text,
    before the file system is asked anything), a symlink out of them, or anything but a
    regular file (a device, a FIFO, a socket): one answer whether or not it exists.
    NotThere for a name inside them that nothing has. The only check of a file a request
    names: the request's path fields and the documents' references all come here.
    """
    if not reference or "\0" in reference or os.path.isabs(reference):
        raise OutOfBounds
    joined = Path(start) / reference
    if not _within(Path(os.path.normpath(joined)), roots):
        raise OutOfBounds
    real = Path(os.path.realpath(joined))
    if not _within(real, roots):
        raise OutOfBounds
    try:
        mode = os.stat(real).st_mode
    except OSError as e:  # missing, a loop, a name too long, a folder it may not enter
        raise NotThere from e
    if not (stat.S_ISDIR(mode) if folder else stat.S_ISREG(mode)):
        raise OutOfBounds
    return real


def _within(path: Path, roots: Sequence[Path]) -> bool:
    return any(path.is_relative_to(r) for r in roots)


@dataclass(frozen=True)
class ServedFiles:
    """What one request may read: the server's folders, and the meshes the request sent
    (in ``inline``, the request's private folder, which also holds its inline documents)."""

    roots: Roots
    inline: Path | None = None
    sent: frozenset[str] = frozenset()

    def path_field(self, kind: str, path: str, field: str) -> Path:
        """A request's path field (kind "cell", "part" or "model"): a file relative to the
        folder of its kind, which the path may not leave."""
        name = FOLDER_OF[kind]
        root = getattr(self.roots, name)
        if root is None:
            raise invalid(field, f"the server serves no {name} folder: send the document inline")
        try:
            return inside(root, path, [root])
        except OutOfBounds as e:
            refused = f"not a file the server serves: a path relative to its {name} folder"
            raise invalid(field, f"{refused}, inside it") from e
        except NotThere as e:
            missing = f"{field}: no such file in the server's {name} folder"
            raise RequestError("not_found", missing) from e

    def __call__(self, base: Path | None, reference: str, kind: str) -> Path:
        """A document's reference (robots.geometry.Resolver): relative to the document in
        the server's folders, or for an inline document to the folder of its kind (a mesh
        the request sent first); inside the server's folders either way."""
        name = FOLDER_OF[kind]
        if base is not None and base != self.inline:
            start, where = Path(os.path.realpath(base)), "the document"
            missing = "no such file relative to the document"
        elif kind == "mesh" and reference in self.sent and self.inline is not None:
            return self.inline / reference
        else:
            start, where = getattr(self.roots, name), f"the server's {name} folder"
            missing = f"no such file in {where}"
            if start is None:
                raise ValueError(f"the server serves no {name} folder to name files from")
        try:
            return inside(start, reference, self.roots.served(), kind == "package_dir")
        except OutOfBounds as e:
            raise ValueError(
                f"not a file the server serves: a path relative to {where} that stays "
                "inside the server's folders"
            ) from e
        except NotThere as e:
            raise ValueError(missing) from e


@contextmanager
def request_files(sent: Iterable[pb.MeshFile] = ()) -> Iterator[ServedFiles]:
    """The files a request may read, with a private temporary folder for its inline
    documents and the meshes it sent (each checked to be a mesh)."""
    roots = Roots.from_env()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        yield ServedFiles(roots, folder, mesh_files(sent, folder))


def mesh_files(sent: Iterable[pb.MeshFile], folder: Path) -> frozenset[str]:
    """Write the meshes a request sent into its folder, under the names its parts give
    (which win over the parts folder's), each checked to be a mesh it can read; the names."""
    problems, names = [], set()
    for k, mesh in enumerate(sent):
        field = f"meshes[{k}]"
        name = mesh.name
        if not name or Path(name).name != name or name.startswith("."):
            problems.append((f"{field}.name", "a file name without folders, such as mold-b.stl"))
            continue
        if Path(name).suffix.lower() not in MESH_SUFFIXES:
            known = ", ".join(MESH_SUFFIXES)
            problems.append((f"{field}.name", f"unsupported mesh type; use {known}"))
            continue
        if name in names:
            problems.append((f"{field}.name", f"{bounded(repr(name), MAX_QUOTE_CHARS)} sent twice"))
            continue
        names.add(name)
        if len(mesh.data) > MAX_MESH_UPLOAD_BYTES:
            problems.append((f"{field}.data", f"larger than {MAX_MESH_UPLOAD_BYTES} bytes"))
            continue
        (folder / name).write_bytes(mesh.data)
        try:
            Mesh.model_validate({"type": "mesh", "file": name}, context={"base_dir": folder})
        except ValidationError as e:
            reason = "; ".join(err["msg"].removeprefix("Value error, ") for err in e.errors())
            problems.append((f"{field}.data", reason))
    if problems:
        raise RequestError(
            "invalid_argument", "; ".join(f"{f}: {d}" for f, d in problems), problems
        )
    return frozenset(names)


def cell_from(source: pb.CellSource, field: str = "cell", scene: bool = False) -> Cell:
    """The request's cell; with ``scene`` a motion query's scene may have no part."""
    which = source.WhichOneof("source")
    if which not in ("path", "yaml"):
        raise invalid(field, "required: a cell path on the server or the cell's yaml")
    cell = _load(source, "cell", field, lambda path: load_cell(path, scene=scene))
    if cell.part is not None:
        sized(cell.part, f"{field}.{which}")
    return cell


def robot_for(cell: Cell, field: str = "cell") -> Robot:
    """The cell's robot; what only loading it finds (a home of the wrong length, a file that
    is no URDF) is a problem of the request's cell."""
    try:
        return load_robot(cell)
    except CellError as e:
        raise file_violations(e, field) from e


def part_from(source: pb.PartSource, field: str = "part", geometry: bool = False) -> Part | None:
    """The part the request names, or None when it names none; a stored part with its
    geometry when ``geometry`` (for planning), else with its tasks alone (for sequencing)."""
    which = source.WhichOneof("source")
    if which == "stored_id":
        return _stored_part(source.stored_id, f"{field}.stored_id", geometry)
    if which not in ("path", "yaml"):
        return None
    return sized(_load(source, "part", field, load_part), f"{field}.{which}")


def _load(
    source: pb.CellSource | pb.PartSource, kind: str, field: str, loader: Callable[[Path], T]
) -> T:
    """A cell or part document the request names by ``path`` (in the served folder of its
    ``kind``) or sends as ``yaml``, read by ``loader`` with its references kept inside the
    served folders; its problems as violations of ``field.path`` or ``field.yaml``."""
    which = source.WhichOneof("source")
    with request_files() as files:
        if which == "path":
            path = files.path_field(kind, source.path, f"{field}.path")
        else:
            path = files.inline / f"{kind}.yaml"
            path.write_text(document(source.yaml, f"{field}.yaml"))
        try:
            with resolving(files):
                return loader(path)
        except CellError as e:
            raise file_violations(e, f"{field}.{which}") from e


def sized(part: Part, field: str) -> Part:
    """The part, if the server plans and sequences parts of its size (MAX_TASKS)."""
    if len(part.tasks) > MAX_TASKS:
        raise invalid(
            field, f"{len(part.tasks)} tasks; this server takes parts of at most {MAX_TASKS}"
        )
    return part


def with_part(cell: Cell, part: Part | None, field: str = "part") -> Cell:
    """The cell with the request's part in the cell part's place (as ``cellseq plan
    --part``); a tool the cell lacks is a violation of ``field``."""
    try:
        return cellpart.with_part(cell, part)
    except FileError as e:
        raise file_violations(e, field) from e


def model_from(source: pb.ModelSource, field: str = "model") -> Model | None:
    from service.learning.training import load_model

    which = source.WhichOneof("source")
    if which == "path":
        path = ServedFiles(Roots.from_env()).path_field("model", source.path, f"{field}.path")
        try:
            return load_model(path)
        except ModelFileError as e:  # its message names the file: the request's path instead
            reason = str(e).replace(str(path), source.path).removeprefix(f"{source.path}: ")
            reason = bounded(reason, MAX_QUOTE_CHARS)
            raise invalid(f"{field}.path", f"not a usable model file: {reason}") from e
    if which == "ref":
        from service.learning import storeids
        from service.store import modelstore
        from service.store.db import StoreError

        with job_store() as store:
            try:
                storeids.check_model(store, source.ref)  # else the nearest stored names
                return modelstore.load_model(store, source.ref)
            except StoreError as e:
                raise RequestError("not_found", f"{field}.ref: {e}") from e
            except ModelFileError as e:  # its message names the store's URL: not for clients
                raise RequestError(
                    "failed_precondition", f"{field}.ref: the stored model cannot be read"
                ) from e
    return None


def planning_options(
    opts: pb.PlanningOptions, budget: float | None, planning: Planning | None = None
) -> tuple[PlanOptions, bool]:
    """The plan options, and whether the deadline (``budget`` seconds) capped the time limit.

    Fields the request leaves at zero (or unset) come from the cell's ``planning`` section,
    then from MotionOptions' defaults.
    """
    problems = []
    base = planning.model_dump(exclude_none=True) if planning is not None else {}
    planner = opts.planner_id or base.get("planner", "RRTConnect")
    if planner not in PLANNERS:
        problems.append(
            ("options.planner_id", f"unknown {planner!r}; known: {', '.join(PLANNERS)}")
        )
    limit = opts.time_limit or min(base.get("time_limit", 1.0), MAX_TIME_LIMIT)
    if not (math.isfinite(limit) and 0 < limit <= MAX_TIME_LIMIT):
        problems.append(
            (
                "options.time_limit",
                f"must be a positive number of seconds, at most {MAX_TIME_LIMIT}",
            )
        )
    for name in ("velocity_scaling", "acceleration_scaling"):
        value = getattr(opts, name)
        if value and not (math.isfinite(value) and MIN_SCALING <= value <= 1):
            problems.append((f"options.{name}", f"must be in [{MIN_SCALING}, 1]"))
    if problems:
        raise RequestError(
            "invalid_argument", "; ".join(f"{f}: {d}" for f, d in problems), problems
        )
    capped = budget is not None and budget < limit
    overrides = {"planner": planner, "time_limit": min(limit, budget) if capped else limit}
    overrides |= {k: getattr(opts, k) for k in _ZERO_IS_DEFAULT if getattr(opts, k)}
    overrides |= {k: getattr(opts, k) for k in _OPTIONAL if opts.HasField(k)}
    try:
        motion = MotionOptions(**{**base, **overrides})
    except ValueError as e:  # "field: problem; field: problem", MotionOptions' names
        found = [p.split(": ", 1) for p in str(e).split("; ")]
        violations = [(f"options.{_PROTO_NAMES.get(f, f)}", d) for f, d in found]
        raise RequestError("invalid_argument", f"options: {e}", violations) from e
    return PlanOptions(motion=motion), capped


# PlanningOptions fields as MotionOptions takes them: left at zero, or unset, means default.
_ZERO_IS_DEFAULT = ("seed", "range", "simplify_time", "resolution")
_OPTIONAL = ("goal_bias", "intermediate_states", "simplify")
_PROTO_NAMES = {"planner": "planner_id"}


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


def beam_for(part: Part, width: int, field: str = "options.beam_width") -> int:
    """The beam width, if its work over the part is within MAX_BEAM_WORK."""
    if width * len(part.tasks) > MAX_BEAM_WORK:
        most = max(MAX_BEAM_WORK // len(part.tasks), 1)
        raise invalid(field, f"{width} over {len(part.tasks)} tasks; at most {most} for this part")
    return width


def sequencing_options(opts: pb.SequencingOptions, width: int, top_k: int) -> tuple[int, int]:
    """Beam width and top k, the defaults where zero."""
    width, top_k = opts.beam_width or width, opts.top_k or top_k
    problems = [
        (f"options.{name}", f"at most {bound}")
        for name, value, bound in (("beam_width", width, MAX_BEAM), ("top_k", top_k, MAX_TOP_K))
        if value > bound
    ]
    if problems:
        raise RequestError(
            "invalid_argument", "; ".join(f"{f}: {d}" for f, d in problems), problems
        )
    return width, top_k


def enum_value(value: int, enum, field: str) -> int:
    """An enum field's value, refused when the client sent a number the enum does not have
    (proto3 keeps unknown numbers rather than rejecting them)."""
    if value not in enum.values():
        known = ", ".join(enum.keys())
        raise invalid(field, f"unknown value {value}; known: {known}")
    return value


@contextmanager
def job_store() -> Iterator[Store]:
    """The server's store for one job. A store that cannot be opened (a bad URL, a database
    that refuses the connection or is not one, a newer schema) or that fails under a query
    (connection lost, locked past its timeout) is the server's trouble, not the request's:
    UNAVAILABLE, its detail (which names the URL) in the log only."""
    from sqlalchemy.exc import DBAPIError, DisconnectionError, InterfaceError, OperationalError
    from sqlalchemy.exc import TimeoutError as PoolTimeout

    from service.store.db import StoreError, open_store

    try:
        store = open_store()
    except (StoreError, DBAPIError) as e:
        logging.getLogger("cellseq.grpc").error("store: %s", e)
        raise RequestError("unavailable", "the store cannot be opened") from e
    try:
        yield store
    except (OperationalError, InterfaceError, DisconnectionError, PoolTimeout) as e:
        logging.getLogger("cellseq.grpc").error("store: %s", e)
        raise RequestError("unavailable", "the store is unavailable") from e
    finally:
        store.close()


def _stored_part(part_id: str, field: str, geometry: bool) -> Part:
    from service.learning import storeids
    from service.store.db import StoreError
    from service.store.parts import get_part, get_part_with_geometry

    with job_store() as store:
        try:
            storeids.check_part(store, part_id)  # else the nearest stored ids
            if geometry:
                return sized(get_part_with_geometry(store, part_id), field)
            return sized(get_part(store, part_id), field)
        except StoreError as e:
            raise RequestError("not_found", f"{field}: {e}") from e
        except CellError as e:
            raise RequestError(
                "failed_precondition",
                f"{field}: stored part {part_id!r} cannot be planned here: {e}",
            ) from e


def _join(prefix: str, field: str) -> str:
    return f"{prefix}.{field}" if field else prefix


def _described(issue: Issue) -> str:
    return f"line {issue.line}: {issue.message}" if issue.line else issue.message
