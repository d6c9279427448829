"""Per-task scalar quantities that features compare: numeric attributes and built-in geometry.

A quantity is one number per task, scaled to [0, 1] on its part, NaN where a task lacks it.
Numeric attributes are min-max scaled over the tasks that carry them; a part that lacks an
attribute altogether gives all NaN, so every feature over it is off (zero) on that part.
Built-in geometric quantities are named with a leading ``@`` so that they never collide
with a part's attribute names.

Rows and columns (`grid_labels`) let features see whether two tasks lie in the same row of
a hole or region grid, which rule-made orders (rows, serpentines) depend on.
"""

from __future__ import annotations

import numpy as np

from sequencing.tasks import TaskSet

GEOMETRIC: dict[str, str] = {
    "@x": "part-frame x of the task, min-max scaled on the part",
    "@y": "part-frame y of the task, min-max scaled on the part",
    "@z": "part-frame z of the task, min-max scaled on the part",
    "@centre": "distance in the x-y plane from the centre of the x-y bounding box of the "
    "part's tasks, divided by the largest such distance (0 at the centre, 1 for the "
    "farthest task)",
    "@boundary": "distance to the nearest side of the x-y bounding box of the part's tasks, "
    "divided by the largest such distance (0 on the boundary, 1 deepest inside)",
    "@corner": "1 minus the distance to the nearest corner of the x-y bounding box of the "
    "part's tasks divided by the largest such distance (1 at a corner)",
    "@degree": "number of edge neighbours, divided by the part's largest (corners and edges "
    "of a region mesh have few)",
    "@outline": "the widest angle in the x-y plane around the task with none of its 8 "
    "nearest tasks in it (PCL's boundary angle criterion), divided by 360°: 0.125 "
    "inside a square grid, 0.5 on the outline, 0.75 at a convex corner of it, whatever the "
    "outline's shape",
    "@extreme": "1 for the task nearest each corner of the x-y bounding box of the part's "
    "tasks (the extremes a sheet is tacked at), else 0",
    "@row": "the task's row (`grid_labels` along part-frame y: rows of a hole or region grid, "
    "counted up from the lowest y), divided by the part's highest row; named in --features, "
    "not offered to the feature choice (`candidates`)",
    "@column": "the task's column, as @row along part-frame x",
}
GRID_QUANTITIES = {"@row": 1, "@column": 0}  # the axis whose coordinate groups the tasks
OUTLINE_NEIGHBOURS = 8  # PCL's boundary estimation looks at a handful of nearest points
GRID_TOLERANCE = 0.35  # coordinates within this share of the typical spacing share a row


def _minmax(values: np.ndarray) -> np.ndarray:
    """Scale to [0, 1] over the finite entries; a constant quantity becomes all zero."""
    finite = np.isfinite(values)
    if not finite.any():
        return np.full(values.shape, np.nan)
    low, high = values[finite].min(), values[finite].max()
    span = high - low
    scaled = (values - low) / span if span > 0 else np.zeros(values.shape)
    return np.where(finite, scaled, np.nan)


def _share_of_max(values: np.ndarray) -> np.ndarray:
    top = values.max()
    return values / top if top > 0 else np.zeros(values.shape)


def _bbox_xy(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    xy = positions[:, :2]
    return xy.min(axis=0), xy.max(axis=0)


def _open_angle(xy: np.ndarray, k: int = OUTLINE_NEIGHBOURS) -> np.ndarray:
    """Per point, the largest angle (degrees) between the directions to its k nearest
    points: a point on the outline of a layout has a wide empty sector outward."""
    if len(xy) < 2:
        return np.full(len(xy), 360.0)
    offsets = xy[None] - xy[:, None]
    dist = np.linalg.norm(offsets, axis=2)
    np.fill_diagonal(dist, np.inf)
    nearest = np.argsort(dist, axis=1)[:, : min(k, len(xy) - 1)]
    rows = np.arange(len(xy))[:, None]
    angle = np.sort(np.degrees(np.arctan2(offsets[rows, nearest, 1], offsets[rows, nearest, 0])))
    return np.diff(np.concatenate([angle, angle[:, :1] + 360.0], axis=1), axis=1).max(axis=1)


def geometric(taskset: TaskSet, name: str) -> np.ndarray:
    """A built-in geometric quantity (see `GEOMETRIC`) of every task, in [0, 1]."""
    pos = taskset.positions
    if name in ("@x", "@y", "@z"):
        return _minmax(pos[:, "xyz".index(name[1])])
    low, high = _bbox_xy(pos)
    xy = pos[:, :2]
    if name == "@centre":
        return _share_of_max(np.linalg.norm(xy - (low + high) / 2, axis=1))
    if name == "@boundary":
        return _share_of_max(np.minimum(xy - low, high - xy).min(axis=1))
    if name == "@corner":
        corners = np.array([[low[0], low[1]], [low[0], high[1]], [high[0], low[1]], high])
        near = np.linalg.norm(xy[:, None, :] - corners[None], axis=-1).min(axis=1)
        return 1.0 - _share_of_max(near)
    if name == "@extreme":
        corners = np.array([[low[0], low[1]], [low[0], high[1]], [high[0], low[1]], high])
        nearest = np.linalg.norm(xy[:, None, :] - corners[None], axis=-1).argmin(axis=0)
        out = np.zeros(len(pos))
        out[nearest] = 1.0
        return out
    if name == "@outline":
        return _open_angle(xy) / 360.0
    if name in GRID_QUANTITIES:
        return _share_of_max(grid_labels(pos, GRID_QUANTITIES[name]).astype(np.float64))
    if name == "@degree":
        return _share_of_max(taskset.adjacency.sum(axis=1).astype(np.float64))
    raise KeyError(name)


TOOL_PREFIX = "@tool="  # @tool=<t>: 1 for the tasks of tool t, else 0 (which tool first)


def quantity(taskset: TaskSet, name: str) -> np.ndarray:
    """The named quantity of every task, in [0, 1], NaN where missing (see module doc)."""
    if name.startswith(TOOL_PREFIX):
        return (np.asarray(taskset.tools) == name[len(TOOL_PREFIX) :]).astype(np.float64)
    if name.startswith("@"):
        return geometric(taskset, name)
    if name not in taskset.attributes:
        return np.full(taskset.n, np.nan)
    return _minmax(taskset.attributes[name])


def is_quantity(name: str) -> bool:
    """Whether a name can be a quantity: a built-in one, or any attribute name."""
    if name.startswith(TOOL_PREFIX):
        return len(name) > len(TOOL_PREFIX)
    return name in GEOMETRIC or (bool(name) and not name.startswith("@"))


def typical_spacing(positions: np.ndarray) -> float:
    """Median distance from each task to its nearest other task (0 for a single task); the
    two middle values' mean by hand, as np.median's NaN check imports numpy.ma (20 ms of a
    `cellseq sequence`)."""
    if len(positions) < 2:
        return 0.0
    dist = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    nearest = np.sort(dist.min(axis=1))
    n = len(nearest)
    return float((nearest[(n - 1) // 2] + nearest[n // 2]) / 2)


def grid_labels(positions: np.ndarray, axis: int) -> np.ndarray:
    """Row labels along one part-frame axis: tasks whose coordinate agrees within the grid
    tolerance (a share of the typical spacing) share a label. Labels count up with the
    coordinate."""
    coord = positions[:, axis]
    order = np.argsort(coord, kind="stable")
    tol = GRID_TOLERANCE * typical_spacing(positions)
    breaks = np.diff(coord[order]) > tol
    labels = np.empty(len(coord), dtype=np.int64)
    labels[order] = np.concatenate([[0], np.cumsum(breaks)])
    return labels


def is_grid(positions: np.ndarray, axis: int) -> bool:
    """Whether the tasks form rows along an axis: at most half as many rows as tasks, and
    some row holds three or more tasks."""
    labels = grid_labels(positions, axis)
    rows = labels.max() + 1
    return bool(rows <= len(labels) / 2 and np.bincount(labels).max() >= 3)
