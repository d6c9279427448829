"""Randomized cluttered scenes and motion problems inside them, for tests and benchmarks.

Six kinds of scene around a Panda or a UR5 standing at the origin: a shelf with cans on its
boards, a cage of bars, a table with objects on it, a bin with objects in it, a cage barred
on every side but for a window in front (``cage_heavy``) and a shelf of narrow cubbies
(``narrow_shelf``: low boards and dividers). Every layout is drawn from a seed. The ends of
a problem are grasp-like poses in the clutter (in front of a can on a shelf, among objects
on a table, down in the bin, inside the cage) solved by IK, each kept only when the robot
there is collision-free, so every problem has valid ends.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from robots.cell import Cell, Obstacle, PlacedShape, RobotSpec, Tool
from robots.certify import joint_axis
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder, Pose
from robots.kinematics import IKOptions, IKSolver, TaskTarget
from robots.robot import Robot, load_robot

ROBOTS = ("panda", "ur5")
KINDS = ("shelf", "cage", "table", "bin", "cage_heavy", "narrow_shelf")
TOOL = "grip"
DOWN, FORWARD = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
# The UR5 carries a small parallel gripper; the Panda's hand and fingers are its own links.
TOOLS = {
    "panda": Tool(name=TOOL, tcp=Pose()),
    "ur5": Tool(
        name=TOOL,
        tcp=Pose(xyz=(0.0, 0.0, 0.15)),
        shapes=[
            PlacedShape(
                geometry=Box(type="box", size=(0.08, 0.06, 0.1)), pose=Pose(xyz=(0.0, 0.0, 0.05))
            ),
            *(
                PlacedShape(
                    geometry=Box(type="box", size=(0.015, 0.015, 0.05)),
                    pose=Pose(xyz=(0.0, y, 0.125)),
                )
                for y in (-0.03, 0.03)
            ),
        ],
    ),
}


@dataclass(frozen=True)
class Problem:
    """One motion query: a scene and two collision-free configurations in it."""

    robot: str
    kind: str
    layout: int
    cell: Cell
    start: np.ndarray
    goal: np.ndarray


def scene(robot: str, kind: str, seed: int) -> Cell:
    """A cell of ``robot`` and the obstacles of one random layout of ``kind`` (no part)."""
    rng = np.random.default_rng(seed)
    obstacles = [_box("floor", (2.0, 2.0, 0.02), (0.0, 0.0, -0.011))]
    obstacles += _BUILDERS[kind](rng)
    return Cell(
        name=f"{robot}-{kind}-{seed}",
        robot=RobotSpec(model=robot),
        tools=[TOOLS[robot]],
        obstacles=obstacles,
    )


def problems(robot: str, kind: str, seed: int, per_layout: int = 4) -> Iterator[Problem]:
    """Up to ``per_layout`` problems in layout ``seed``: pairs of valid grasp-like ends."""
    cell = scene(robot, kind, seed)
    arm = load_robot(cell)
    world = CollisionWorld.for_cell(arm, cell, TOOL)
    ends = list(_valid_ends(arm, world, kind, np.random.default_rng(seed + 1), per_layout + 1))
    for a, b in itertools.islice(itertools.pairwise(ends), per_layout):
        yield Problem(robot, kind, seed, cell, a, b)


def _valid_ends(
    arm: Robot, world: CollisionWorld, kind: str, rng: np.random.Generator, count: int
) -> Iterator[np.ndarray]:
    solver = IKSolver(arm, TOOL, IKOptions(seeds=8, max_solutions=2))
    found = 0
    for _ in range(12 * count):
        position, axis = _TARGETS[kind](world, rng)
        for q in solver.solve(TaskTarget(position, axis), seed=int(rng.integers(1 << 30))):
            q = _within_half_turn(arm, q)
            if world.is_valid(q):
                yield q
                found += 1
                break
        if found == count:
            return


def _within_half_turn(arm: Robot, q: np.ndarray) -> np.ndarray:
    """The same pose with each revolute joint turned by whole turns into [-π, π) where its
    limits allow. IK lands anywhere in a ±2π range, and ends a turn apart can be
    unreachable from each other: a UR5 shoulder going from -1.3 to 3.8 rad must point the
    arm straight down (π/2) on the way, into the floor."""
    model = arm.model
    revolute = np.zeros(arm.nq, dtype=bool)
    for j in range(1, model.njoints):
        revolute[model.joints[j].idx_q] = joint_axis(model, j)[1]
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    keep = revolute & (wrapped >= arm.lower) & (wrapped <= arm.upper)
    return np.where(keep, wrapped, q)


def _at(xyz) -> Pose:
    x, y, z = map(float, xyz)
    return Pose(xyz=(x, y, z))


def _box(name: str, size, xyz) -> Obstacle:
    return Obstacle(name=name, geometry=Box(type="box", size=tuple(size)), pose=_at(xyz))


def _can(name: str, radius: float, height: float, xyz) -> Obstacle:
    return Obstacle(
        name=name,
        geometry=Cylinder(type="cylinder", radius=radius, length=height),
        pose=_at(xyz),
    )


def _env(world: CollisionWorld, prefix: str) -> list:
    return [b for b in world.env_bodies if b.name.startswith(prefix)]


# --------------------------------------------------------------------------------- shelf


def _shelf(rng: np.random.Generator) -> list[Obstacle]:
    front, cy = rng.uniform(0.45, 0.6), rng.uniform(-0.2, 0.2)
    depth, width, t = 0.3, 0.8, 0.02
    z0, gap = rng.uniform(0.05, 0.2), rng.uniform(0.28, 0.36)
    levels = [z0 + k * gap for k in range(3)]
    top = levels[-1] + gap
    cx = front + depth / 2
    out = [_box(f"board{k}", (depth, width, t), (cx, cy, z)) for k, z in enumerate([*levels, top])]
    out += [_box(f"side{s}", (depth, t, top), (cx, cy + s * width / 2, top / 2)) for s in (-1, 1)]
    out.append(_box("back", (t, width, top), (front + depth, cy, top / 2)))
    for k, z in enumerate(levels):
        ys = _spread(rng, cy - width / 2 + 0.08, cy + width / 2 - 0.08, 3, 0.16)
        for i, y in enumerate(ys):
            r, h = rng.uniform(0.025, 0.04), rng.uniform(0.08, 0.18)
            x = rng.uniform(front + 0.12, front + depth - 0.06)
            out.append(_can(f"can{k}.{i}", r, h, (x, y, z + t / 2 + h / 2)))
    return out


def _narrow_shelf(rng: np.random.Generator) -> list[Obstacle]:
    """A shelf of cubbies 22-28 cm wide and 22-26 cm high, a can in most of them: each end
    is in a box open only at its front, with little room to turn the wrist."""
    front, cy = rng.uniform(0.45, 0.6), rng.uniform(-0.2, 0.2)
    depth, t = 0.3, 0.02
    cubby, gap = rng.uniform(0.22, 0.28), rng.uniform(0.22, 0.26)
    columns = int(rng.integers(3, 5))
    width = columns * cubby
    z0 = rng.uniform(0.05, 0.2)
    levels = [z0 + k * gap for k in range(4)]
    top = levels[-1] + gap
    cx = front + depth / 2
    out = [_box(f"board{k}", (depth, width, t), (cx, cy, z)) for k, z in enumerate([*levels, top])]
    for c in range(columns + 1):  # the sides and the dividers between the cubbies
        y = cy - width / 2 + c * cubby
        out.append(_box(f"divider{c}", (depth, t, top - z0), (cx, y, (top + z0) / 2)))
    out.append(_box("back", (t, width, top), (front + depth, cy, top / 2)))
    for k, z in enumerate(levels):
        for c in range(columns):
            if rng.random() < 0.25:
                continue
            r, h = rng.uniform(0.025, 0.04), rng.uniform(0.08, min(0.18, gap - 0.05))
            x = rng.uniform(front + 0.12, front + depth - 0.06)
            y = cy - width / 2 + (c + 0.5) * cubby + rng.uniform(-0.3, 0.3) * (cubby / 2 - r)
            out.append(_can(f"can{k}.{c}", r, h, (x, y, z + t / 2 + h / 2)))
    return out


def _shelf_target(world: CollisionWorld, rng: np.random.Generator):
    """In front of a can, at its height, pointing into the shelf."""
    can = _env(world, "can")[rng.integers(len(_env(world, "can")))]
    x, y, z = can.placement[:3, 3]
    radius = can.half[0]
    return np.array([x - radius - rng.uniform(0.06, 0.1), y, z + rng.uniform(-0.02, 0.03)]), FORWARD


# ---------------------------------------------------------------------------------- cage


def _cage(rng: np.random.Generator) -> list[Obstacle]:
    centre, half = _cage_frame(rng)
    out = _cage_edges(centre, half)
    for k in range(int(rng.integers(2, 5))):  # extra bars across random faces but the front
        axis, face = int(rng.integers(1, 3)), int(rng.choice([-1, 1]))
        along = [a for a in range(3) if a != axis][int(rng.integers(2))]
        out.append(_cage_bar(f"bar{k}", centre, half, axis, face, along, rng.uniform(-0.6, 0.6)))
    return out


def _cage_heavy(rng: np.random.Generator) -> list[Obstacle]:
    """A cage barred on its back, sides, top and bottom every 8-12 cm both ways, and on its
    front but for a window about a third of the face wide: every way in is through the
    window, and ends inside and outside it are joined only through it."""
    centre, half = _cage_frame(rng)
    out = _cage_edges(centre, half)
    k = 0
    for axis in range(3):
        for face in (-1, 1):
            if (axis, face) == (0, -1):
                continue  # the front: below
            for along in (a for a in range(3) if a != axis):
                rest = next(a for a in range(3) if a not in (axis, along))
                count = int(2 * half[rest] / rng.uniform(0.08, 0.12))
                for u in np.linspace(-1, 1, count + 1)[1:-1]:
                    out.append(_cage_bar(f"bar{k}", centre, half, axis, face, along, u))
                    k += 1
    # The front: vertical bars but where the window is, and one across below and above it.
    window = rng.uniform(-0.3, 0.3) * half[1], rng.uniform(0.45, 0.6) * half[1]
    for u in np.linspace(-1, 1, int(2 * half[1] / 0.1) + 1)[1:-1]:
        if abs(u * half[1] - window[0]) > window[1]:
            out.append(_cage_bar(f"bar{k}", centre, half, 0, -1, 2, u))
            k += 1
    for u in (-0.6, 0.6):
        out.append(_cage_bar(f"bar{k}", centre, half, 0, -1, 1, u))
        k += 1
    return out


def _cage_frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A cage's centre and half-extents."""
    cx, cy = rng.uniform(0.45, 0.6), rng.uniform(-0.25, 0.25)
    half = np.array([rng.uniform(0.15, 0.2), rng.uniform(0.15, 0.22), rng.uniform(0.16, 0.22)])
    cz = rng.uniform(0.05, 0.25) + half[2]
    return np.array([cx, cy, cz]), half


def _cage_edges(centre: np.ndarray, half: np.ndarray, t: float = 0.02) -> list[Obstacle]:
    """The twelve edges of the cage's box."""
    out = []
    for axis in range(3):
        for k, (s, u) in enumerate(itertools.product((-1, 1), repeat=2)):
            size = np.full(3, t)
            size[axis] = 2 * half[axis] + t
            offset = np.zeros(3)
            others = [a for a in range(3) if a != axis]
            offset[others[0]], offset[others[1]] = s * half[others[0]], u * half[others[1]]
            out.append(_box(f"edge{axis}.{k}", size, centre + offset))
    return out


def _cage_bar(
    name: str, centre, half, axis: int, face: int, along: int, u: float, t: float = 0.02
) -> Obstacle:
    """A bar in the face normal to ``axis`` on side ``face``, running ``along`` an axis, at
    ``u`` (-1..1) of the face's half-extent across it."""
    size = np.full(3, t)
    size[along] = 2 * half[along]
    offset = np.zeros(3)
    offset[axis] = face * half[axis]
    rest = next(a for a in range(3) if a not in (axis, along))
    offset[rest] = u * half[rest]
    return _box(name, size, centre + offset)


def _cage_target(world: CollisionWorld, rng: np.random.Generator):
    """Inside the cage (half the time) or just outside it, pointing in or down."""
    edges = np.array([b.placement[:3, 3] for b in _env(world, "edge")])
    lo, hi = edges.min(axis=0), edges.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    inside = rng.random() < 0.5
    offset = rng.uniform(-0.35, 0.35, 3) * half
    if not inside:
        offset[0] = -half[0] - rng.uniform(0.08, 0.2)
    return centre + offset, DOWN if rng.random() < 0.5 else FORWARD


def _cage_heavy_target(world: CollisionWorld, rng: np.random.Generator):
    """Inside the cage (half the time) or outside it, in front of it, beside it or above
    it, pointing in or down: an end inside and one outside are joined only through the
    window."""
    edges = np.array([b.placement[:3, 3] for b in _env(world, "edge")])
    lo, hi = edges.min(axis=0), edges.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    offset = rng.uniform(-0.35, 0.35, 3) * half
    if rng.random() >= 0.5:
        axis, side = [(0, -1), (1, -1), (1, 1), (2, 1)][int(rng.integers(4))]
        offset[axis] = side * (half[axis] + rng.uniform(0.08, 0.2))
    return centre + offset, DOWN if rng.random() < 0.5 else FORWARD


# --------------------------------------------------------------------------------- table


def _table(rng: np.random.Generator) -> list[Obstacle]:
    height, near = rng.uniform(0.0, 0.25), rng.uniform(0.25, 0.35)
    size = (0.6, 1.2, 0.04)
    cy = rng.uniform(-0.2, 0.2)
    out = [_box("table", size, (near + size[0] / 2, cy, height - 0.02))]
    for i in range(int(rng.integers(8, 21))):
        x, y = rng.uniform(near + 0.05, near + 0.55), rng.uniform(cy - 0.55, cy + 0.55)
        if rng.random() < 0.5:
            s = rng.uniform(0.04, 0.1, 3)
            out.append(_box(f"obj{i}", s, (x, y, height + s[2] / 2)))
        else:
            r, h = rng.uniform(0.02, 0.05), rng.uniform(0.06, 0.25)
            out.append(_can(f"obj{i}", r, h, (x, y, height + h / 2)))
    return out


def _table_target(world: CollisionWorld, rng: np.random.Generator):
    """Among the objects: down between them, or beside one from the front."""
    table = _env(world, "table")[0]
    centre, half = table.placement[:3, 3], table.half
    top = centre[2] + half[2]
    xy = centre[:2] + rng.uniform(-0.9, 0.9, 2) * half[:2]
    return np.array([*xy, top + rng.uniform(0.04, 0.15)]), DOWN if rng.random() < 0.7 else FORWARD


# ----------------------------------------------------------------------------------- bin


def _bin(rng: np.random.Generator) -> list[Obstacle]:
    cx, cy = rng.uniform(0.4, 0.6), rng.uniform(-0.35, 0.35)
    lx, ly, wall, t = rng.uniform(0.3, 0.4), rng.uniform(0.35, 0.5), rng.uniform(0.15, 0.25), 0.02
    floor = rng.uniform(0.0, 0.2)
    out = [_box("stand", (lx, ly, floor + 0.001), (cx, cy, floor / 2 - 0.0005))]
    out.append(_box("bin_floor", (lx + t, ly + t, t), (cx, cy, floor + t / 2)))
    for s in (-1, 1):
        out.append(_box(f"bin_x{s}", (t, ly + t, wall), (cx + s * lx / 2, cy, floor + wall / 2)))
        out.append(_box(f"bin_y{s}", (lx + t, t, wall), (cx, cy + s * ly / 2, floor + wall / 2)))
    for i in range(int(rng.integers(3, 7))):
        size = rng.uniform(0.04, 0.09, 3)
        x = cx + rng.uniform(-0.4, 0.4) * lx
        y = cy + rng.uniform(-0.4, 0.4) * ly
        out.append(_box(f"item{i}", size, (x, y, floor + t + size[2] / 2)))
    return out


def _bin_target(world: CollisionWorld, rng: np.random.Generator):
    """Down into the bin, between its items."""
    floor = _env(world, "bin_floor")[0]
    centre, half = floor.placement[:3, 3], floor.half
    xy = centre[:2] + rng.uniform(-0.7, 0.7, 2) * half[:2]
    return np.array([*xy, centre[2] + rng.uniform(0.08, 0.2)]), DOWN


def _spread(rng: np.random.Generator, lo: float, hi: float, n: int, gap: float) -> list[float]:
    """Up to ``n`` values in [lo, hi] at least ``gap`` apart (rejection sampling)."""
    out: list[float] = []
    for _ in range(20 * n):
        v = rng.uniform(lo, hi)
        if all(abs(v - w) >= gap for w in out):
            out.append(v)
        if len(out) == n:
            break
    return out


_BUILDERS = {
    "shelf": _shelf,
    "cage": _cage,
    "table": _table,
    "bin": _bin,
    "cage_heavy": _cage_heavy,
    "narrow_shelf": _narrow_shelf,
}
_TARGETS = {
    "shelf": _shelf_target,
    "cage": _cage_target,
    "table": _table_target,
    "bin": _bin_target,
    "cage_heavy": _cage_heavy_target,
    "narrow_shelf": _shelf_target,
}
