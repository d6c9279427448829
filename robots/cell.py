"""The cell model: what a cell file says about the robot, its tools, the part and the obstacles.

Loading is three passes, each reporting every problem it finds, all as
``FILE:LINE: field.path: what is wrong``: YAML syntax, structure (pydantic), then the
semantic checks that need the whole file (ids, precedence, tools). See docs/formats.md.
"""

from __future__ import annotations

import difflib
import graphlib
import json
import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_serializer,
    model_validator,
)

from robots.geometry import (
    SHAPE_TYPES,
    Box,
    Cylinder,
    Mesh,
    Number,
    Point,
    Pose,
    Positive,
    Shape,
    Sphere,
    Strict,
    Vec2,
    Vec3,
    is_file,
    referenced,
    resolving_references,
)
from robots.issues import FileError, Issue, dotted, nearest_line, validation_issues
from robots.safeyaml import load_yaml

# Fixed-base arms of example-robot-data whose collision meshes trimesh reads (STL).
SUPPORTED_ROBOTS = ("panda", "ur3", "ur5", "ur10", "xarm7")

# Physical bounds on cell-file numbers (docs/formats.md): beyond them a value is a typo, and
# it would cost minutes of work or overflow downstream rather than plan anything.
MAX_JOINT = 100.0  # rad or m: joint values; the robot's own limits are checked when loaded
MAX_ACCELERATION = 1e4  # rad/s²
MAX_SENSOR_RANGE = 20.0  # m: farther than any depth camera reads
MAX_PIXELS = 1 << 20  # per depth image
MIN_VOXEL, MAX_VOXEL = 0.005, 0.5  # m
MAX_VOXELS = 8_000_000  # in the unknown-space grid (about 80 MB of counters)
MAX_PADDING = 0.5  # m around a known obstacle: more is a typo, and closes the cell
Joint = Annotated[Number, Field(ge=-MAX_JOINT, le=MAX_JOINT)]
Scaling = Annotated[Number, Field(ge=0.01, le=1)]  # of the robot's limits: 1 % at the least
Pixels = Annotated[int, Field(strict=True, gt=0, le=4096)]


class CellError(FileError):
    """A cell or part file that cannot be used; carries every problem found, not just the first."""


MAX_META_BYTES = 65536  # a part's or demo's free `meta` mapping, as JSON
Label = Annotated[str, Field(min_length=1, max_length=200)]


class Neighbor(Strict):
    """A neighbouring task: sharing an edge (weight: e.g. the shared boundary length) or
    touching at a corner."""

    id: Annotated[str, Field(min_length=1)]
    kind: Literal["edge", "corner"] = "edge"
    weight: Annotated[Number, Field(gt=0, le=1e6)] = 1.0

    @model_serializer(mode="wrap")
    def _short_form(self, handler: Any) -> Any:
        """A plain edge neighbour is written back as its id, as in the file: stored parts
        keep the content hash they had before neighbours had kinds and weights."""
        if self.kind == "edge" and self.weight == 1.0:
            return self.id
        return handler(self)


class Task(Strict):
    id: Annotated[str, Field(min_length=1)]
    kind: Annotated[str, Field(min_length=1)]
    tool: Annotated[str, Field(min_length=1)]
    position: Point
    normal: Vec3
    x_axis: Vec3 | None = None
    neighbors: list[Neighbor] = []
    after: list[str] = []
    attributes: dict[str, Annotated[Number, Field(ge=-1e6, le=1e6)] | Label] = {}

    @field_validator("neighbors", mode="before")
    @classmethod
    def _plain_ids(cls, v: Any) -> Any:
        """A plain id is an edge neighbour of weight 1 (the short form)."""
        if isinstance(v, list):
            return [{"id": x} if isinstance(x, str) else x for x in v]
        return v

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        n = math.hypot(*v)
        if n < 1e-9:
            raise ValueError("zero-length normal")
        return (v[0] / n, v[1] / n, v[2] / n)

    @model_validator(mode="after")
    def _x_axis_not_along_normal(self) -> Task:
        if self.x_axis is not None:
            nx = math.hypot(*self.x_axis)
            dot = sum(a * b for a, b in zip(self.x_axis, self.normal, strict=True))
            if nx < 1e-9 or abs(dot) > 0.999 * nx:
                raise ValueError("x_axis must be non-zero and not parallel to the normal")
        return self


class Part(Strict):
    """A part: its tasks, and its geometry where a plan needs it (not for sequencing)."""

    id: Annotated[str, Field(min_length=1)]
    pose: Pose = Pose()
    geometry: Shape | None = None
    tasks: Annotated[list[Task], Field(min_length=1)]
    description: str = ""
    meta: dict[str, Any] = {}

    @field_validator("meta")
    @classmethod
    def _meta_is_small_json(cls, v: dict[str, Any]) -> dict[str, Any]:
        """Free provenance (who, CAD revision, source file): kept and returned as given."""
        try:
            size = len(json.dumps(v, allow_nan=False))
        except (TypeError, ValueError) as e:
            raise ValueError(f"must be plain JSON data (strings, numbers, lists, maps): {e}") from e
        if size > MAX_META_BYTES:
            raise ValueError(f"{size} bytes as JSON; at most {MAX_META_BYTES}")
        return v


class PlacedShape(Strict):
    geometry: Shape
    pose: Pose = Pose()


class Obstacle(PlacedShape):
    """A body of the cell. ``padding`` (m) grows a known obstacle as the planner sees it, a
    clearance its motions keep (as MoveIt's padding); the ground truth is never padded."""

    name: Annotated[str, Field(min_length=1)]
    padding: Annotated[Number, Field(ge=0, le=MAX_PADDING)] = 0.0

    @model_validator(mode="after")
    def _padding_grows_a_primitive(self) -> Obstacle:
        if self.padding and isinstance(self.geometry, Mesh):
            raise ValueError("padding grows boxes, cylinders and spheres; grow a mesh in CAD")
        return self

    def padded(self) -> Obstacle:
        """The obstacle grown by its padding on every side (itself where it has none)."""
        pad, shape = self.padding, self.geometry
        if not pad:
            return self
        if isinstance(shape, Box):
            grown: Any = shape.model_copy(update={"size": tuple(x + 2 * pad for x in shape.size)})
        elif isinstance(shape, Cylinder):
            grown = shape.model_copy(
                update={"radius": shape.radius + pad, "length": shape.length + 2 * pad}
            )
        elif isinstance(shape, Sphere):
            grown = shape.model_copy(update={"radius": shape.radius + pad})
        else:  # a mesh: its padding is refused when the cell is read
            raise ValueError(f"obstacle {self.name!r}: a mesh is not padded")
        return self.model_copy(update={"geometry": grown, "padding": 0.0})


class Tool(Strict):
    """An end effector: its TCP and collision shapes, both relative to the robot's flange."""

    name: Annotated[str, Field(min_length=1)]
    tcp: Pose
    shapes: list[PlacedShape] = []


class JointLimit(Strict):
    """Position limits for one joint, narrowing its URDF limits (either bound may stay)."""

    lower: Joint | None = None
    upper: Joint | None = None

    @model_validator(mode="after")
    def _ordered(self) -> JointLimit:
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise ValueError("lower must be below upper")
        return self


class RobotSpec(Strict):
    model: str | None = None
    urdf: str | None = None
    srdf: str | None = None
    package_dirs: list[str] = []
    base: Pose = Pose()
    flange: str | None = None
    home: list[Joint] | None = None
    locked_joints: dict[str, Joint] | None = None
    joint_limits: dict[str, JointLimit] = {}  # per moving joint, within its URDF limits
    velocity_scaling: Scaling = 1.0
    acceleration_scaling: Scaling = 1.0
    acceleration_limits: list[Annotated[Positive, Field(le=MAX_ACCELERATION)]] | None = None

    @field_validator("model")
    @classmethod
    def _known(cls, v: str | None) -> str | None:
        if v is not None and v not in SUPPORTED_ROBOTS:
            raise ValueError(f"unknown robot {v!r}; supported: {', '.join(SUPPORTED_ROBOTS)}")
        return v

    @field_validator("urdf", "srdf", "package_dirs")
    @classmethod
    def _resolved(cls, v: Any, info: ValidationInfo) -> Any:
        """Under a resolver (the server's), the files it allows, as absolute paths; else as
        written, and robot.py reads them relative to the cell file."""
        if v is None or not resolving_references():
            return v
        base = (info.context or {}).get("base_dir")
        name = info.field_name
        assert name is not None  # a field validator always has its field
        kind = "package_dir" if name == "package_dirs" else name
        if isinstance(v, list):
            return [str(referenced(base, d, kind)) for d in v]
        return str(referenced(base, v, kind))

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if (self.model is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'model' (example-robot-data) or 'urdf'")
        return self


class SensorMount(Strict):
    """A camera carried by the robot: the link (a frame of the robot model) it rides on and
    its optical frame's pose in that link's frame."""

    link: Annotated[str, Field(min_length=1)]
    pose: Pose = Pose()


class DepthSensor(Strict):
    """A simulated depth camera; its optical frame looks along +z, x right, y down. Fixed in
    the cell (``pose``, in the world) or carried by the robot (``mount``)."""

    name: Annotated[str, Field(min_length=1)]
    type: Literal["depth"] = "depth"
    pose: Pose | None = None
    mount: SensorMount | None = None
    fov_deg: Vec2
    resolution: tuple[Pixels, Pixels]
    range: Vec2
    noise_std: Annotated[Number, Field(ge=0, le=1)] = 0.0

    @model_validator(mode="after")
    def _sane(self) -> DepthSensor:
        if (self.pose is None) == (self.mount is None):
            raise ValueError(
                "give exactly one of 'pose' (a fixed camera) or 'mount' (on the robot)"
            )
        if not all(0 < f < 180 for f in self.fov_deg):
            raise ValueError("fov_deg must lie strictly between 0 and 180")
        if not 0 <= self.range[0] < self.range[1] <= MAX_SENSOR_RANGE:
            raise ValueError(
                f"range must be [near, far] with 0 <= near < far <= {MAX_SENSOR_RANGE} m"
            )
        if self.resolution[0] * self.resolution[1] > MAX_PIXELS:
            raise ValueError(f"resolution must have at most {MAX_PIXELS} pixels")
        return self


class Bounds(Strict):
    min: Point
    max: Point

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        if any(lo >= hi for lo, hi in zip(self.min, self.max, strict=True)):
            raise ValueError("bounds.min must be below bounds.max on every axis")
        return self


class UnknownSpace(Strict):
    """How the planner treats space no sensor has seen (used by the observation model)."""

    policy: Literal["conservative", "optimistic"] = "conservative"
    voxel_size: Annotated[Number, Field(ge=MIN_VOXEL, le=MAX_VOXEL)] = 0.02
    margin: Annotated[Number, Field(ge=0, le=1)] = 0.0
    bounds: Bounds | None = None

    @model_validator(mode="after")
    def _grid_size(self) -> UnknownSpace:
        if self.bounds is not None:
            sides = [hi - lo for lo, hi in zip(self.bounds.min, self.bounds.max, strict=True)]
            voxels = math.prod(math.ceil(d / self.voxel_size) for d in sides)
            if voxels > MAX_VOXELS:
                raise ValueError(
                    f"bounds at voxel_size {self.voxel_size} make {voxels} voxels; "
                    f"at most {MAX_VOXELS} (a coarser voxel_size or smaller bounds)"
                )
        return self


class Annotation(Strict):
    """Human guidance: a keep-out zone or a sketched obstacle (added to what the planner
    avoids), or a region declared free (clears sensed and unknown voxels inside it)."""

    kind: Literal["keep_out", "free", "obstacle"]
    name: Annotated[str, Field(min_length=1)]
    geometry: Shape
    pose: Pose = Pose()
    note: str = ""


# rad between a motion's discretely checked states: at 1 mrad a joint's full turn is 6,300
# states, and finer steps only multiply them (2.2e-16 asked for 1e16 and ran out of
# memory); past 0.5 rad the certifier does nearly all the work
RESOLUTION_BOUNDS = (0.001, 0.5)


class Planning(Strict):
    """Motion planner settings (``robots.motion.MotionOptions``); absent keys keep its
    defaults. Bounds as there: a 1e9 s time limit is a typo, not a plan to wait for."""

    planner: Literal["RRTConnect", "RRT", "PRM", "PRMstar", "BITstar", "InformedRRTstar"] | None = (
        None
    )
    time_limit: Annotated[Number, Field(gt=0, le=3600)] | None = None
    seed: Annotated[int, Field(strict=True, ge=1, le=2**32 - 1)] | None = None
    resolution: (
        Annotated[Number, Field(ge=RESOLUTION_BOUNDS[0], le=RESOLUTION_BOUNDS[1])] | None
    ) = None
    range: Annotated[Number, Field(gt=0, le=100)] | None = None
    goal_bias: Annotated[Number, Field(ge=0, le=1)] | None = None
    intermediate_states: bool | None = None
    simplify: bool | None = None
    simplify_time: Annotated[Number, Field(gt=0, le=3600)] | None = None


class Cell(Strict):
    name: Annotated[str, Field(min_length=1)]
    robot: RobotSpec
    tools: list[Tool] = []  # none for a motion-only scene (robot and obstacles)
    part: Part | None = None  # none for a motion-only scene
    obstacles: list[Obstacle] = []
    hidden: list[Obstacle] = []
    sensors: list[DepthSensor] = []
    unknown_space: UnknownSpace = UnknownSpace()
    annotations: list[Annotation] = []
    planning: Planning = Planning()
    source: str = Field(default="", exclude=True)
    _lines: dict[str, int] = PrivateAttr(default_factory=dict)  # field path -> its file line

    def issue(self, field: str, message: str) -> Issue:
        """A problem in the cell that only loading its robot finds (a home of the wrong length,
        a joint the URDF lacks), named as the loader names the file's own: the file's path and
        the line of ``field`` (a dotted path, ``robot.home``) or of its nearest enclosing one."""
        file = shown(Path(self.source)) if self.source else "<cell>"
        return Issue(file, _line_of(self._lines, field), field, message)

    def tool(self, name: str) -> Tool:
        return next(t for t in self.tools if t.name == name)

    def require_part(self) -> Part:
        """The part, for what only a cell with one can do: plan, validate, reach its tasks
        (a motion query's scene has none)."""
        if self.part is None:
            raise ValueError(f"cell {self.name!r} has no part")
        return self.part


# ----------------------------------------------------------------------------- loading


def load_cell(path: str | Path, scene: bool = False) -> Cell:
    """Read and fully validate a cell file; raise CellError listing every problem.

    Only a motion query (``scene``: a robot and obstacles) takes a file without a part.
    """
    path = Path(path)
    data, lines = _read_yaml(path)
    part = data.get("part") if isinstance(data, dict) else None
    part_file: Path | None = None
    if isinstance(part, dict) and "file" in part:
        try:
            part_file = referenced(path.parent, str(part["file"]), "part")
        except ValueError as e:
            raise CellError([_issue(path, lines, ("part", "file"), str(e))]) from e
        overrides = {k: v for k, v in part.items() if k != "file"}
        data["part"] = _part_with_overrides(load_part(part_file), overrides, path, lines)
    cell = _validate(Cell, data, path, lines)
    issues = list(_cell_issues(cell, path, lines, part_file))
    if cell.part is None and not scene:
        issues.append(Issue(shown(path), None, "part", "required (a part and its tasks to plan)"))
    elif cell.part is not None and cell.part.geometry is None:
        where = shown(part_file or path)
        field = "geometry" if part_file else "part.geometry"
        issues.append(Issue(where, None, field, "required in a cell (planning collides with it)"))
    if issues:
        raise CellError(issues)
    loaded = cell.model_copy(update={"source": str(path.resolve())})
    loaded._lines = lines
    return loaded


def load_part(path: str | Path) -> Part:
    """Read and validate a standalone part file (the ``part`` section of a cell on its own)."""
    path = Path(path)
    data, lines = _read_yaml(path)
    part = _validate(Part, data, path, lines)
    issues = list(_task_issues(part.tasks, "tasks", path, lines))
    if issues:
        raise CellError(issues)
    return part


def is_part_file(path: str | Path) -> bool:
    """Whether a file is a part on its own (tasks at the top level, no robot): `cellseq check`
    takes both kinds. Unreadable files raise CellError."""
    data, _ = _read_yaml(Path(path))
    return "tasks" in data and "robot" not in data


def _part_with_overrides(part: Part, overrides: dict[str, Any], path: Path, lines) -> Part:
    if not overrides:
        return part
    unknown = set(overrides) - {"pose"}
    if unknown:
        field = f"part.{sorted(unknown)[0]}"
        raise CellError(
            [Issue(shown(path), lines.get(field), field, "only 'pose' may be given beside 'file'")]
        )
    pose = _validate(Pose, overrides["pose"], path, lines, prefix=("part", "pose"))
    return part.model_copy(update={"pose": pose})


def _read_yaml(path: Path) -> tuple[Any, dict[str, int]]:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        why = e.strerror if isinstance(e, OSError) else "not UTF-8 text"
        raise CellError([Issue(str(path), None, "", f"cannot read file: {why}")]) from e
    try:
        data, lines = load_yaml(text, shown(path))
    except FileError as e:
        raise CellError(e.issues) from e
    if not isinstance(data, dict):
        raise CellError([Issue(shown(path), 1, "", "expected a mapping at the top level")])
    return data, lines


def _validate(model, data: Any, path: Path, lines: dict[str, int], prefix: tuple = ()):
    try:
        return model.model_validate(data, context={"base_dir": path.parent})
    except ValidationError as e:
        issues = validation_issues(e, data, shown(path), lines, prefix, SHAPE_TYPES)
        raise CellError([_suggested(i) for i in issues]) from e


def shown(path: Path) -> str:
    """How an issue names a file: its path from the working folder where it lies inside it
    (robots/cells/parts/plates/plate-a.yaml, not plate-a.yaml among several), else its name
    (never a server's or a temporary folder's path)."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return path.name


def _field_names() -> frozenset[str]:
    """Every key a cell or part file may use, for "did you mean" on an unknown one."""
    models: tuple[type[Strict], ...] = (Cell, RobotSpec, Tool, PlacedShape, Obstacle, Part, Task)
    models += (Neighbor, JointLimit, SensorMount, DepthSensor, Bounds, UnknownSpace, Annotation)
    models += (Planning, Pose, Box, Cylinder, Sphere, Mesh)
    return frozenset(name for m in models for name in m.model_fields)


def _suggested(issue: Issue) -> Issue:
    """An unknown field with the known one it most likely misspells (neighbours: neighbors)."""
    if issue.message != "unknown field":
        return issue
    key = issue.field.rsplit(".", 1)[-1]
    close = difflib.get_close_matches(key, _field_names(), n=1, cutoff=0.75)
    if not close:
        return issue
    return replace(issue, message=f"unknown field; did you mean {close[0]!r}?")


def _line_of(lines: dict[str, int], field: str) -> int | None:
    """The line of a dotted field path, or of its nearest enclosing field that has one."""
    while field:
        if field in lines:
            return lines[field]
        field = field[: max(field.rfind("."), field.rfind("["), 0)]
    return None


def _issue(path: Path, lines: dict[str, int], loc: tuple, message: str) -> Issue:
    return Issue(shown(path), nearest_line(lines, loc), dotted(loc), message)


def _task_issues(tasks: list[Task], prefix: str, path: Path, lines) -> Iterator[Issue]:
    """Ids unique, references resolvable, precedence acyclic."""
    base = tuple(prefix.split("."))
    first: dict[str, int] = {}
    for i, t in enumerate(tasks):
        if t.id in first:
            yield _issue(
                path,
                lines,
                (*base, i, "id"),
                f"duplicate task id {t.id!r} (first at {prefix}[{first[t.id]}])",
            )
        first.setdefault(t.id, i)
    for i, t in enumerate(tasks):
        refs = [("neighbors", k, n.id) for k, n in enumerate(t.neighbors)]
        for key, k, ref in refs + [("after", k, a) for k, a in enumerate(t.after)]:
            if ref not in first:
                yield _issue(path, lines, (*base, i, key, k), f"unknown task id {ref!r}")
            elif ref == t.id:
                yield _issue(path, lines, (*base, i, key, k), "a task cannot refer to itself")
    yield from _neighbor_issues(tasks, base, path, lines)
    graph = {t.id: {a for a in t.after if a in first and a != t.id} for t in tasks}
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as e:
        cycle = " -> ".join(reversed(e.args[1]))
        yield _issue(path, lines, (*base,), f"precedence cycle: {cycle}")


def _neighbor_issues(tasks: list[Task], base: tuple, path: Path, lines) -> Iterator[Issue]:
    """A pair of tasks listed as neighbours twice must agree on the kind and the weight."""
    said: dict[frozenset[str], tuple[str, float, int, int]] = {}
    for i, t in enumerate(tasks):
        for k, n in enumerate(t.neighbors):
            pair = frozenset((t.id, n.id))
            if len(pair) < 2:
                continue
            if pair in said and said[pair][:2] != (n.kind, n.weight):
                kind, weight, j, m = said[pair]
                where = f"{'.'.join(map(str, base))}[{j}].neighbors[{m}]"
                yield _issue(
                    path,
                    lines,
                    (*base, i, "neighbors", k),
                    f"{t.id}-{n.id} is {n.kind} of weight {n.weight:g} here but {kind} of "
                    f"weight {weight:g} at {where}",
                )
            said.setdefault(pair, (n.kind, n.weight, i, k))


def _cell_issues(cell: Cell, path: Path, lines, part_file: Path | None) -> Iterator[Issue]:
    tasks = cell.part.tasks if cell.part else []
    if part_file is None:
        yield from _task_issues(tasks, "part.tasks", path, lines)
    tools = [t.name for t in cell.tools]
    yield from _duplicates(tools, "tools", "tool name", path, lines)
    for kind in ("obstacles", "hidden"):
        yield from _duplicates([o.name for o in getattr(cell, kind)], kind, "name", path, lines)
    yield from _duplicates([s.name for s in cell.sensors], "sensors", "sensor name", path, lines)
    yield from _duplicates(
        [a.name for a in cell.annotations], "annotations", "annotation name", path, lines
    )
    for k, o in enumerate(cell.hidden):
        if o.padding:
            message = "the ground truth is not padded (padding is for known obstacles)"
            yield _issue(path, lines, ("hidden", k, "padding"), message)
    where = shown(part_file or path)
    for i, t in enumerate(tasks):
        if t.tool not in tools:
            field = f"{'' if part_file else 'part.'}tasks[{i}].tool"
            yield Issue(
                where,
                None if part_file else lines.get(field),
                field,
                f"unknown tool {t.tool!r}; the cell's tools are {', '.join(tools)}",
            )
    spec = cell.robot
    for key in ("urdf", "srdf"):
        value = getattr(spec, key)
        if value is not None and not is_file(path.parent / value):
            yield _issue(path, lines, ("robot", key), f"file not found: {path.parent / value}")


def _duplicates(names: list[str], prefix: str, what: str, path: Path, lines) -> Iterator[Issue]:
    seen: set[str] = set()
    for i, name in enumerate(names):
        if name in seen:
            yield _issue(path, lines, (prefix, i, "name"), f"duplicate {what} {name!r}")
        seen.add(name)
