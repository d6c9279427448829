"""The scene of the 3-D view: a cell, its robot and optionally a plan, as one document.

The document is JSON (names, colours, placements, segment and task records) plus one buffer
of binary arrays it points into (mesh vertices and faces, the pose of every robot frame at
each sample, voxel indices), which ``viewer.js`` draws with three.js. The browser does no
kinematics: every robot frame's placement comes from pinocchio here, sampled at
SAMPLE_RATE and interpolated in between; that is what the eye needs of a 4 ms plan.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from robots.cell import Cell
from robots.collision import CollisionWorld
from robots.geometry import Shape
from robots.issues import Issue
from robots.kinematics import task_target
from robots.proximity import bodies_named, closest_approach, configuration_at, contact_point
from robots.robot import Robot
from robots.validation import Segment, hermite
from robots.visual import frame_placements, robot_visuals
from service.web.view3d.validation import ValidationRecord, ViewInputError, fit_issues

SCHEMA = "cellseq.view/v1"
SAMPLE_RATE = 30.0  # Hz: robot poses per second of plan; the viewer interpolates between
FACES_PER_SHAPE = 20000  # a cell mesh (part, obstacle) beyond this is decimated
MAX_COLLISION_MARKS = 200  # contact points drawn; the rest are counted
# m: the report's closest approach against the one found again (a plan file's joint values
# are rounded to 1e-7 rad; another plan misses by far more)
CLEARANCE_TOLERANCE = 1e-5
DECIMALS = 6  # of numbers in the document (µm, µs)
VOXEL_SURFACE_ABOVE = 20000  # voxels in a layer beyond which only its surface is sent

COLORS = {
    "part": "#c8a878",
    "obstacle": "#8d949c",
    "hidden": "#e0443e",
    "keep_out": "#f2b134",
    "obstacle_annotation": "#f2b134",
    "free": "#48b06a",
}
TOOL_COLORS = ("#3b82c4", "#d9822b", "#8e5bb5", "#2a9d8f", "#c44569", "#6a994e")


@dataclass(frozen=True)
class VoxelLayer:
    """One kind of voxel the view can show: a mask on the observation grid."""

    name: str  # occupied, unknown, ...
    mask: np.ndarray
    avoided: bool  # an obstacle to the planner (else shown for what it is)


@dataclass(frozen=True)
class VoxelView:
    origin: np.ndarray
    size: float
    layers: list[VoxelLayer]
    note: str = ""


@dataclass
class Scene:
    """The document and its binary buffer."""

    doc: dict
    data: bytes


@dataclass
class _Buffers:
    data: bytearray = field(default_factory=bytearray)

    def add(self, array: np.ndarray, dtype: str) -> dict:
        """Append an array (4-byte aligned); its reference for the document."""
        a = np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
        offset = len(self.data)
        self.data += a.tobytes()
        self.data += b"\0" * (-len(self.data) % 4)
        return {"offset": offset, "count": int(a.size), "dtype": np.dtype(dtype).name}


@dataclass
class _Meshes:
    """Meshes by content: a shape used twice (a tool in two places) is sent once."""

    buffers: _Buffers
    records: list[dict] = field(default_factory=list)
    ids: dict[str, int] = field(default_factory=dict)

    def add(self, vertices: np.ndarray, faces: np.ndarray) -> int:
        vertices = np.asarray(vertices, dtype=np.float32)
        faces = np.asarray(faces, dtype=np.uint32)
        key = hashlib.sha1(vertices.tobytes() + faces.tobytes()).hexdigest()
        if key not in self.ids:
            index = "u2" if len(vertices) < 65536 else "u4"
            self.ids[key] = len(self.records)
            self.records.append(
                {
                    "positions": self.buffers.add(vertices, "f4"),
                    "indices": self.buffers.add(faces, index),
                }
            )
        return self.ids[key]

    def shape(self, geometry: Shape) -> int:
        mesh = geometry.mesh()
        if len(mesh.faces) > FACES_PER_SHAPE:
            mesh = mesh.simplify_quadric_decimation(face_count=FACES_PER_SHAPE)
        return self.add(mesh.vertices, mesh.faces)


def build_scene(
    cell: Cell,
    robot: Robot,
    segments: list[Segment] | None = None,
    order: list[str] | None = None,
    marks: dict | None = None,
    voxels: VoxelView | None = None,
    planners: list[str] | None = None,
    sources: dict[str, str] | None = None,
) -> Scene:
    """The view's document; ``marks`` from ``validation_marks`` of the same plan."""
    buffers = _Buffers()
    meshes = _Meshes(buffers)
    visuals = robot_visuals(cell, robot)
    mounts = {s.mount.link for s in cell.sensors if s.mount is not None}
    frames = sorted({v.frame for v in visuals} | {robot.flange} | mounts)
    doc: dict = {
        "schema": SCHEMA,
        "cell": cell.name,
        "part": cell.part.id if cell.part else "",
        "robot": robot.name,
        "sources": sources or {},
        "frames": frames,
        "robot_meshes": [
            {
                "frame": frames.index(v.frame),
                "mesh": meshes.add(v.vertices, v.faces),
                "color": _hex(v.color),
            }
            for v in visuals
        ],
        "flange": frames.index(robot.flange),
        "tools": _tools(cell, meshes),
        "bodies": _bodies(cell, meshes),
        "tasks": _tasks(cell, order),
        "sensors": _sensors(cell, frames),
    }
    doc["plan"] = _plan(robot, cell, segments, frames, planners, buffers)
    doc["validation"] = marks
    doc["voxels"] = _voxels(voxels, buffers) if voxels else None
    doc["meshes"] = meshes.records
    doc["bounds"] = _bounds(cell, robot)
    return Scene(_rounded(doc), bytes(buffers.data))


def _tools(cell: Cell, meshes: _Meshes) -> list[dict]:
    return [
        {
            "name": tool.name,
            "color": TOOL_COLORS[k % len(TOOL_COLORS)],
            "tcp": _matrix(tool.tcp.matrix()),
            "shapes": [
                {"mesh": meshes.shape(s.geometry), "matrix": _matrix(s.pose.matrix())}
                for s in tool.shapes
            ],
        }
        for k, tool in enumerate(cell.tools)
    ]


def _bodies(cell: Cell, meshes: _Meshes) -> list[dict]:
    """The part, the known obstacles, the hidden ones and the annotations, placed."""
    placed = []
    if cell.part is not None and cell.part.geometry is not None:
        placed.append(("part", cell.part.id, cell.part.geometry, cell.part.pose))
    placed += [("obstacle", o.name, o.geometry, o.pose) for o in cell.obstacles]
    placed += [("hidden", o.name, o.geometry, o.pose) for o in cell.hidden]
    for a in cell.annotations:
        kind = "obstacle_annotation" if a.kind == "obstacle" else a.kind
        placed.append((kind, a.name, a.geometry, a.pose))
    return [
        {
            "kind": kind,
            "name": name,
            "mesh": meshes.shape(geometry),
            "matrix": _matrix(pose.matrix()),
            "color": COLORS[kind],
        }
        for kind, name, geometry, pose in placed
    ]


def _tasks(cell: Cell, order: list[str] | None) -> list[dict]:
    if cell.part is None:
        return []
    number = {tid: k + 1 for k, tid in enumerate(order or [])}
    tools = [t.name for t in cell.tools]
    out = []
    for task in cell.part.tasks:
        target = task_target(cell, task)
        out.append(
            {
                "id": task.id,
                "kind": task.kind,
                "tool": task.tool,
                "color": TOOL_COLORS[tools.index(task.tool) % len(TOOL_COLORS)],
                "position": target.position.tolist(),
                "normal": (-target.axis).tolist(),
                "number": number.get(task.id),
            }
        )
    return out


def _sensors(cell: Cell, frames: list[str]) -> list[dict]:
    """The cameras: fixed in the cell (a placement in the world), or carried by a robot link
    (``frame``, an index into ``frames``, and the placement in that link's frame)."""
    return [
        {
            "name": s.name,
            "frame": None if s.mount is None else frames.index(s.mount.link),
            "matrix": _matrix((s.pose if s.mount is None else s.mount.pose).matrix()),
            "fov_deg": list(s.fov_deg),
            "range": list(s.range),
        }
        for s in cell.sensors
    ]


def _plan(
    robot: Robot,
    cell: Cell,
    segments: list[Segment] | None,
    frames: list[str],
    planners: list[str] | None,
    buffers: _Buffers,
) -> dict:
    """Frame poses over time (the home pose alone without a plan), the TCP path, segments."""
    first_tool = (
        cell.part.tasks[0].tool if cell.part else (cell.tools[0].name if cell.tools else "")
    )
    if not segments:
        times, qs, tools = np.zeros(1), robot.home[None], [first_tool]
        records: list[dict] = []
    else:
        times, qs, tools, records = _samples(segments, planners)
    placements = frame_placements(robot, frames, qs)
    tcp_names = sorted({t for t in tools if t})
    tcps = frame_placements(robot, [f"tcp:{t}" for t in tcp_names], qs)[..., :3, 3]
    tcp = tcps[np.arange(len(qs)), [tcp_names.index(t) for t in tools]] if tcp_names else None
    quats = Rotation.from_matrix(placements[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    return {
        "duration": float(times[-1]),
        "samples": len(times),
        "times": buffers.add(times, "f4"),
        "positions": buffers.add(placements[..., :3, 3], "f4"),
        "quaternions": buffers.add(quats, "f4"),
        "tcp": buffers.add(tcp, "f4") if tcp is not None else None,
        "joints": robot.joint_names,
        "lower": robot.lower.tolist(),
        "upper": robot.upper.tolist(),
        "q": buffers.add(qs, "f4"),
        "segments": records,
        "home_tool": first_tool,
    }


def _samples(segments: list[Segment], planners: list[str] | None):
    """Configurations every 1/SAMPLE_RATE s of each segment (ends included, shared ends
    once), their plan times, the tool at each, and the segment records."""
    times, qs, tools, records = [], [], [], []
    offset = 0.0
    for k, seg in enumerate(segments):
        tr = seg.trajectory
        steps = max(1, math.ceil(tr.duration * SAMPLE_RATE))
        local = np.linspace(0.0, tr.duration, steps + 1) if tr.duration > 0 else np.zeros(1)
        q = hermite(tr, local)[0] if len(tr.t) > 1 else np.repeat(tr.q[:1], len(local), 0)
        if k > 0:  # the previous segment's last sample is this one's first
            local, q = local[1:], q[1:]
        first = sum(len(t) for t in times)
        times.append(offset + local)
        qs.append(q)
        tools += [seg.tool] * len(local)
        records.append(
            {
                "kind": seg.kind,
                "start": seg.start,
                "end": seg.end,
                "tool": seg.tool,
                "planner": planners[k] if planners else "",
                "t0": offset,
                "t1": offset + tr.duration,
                "first": max(0, first - (1 if k > 0 else 0)),
                "last": first + len(local) - 1,
            }
        )
        offset += tr.duration
    return np.concatenate(times), np.concatenate(qs), tools, records


def validation_marks(
    robot: Robot,
    cell: Cell,
    segments: list[Segment] | None,
    record: ValidationRecord,
    file: str,
) -> dict:
    """The report's verdict and its places: the closest approach found again along the same
    samples (its distance must be the report's), and each collision's contact point. A
    report that does not fit the plan raises ViewInputError naming ``file`` and the field."""
    if not segments:
        raise ViewInputError([Issue(file, None, "", "a validation needs the plan it validates")])
    worlds = {
        tool: CollisionWorld.for_cell(robot, cell, tool, include_hidden=True)
        for tool in {s.tool for s in segments}
    }
    issues = fit_issues(record, file, [s.trajectory.duration for s in segments])
    issues += _unknown_bodies(record, worlds, cell.name, file)
    if issues:
        raise ViewInputError(issues)
    return {
        "valid": record.valid,
        "cycle_time": record.cycle_time,
        "min_clearance": record.min_clearance,
        "clearance_pair": record.clearance_pair,
        "closest": _closest_mark(record, worlds, segments, file),
        "collisions": _collision_marks(record, worlds, segments),
        "collisions_total": len(record.collisions),
        "limits": [
            {
                "quantity": c.quantity,
                "ratio": c.worst_ratio,
                "joint": c.joint,
                "t": c.t,
                "holds": c.worst_ratio <= record.limit_tolerance,
            }
            for c in record.limits
        ],
        "problems": record.problems(),
    }


def _unknown_bodies(
    record: ValidationRecord, worlds: dict[str, CollisionWorld], cell: str, file: str
) -> list[Issue]:
    """The bodies the report names that the cell does not have (a report of another cell)."""

    def known(name: str) -> bool:
        return any(bodies_named(w, name) for w in worlds.values())

    issues = [
        Issue(
            file,
            None,
            "clearance_pair",
            f"no body {name!r} in cell {cell!r} (a report of another cell?)",
        )
        for name in record.pair() or ()
        if not known(name)
    ]
    for k, c in enumerate(record.collisions):
        for key in ("a", "b"):
            if not known(getattr(c, key)):
                message = f"no body {getattr(c, key)!r} in cell {cell!r}"
                issues.append(Issue(file, None, f"collisions[{k}].{key}", message))
    return issues


def _closest_mark(
    record: ValidationRecord,
    worlds: dict[str, CollisionWorld],
    segments: list[Segment],
    file: str,
) -> dict | None:
    """The closest approach found again along the report's samples; ViewInputError when its
    distance is not the report's (a report of another plan)."""
    pair = record.pair()
    if not pair or record.min_clearance is None or record.min_clearance <= 0:
        return None
    found = closest_approach(worlds, segments, *pair, step=record.step)
    if abs(found.distance - record.min_clearance) > CLEARANCE_TOLERANCE:
        message = (
            f"{record.min_clearance * 1000:.3f} mm, but {pair[0]} and {pair[1]} come "
            f"within {found.distance * 1000:.3f} mm in this plan (a report of another plan?)"
        )
        raise ViewInputError([Issue(file, None, "min_clearance", message)])
    return {
        "t": found.t,
        "distance": found.distance,
        "a": pair[0],
        "b": pair[1],
        "points": [found.a.tolist(), found.b.tolist()],
    }


def _collision_marks(
    record: ValidationRecord, worlds: dict[str, CollisionWorld], segments: list[Segment]
) -> list[dict]:
    """Each reported collision (up to MAX_COLLISION_MARKS) with its contact point."""
    offsets = np.concatenate([[0.0], np.cumsum([s.trajectory.duration for s in segments])])
    marks = []
    for c in record.collisions[:MAX_COLLISION_MARKS]:
        seg = segments[c.segment]
        q = configuration_at(seg, c.t_start - offsets[c.segment])
        point = contact_point(worlds[seg.tool], q, c.a, c.b)
        marks.append(
            {
                "segment": c.segment,
                "t_start": c.t_start,
                "t_end": c.t_end,
                "a": c.a,
                "b": c.b,
                "hidden": c.hidden,
                "point": point.tolist(),
            }
        )
    return marks


def _voxels(view: VoxelView, buffers: _Buffers) -> dict:
    layers = []
    for layer in view.layers:
        mask = np.asarray(layer.mask, dtype=bool)
        total = int(mask.sum())
        shown = mask & ~ndimage.binary_erosion(mask) if total > VOXEL_SURFACE_ABOVE else mask
        ijk = np.argwhere(shown)
        layers.append(
            {
                "name": layer.name,
                "avoided": layer.avoided,
                "count": total,
                "shown": len(ijk),
                "ijk": buffers.add(ijk, "u2"),
            }
        )
    return {
        "origin": np.asarray(view.origin).tolist(),
        "size": view.size,
        "layers": layers,
        "note": view.note,
    }


def _bounds(cell: Cell, robot: Robot) -> dict:
    """Where the camera looks first: the part (else the robot's base) and the work area."""
    if cell.part is not None:
        target = np.mean([task_target(cell, t).position for t in cell.part.tasks], axis=0)
    else:
        target = np.asarray(cell.robot.base.xyz)
    base = np.asarray(cell.robot.base.xyz)
    return {"target": target.tolist(), "base": base.tolist()}


def _matrix(m: np.ndarray) -> list[float]:
    """Column-major, as three.js's Matrix4.fromArray reads it."""
    return np.asarray(m, dtype=float).T.ravel().tolist()


def _hex(rgba: tuple[float, ...]) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3])


def _rounded(value):
    """Numbers of the document to DECIMALS places (the document stays small and readable)."""
    if isinstance(value, float):
        return round(value, DECIMALS) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return _rounded(value.item())
    return value
