"""The input interface of sequencing: a part's tasks as arrays, and demonstrations over them.

sequencing never sees the cell model; robots/ and service/ turn part YAML into a `TaskSet`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeGuard

import numpy as np

NORMAL_TOLERANCE = 1e-3  # |‖n‖ - 1| accepted, then normalised
# Demonstrations: part id -> orders of that part's task indices.
Demos = Mapping[str, Sequence[np.ndarray | Sequence[int]]]


class TaskSetError(ValueError):
    """A TaskSet or a demonstration is malformed; the message names the part and the field."""


def _fail(part_id: str, name: str, problem: str) -> TaskSetError:
    return TaskSetError(f"TaskSet {part_id!r}: field '{name}': {problem}")


def _float_array(
    part_id: str, name: str, value: object, shape: tuple[int, ...], missing: bool = False
) -> np.ndarray:
    """A read-only float array; NaN is allowed (as 'missing') only where ``missing``."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise _fail(part_id, name, f"not numeric ({exc})") from exc
    if arr.shape != shape:
        raise _fail(part_id, name, f"expected shape {shape}, got {arr.shape}")
    if np.isinf(arr).any() or (not missing and np.isnan(arr).any()):
        raise _fail(part_id, name, "contains NaN or inf" if not missing else "contains inf")
    arr.setflags(write=False)
    return arr


def _bool_array(part_id: str, name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value)
    if arr.shape != shape:
        raise _fail(part_id, name, f"expected shape {shape}, got {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.all(np.isin(arr, (0, 1))):
            raise _fail(part_id, name, f"expected booleans, got dtype {arr.dtype}")
        arr = arr.astype(bool)
    arr.setflags(write=False)
    return arr


def _non_empty_strings(items: tuple[object, ...]) -> TypeGuard[tuple[str, ...]]:
    return all(isinstance(x, str) and x for x in items)


def _str_tuple(part_id: str, name: str, value: Iterable[object], n: int | None) -> tuple[str, ...]:
    items = tuple(value)
    if not _non_empty_strings(items):
        raise _fail(part_id, name, "every entry must be a non-empty string")
    if n is not None and len(items) != n:
        raise _fail(part_id, name, f"expected {n} entries (one per task), got {len(items)}")
    return items


def _categories(part_id: str, value: object, n: int) -> dict[str, tuple[str, ...]]:
    """Categorical attributes: name -> one label per task, "" where a task lacks it."""
    if not isinstance(value, dict):
        raise _fail(part_id, "categories", "must be a dict of name -> labels")
    out = {}
    for key, labels in value.items():
        if not isinstance(key, str) or not key:
            raise _fail(part_id, "categories", f"category names must be strings, got {key!r}")
        items = tuple(labels)
        if len(items) != n or not all(isinstance(x, str) for x in items):
            raise _fail(part_id, f"categories[{key!r}]", f"expected {n} strings, one per task")
        out[key] = items
    return out


def _edge_weight(part_id: str, value: object, adjacency: np.ndarray) -> np.ndarray:
    """Edge weights: symmetric, finite, > 0 exactly on the edge neighbours."""
    n = len(adjacency)
    weight = _float_array(part_id, "edge_weight", value, (n, n))
    if not np.array_equal(weight, weight.T):
        raise _fail(part_id, "edge_weight", "must be symmetric")
    if (weight < 0).any():
        raise _fail(part_id, "edge_weight", "must be non-negative")
    if not np.array_equal(weight > 0, adjacency):
        raise _fail(part_id, "edge_weight", "must be > 0 exactly where tasks are edge neighbours")
    return weight


def topological_order(precedence: np.ndarray) -> np.ndarray | None:
    """Kahn's algorithm, one layer of sources per pass; None when the relation has a cycle."""
    remaining = np.ones(len(precedence), dtype=bool)
    indegree = precedence.sum(axis=0).astype(np.int64)
    order: list[np.ndarray] = []
    while remaining.any():
        sources = np.flatnonzero(remaining & (indegree == 0))
        if sources.size == 0:
            return None
        order.append(sources)
        remaining[sources] = False
        indegree -= precedence[sources].sum(axis=0)
    return np.concatenate(order) if order else np.zeros(0, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class TaskSet:
    """One part's tasks. Arrays are copied, typed and made read-only on construction.

    Compared by identity (eq=False): element-wise array equality has no single truth value.
    """

    part_id: str
    ids: tuple[str, ...]
    positions: np.ndarray
    normals: np.ndarray
    tools: tuple[str, ...]
    kinds: tuple[str, ...]
    adjacency: np.ndarray
    precedence: np.ndarray
    attributes: dict[str, np.ndarray] = field(default_factory=dict)
    joint_cost: np.ndarray | None = None
    reachable: np.ndarray | None = None
    edge_weight: np.ndarray | None = None
    corner_adjacency: np.ndarray | None = None
    categories: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.part_id, str) or not self.part_id:
            raise TaskSetError("TaskSet: field 'part_id': must be a non-empty string")
        pid = self.part_id
        ids = _str_tuple(pid, "ids", self.ids, None)
        n = len(ids)
        if n == 0:
            raise _fail(pid, "ids", "a part needs at least one task")
        if len(set(ids)) != n:
            dup = sorted({x for x in ids if ids.count(x) > 1})
            raise _fail(pid, "ids", f"duplicate task ids {dup}")
        set_ = object.__setattr__
        set_(self, "ids", ids)
        set_(self, "positions", _float_array(pid, "positions", self.positions, (n, 3)))
        normals = _float_array(pid, "normals", self.normals, (n, 3))
        length = np.linalg.norm(normals, axis=1)
        bad = np.flatnonzero(np.abs(length - 1.0) > NORMAL_TOLERANCE)
        if bad.size:
            raise _fail(pid, "normals", f"not unit length for tasks {[ids[i] for i in bad[:5]]}")
        normals = normals / length[:, None]  # rounded inputs (0.7071) become exactly unit
        normals.setflags(write=False)
        set_(self, "normals", normals)
        set_(self, "tools", _str_tuple(pid, "tools", self.tools, n))
        set_(self, "kinds", _str_tuple(pid, "kinds", self.kinds, n))
        adjacency = _bool_array(pid, "adjacency", self.adjacency, (n, n))
        if not np.array_equal(adjacency, adjacency.T):
            raise _fail(pid, "adjacency", "must be symmetric")
        if adjacency.diagonal().any():
            raise _fail(pid, "adjacency", "a task cannot be its own neighbour")
        set_(self, "adjacency", adjacency)
        precedence = _bool_array(pid, "precedence", self.precedence, (n, n))
        if topological_order(precedence) is None:
            raise _fail(pid, "precedence", "contains a cycle")
        set_(self, "precedence", precedence)
        if not isinstance(self.attributes, dict):
            raise _fail(pid, "attributes", "must be a dict of name -> (N,) array")
        attrs = {}
        for key, value in self.attributes.items():
            if not isinstance(key, str) or not key:
                raise _fail(pid, "attributes", f"attribute names must be strings, got {key!r}")
            attrs[key] = _float_array(pid, f"attributes[{key!r}]", value, (n,), missing=True)
        set_(self, "attributes", attrs)
        set_(self, "categories", _categories(pid, self.categories, n))
        if self.edge_weight is not None:
            set_(self, "edge_weight", _edge_weight(pid, self.edge_weight, adjacency))
        if self.corner_adjacency is not None:
            corner = _bool_array(pid, "corner_adjacency", self.corner_adjacency, (n, n))
            if not np.array_equal(corner, corner.T) or corner.diagonal().any():
                raise _fail(pid, "corner_adjacency", "must be symmetric with a zero diagonal")
            if (corner & adjacency).any():
                i, j = np.argwhere(corner & adjacency)[0]
                raise _fail(
                    pid, "corner_adjacency", f"{ids[i]!r}-{ids[j]!r} is an edge neighbour too"
                )
            set_(self, "corner_adjacency", corner)
        if self.joint_cost is not None:
            cost = _float_array(pid, "joint_cost", self.joint_cost, (n, n))
            if (cost < 0).any():
                raise _fail(pid, "joint_cost", "must be non-negative")
            set_(self, "joint_cost", cost)
        if self.reachable is not None:
            set_(self, "reachable", _bool_array(pid, "reachable", self.reachable, (n,)))

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def neighbour_weights(self) -> np.ndarray:
        """(N, N) edge-neighbour weights: `edge_weight`, or 1 for every edge neighbour."""
        if self.edge_weight is not None:
            return self.edge_weight
        return self.adjacency.astype(np.float64)

    @property
    def corner_neighbours(self) -> np.ndarray:
        """(N, N) corner-contact neighbours (none when not given)."""
        if self.corner_adjacency is not None:
            return self.corner_adjacency
        return np.zeros((self.n, self.n), dtype=bool)

    def index_of(self, task_ids: list[str] | tuple[str, ...]) -> np.ndarray:
        """Task indices for ids (as in a demo JSONL `sequence`); unknown ids raise."""
        lookup = {t: i for i, t in enumerate(self.ids)}
        missing = [t for t in task_ids if t not in lookup]
        if missing:
            raise _fail(self.part_id, "sequence", f"unknown task ids {missing[:5]}")
        return np.array([lookup[t] for t in task_ids], dtype=np.int64)


def transitive_closure(precedence: np.ndarray) -> np.ndarray:
    """ancestors[i, j] True when task i must (directly or indirectly) precede task j."""
    closure = precedence.copy()
    while True:
        grown = closure | ((closure.astype(np.int64) @ closure.astype(np.int64)) > 0)
        if np.array_equal(grown, closure):
            return closure
        closure = grown


def schedulable(taskset: TaskSet) -> np.ndarray:
    """Tasks that can be put in an order: reachable, and with every predecessor reachable.

    A reachable task after an unreachable one is *blocked*: doing it would break precedence.
    """
    if taskset.reachable is None:
        return np.ones(taskset.n, dtype=bool)
    closure = transitive_closure(taskset.precedence)
    blocked = (closure & ~taskset.reachable[:, None]).any(axis=0)
    return taskset.reachable & ~blocked


def check_order(taskset: TaskSet, order: np.ndarray | list[int]) -> np.ndarray:
    """Validate a demonstration: a permutation of the schedulable tasks that honours precedence."""
    pid = taskset.part_id
    arr = np.asarray(order)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise _fail(pid, "sequence", f"must be a 1-D array of task indices, got {arr.dtype}")
    arr = arr.astype(np.int64)
    active = np.flatnonzero(schedulable(taskset))
    if arr.size != active.size or not np.array_equal(np.sort(arr), active):
        raise _fail(
            pid,
            "sequence",
            f"is not a permutation of the {active.size} schedulable tasks "
            f"(got {arr.size} entries, {np.unique(arr).size} distinct)",
        )
    position = np.full(taskset.n, -1)
    position[arr] = np.arange(arr.size)
    before, after = np.nonzero(taskset.precedence)
    keep = (position[before] >= 0) & (position[after] >= 0)
    wrong = keep & (position[before] > position[after])
    if wrong.any():
        i, j = before[wrong][0], after[wrong][0]
        raise _fail(
            pid,
            "sequence",
            f"breaks precedence: {taskset.ids[i]!r} must come before {taskset.ids[j]!r}",
        )
    return arr


def check_orders(taskset: TaskSet, orders: Sequence[np.ndarray | Sequence[int]]) -> np.ndarray:
    """(D, K) the demonstrations validated (`check_order`) and stacked; (0, 0) for none."""
    checked = [check_order(taskset, np.asarray(o)) for o in orders]
    return np.stack(checked) if checked else np.zeros((0, 0), dtype=np.int64)
