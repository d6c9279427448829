"""Writes the collision spheres shipped under robots/spheres/: for each robot link's collision
mesh of the shipped robots (example-robot-data's Panda and UR5), a few spheres whose union
contains the whole solid mesh.

Run ``python -m robots.examples.spheres`` to regenerate them. The compiled checker
(robots/native/statecheck.cpp) uses them as a conservative prefilter: a body whose spheres
are all clear of an obstacle is clear of it, so coal is not called; anything else goes to
coal as before. Containment is what makes that safe, and it holds by construction:

* the mesh's bounding box is cut into cubic cells of ``PITCH``; a cell can meet the solid
  only if its centre is inside the mesh or within half a cell diagonal of its surface, so
  those cells (a superset of the ones meeting the solid) are kept;
* the kept cells are grouped (k-means on their centres) and each group's sphere is the
  smallest found that holds all eight corners of every cell of the group (a sphere is
  convex: it then holds the cells, hence every point of the solid in them);
* the sphere count grows until the spheres overshoot the mesh by at most ``OVERSHOOT`` at
  the 95th percentile of points on them, so that the prefilter settles most near misses.

Each body is keyed by a fingerprint of its mesh, so a robot whose URDF names the same mesh
files finds them, and a changed mesh finds none (its body falls back to coal alone).
tests/test_spheres.py checks containment again on points the generator did not use.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import fcl
import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

from robots import EXAMPLE_CELLS
from robots.bodies import bvh, robot_bodies
from robots.cell import load_cell
from robots.robot import load_robot
from robots.spheres import SPHERES_DIR, fingerprint
from robots.statecheck import inside_mesh

PITCH = 0.004  # m: the cells the solid is cut into
# m: a sphere reaches at most about this far beyond the mesh (its radius is its centre's
# depth in the mesh plus this); more than a cell's diagonal, so that the outermost cells fit.
REACH = 0.015
CANDIDATES = 24  # spheres weighed for each one kept
ROBOTS = {"panda": "panda-layup-mold.yaml", "ur5": "ur5-drill-plate.yaml"}
_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def solid_cells(mesh: trimesh.Trimesh, pitch: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells of ``pitch`` that may meet the solid mesh (a superset): their centres
    (N, 3), whether each centre is inside, and each inside centre's depth (distance to the
    nearest cell centre not inside, less half a cell; 0 for the others)."""
    lo, hi = mesh.bounds
    axes = [np.arange(a - pitch, b + pitch, pitch) + pitch / 2 for a, b in zip(lo, hi, strict=True)]
    shape = [len(a) for a in axes]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = inside_mesh(mesh, centres)
    reach = pitch * np.sqrt(3) / 2 * (1 + 1e-6)
    near = np.zeros(len(centres), dtype=bool)
    # Only centres within the reach of a triangle's box can be that near its surface.
    tri = mesh.triangles
    tlo, thi = tri.min(axis=1) - reach, tri.max(axis=1) + reach
    index = np.floor((centres - (lo - pitch)) / pitch).astype(int)
    grid = np.zeros(shape, dtype=bool)
    for a, b in zip(tlo, thi, strict=True):
        i0 = np.maximum(np.floor((a - (lo - pitch)) / pitch).astype(int), 0)
        i1 = np.floor((b - (lo - pitch)) / pitch).astype(int) + 1
        grid[i0[0] : i1[0], i0[1] : i1[1], i0[2] : i1[2]] = True
    candidates = grid[tuple(index.T)] & ~inside
    if candidates.any():
        near[np.flatnonzero(candidates)] = surface_distance(mesh, centres[candidates]) <= reach
    depth = ndimage.distance_transform_edt(inside.reshape(shape)).ravel() * pitch - pitch / 2
    keep = inside | near
    return centres[keep], inside[keep], np.where(inside, np.maximum(depth, 0.0), 0.0)[keep]


def surface_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Distance from points outside ``mesh`` to its surface (python-fcl, point by point)."""
    surface = fcl.CollisionObject(bvh(mesh), fcl.Transform())
    point = fcl.CollisionObject(fcl.Sphere(1e-12), fcl.Transform())
    request, out = fcl.DistanceRequest(), np.empty(len(points))
    for i, p in enumerate(points):
        point.setTranslation(p)
        out[i] = fcl.distance(point, surface, request, fcl.DistanceResult())
    return out


def cover(cells: np.ndarray, inside: np.ndarray, depth: np.ndarray, pitch: float) -> np.ndarray:
    """Spheres (S, 4) whose union holds every cell of centre ``cells`` whole (all eight
    corners in one sphere), greedily: the uncovered cell farthest from the spheres so far
    is covered next, by the sphere about an inside centre (radius its depth + ``REACH``)
    that covers the most uncovered cells; a cell no such sphere covers gets its own."""
    half = pitch * np.sqrt(3) / 2
    tree = cKDTree(cells)
    covered = np.zeros(len(cells), dtype=bool)
    centres = np.flatnonzero(inside)
    rng = np.random.default_rng(0)
    spheres: list[np.ndarray] = []
    held: list[np.ndarray] = []  # the cells each sphere was made to hold
    gap = np.full(len(cells), np.inf)  # distance from each cell to the nearest kept centre
    while not covered.all():
        u = np.flatnonzero(~covered)[np.argmax(gap[~covered])]
        reach = np.linalg.norm(cells[centres] - cells[u], axis=1) + half
        able = centres[reach <= depth[centres] + REACH]
        if len(able) > CANDIDATES:
            able = rng.choice(able, CANDIDATES, replace=False)
        best, best_cells = None, np.array([u])
        for c in able:
            hold = np.array(tree.query_ball_point(cells[c], depth[c] + REACH - half))
            hold = hold[~covered[hold]]
            if best is None or len(hold) > len(best_cells):
                best, best_cells = c, hold
        centre = cells[u] if best is None else cells[best]
        corners = (cells[best_cells][:, None] + _SIGNS * pitch / 2).reshape(-1, 3)
        radius = np.linalg.norm(corners - centre, axis=1).max() * (1 + 1e-9) + 1e-8
        spheres.append(np.array([*centre, radius]))
        covered[best_cells] = True
        gap = np.minimum(gap, np.linalg.norm(cells - centre, axis=1))
        held.append(best_cells)
    return prune(np.array(spheres), held, cells, pitch)


def prune(spheres: np.ndarray, held: list[np.ndarray], cells: np.ndarray, pitch: float):
    """``spheres`` less those, smallest first, whose cells (``held``) the others hold whole."""
    keep = np.ones(len(spheres), dtype=bool)
    for i in np.argsort(spheres[:, 3]):
        keep[i] = False
        corners = (cells[held[i]][:, None] + _SIGNS * pitch / 2).reshape(len(held[i]), 8, 1, 3)
        others = spheres[keep]
        inside = np.linalg.norm(corners - others[:, :3], axis=3) <= others[:, 3]
        if not inside.all(axis=1).any(axis=1).all():
            keep[i] = True
    return spheres[keep]


def overshoot(mesh: trimesh.Trimesh, spheres: np.ndarray, per_sphere: int = 200) -> float:
    """95th percentile of the distance from points on the union's boundary to the mesh."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(per_sphere, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = (spheres[:, None, :3] + spheres[:, None, 3:] * directions).reshape(-1, 3)
    depth = np.linalg.norm(points[:, None] - spheres[None, :, :3], axis=2) - spheres[None, :, 3]
    points = points[depth.min(axis=1) >= -1e-9]  # on the union's boundary, not inside another
    outside = points[~inside_mesh(mesh, points)]
    distance = np.zeros(len(points))
    distance[: len(outside)] = surface_distance(mesh, outside)
    return float(np.percentile(distance, 95))


def body_spheres(mesh: trimesh.Trimesh) -> tuple[np.ndarray, float]:
    """A body's spheres and how far they overshoot it (95th percentile)."""
    spheres = cover(*solid_cells(mesh, PITCH), PITCH)
    return spheres, overshoot(mesh, spheres)


def robot_file(model: str, cell_file: str) -> dict:
    """The sphere file of the robot of shipped cell ``cell_file``."""
    robot = load_robot(load_cell(EXAMPLE_CELLS / cell_file))
    bodies = []
    for body in robot_bodies(robot):
        if not isinstance(body.geometry, fcl.BVHModel | fcl.Box):
            continue  # a round primitive's mesh lies inside it (robots.statecheck)
        spheres, over = body_spheres(body.mesh)
        inside = inside_mesh(body.mesh, spheres[:, :3])
        over_mm = over * 1e3
        print(
            f"{model} {body.name}: {len(spheres)} spheres, overshoot p95 {over_mm:.1f} mm",
            flush=True,
        )
        bodies.append(
            {
                "name": body.name,
                "fingerprint": fingerprint(body.mesh),
                "overshoot_p95": round(over, 6),
                # x, y, z, r in the mesh's frame; whether the centre is inside the mesh
                "spheres": [[round(float(v), 9) for v in s] for s in spheres],
                "centre_inside": [bool(v) for v in inside],
            }
        )
    return {
        "robot": model,
        "generator": "python -m robots.examples.spheres",
        "pitch": PITCH,
        "bodies": bodies,
    }


def dump(data: dict) -> str:
    """``data`` as JSON with each sphere (and each list of flags) on one line."""
    text = json.dumps(data, indent=1)
    return re.sub(
        r"\[\s+([-0-9.eEtrufals,\s]+?)\s+\]", lambda m: f"[{' '.join(m[1].split())}]", text
    )


def main() -> None:
    SPHERES_DIR.mkdir(exist_ok=True)
    for model, cell_file in ROBOTS.items():
        path = Path(SPHERES_DIR / f"{model}.json")
        path.write_text(dump(robot_file(model, cell_file)) + "\n")
        print("wrote", path)


if __name__ == "__main__":
    main()
