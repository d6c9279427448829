"""Writes the example cells and part families shipped under robots/cells/.

Run ``python -m robots.examples.cells`` to regenerate them; a test checks the shipped files
are what this module writes, so they never drift from it. Two kinds of work:

- plates: a UR5 drills fixtured aluminium plates with a 5 mm and an 8 mm drill; layouts are
  grids, staggered grids and bolt circles, with tack holes that must be drilled first;
- molds: a Panda drapes the regions of a layup mold (a heightfield solid) with a roller on
  curved regions and a flat pad on flat ones; regions carry curvature and height.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml

from robots import EXAMPLE_CELLS
from robots.geometry import look_at_rpy

PLATE_TOP = 0.75 + 0.05  # table top plus fixture riser, metres
MOLD_BASE = 0.75 + 0.02  # table top plus mold carrier
MOLD_X = 0.45  # mold centre in front of the Panda
PANDA_BASE = 0.9  # the Panda stands on a 15 cm pedestal: reaching down is its weak side


# ------------------------------------------------------------------------------ plates


@dataclass(frozen=True)
class PlateSpec:
    id: str
    size: tuple[float, float]
    layout: str  # grid | staggered | circles
    rows: int
    cols: int
    circles: int = 0


PLATES = [
    PlateSpec("plate-a", (0.40, 0.30), "circles", 4, 4, circles=1),
    PlateSpec("plate-b", (0.34, 0.26), "grid", 3, 4),
    PlateSpec("plate-c", (0.42, 0.30), "staggered", 4, 5),
    PlateSpec("plate-d", (0.44, 0.32), "grid", 5, 6),
    PlateSpec("plate-e", (0.46, 0.34), "circles", 3, 4, circles=2),
    PlateSpec("plate-f", (0.46, 0.34), "grid", 7, 8),
    PlateSpec("plate-g", (0.44, 0.34), "staggered", 6, 9),
    PlateSpec("plate-h", (0.30, 0.24), "circles", 2, 3, circles=1),
    PlateSpec("plate-i", (0.46, 0.36), "circles", 6, 6, circles=2),
    PlateSpec("plate-j", (0.38, 0.28), "staggered", 3, 6),
]
PLATE_THICKNESS = 0.01


def plate_part(spec: PlateSpec) -> dict:
    """Holes on the plate's top face (part frame at the plate centre), normals +z."""
    lx, ly = spec.size
    z = PLATE_THICKNESS / 2
    holes: list[dict] = []
    margin = 0.05
    xs = np.linspace(-lx / 2 + margin, lx / 2 - margin, spec.cols)
    ys = np.linspace(-ly / 2 + margin, ly / 2 - margin, spec.rows)
    pitch = xs[1] - xs[0] if spec.cols > 1 else lx
    for r, y in enumerate(ys):
        for c, x in enumerate(xs):
            if spec.layout == "staggered" and r % 2:
                x = x + pitch / 2
                if x > lx / 2 - margin + 1e-9:
                    continue
            holes.append(_hole(f"g{r}{c:02d}", "drill-5", 5.0, (x, y, z)))
    tacks = [
        _hole(f"t{k}", "drill-5", 5.0, (sx * (lx / 2 - 0.02), sy * (ly / 2 - 0.02), z))
        for k, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)])
    ]
    for k in range(spec.circles):
        cx = (k - (spec.circles - 1) / 2) * lx / max(spec.circles, 1) * 0.9
        for a in range(8):
            ang = a * math.pi / 4
            p = (cx + 0.045 * math.cos(ang), 0.045 * math.sin(ang), z)
            holes.append(_hole(f"c{k}{a}", "drill-8", 8.0, p, after=[t["id"] for t in tacks]))
    if spec.circles:  # grid holes must stay clear of the bolt circles
        centres = [
            ((k - (spec.circles - 1) / 2) * lx / max(spec.circles, 1) * 0.9, 0.0)
            for k in range(spec.circles)
        ]
        holes = [
            h
            for h in holes
            if h["id"].startswith("c")
            or min(math.dist(h["position"][:2], c) for c in centres) > 0.075
        ]
    tasks = tacks + holes
    _link_neighbors(tasks, radius=1.6 * _typical_spacing(tasks))
    return {
        "id": spec.id,
        "description": f"{lx * 1e3:.0f}x{ly * 1e3:.0f} mm plate, {spec.layout}, {len(tasks)} holes",
        "geometry": {"type": "box", "size": [lx, ly, PLATE_THICKNESS]},
        "tasks": tasks,
    }


def _hole(hid: str, tool: str, diameter: float, p, after: list[str] | None = None) -> dict:
    task = {
        "id": hid,
        "kind": "drill",
        "tool": tool,
        "position": [round(float(v), 5) for v in p],
        "normal": [0.0, 0.0, 1.0],
        "attributes": {"diameter": diameter, "depth": PLATE_THICKNESS},
    }
    if after:
        task["after"] = after
    return task


def _typical_spacing(tasks: list[dict]) -> float:
    p = np.array([t["position"] for t in tasks])
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p)) * 1e9
    return float(np.median(d.min(axis=1)))


def _link_neighbors(tasks: list[dict], radius: float) -> None:
    p = np.array([t["position"] for t in tasks])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    for i, t in enumerate(tasks):
        t["neighbors"] = [tasks[j]["id"] for j in np.nonzero((d[i] < radius) & (d[i] > 0))[0]]


# ------------------------------------------------------------------------------- molds


@dataclass(frozen=True)
class MoldSpec:
    id: str
    size: tuple[float, float]
    shape: str  # dome | ridge | saddle | wave
    height: float
    rows: int
    cols: int


MOLDS = [
    MoldSpec("mold-a", (0.36, 0.30), "dome", 0.06, 4, 6),
    MoldSpec("mold-b", (0.30, 0.24), "ridge", 0.05, 3, 4),
    MoldSpec("mold-c", (0.36, 0.28), "saddle", 0.04, 4, 5),
    MoldSpec("mold-d", (0.38, 0.30), "wave", 0.03, 5, 6),
    MoldSpec("mold-e", (0.40, 0.32), "dome", 0.08, 7, 8),
    MoldSpec("mold-f", (0.34, 0.26), "ridge", 0.07, 4, 4),
    MoldSpec("mold-g", (0.40, 0.30), "saddle", 0.05, 6, 9),
    MoldSpec("mold-h", (0.32, 0.28), "wave", 0.04, 3, 5),
    MoldSpec("mold-i", (0.38, 0.30), "dome", 0.05, 5, 5),
    MoldSpec("mold-j", (0.40, 0.32), "ridge", 0.04, 6, 6),
]
MOLD_THICKNESS = 0.03  # solid below the lowest point of the surface
FLAT_CURVATURE = 2.0  # 1/m: below it a region is draped with the pad, above with the roller


def mold_surface(spec: MoldSpec) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """z(x, y) of the mold's top surface above its base, in the part frame."""
    lx, ly, h = spec.size[0], spec.size[1], spec.height
    shapes = {
        "dome": lambda x, y: h * np.cos(np.pi * x / lx) * np.cos(np.pi * y / ly),
        "ridge": lambda x, y: h * np.cos(np.pi * y / ly) ** 2,
        "saddle": lambda x, y: h * (0.5 + 2.0 * ((x / lx) ** 2 - (y / ly) ** 2)),
        "wave": lambda x, y: h * (0.5 + 0.5 * np.sin(2 * np.pi * x / lx)),
    }
    f = shapes[spec.shape]
    return lambda x, y: MOLD_THICKNESS + f(x, y)


def mold_mesh(spec: MoldSpec, n: int = 33) -> trimesh.Trimesh:
    """A watertight heightfield solid: the surface on top, flat sides and bottom."""
    lx, ly = spec.size
    z = mold_surface(spec)
    xs, ys = np.linspace(-lx / 2, lx / 2, n), np.linspace(-ly / 2, ly / 2, n)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    top = np.column_stack([gx.ravel(), gy.ravel(), z(gx, gy).ravel()])
    bottom = top.copy()
    bottom[:, 2] = 0.0
    verts = np.vstack([top, bottom])
    idx = np.arange(n * n).reshape(n, n)
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            faces += [[a, b, c], [a, c, d]]
            off = n * n
            faces += [[a + off, c + off, b + off], [a + off, d + off, c + off]]
    rim = [*idx[:, 0], *idx[-1, 1:], *idx[-2::-1, -1], *idx[0, -2:0:-1]]
    for k in range(len(rim)):
        a, b = rim[k], rim[(k + 1) % len(rim)]
        faces += [[a, a + n * n, b], [b, a + n * n, b + n * n]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def mold_part(spec: MoldSpec, mesh_file: str) -> dict:
    lx, ly = spec.size
    z = mold_surface(spec)
    xs = (np.arange(spec.cols) + 0.5) / spec.cols * lx - lx / 2
    ys = (np.arange(spec.rows) + 0.5) / spec.rows * ly - ly / 2
    eps = 1e-4
    tasks: list[dict[str, Any]] = []
    grid: dict[tuple[int, int], str] = {}
    for r, y in enumerate(ys):
        for c, x in enumerate(xs):
            zx = (z(x + eps, y) - z(x - eps, y)) / (2 * eps)
            zy = (z(x, y + eps) - z(x, y - eps)) / (2 * eps)
            zxx = (z(x + eps, y) - 2 * z(x, y) + z(x - eps, y)) / eps**2
            zyy = (z(x, y + eps) - 2 * z(x, y) + z(x, y - eps)) / eps**2
            normal = np.array([-zx, -zy, 1.0]) / math.sqrt(zx * zx + zy * zy + 1)
            curvature = abs(zxx + zyy) / 2  # mean curvature, small-slope approximation
            rid = f"r{r}{c}"
            grid[(r, c)] = rid
            tasks.append(
                {
                    "id": rid,
                    "kind": "drape",
                    "tool": "roller" if curvature > FLAT_CURVATURE else "pad",
                    "position": [round(float(x), 5), round(float(y), 5), round(float(z(x, y)), 5)],
                    "normal": [round(float(v), 5) for v in normal],
                    "attributes": {
                        "curvature": round(float(curvature), 4),
                        "height": round(float(z(x, y)), 5),
                    },
                }
            )
    for t in tasks:
        r, c = int(t["id"][1]), int(t["id"][2:])
        t["neighbors"] = [
            grid[k] for k in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)) if k in grid
        ]
    crest = max(tasks, key=lambda t: t["attributes"]["height"])
    for t in tasks:
        if t["id"] in crest["neighbors"]:
            t["after"] = [crest["id"]]  # the ply is anchored at the crest, then worked outwards
    return {
        "id": spec.id,
        "description": f"{spec.shape} mold {lx * 1e3:.0f}x{ly * 1e3:.0f} mm, {len(tasks)} regions",
        "geometry": {"type": "mesh", "file": mesh_file},
        "tasks": tasks,
    }


# ------------------------------------------------------------------------------- cells


def _sensor(name: str, eye, target) -> dict:
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    return {
        "name": name,
        "type": "depth",
        "pose": {"xyz": eye.tolist(), "rpy": look_at_rpy(eye, target)},
        "fov_deg": [70.0, 55.0],
        "resolution": [96, 72],
        "range": [0.2, 3.0],
        "noise_std": 0.002,
    }


def _box(name: str, size, xyz) -> dict:
    return {
        "name": name,
        "geometry": {"type": "box", "size": list(size)},
        "pose": {"xyz": list(xyz)},
    }


def ur5_cell() -> dict:
    plate_z = PLATE_TOP + PLATE_THICKNESS / 2
    return {
        "name": "ur5-drill-plate",
        "robot": {
            "model": "ur5",
            "base": {"xyz": [0.0, 0.0, 0.75]},
            "flange": "tool0",
            "home": [0.0, -1.9, 1.9, -1.571, -1.571, 0.0],
            "velocity_scaling": 0.5,
            "acceleration_scaling": 0.5,
        },
        "tools": [
            _drill("drill-5", 0.165, 0.0025),
            _drill("drill-8", 0.18, 0.004),
        ],
        "part": {"file": "parts/plates/plate-a.yaml", "pose": {"xyz": [0.5, 0.0, plate_z]}},
        "obstacles": [
            _box("table", (1.4, 1.0, 0.05), (0.3, 0.0, 0.725)),
            _box("riser", (0.40, 0.30, 0.05), (0.5, 0.0, 0.775)),
            _box("clamp-left", (0.06, 0.04, 0.09), (0.5, -0.21, 0.795)),
            _box("clamp-right", (0.06, 0.04, 0.09), (0.5, 0.21, 0.795)),
            _box("stop-back", (0.02, 0.30, 0.03), (0.74, 0.0, PLATE_TOP + 0.015)),
        ],
        "hidden": [
            {
                "name": "cable",
                "geometry": {"type": "cylinder", "radius": 0.012, "length": 0.9},
                "pose": {"xyz": [0.45, 0.0, 1.28], "rpy": [1.5708, 0.0, 0.0]},
            },
            _box("loose-clamp", (0.05, 0.05, 0.06), (0.27, -0.27, 0.78)),
        ],
        "sensors": [
            _sensor("cam-front", [1.3, 0.0, 1.7], [0.5, 0.0, plate_z]),
            _sensor("cam-left", [0.5, -1.1, 1.5], [0.45, 0.0, 0.95]),
            _sensor("cam-right", [0.5, 1.1, 1.5], [0.45, 0.0, 0.95]),
            _sensor("cam-back", [-0.7, 0.0, 1.9], [0.3, 0.0, 0.9]),
            _sensor("cam-top", [0.55, 0.05, 2.1], [0.5, 0.0, plate_z]),
        ],
        "unknown_space": {
            "policy": "conservative",
            "voxel_size": 0.02,
            "bounds": {"min": [-0.4, -0.5, 0.75], "max": [1.0, 0.5, 1.6]},
        },
    }


def _drill(name: str, tcp: float, bit_radius: float) -> dict:
    """A spindle on the flange and a bit ending 2 mm short of the TCP, which touches the part."""
    body = 0.10
    bit = tcp - body - 0.002
    return {
        "name": name,
        "tcp": {"xyz": [0.0, 0.0, tcp]},
        "shapes": [
            {
                "geometry": {"type": "cylinder", "radius": 0.035, "length": body},
                "pose": {"xyz": [0, 0, body / 2]},
            },
            {
                "geometry": {"type": "cylinder", "radius": bit_radius, "length": round(bit, 4)},
                "pose": {"xyz": [0, 0, round(body + bit / 2, 4)]},
            },
        ],
    }


def panda_cell() -> dict:
    return {
        "name": "panda-layup-mold",
        "robot": {
            "model": "panda",
            "base": {"xyz": [0.0, 0.0, PANDA_BASE]},
            "flange": "panda_hand_tcp",
            "home": [0.0, -0.4, 0.0, -2.3, 0.0, 1.9, 0.785],
            "velocity_scaling": 0.5,
            "acceleration_scaling": 0.5,
        },
        "tools": [
            {
                "name": "roller",
                "tcp": {"xyz": [0.0, 0.0, 0.07]},
                "shapes": [
                    {
                        "geometry": {"type": "cylinder", "radius": 0.008, "length": 0.03},
                        "pose": {"xyz": [0, 0, 0.015]},
                    },
                    {
                        "geometry": {"type": "cylinder", "radius": 0.018, "length": 0.05},
                        "pose": {"xyz": [0, 0, 0.05], "rpy": [0.0, 1.5708, 0.0]},
                    },
                ],
            },
            {
                "name": "pad",
                "tcp": {"xyz": [0.0, 0.0, 0.06]},
                "shapes": [
                    {
                        "geometry": {"type": "cylinder", "radius": 0.008, "length": 0.045},
                        "pose": {"xyz": [0, 0, 0.0225]},
                    },
                    {
                        "geometry": {"type": "cylinder", "radius": 0.025, "length": 0.012},
                        "pose": {"xyz": [0, 0, 0.052]},
                    },
                ],
            },
        ],
        "part": {"file": "parts/molds/mold-a.yaml", "pose": {"xyz": [MOLD_X, 0.0, MOLD_BASE]}},
        "obstacles": [
            _box("table", (1.4, 1.0, 0.05), (0.3, 0.0, 0.725)),
            _box("pedestal", (0.24, 0.24, PANDA_BASE - 0.75), (0.0, 0.0, (PANDA_BASE + 0.75) / 2)),
            _box("carrier", (0.46, 0.40, 0.02), (MOLD_X, 0.0, 0.76)),
            _box("rail", (0.04, 0.40, 0.06), (MOLD_X + 0.27, 0.0, 0.80)),
        ],
        "hidden": [
            {
                "name": "vacuum-hose",
                "geometry": {"type": "cylinder", "radius": 0.02, "length": 0.45},
                "pose": {"xyz": [MOLD_X + 0.3, 0.3, 1.35]},
            },
            _box("ply-stack", (0.12, 0.10, 0.05), (0.25, -0.33, 0.775)),
        ],
        # The camera on the hand looks where the fixed ones leave the arm's way unseen, before
        # the robot moves there (service/planning/activeviews.py).
        "sensors": [
            _sensor("cam-over", [MOLD_X + 0.45, -0.6, 1.6], [MOLD_X, 0.0, MOLD_BASE]),
            _sensor("cam-left", [MOLD_X, -1.1, 1.4], [MOLD_X - 0.05, 0.0, 1.0]),
            _sensor("cam-right", [MOLD_X, 1.1, 1.4], [MOLD_X - 0.05, 0.0, 1.0]),
            _sensor("cam-back", [-0.7, 0.0, 1.9], [0.3, 0.0, 0.95]),
            _sensor("cam-top", [MOLD_X + 0.05, 0.05, 2.1], [MOLD_X, 0.0, MOLD_BASE]),
            {
                "name": "cam-wrist",
                "type": "depth",
                "mount": {
                    "link": "panda_hand_tcp",
                    "pose": {"xyz": [0.08, 0.0, -0.06], "rpy": [0.0, -0.2, 0.0]},
                },
                "fov_deg": [80.0, 60.0],
                "resolution": [96, 72],
                "range": [0.1, 1.5],
                "noise_std": 0.002,
            },
        ],
        "unknown_space": {
            "policy": "conservative",
            "voxel_size": 0.02,
            "bounds": {"min": [-0.3, -0.6, 0.75], "max": [1.0, 0.6, 1.5]},
        },
    }


# ------------------------------------------------------------------------------ writing


def write_all(root: Path = EXAMPLE_CELLS) -> list[Path]:
    """Write every example file under ``root``; return the paths written."""
    written = []
    for spec in PLATES:
        written.append(_dump(root / "parts" / "plates" / f"{spec.id}.yaml", plate_part(spec)))
    for mold in MOLDS:
        stl = root / "parts" / "molds" / f"{mold.id}.stl"
        stl.parent.mkdir(parents=True, exist_ok=True)
        mold_mesh(mold).export(stl)
        written.append(stl)
        written.append(_dump(stl.with_suffix(".yaml"), mold_part(mold, stl.name)))
    written.append(_dump(root / "ur5-drill-plate.yaml", ur5_cell()))
    written.append(_dump(root / "panda-layup-mold.yaml", panda_cell()))
    return written


def _dump(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (
        "# Generated by `python -m robots.examples.cells`; edit the generator, not this file.\n"
    )
    path.write_text(
        header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    )
    return path


if __name__ == "__main__":
    for p in write_all():
        print(p.relative_to(EXAMPLE_CELLS.parent.parent))
