"""Poses and primitive/mesh shapes as they appear in cell files, and their rigid transforms.

Conventions: metres and radians; a pose is a translation ``xyz`` and URDF-style fixed-axis
roll-pitch-yaw ``rpy`` (R = Rz(yaw) · Ry(pitch) · Rx(roll)). Boxes and cylinders are centred
on their frame; a cylinder's axis is its frame's z axis.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, cast

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo, field_validator

if TYPE_CHECKING:
    import pinocchio as pin
    import trimesh

# trimesh and pinocchio are imported where a shape becomes a mesh or a pose a transform: reading
# a part or cell file, as ordering a part does, needs neither (1-3 s of imports between them).

# Bounds where physics puts them: a typo of 1e308 is refused here, naming its field, rather
# than overflowing somewhere in the planner.
MAX_EXTENT = 100.0  # m: positions and sizes; no robot cell is larger
MIN_SIZE = 1e-4  # m: shape dimensions; below this a shape is a typo and meshes degenerate
MAX_ANGLE = 4 * math.pi  # rad: rpy angles (two turns either way)
MAX_COMPONENT = 1e6  # a direction's components, normalized after reading


def _numbers(n: int, bound: float):
    """A validator for a list of exactly ``n`` finite numbers of magnitude at most ``bound``,
    with a message a person reads."""

    def check(value: object) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise ValueError(f"expected {n} numbers, got {type(value).__name__}")
        if len(value) != n:
            raise ValueError(f"expected {n} numbers, got {len(value)}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"expected {n} numbers, got {v!r}")
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"expected finite numbers, got {v!r}")
            if abs(v) > bound:  # before float(): a huge int would overflow
                raise ValueError(f"expected numbers within ±{bound:g}, got {_short(v)}")
            out.append(float(v))
        return tuple(out)

    return BeforeValidator(check)


def _short(v: float) -> str:
    text = repr(v)
    return text if len(text) <= 24 else f"{text[:12]}...({len(text)} digits)"


Vec2 = Annotated[tuple[float, float], _numbers(2, MAX_COMPONENT)]
Vec3 = Annotated[tuple[float, float, float], _numbers(3, MAX_COMPONENT)]
Point = Annotated[tuple[float, float, float], _numbers(3, MAX_EXTENT)]
Angles = Annotated[tuple[float, float, float], _numbers(3, MAX_ANGLE)]
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]  # not a bool, not a string
Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
Length = Annotated[float, Field(strict=True, ge=MIN_SIZE, le=MAX_EXTENT, allow_inf_nan=False)]


class Strict(BaseModel):
    """Base of every cell-file model: unknown keys are errors, not silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(Strict):
    xyz: Point = (0.0, 0.0, 0.0)
    rpy: Angles = (0.0, 0.0, 0.0)

    def se3(self) -> pin.SE3:
        import pinocchio as pin

        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz))

    def matrix(self) -> np.ndarray:
        return self.se3().homogeneous


class Box(Strict):
    type: Literal["box"]
    size: Point

    @field_validator("size")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(v) < MIN_SIZE:
            raise ValueError(f"box sides must be at least {MIN_SIZE} m, got {list(v)}")
        return v

    def mesh(self) -> trimesh.Trimesh:
        import trimesh

        return trimesh.creation.box(extents=self.size)


class Cylinder(Strict):
    type: Literal["cylinder"]
    radius: Length
    length: Length

    def mesh(self) -> trimesh.Trimesh:
        import trimesh

        return trimesh.creation.cylinder(radius=self.radius, height=self.length, sections=32)


class Sphere(Strict):
    type: Literal["sphere"]
    radius: Length

    def mesh(self) -> trimesh.Trimesh:
        import trimesh

        return trimesh.creation.icosphere(subdivisions=3, radius=self.radius)


MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off")
MAX_MESH_BYTES = 64 << 20  # a part's CAD mesh; far past this, loading alone takes minutes
SCALE_RANGE = (1e-6, 1e3)  # µm to km per file unit


# How a document's file reference (a part file, a mesh, the robot's URDF, SRDF or package
# folder) becomes the file read. By default it is relative to the document, as written: the
# CLI reads its user's own files. The server loads requests' documents under a resolver that
# keeps every reference inside the folders it serves (service/grpc/inputs.py). A resolver
# gets the referring document's folder (None: none), the reference and its kind ("part",
# "mesh", "urdf", "srdf", "package_dir"), and raises ValueError, its message fit to show,
# for a reference it refuses.
Resolver = Callable[[Path | None, str, str], Path]
_resolver: ContextVar[Resolver | None] = ContextVar("resolver", default=None)


@contextmanager
def resolving(resolver: Resolver) -> Iterator[None]:
    """Every file reference the loaders meet within is resolved by ``resolver``."""
    token = _resolver.set(resolver)
    try:
        yield
    finally:
        _resolver.reset(token)


def resolving_references() -> bool:
    """Whether a resolver is in force (the files it returns are absolute paths)."""
    return _resolver.get() is not None


def referenced(base: Path | None, reference: str, kind: str) -> Path:
    """The file a document in folder ``base`` means by ``reference``."""
    resolver = _resolver.get()
    if resolver is not None:
        return resolver(base, reference, kind)
    return Path(reference) if base is None else base / reference


class Mesh(Strict):
    """A triangle mesh file (STL, OBJ, PLY, OFF), relative paths resolved against the cell
    file. The file is read when the cell is, so an unreadable mesh is a problem of the cell
    file, reported with its field, not a failure halfway through planning."""

    type: Literal["mesh"]
    file: str
    scale: Vec3 = (1.0, 1.0, 1.0)

    @field_validator("file")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo) -> str:
        base = (info.context or {}).get("base_dir")
        suffix = Path(v).suffix
        if suffix.lower() not in MESH_SUFFIXES:
            known = ", ".join(MESH_SUFFIXES)
            raise ValueError(f"unsupported mesh type {suffix!r}; use {known}")
        path = referenced(None if base is None else Path(base), v, "mesh")
        if not is_file(path):
            raise ValueError(f"mesh file not found: {v}")
        stat = path.stat()
        if stat.st_size > MAX_MESH_BYTES:
            raise ValueError(f"mesh file {v} is larger than {MAX_MESH_BYTES} bytes")
        resolved = str(path.resolve())
        _read_mesh(resolved, stat.st_mtime_ns, stat.st_size)  # raises ValueError if unusable
        return resolved

    @field_validator("scale")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        lo, hi = SCALE_RANGE
        if not all(lo <= c <= hi for c in v):
            raise ValueError(f"scale factors must lie in [{lo:g}, {hi:g}], got {list(v)}")
        return v

    def mesh(self) -> trimesh.Trimesh:
        stat = Path(self.file).stat()
        tm = _read_mesh(self.file, stat.st_mtime_ns, stat.st_size).copy()
        tm.apply_scale(self.scale)
        return tm


def is_file(path: Path) -> bool:
    """Whether ``path`` names a file; False also for a name no file system takes (too long,
    a NUL byte), which Path.is_file raises on."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


@functools.lru_cache(maxsize=64)
def _read_mesh(path: str, mtime_ns: int, size: int) -> trimesh.Trimesh:
    """The mesh in a file (cached per file version); ValueError when it holds no usable one."""
    import trimesh

    name = Path(path).name
    try:
        tm = trimesh.load(path, force="mesh")
    except Exception as e:  # trimesh raises whatever its format readers raise
        raise ValueError(f"cannot read mesh file {name}: {type(e).__name__}") from e
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        raise ValueError(f"mesh file {name} holds no triangles")
    if not np.all(np.isfinite(tm.vertices)) or np.abs(tm.vertices).max() > MAX_EXTENT * 1e3:
        raise ValueError(f"mesh file {name} has vertices that are not finite or are too far out")
    return tm


Shape = Annotated[Box | Cylinder | Sphere | Mesh, Field(discriminator="type")]
SHAPE_TYPES = frozenset({"box", "cylinder", "sphere", "mesh"})


def rotation_aligning_z(axis: np.ndarray, x_hint: np.ndarray | None = None) -> np.ndarray:
    """A rotation whose z column is ``axis``; its x column follows ``x_hint`` where given.

    Used to build task frames: the tool's z axis must point along -normal, and the rotation
    about that axis is either free (any x) or fixed by the task's ``x_axis``.
    """
    z = axis / np.linalg.norm(axis)
    if x_hint is None:
        x_hint = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = x_hint - np.dot(x_hint, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def look_at_rpy(eye: np.ndarray, target: np.ndarray) -> list[float]:
    """rpy of a camera optical frame at ``eye`` looking at ``target`` (z forward, y down)."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    import pinocchio as pin

    return [round(float(v), 5) for v in pin.rpy.matrixToRpy(np.column_stack([x, y, z]))]


def concatenate(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """The meshes as one. trimesh.util.concatenate returns a Trimesh for meshes (an empty one
    for none) but is annotated to return any geometry, a path or a point cloud too."""
    import trimesh

    return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))
