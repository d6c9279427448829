"""Rule demonstrators: orders written the way a process engineer states them, not as a reward.

They test whether the learner can pick a rule out of a few demos when the rule is not one of
its own feature combinations. Every rule is a priority: from the done set and the last task it
gives lexicographic keys, and the next task is the allowed one (schedulable, not done, every
predecessor done) with the smallest keys, ties to the nearest task, then the lowest index. So
every rule order is valid and honours precedence: a task whose predecessors are pending waits,
and the rule takes the best task it may do.

Noise (`demonstrate`), as a person makes it:

- ``"swap"``: the rule's order, then each adjacent pair, left to right, is swapped with
  probability p unless precedence forbids it (a task done one place late; runs of swaps carry
  it further). Without precedence the expected share of swapped pairs is exactly p.
- ``"slip"``: at each step with probability p a uniformly random other allowed task is done
  instead of the rule's choice, and the rule carries on from there (a lapse that changes the
  rest of the order, since the rules look at the last task).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sequencing.tasks import TaskSet, check_order, schedulable

# (done mask, last task or -1) -> keys over all tasks, primary first; smaller is preferred.
Keys = Callable[[np.ndarray, int], tuple[np.ndarray, ...]]
DECIMALS = 9  # keys are rounded so that symmetric layouts tie exactly


@dataclass(frozen=True)
class Rule:
    """A named rule; `prepare` reads the part once and returns its step keys."""

    name: str
    prepare: Callable[[TaskSet], Keys]


def spacing(taskset: TaskSet) -> float:
    """Median distance from a task to its nearest other task: the part's pitch."""
    if taskset.n < 2:
        return 1.0
    d = np.linalg.norm(taskset.positions[:, None] - taskset.positions[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def _distance_from(taskset: TaskSet, last: int, fallback: np.ndarray) -> np.ndarray:
    """Distance from the last task, or `fallback` before the first."""
    if last < 0:
        return fallback
    return np.linalg.norm(taskset.positions - taskset.positions[last], axis=1)


def _bounds(taskset: TaskSet) -> tuple[np.ndarray, np.ndarray]:
    xy = taskset.positions[:, :2]
    return xy.min(axis=0), xy.max(axis=0)


def _centre_distance(taskset: TaskSet) -> np.ndarray:
    """In-plane distance from the centre of the tasks' bounding box (the part centre)."""
    low, high = _bounds(taskset)
    return np.linalg.norm(taskset.positions[:, :2] - (low + high) / 2, axis=1)


def _corner_distance(taskset: TaskSet) -> np.ndarray:
    low, _ = _bounds(taskset)
    return np.linalg.norm(taskset.positions[:, :2] - low, axis=1)


def allowed_tasks(taskset: TaskSet, done: np.ndarray) -> np.ndarray:
    """Mask of the tasks that may come next: schedulable, not done, predecessors all done."""
    waiting = (taskset.precedence & ~done[:, None]).any(axis=0)
    return schedulable(taskset) & ~done & ~waiting


def next_choice(taskset: TaskSet, keys: Keys, done: np.ndarray, last: int) -> int:
    """The allowed task with the smallest keys; ties to the nearest task, then lowest index."""
    candidates = np.flatnonzero(allowed_tasks(taskset, done))
    near = _distance_from(taskset, last, _corner_distance(taskset))
    columns = [np.round(k, DECIMALS)[candidates] for k in (*keys(done, last), near)]
    return int(candidates[np.lexsort([candidates, *reversed(columns)])[0]])


def rule_order(taskset: TaskSet, rule: Rule) -> np.ndarray:
    """The rule's own (noiseless) order of the schedulable tasks."""
    return _run(taskset, rule.prepare(taskset), 0.0, None)


def _run(taskset: TaskSet, keys: Keys, slip: float, rng: np.random.Generator | None) -> np.ndarray:
    done = np.zeros(taskset.n, dtype=bool)
    order: list[int] = []
    last = -1
    for _ in range(int(schedulable(taskset).sum())):
        task = next_choice(taskset, keys, done, last)
        if rng is not None and rng.random() < slip:
            others = np.flatnonzero(allowed_tasks(taskset, done))
            others = others[others != task]
            if others.size:
                task = int(rng.choice(others))
        done[task] = True
        order.append(task)
        last = task
    return check_order(taskset, np.array(order, dtype=np.int64))


def _swap(taskset: TaskSet, order: np.ndarray, p: float, rng: np.random.Generator) -> np.ndarray:
    out = order.copy()
    for i in range(len(out) - 1):
        if rng.random() < p and not taskset.precedence[out[i], out[i + 1]]:
            out[i], out[i + 1] = out[i + 1], out[i]
    return check_order(taskset, out)


def demonstrate(
    taskset: TaskSet, rule: Rule, rng: np.random.Generator, p: float = 0.0, noise: str = "swap"
) -> np.ndarray:
    """A demo by the rule with noise rate p (module docstring); p = 0 gives `rule_order`."""
    if noise == "swap":
        return _swap(taskset, rule_order(taskset, rule), p, rng)
    if noise == "slip":
        return _run(taskset, rule.prepare(taskset), p, rng)
    raise ValueError(f"noise must be 'swap' or 'slip', got {noise!r}")


# --- the rules -------------------------------------------------------------------------------


def greedy_attribute(attribute: str, highest: bool = True) -> Rule:
    """Next: the highest (or lowest) `attribute` among the allowed tasks adjacent to what is
    done (the frontier; all allowed tasks when none is adjacent). First: the global extreme.

    E.g. "drape the highest-curvature region next among those touching what is draped".
    """
    sign = -1.0 if highest else 1.0

    def prepare(taskset: TaskSet) -> Keys:
        if attribute not in taskset.attributes:
            raise ValueError(f"part {taskset.part_id!r} has no attribute {attribute!r}")
        value = sign * taskset.attributes[attribute]
        adjacency = taskset.adjacency

        def keys(done: np.ndarray, last: int) -> tuple[np.ndarray, ...]:
            touching = adjacency[done].any(axis=0)
            has_frontier = (touching & allowed_tasks(taskset, done)).any()
            off_frontier = (~touching).astype(float) if has_frontier else np.zeros(taskset.n)
            return off_frontier, value

        return keys

    return Rule(f"greedy-{'high' if highest else 'low'}-{attribute}", prepare)


def centre_out(outward: bool = True) -> Rule:
    """Next: the allowed task nearest the part centre (outward) or farthest from it (inward).

    The centre is that of the tasks' bounding box in the part's x-y plane.
    """

    def prepare(taskset: TaskSet) -> Keys:
        distance = _centre_distance(taskset) * (1.0 if outward else -1.0)
        return lambda done, last: (distance,)

    return Rule("centre-out" if outward else "outside-in", prepare)


def serpentine(axis: str = "x") -> Rule:
    """Rows along the part's `axis`, taken from the low side of the other axis, alternating
    direction row by row (a lawn-mower path).

    A row is a band one pitch wide (`spacing`) across the other axis.
    """
    along = {"x": 0, "y": 1}[axis]

    def prepare(taskset: TaskSet) -> Keys:
        pos = taskset.positions
        across = pos[:, 1 - along]
        row = np.round((across - across.min()) / spacing(taskset))
        direction = np.where(row % 2 == 0, 1.0, -1.0)
        sweep = direction * pos[:, along]
        return lambda done, last: (row, sweep)

    return Rule(f"serpentine-{axis}", prepare)


def tool_then_nearest(tool_order: tuple[str, ...] | None = None) -> Rule:
    """All tasks of the first tool, then the next tool, ...; within a tool, the nearest task.

    Tool order: `tool_order` (tools not named follow, by name) or the tool names sorted. The
    first task is the one of the first tool nearest the part's minimum corner.
    """

    def prepare(taskset: TaskSet) -> Keys:
        named = list(tool_order or ())
        rest = sorted(set(taskset.tools) - set(named))
        rank_of = {tool: i for i, tool in enumerate(named + rest)}
        rank = np.array([rank_of[t] for t in taskset.tools], dtype=float)
        return lambda done, last: (rank,)

    return Rule("tool-then-nearest", prepare)


def open_side(taskset: TaskSet, k: int = 6) -> np.ndarray:
    """Per task, the largest angle (degrees, in the x-y plane) between the directions to its
    k nearest tasks: about 90 inside a grid, 180 on an edge, 270 at a corner."""
    if taskset.n < 2:
        return np.full(taskset.n, 360.0)
    xy = taskset.positions[:, :2]
    offsets = xy[None] - xy[:, None]
    d = np.linalg.norm(offsets, axis=2)
    np.fill_diagonal(d, np.inf)
    nearest = np.argsort(d, axis=1)[:, : min(k, taskset.n - 1)]
    rows = np.arange(taskset.n)[:, None]
    angle = np.sort(np.degrees(np.arctan2(offsets[rows, nearest, 1], offsets[rows, nearest, 0])))
    gaps = np.diff(np.concatenate([angle, angle[:, :1] + 360.0], axis=1), axis=1)
    return gaps.max(axis=1)


def edge_class(taskset: TaskSet) -> np.ndarray:
    """0 interior, 1 edge (`open_side` over 150°), 2 corner (over 240°): the outline of the
    task layout itself, so ragged outlines and clusters have edges where they end."""
    side = open_side(taskset)
    return (side > 150.0).astype(int) + (side > 240.0).astype(int)


def corners_last() -> Rule:
    """Interior tasks first, then edge tasks, corners last; nearest neighbour within each.

    The first task is the interior task nearest the part centre (classes by `edge_class`).
    """

    def prepare(taskset: TaskSet) -> Keys:
        klass = edge_class(taskset).astype(float)
        centre = _centre_distance(taskset)

        def keys(done: np.ndarray, last: int) -> tuple[np.ndarray, ...]:
            return klass, _distance_from(taskset, last, centre)

        return keys

    return Rule("corners-last", prepare)


def tack_tasks(taskset: TaskSet) -> np.ndarray:
    """The tasks nearest the bounding-box corners, in tack order: diagonal pairs
    (min x min y, max x max y, min x max y, max x min y); distinct tasks."""
    low, high = _bounds(taskset)
    corners = [(low[0], low[1]), (high[0], high[1]), (low[0], high[1]), (high[0], low[1])]
    xy = taskset.positions[:, :2]
    chosen: list[int] = []
    for corner in corners:
        d = np.linalg.norm(xy - np.array(corner), axis=1)
        d[chosen] = np.inf
        if np.isfinite(d).any():
            chosen.append(int(np.argmin(d)))
    return np.array(chosen, dtype=np.int64)


def tack_then_fill() -> Rule:
    """The four extreme tasks first (nearest the bounding-box corners, opposite corners in
    turn, as one tacks a sheet square), then the rest by nearest neighbour."""

    def prepare(taskset: TaskSet) -> Keys:
        tacks = tack_tasks(taskset)
        rank = np.full(taskset.n, float(len(tacks)))
        rank[tacks] = np.arange(len(tacks))
        return lambda done, last: (rank,)

    return Rule("tack-then-fill", prepare)


# --- rules written for the benchmark from shop practice (issue 27) -----------------------------
# Written from how drillers, laminators and fastener setters say they order work, without
# reading the learner's features.


def long_axis(taskset: TaskSet) -> int:
    """0 (x) or 1 (y): the in-plane axis along which the tasks' bounding box is longer."""
    low, high = _bounds(taskset)
    extent = high - low
    return 0 if extent[0] >= extent[1] else 1


def bands(values: np.ndarray, gap: float) -> np.ndarray:
    """Band index per task along one coordinate: sorted values start a new band where they
    jump by more than `gap` (rows or columns of a pattern whose pitch is not uniform)."""
    order = np.argsort(values, kind="stable")
    jumps = np.diff(values[order]) > gap
    band = np.empty(len(values), dtype=float)
    band[order] = np.concatenate([[0], np.cumsum(jumps)])
    return band


def columns_across(taskset: TaskSet) -> tuple[np.ndarray, np.ndarray]:
    """(column band along the long axis, coordinate across it) per task; a column is a band
    across the long axis, split where the tasks are more than half a pitch apart."""
    along = long_axis(taskset)
    xy = taskset.positions[:, :2]
    return bands(xy[:, along], 0.5 * spacing(taskset)), xy[:, 1 - along]


def raster_columns() -> Rule:
    """Columns across the long axis, in order from the datum end (low on the long axis), each
    swept the same way, from the low side of the short axis: a typewriter raster, as with a
    drill that is always fed from one side and brought back before the next column."""

    def prepare(taskset: TaskSet) -> Keys:
        column, across = columns_across(taskset)
        return lambda done, last: (column, across)

    return Rule("raster-columns", prepare)


def hull_rings(taskset: TaskSet) -> np.ndarray:
    """Ring per task, 0 outermost: the tasks on (within a quarter pitch of) the convex hull of
    those not yet in a ring, peeled layer by layer; a last few in a line form the last ring."""
    from scipy.spatial import ConvexHull

    xy = taskset.positions[:, :2]
    tolerance = 0.25 * spacing(taskset)
    ring = np.full(taskset.n, -1.0)
    left = np.arange(taskset.n)
    k = 0
    while left.size:
        points = xy[left]
        if left.size < 3 or np.linalg.matrix_rank(points - points.mean(axis=0), tol=1e-9) < 2:
            ring[left] = k
            break
        equations = ConvexHull(points).equations  # a·p + b ≤ 0 inside
        depth = -(points @ equations[:, :2].T + equations[:, 2]).max(axis=1)
        on = depth <= tolerance
        ring[left[on]] = k
        left = left[~on]
        k += 1
    return ring


def spiral_inward() -> Rule:
    """The outline first, then the next ring in, and so on (rings by `hull_rings`), always
    counter-clockwise about the part centre: the next task of a ring is the one the smallest
    turn on from the last task (the first, the one nearest the datum corner), the way one fixes
    a sheet's edge all round before working in."""

    def prepare(taskset: TaskSet) -> Keys:
        low, high = _bounds(taskset)
        offset = taskset.positions[:, :2] - (low + high) / 2
        angle = np.arctan2(offset[:, 1], offset[:, 0])
        ring = hull_rings(taskset)

        def keys(done: np.ndarray, last: int) -> tuple[np.ndarray, ...]:
            if last < 0:
                return ring, np.zeros(taskset.n)
            return ring, np.mod(angle - angle[last], 2 * np.pi)

        return keys

    return Rule("spiral-inward", prepare)


def alternate_ends() -> Rule:
    """From both ends toward the middle: the next task is in the outermost column left (by
    `columns_across`), at the low end and the high end of the long axis in turn (clamps or
    temporary fasteners set from the ends inward so that the sheet cannot creep); within a
    column, the task nearest the last one."""

    def prepare(taskset: TaskSet) -> Keys:
        column, _ = columns_across(taskset)

        def keys(done: np.ndarray, last: int) -> tuple[np.ndarray, ...]:
            sign = 1.0 if int(done.sum()) % 2 == 0 else -1.0
            return (sign * column,)

        return keys

    return Rule("alternate-ends", prepare)


def attribute_bands(attribute: str, bands_count: int = 3) -> Rule:
    """Tasks in `bands_count` equal-count bands of `attribute`, the highest band first (the
    most curved regions while the material is freshest, the largest holes first); within a
    band, the nearest task, starting from the datum corner."""

    def prepare(taskset: TaskSet) -> Keys:
        if attribute not in taskset.attributes:
            raise ValueError(f"part {taskset.part_id!r} has no attribute {attribute!r}")
        value = np.nan_to_num(taskset.attributes[attribute], nan=-np.inf)
        edges = np.quantile(value[np.isfinite(value)], np.linspace(0, 1, bands_count + 1)[1:-1])
        band = -np.searchsorted(edges, value, side="right").astype(float)
        return lambda done, last: (band,)

    return Rule(f"bands-of-{attribute}", prepare)
