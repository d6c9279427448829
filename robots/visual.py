"""The robot as it looks: the URDF's visual meshes per link, decimated for a viewer.

The planner works with collision geometry; a person checking a plan wants to recognise the
arm, so pictures use the visual meshes (COLLADA for the example-robot-data arms, with their
material colours). Each mesh is baked into the coordinates of the robot frame it hangs on,
by name, so the cell's robot (locked joints folded in, base placed) poses it with
``frame_placements``. Meshes are decimated towards a face budget per link with trimesh's
quadric decimation (fast-simplification): the eye does not need 30,000 faces per link. The
budget is a target: the decimation stops short of it where a collapse would fold the
surface (the UR5's upper arm keeps 8,000 of its 29,000 faces for a target of 4,000).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import trimesh

from robots.cell import Cell
from robots.geometry import concatenate
from robots.robot import Robot, model_files

FACES_PER_LINK = 4000  # triangles per link after decimation, shared among its colours
MIN_FACES = 64  # no colour group is decimated below this (small parts keep their shape)
DEFAULT_COLOR = (0.7, 0.7, 0.72, 1.0)  # a mesh without a material


@dataclass(frozen=True)
class VisualMesh:
    """One colour of one link: vertices in the frame ``frame``'s coordinates."""

    frame: str
    vertices: np.ndarray  # (n, 3) float
    faces: np.ndarray  # (m, 3) int
    color: tuple[float, float, float, float]  # RGBA in [0, 1]


def robot_visuals(
    cell: Cell, robot: Robot, faces_per_link: int = FACES_PER_LINK
) -> list[VisualMesh]:
    """The robot's visual meshes, grouped by link and colour, decimated towards the budget;
    only links the cell's model keeps (a locked joint's link stays, folded in)."""
    base_dir = Path(cell.source).parent if cell.source else Path.cwd()
    urdf, _, package_dirs = model_files(cell.robot, base_dir)
    meshes = _visuals(str(urdf), tuple(package_dirs), faces_per_link)
    return [m for m in meshes if robot.model.existFrame(m.frame)]


@functools.lru_cache(maxsize=8)
def _visuals(
    urdf: str, package_dirs: tuple[str, ...], faces_per_link: int
) -> tuple[VisualMesh, ...]:
    """Read and decimate once per URDF (seconds for the example arms' COLLADA meshes)."""
    full, visual = pin.buildModelsFromUrdf(
        urdf, package_dirs=list(package_dirs), geometry_types=pin.GeometryType.VISUAL
    )[:2]
    by_frame: dict[str, list[tuple[trimesh.Trimesh, tuple]]] = {}
    for g in visual.geometryObjects:
        frame = full.frames[g.parentFrame]
        offset = (frame.placement.inverse() * g.placement).homogeneous
        for mesh, color in _colored_meshes(g):
            mesh.apply_transform(offset)
            by_frame.setdefault(frame.name, []).append((mesh, color))
    out = []
    for frame, parts in by_frame.items():
        out += _merge_and_decimate(frame, parts, faces_per_link)
    return tuple(out)


def frame_placements(robot: Robot, frames: list[str], qs: np.ndarray) -> np.ndarray:
    """World placements (T, F, 4, 4) of the named frames at each configuration."""
    ids = [robot.model.getFrameId(f) for f in frames]
    data = robot.model.createData()
    out = np.empty((len(qs), len(ids), 4, 4))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(robot.model, data, q)
        for i, fid in enumerate(ids):
            out[k, i] = data.oMf[fid].homogeneous
    return out


def _colored_meshes(g: pin.GeometryObject) -> list[tuple[trimesh.Trimesh, tuple]]:
    """The geometry object's meshes with their colours, in the object's frame."""
    scale = np.asarray(g.meshScale)
    if not g.meshPath:
        return []  # primitives in a visual model: the example arms have none
    loaded = trimesh.load(g.meshPath)
    pieces: list[tuple[trimesh.Trimesh, tuple]] = []  # none from a file of points or lines
    if isinstance(loaded, trimesh.Trimesh):
        pieces.append((loaded, _color(loaded)))
    elif isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            transform, name = loaded.graph[node]
            mesh = loaded.geometry[name]
            if isinstance(mesh, trimesh.Trimesh) and len(mesh.faces):
                pieces.append((mesh.copy().apply_transform(transform), _color(mesh)))
    out = []
    for mesh, color in pieces:
        plain = trimesh.Trimesh(mesh.vertices * scale, mesh.faces, process=False)
        out.append((plain, color))
    return out


def _color(mesh: trimesh.Trimesh) -> tuple[float, float, float, float]:
    visual = mesh.visual
    material = getattr(visual, "material", None)
    if material is not None and getattr(material, "main_color", None) is not None:
        rgba = np.asarray(material.main_color, dtype=float)
    elif isinstance(visual, trimesh.visual.ColorVisuals) and visual.kind in ("face", "vertex"):
        rgba = np.asarray(visual.main_color, dtype=float)
    else:
        return DEFAULT_COLOR
    r, g, b, a = (round(float(c) / 255, 3) for c in rgba[:4])
    return r, g, b, a


def _merge_and_decimate(
    frame: str, parts: list[tuple[trimesh.Trimesh, tuple]], budget: int
) -> list[VisualMesh]:
    """One mesh per colour, each decimated to its share of the link's face budget."""
    groups: dict[tuple, list[trimesh.Trimesh]] = {}
    for mesh, color in parts:
        groups.setdefault(color, []).append(mesh)
    merged = {c: concatenate(ms) for c, ms in groups.items()}
    total = sum(len(m.faces) for m in merged.values())
    out = []
    for color, mesh in merged.items():
        mesh.merge_vertices()
        target = max(MIN_FACES, round(budget * len(mesh.faces) / total))
        if len(mesh.faces) > target:
            mesh = mesh.simplify_quadric_decimation(face_count=target)
        vertices, faces = np.array(mesh.vertices), np.array(mesh.faces)
        vertices.setflags(write=False)  # shared by every caller through the cache
        faces.setflags(write=False)
        out.append(VisualMesh(frame, vertices, faces, color))
    return out
