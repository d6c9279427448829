"""Poses and primitive/mesh shapes as they appear in cell files, and their rigid transforms.

Conventions: metres and radians; a pose is a translation ``xyz`` and URDF-style fixed-axis
roll-pitch-yaw ``rpy`` (R = Rz(yaw) · Ry(pitch) · Rx(roll)). Boxes and cylinders are centred
on their frame; a cylinder's axis is its frame's z axis.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pinocchio as pin
import trimesh
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo, field_validator


def _numbers(n: int):
    """A validator for a list of exactly ``n`` finite numbers, with a message a person reads."""

    def check(value: object) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise ValueError(f"expected {n} numbers, got {type(value).__name__}")
        if len(value) != n:
            raise ValueError(f"expected {n} numbers, got {len(value)}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"expected {n} numbers, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"expected finite numbers, got {v!r}")
            out.append(float(v))
        return tuple(out)

    return BeforeValidator(check)


Vec2 = Annotated[tuple[float, float], _numbers(2)]
Vec3 = Annotated[tuple[float, float, float], _numbers(3)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class Strict(BaseModel):
    """Base of every cell-file model: unknown keys are errors, not silently ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(Strict):
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def se3(self) -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz))

    def matrix(self) -> np.ndarray:
        return self.se3().homogeneous


class Box(Strict):
    type: Literal["box"]
    size: Annotated[tuple[float, float, float], _numbers(3)]

    @field_validator("size")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(v) <= 0:
            raise ValueError(f"box sides must be positive, got {list(v)}")
        return v

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.box(extents=self.size)


class Cylinder(Strict):
    type: Literal["cylinder"]
    radius: Positive
    length: Positive

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.cylinder(radius=self.radius, height=self.length, sections=32)


class Sphere(Strict):
    type: Literal["sphere"]
    radius: Positive

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.icosphere(subdivisions=3, radius=self.radius)


class Mesh(Strict):
    """A triangle mesh file (STL, OBJ, PLY), relative paths resolved against the cell file."""

    type: Literal["mesh"]
    file: str
    scale: Vec3 = (1.0, 1.0, 1.0)

    @field_validator("file")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo) -> str:
        base = (info.context or {}).get("base_dir")
        path = Path(v) if base is None else Path(base) / v
        if not path.is_file():
            raise ValueError(f"mesh file not found: {path}")
        return str(path.resolve())

    def mesh(self) -> trimesh.Trimesh:
        tm = trimesh.load(self.file, force="mesh")
        tm.apply_scale(self.scale)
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
    return [round(float(v), 5) for v in pin.rpy.matrixToRpy(np.column_stack([x, y, z]))]
