"""Feature library: φ(S, l, a) for the sequencing MDP, split into pair and set terms.

Pair terms f(l, a) depend only on the last task l and the next task a, so a part's pair
features are one N×N×Fp array. Set terms g(S, a) depend on the done set S and a; they are
computed in batch for many sets at once from a `SetState`, which carries the running
bookkeeping (processed-neighbour counts, distance to the done region) so that extending a set
by one task is O(N), not O(N²).

Every feature is scaled to [0, 1] per part (see `describe`), so that weights learned on one
part transfer to parts of another size. The first step of an order has no last task: its pair
features are all zero, and its set features are those of the empty done set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sequencing.tasks import TaskSet, schedulable

PAIR_FEATURES: dict[str, str] = {
    "travel": "Euclidean distance |p_a - p_l| divided by the part diameter (largest distance "
    "between two tasks of the part).",
    "joint_travel": "joint-space travel joint_cost[l, a] divided by the part's largest "
    "joint_cost entry; needs TaskSet.joint_cost.",
    "tool_change": "1 if tools[l] != tools[a], else 0.",
    "kind_change": "1 if kinds[l] != kinds[a], else 0.",
    "approach_change": "angle between the normals of l and a, divided by pi.",
    "height_change": "|z_a - z_l| (part-frame z) divided by the part diameter.",
    "axis_sweep": "|cos| of the angle between the travel direction p_a - p_l and the part's "
    "principal axis (first principal component of the task positions); 1 for moves along "
    "the long axis, 0 across it. Markov in (l, a).",
}
SET_FEATURES: dict[str, str] = {
    "nbr_done_count": "number of a's neighbours already done, divided by the part's largest "
    "neighbour count. Its sum over a whole order is the number of adjacency edges, the same "
    "for every order, so a linear MaxEnt reward cannot use it; it matters to the MLP and to "
    "per-step models.",
    "nbr_done_frac": "fraction of a's neighbours already done (0 when a has none).",
    "dist_to_done": "distance from a to the nearest done task, divided by the part diameter; "
    "0 at the first step (empty done set).",
}
PARAM_PAIR_FEATURES: dict[str, str] = {
    "attr_change": "|v_a - v_l| for attribute v, divided by the attribute's range on the "
    "part (0 when the attribute is constant).",
}
PARAM_SET_FEATURES: dict[str, str] = {
    "attr": "attribute value at a, min-max scaled on the part, times the remaining fraction "
    "(N_s - 1 - |S|) / (N_s - 1) of the N_s schedulable tasks. The plain value at a sums to the "
    "same total over every order; weighting it by what remains rewards doing high values "
    "early (positive weight) or late (negative weight).",
}
BASE_FEATURES: tuple[str, ...] = (
    "travel",
    "tool_change",
    "kind_change",
    "approach_change",
    "height_change",
    "axis_sweep",
    "nbr_done_frac",
    "dist_to_done",
)


class FeatureError(ValueError):
    """A feature name is unknown, or a TaskSet lacks the data a chosen feature needs."""


def _split(name: str) -> tuple[str, str | None]:
    base, sep, arg = name.partition(":")
    return (base, arg) if sep else (base, None)


def is_pair_feature(name: str) -> bool:
    base, arg = _split(name)
    if arg is None and base in PAIR_FEATURES:
        return True
    if arg is None and base in SET_FEATURES:
        return False
    if arg and base in PARAM_PAIR_FEATURES:
        return True
    if arg and base in PARAM_SET_FEATURES:
        return False
    known = sorted(PAIR_FEATURES) + sorted(SET_FEATURES)
    params = [f"{p}:<attribute>" for p in (*PARAM_PAIR_FEATURES, *PARAM_SET_FEATURES)]
    raise FeatureError(f"unknown feature {name!r}; known: {known + params}")


def describe(name: str) -> str:
    """The definition and scaling of a feature, as stored in model files."""
    base, arg = _split(name)
    table = {**PAIR_FEATURES, **SET_FEATURES, **PARAM_PAIR_FEATURES, **PARAM_SET_FEATURES}
    is_pair_feature(name)
    text = table[base]
    return text.replace("attribute v", f"attribute {arg!r}") if arg else text


@dataclass(frozen=True)
class FeatureSpec:
    """The chosen features, by name. φ is laid out as pair features then set features."""

    names: tuple[str, ...] = BASE_FEATURES

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names:
            raise FeatureError("a feature spec needs at least one feature")
        if len(set(names)) != len(names):
            raise FeatureError(f"duplicate feature names in {names}")
        for name in names:
            is_pair_feature(name)
        object.__setattr__(self, "names", names)

    @property
    def pair_names(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if is_pair_feature(n))

    @property
    def set_names(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if not is_pair_feature(n))

    @property
    def layout(self) -> tuple[str, ...]:
        return self.pair_names + self.set_names


def _safe_div(num: np.ndarray, den: float | np.ndarray) -> np.ndarray:
    den = np.asarray(den, dtype=np.float64)
    return np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape), where=den > 0)


def _attribute(taskset: TaskSet, name: str, feature: str) -> np.ndarray:
    if name not in taskset.attributes:
        raise FeatureError(
            f"feature {feature!r} needs attribute {name!r}, which part {taskset.part_id!r} "
            f"lacks (it has {sorted(taskset.attributes)})"
        )
    return taskset.attributes[name]


def principal_axis(positions: np.ndarray) -> np.ndarray:
    """Unit first principal component of the positions (x axis when all coincide)."""
    centred = positions - positions.mean(axis=0)
    if not np.any(centred):
        return np.array([1.0, 0.0, 0.0])
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[0]


def _pair_feature(taskset: TaskSet, name: str, dist: np.ndarray, diam: float) -> np.ndarray:
    base, arg = _split(name)
    pos = taskset.positions
    if base == "travel":
        return dist / diam
    if base == "joint_travel":
        if taskset.joint_cost is None:
            raise FeatureError(
                f"feature 'joint_travel' needs TaskSet.joint_cost, which part "
                f"{taskset.part_id!r} lacks"
            )
        return _safe_div(taskset.joint_cost, taskset.joint_cost.max())
    if base in ("tool_change", "kind_change"):
        labels = np.unique(
            taskset.tools if base == "tool_change" else taskset.kinds, return_inverse=True
        )[1]
        return (labels[:, None] != labels[None, :]).astype(np.float64)
    if base == "approach_change":
        cos = np.clip(taskset.normals @ taskset.normals.T, -1.0, 1.0)
        return np.arccos(cos) / np.pi
    if base == "height_change":
        return np.abs(pos[None, :, 2] - pos[:, None, 2]) / diam
    if base == "axis_sweep":
        delta = pos[None, :, :] - pos[:, None, :]
        return np.abs(_safe_div(delta @ principal_axis(pos), dist))
    values = _attribute(taskset, arg or "", name)
    return _safe_div(np.abs(values[None, :] - values[:, None]), np.ptp(values))


@dataclass(frozen=True)
class SetState:
    """Done sets in batch, with the bookkeeping the set features need.

    done (M, N) bool; n_done (M,) int; nbr_count (M, N) processed neighbours of each task;
    mindist (M, N) distance from each task to the nearest done task (inf for an empty set);
    waiting (M, N) predecessors of each task not yet done (kept so that `allowed` needs no
    matrix product per step).
    """

    done: np.ndarray
    n_done: np.ndarray
    nbr_count: np.ndarray
    mindist: np.ndarray
    waiting: np.ndarray

    def extend(self, rows: np.ndarray, tasks: np.ndarray, part: PartFeatures) -> SetState:
        """The sets done[rows] ∪ {tasks}, one per entry of rows/tasks."""
        done = self.done[rows].copy()
        done[np.arange(len(rows)), tasks] = True
        return SetState(
            done=done,
            n_done=self.n_done[rows] + 1,
            nbr_count=self.nbr_count[rows] + part.adjacency[tasks],
            mindist=np.minimum(self.mindist[rows], part.dist[tasks]),
            waiting=self.waiting[rows] - part.precedence[tasks],
        )


@dataclass(frozen=True)
class PartFeatures:
    """A TaskSet compiled for one FeatureSpec: the pair tensor and what the set terms need."""

    spec: FeatureSpec
    pair: np.ndarray  # (N, N, Fp)
    active: np.ndarray  # (N,) schedulable tasks
    precedence: np.ndarray  # (N, N) int, precedence[i, j] = 1: i before j
    adjacency: np.ndarray  # (N, N) float
    dist: np.ndarray  # (N, N) metres
    diam: float
    attr_set: np.ndarray  # (N, number of attr:<x> set features), min-max scaled

    @property
    def n(self) -> int:
        return len(self.active)

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    def empty(self, m: int = 1) -> SetState:
        n = self.n
        return SetState(
            done=np.zeros((m, n), dtype=bool),
            n_done=np.zeros(m, dtype=np.int64),
            nbr_count=np.zeros((m, n)),
            mindist=np.full((m, n), np.inf),
            waiting=np.repeat(self.precedence.sum(axis=0)[None, :], m, axis=0),
        )

    def allowed(self, sets: SetState) -> np.ndarray:
        """(M, N): tasks that may come next: schedulable, not done, all predecessors done."""
        return self.active & ~sets.done & (sets.waiting == 0)

    def set_features(self, sets: SetState) -> np.ndarray:
        """(M, N, Fs) set features g(S, a) for every set in the batch and every task a."""
        m, n = sets.done.shape
        degree = self.adjacency.sum(axis=0)
        columns = []
        attr_col = 0
        remaining = _safe_div(
            self.n_active - 1 - sets.n_done.astype(np.float64), float(self.n_active - 1)
        )
        for name in self.spec.set_names:
            base, _ = _split(name)
            if base == "nbr_done_count":
                columns.append(_safe_div(sets.nbr_count, degree.max()))
            elif base == "nbr_done_frac":
                columns.append(_safe_div(sets.nbr_count, degree[None, :]))
            elif base == "dist_to_done":
                near = np.where(np.isinf(sets.mindist), 0.0, sets.mindist)
                columns.append(np.minimum(near / self.diam, 1.0))
            else:
                columns.append(self.attr_set[None, :, attr_col] * remaining[:, None])
                attr_col += 1
        if not columns:
            return np.zeros((m, n, 0))
        return np.stack(columns, axis=-1)


def compile_part(taskset: TaskSet, spec: FeatureSpec) -> PartFeatures:
    """Compute the pair tensor and per-part scales of `taskset` for the features in `spec`."""
    pos = taskset.positions
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    diam = float(dist.max()) or 1.0
    n = taskset.n
    pair = (
        np.stack([_pair_feature(taskset, f, dist, diam) for f in spec.pair_names], axis=-1)
        if spec.pair_names
        else np.zeros((n, n, 0))
    )
    attrs = []
    for name in spec.set_names:
        base, arg = _split(name)
        if base == "attr":
            values = _attribute(taskset, arg or "", name)
            attrs.append(_safe_div(values - values.min(), np.ptp(values)))
    return PartFeatures(
        spec=spec,
        pair=pair,
        active=schedulable(taskset),
        precedence=taskset.precedence.astype(np.int64),
        adjacency=taskset.adjacency.astype(np.float64),
        dist=dist,
        diam=diam,
        attr_set=np.stack(attrs, axis=-1) if attrs else np.zeros((n, 0)),
    )
