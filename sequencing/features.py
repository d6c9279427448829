"""Feature library: φ(S, l, a) for the sequencing MDP, split into pair and set terms.

Pair terms f(l, a) depend only on the last task l and the next task a, so a part's pair
features are one N×N×Fp array. Set terms g(S, a) depend on the done set S and a; they are
computed in batch for many sets at once from a `SetState`, which carries the running
bookkeeping (processed-neighbour counts and weights, distance to the done region, sums and
extremes of quantities over the done set) so that extending a set by one task is O(N).

Features over a quantity (`sequencing.quantities`: a numeric attribute or a built-in ``@``
geometric quantity) are named ``base:quantity``, e.g. ``rank:curvature`` or
``attr:@centre``; ``cat_change:<name>`` compares a categorical attribute. A quantity a task
lacks makes every feature over it 0 at that task ("off"), and a part that lacks it entirely
has the feature off everywhere.

Every feature is scaled per part (see `describe`) to [0, 1], or [-1, 1] for the signed
``vs_*`` comparisons, so that weights learned on one part transfer to parts of another
size. The first step of an order has no last task: its pair features are all zero, and its
set features are those of the empty done set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from sequencing.quantities import GEOMETRIC, TOOL_PREFIX, grid_labels, is_quantity, quantity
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
    "is_neighbour": "1 if a is an edge neighbour of l, else 0.",
    "is_corner_neighbour": "1 if a touches l at a corner (corner neighbours), else 0.",
    "edge_weight": "weight of the edge l-a (e.g. shared boundary length) divided by the "
    "part's largest edge weight; 0 if not neighbours.",
    "row_change": "1 if a lies in another row than l (rows: part-frame y coordinates that "
    "agree within 0.35 of the typical task spacing), else 0.",
    "col_change": "1 if a lies in another column than l (columns: x coordinates, as rows).",
}
SET_FEATURES: dict[str, str] = {
    "nbr_done_count": "number of a's neighbours already done, divided by the part's largest "
    "neighbour count. Its sum over a whole order is the number of adjacency edges, the same "
    "for every order, so a linear MaxEnt reward cannot use it; it matters to the MLP and to "
    "per-step models.",
    "nbr_done_frac": "fraction of a's neighbours already done (0 when a has none).",
    "dist_to_done": "distance from a to the nearest done task, divided by the part diameter; "
    "0 at the first step (empty done set).",
    "on_frontier": "1 if a is an edge neighbour of a done task, else 0 (0 at the first step).",
    "edge_done_share": "edge weight from a to its done neighbours over the total edge weight "
    "of a (weighted nbr_done_frac; 0 when a has no neighbours).",
    "corner_done_frac": "fraction of a's corner neighbours already done (0 when a has none).",
    "dist_to_centroid": "distance from a to the centroid of the done tasks, divided by the "
    "part diameter; 0 at the first step.",
}
QUANTITY_PAIR_FEATURES: dict[str, str] = {
    "attr_change": "|q_a - q_l| for quantity q (scaled to [0, 1] on the part).",
    "tool_start": "q_a if a uses another tool than l (a tool group starts at a), else 0: "
    "where each tool group begins, as `first` says where the order begins.",
}
QUANTITY_SET_FEATURES: dict[str, str] = {
    "attr": "quantity q at a times the remaining fraction (N_s - 1 - |S|) / (N_s - 1) of the "
    "N_s schedulable tasks. The plain value at a sums to the same total over every order; "
    "weighting it by what remains rewards doing high values early (positive weight) or late "
    "(negative weight).",
    "rank": "rank of q_a among the tasks that may come next, 0 for the lowest, 1 for the "
    "highest (ties share the mean rank; 1 when a is the only one): 'the highest remaining "
    "next' is a large weight on it.",
    "frontier_rank": "rank of q_a, as `rank`, among the frontier: the tasks that may come next "
    "and touch a done task (all that may come next when none touches one, as at the first "
    "step); 0 for tasks off the frontier.",
    "first": "q_a at the first step of the order, 0 at every other step: where orders start.",
    "value": "q_a itself at every step, a column of the ranker's alone (its band keys cut it: "
    "'the tasks with q below a bound first'); its sum is the same over every order, so a "
    "linear MaxEnt reward cannot use it, and the feature choice leaves it out of the step "
    "model.",
    "nbr_mean": "mean q over a's done edge neighbours (0 when none is done).",
    "vs_done_mean": "q_a minus the mean of q over the done tasks (0 at the first step).",
    "vs_done_max": "q_a minus the largest q over the done tasks (0 at the first step).",
    "vs_done_min": "q_a minus the smallest q over the done tasks (0 at the first step).",
    "vs_rest_mean": "q_a minus the mean of q over the tasks not yet done (a included).",
    "vs_rest_max": "q_a minus the largest q over the tasks not yet done (0 when a is the largest).",
    "vs_rest_min": "q_a minus the smallest q over the tasks not yet done.",
}
TOOL_SET_FEATURES: dict[str, str] = {
    "tool_early": "1 if a uses tool t, times the remaining fraction (as `attr`): a positive "
    "weight does that tool's tasks early, a negative one late (which tool group comes first).",
}
CATEGORY_PAIR_FEATURES: dict[str, str] = {
    "cat_change": "1 if categorical attribute c differs between l and a (0 where either lacks it).",
}
# The fixed feature set used when features are named rather than chosen automatically.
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
_DONE_STATS = ("vs_done_mean", "vs_done_max", "vs_done_min", "nbr_mean")


class FeatureError(ValueError):
    """A feature name is unknown, or a TaskSet lacks the data a chosen feature needs."""


def split_name(name: str) -> tuple[str, str | None]:
    """``"rank:curvature"`` -> ``("rank", "curvature")``; ``"travel"`` -> ``("travel", None)``."""
    base, sep, arg = name.partition(":")
    return (base, arg) if sep else (base, None)


def is_pair_feature(name: str) -> bool:
    """Whether a feature is a pair term; raises FeatureError for an unknown name."""
    base, arg = split_name(name)
    if arg is None and base in PAIR_FEATURES:
        return True
    if arg is None and base in SET_FEATURES:
        return False
    if arg is not None and base in CATEGORY_PAIR_FEATURES and arg:
        return True
    if arg is not None and base in TOOL_SET_FEATURES and arg:
        return False
    if arg is not None and is_quantity(arg):
        if base in QUANTITY_PAIR_FEATURES:
            return True
        if base in QUANTITY_SET_FEATURES:
            return False
    known = sorted(PAIR_FEATURES) + sorted(SET_FEATURES)
    params = [f"{p}:<quantity>" for p in (*QUANTITY_PAIR_FEATURES, *QUANTITY_SET_FEATURES)]
    params += ["cat_change:<category>", "tool_early:<tool>"]
    raise FeatureError(
        f"unknown feature {name!r}; known: {known + params} "
        f"(a quantity is an attribute name or one of {' '.join(GEOMETRIC)} @tool=<tool>)"
    )


def describe(name: str) -> str:
    """The definition and scaling of a feature, as stored in model files."""
    base, arg = split_name(name)
    is_pair_feature(name)
    table = {
        **PAIR_FEATURES,
        **SET_FEATURES,
        **QUANTITY_PAIR_FEATURES,
        **QUANTITY_SET_FEATURES,
        **CATEGORY_PAIR_FEATURES,
        **TOOL_SET_FEATURES,
    }
    text = table[base]
    if arg is None:
        return text
    if base in TOOL_SET_FEATURES:
        return text.replace("tool t", f"tool {arg!r}")
    if base in CATEGORY_PAIR_FEATURES:
        return text.replace("attribute c", f"attribute {arg!r}")
    what = GEOMETRIC.get(arg, f"attribute {arg!r}, min-max scaled on the part")
    if arg.startswith(TOOL_PREFIX):
        what = f"1 for the tasks of tool {arg[len(TOOL_PREFIX) :]!r}, else 0"
    return f"{text} Here q = {what}."


def quantity_of(name: str) -> str | None:
    """The quantity a ``base:quantity`` feature is over (None for other features)."""
    base, arg = split_name(name)
    if arg is not None and base in {**QUANTITY_PAIR_FEATURES, **QUANTITY_SET_FEATURES}:
        return arg
    return None


@dataclass(frozen=True)
class FeatureSpec:
    """The chosen features, by name. φ is laid out as pair features then set features.

    stat_quantities: the quantities whose sums and extremes over the done set the set
    features need.
    """

    names: tuple[str, ...] = BASE_FEATURES
    pair_names: tuple[str, ...] = field(init=False, repr=False, compare=False)
    set_names: tuple[str, ...] = field(init=False, repr=False, compare=False)
    stat_quantities: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names:
            raise FeatureError("a feature spec needs at least one feature")
        if len(set(names)) != len(names):
            raise FeatureError(f"duplicate feature names in {names}")
        pair = tuple(n for n in names if is_pair_feature(n))
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "pair_names", pair)
        object.__setattr__(self, "set_names", tuple(n for n in names if n not in pair))
        stats: list[str] = []
        for base, arg in map(split_name, self.set_names):
            if base in _DONE_STATS and arg not in stats:
                stats.append(arg or "")
        object.__setattr__(self, "stat_quantities", tuple(stats))

    @property
    def layout(self) -> tuple[str, ...]:
        return self.pair_names + self.set_names


def _safe_div(num: np.ndarray, den: float | np.ndarray) -> np.ndarray:
    den = np.asarray(den, dtype=np.float64)
    return np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape), where=den > 0)


def principal_axis(positions: np.ndarray) -> np.ndarray:
    """Unit first principal component of the positions (x axis when all coincide)."""
    centred = positions - positions.mean(axis=0)
    if not np.any(centred):
        return np.array([1.0, 0.0, 0.0])
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[0]


def _label_change(labels: np.ndarray | tuple[str, ...]) -> np.ndarray:
    codes = np.unique(np.asarray(labels), return_inverse=True)[1]
    return (codes[:, None] != codes[None, :]).astype(np.float64)


def _pair_feature(taskset: TaskSet, name: str, dist: np.ndarray, diam: float) -> np.ndarray:
    base, arg = split_name(name)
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
    if base == "tool_change":
        return _label_change(taskset.tools)
    if base == "kind_change":
        return _label_change(taskset.kinds)
    if base == "approach_change":
        cos = np.clip(taskset.normals @ taskset.normals.T, -1.0, 1.0)
        return np.arccos(cos) / np.pi
    if base == "height_change":
        return np.abs(pos[None, :, 2] - pos[:, None, 2]) / diam
    if base == "axis_sweep":
        delta = pos[None, :, :] - pos[:, None, :]
        return np.abs(_safe_div(delta @ principal_axis(pos), dist))
    if base == "is_neighbour":
        return taskset.adjacency.astype(np.float64)
    if base == "is_corner_neighbour":
        return taskset.corner_neighbours.astype(np.float64)
    if base == "edge_weight":
        weights = taskset.neighbour_weights
        return _safe_div(weights, weights.max()) if weights.size else weights
    if base in ("row_change", "col_change"):
        return _label_change(grid_labels(pos, 1 if base == "row_change" else 0))
    if base == "cat_change":
        labels = np.asarray(taskset.categories.get(arg or "", ("",) * taskset.n))
        present = labels != ""
        return _label_change(labels) * (present[:, None] & present[None, :])
    values = quantity(taskset, arg or "")
    if base == "tool_start":
        return _label_change(taskset.tools) * np.nan_to_num(values)[None, :]
    return np.nan_to_num(np.abs(values[None, :] - values[:, None]))


@dataclass(frozen=True)
class SetState:
    """Done sets in batch, with the bookkeeping the set features need.

    done (M, N) bool; n_done (M,); nbr_count (M, N) done edge neighbours of each task;
    nbr_weight (M, N) their summed edge weights; corner_count (M, N) done corner neighbours;
    mindist (M, N) distance from each task to the nearest done task (inf for an empty set);
    waiting (M, N) predecessors of each task not yet done (so that `allowed` needs no
    matrix product per step); pos_sum (M, 3) summed positions of the done tasks; q_sum,
    q_count, q_max, q_min (M, Q) over the done tasks of the spec's stat quantities (missing
    values skipped); nbr_q (M, N, Q) and nbr_q_count (M, N, Q) over each task's done
    neighbours.
    """

    done: np.ndarray
    n_done: np.ndarray
    nbr_count: np.ndarray
    nbr_weight: np.ndarray
    corner_count: np.ndarray
    mindist: np.ndarray
    waiting: np.ndarray
    pos_sum: np.ndarray
    q_sum: np.ndarray
    q_count: np.ndarray
    q_max: np.ndarray
    q_min: np.ndarray
    nbr_q: np.ndarray
    nbr_q_count: np.ndarray

    def extend(self, rows: np.ndarray, tasks: np.ndarray, part: PartFeatures) -> SetState:
        """The sets done[rows] ∪ {tasks}, one per entry of rows/tasks."""
        done = self.done[rows].copy()
        done[np.arange(len(rows)), tasks] = True
        values = part.stats[tasks]  # (m, Q), NaN where missing
        present = ~np.isnan(values)
        filled = np.where(present, values, 0.0)
        adjacent = part.adjacency[tasks][:, :, None]  # (m, N, 1)
        return SetState(
            done=done,
            n_done=self.n_done[rows] + 1,
            nbr_count=self.nbr_count[rows] + part.adjacency[tasks],
            nbr_weight=self.nbr_weight[rows] + part.weights[tasks],
            corner_count=self.corner_count[rows] + part.corners[tasks],
            mindist=np.minimum(self.mindist[rows], part.dist[tasks]),
            waiting=self.waiting[rows] - part.precedence[tasks],
            pos_sum=self.pos_sum[rows] + part.positions[tasks],
            q_sum=self.q_sum[rows] + filled,
            q_count=self.q_count[rows] + present,
            q_max=np.fmax(self.q_max[rows], values),
            q_min=np.fmin(self.q_min[rows], values),
            nbr_q=self.nbr_q[rows] + adjacent * filled[:, None, :],
            nbr_q_count=self.nbr_q_count[rows] + adjacent * present[:, None, :],
        )


@dataclass(frozen=True)
class Quantity:
    """A quantity of a part's tasks, with what the set features reuse at every step."""

    values: np.ndarray  # (N,) in [0, 1], NaN missing
    filled: np.ndarray  # (N,) missing as 0
    present: np.ndarray  # (N,) bool
    order: np.ndarray  # (N,) tasks by increasing value, missing last
    group: np.ndarray  # (N,) tie group of each sorted position
    starts: np.ndarray  # (G,) first sorted position of each group

    @classmethod
    def of(cls, values: np.ndarray) -> Quantity:
        present = ~np.isnan(values)
        order = np.argsort(np.where(present, values, np.inf), kind="stable")
        sorted_vals = np.where(present, values, np.inf)[order]
        new_group = np.concatenate([[True], sorted_vals[1:] != sorted_vals[:-1]])
        return cls(
            values=values,
            filled=np.where(present, values, 0.0),
            present=present,
            order=order,
            group=np.cumsum(new_group) - 1,
            starts=np.flatnonzero(new_group),
        )


@dataclass(frozen=True)
class RankTable:
    """Several quantities' `Quantity.ranks` at once (one set of array operations for all of
    them, not one per column: a step's arrays are small, so the calls' overhead dominated).
    Per quantity q and sorted position p: order[q, p], and where p's tie group starts and
    ends (the sorted positions [start, end)).

    A rank is that of a task's value among the tasks marked (M, N), in [0, 1]: 0 lowest, 1
    highest, ties the mean rank, 1 for a lone task; 0 where a task is not marked or lacks
    the value. O(M Q N): counts of marked tasks below each tie group."""

    order: np.ndarray  # (Q, N)
    present: np.ndarray  # (Q, N) by task
    start: np.ndarray  # (Q, N) by task: where its tie group starts in the sorted order
    end: np.ndarray  # (Q, N) by task: where its tie group ends

    @classmethod
    def of(cls, quantities: list[Quantity], n: int) -> RankTable:
        starts, ends = [], []
        for q in quantities:
            bounds = np.append(q.starts, n)
            start, end = np.empty(n, np.int64), np.empty(n, np.int64)
            start[q.order], end[q.order] = bounds[q.group], bounds[q.group + 1]
            starts.append(start)
            ends.append(end)
        rows = (
            np.stack(a) if quantities else np.zeros((0, n), np.int64)
            for a in ([q.order for q in quantities], [q.present for q in quantities], starts, ends)
        )
        return cls(*rows)

    def ranks(self, among: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """(M, Q, C) the rank of the value of each quantity of each task in `cols` (C,) among
        the tasks marked in `among` (M, N): counted over every task, kept for `cols` only."""
        m, (k, n) = len(among), self.order.shape
        marked = among[:, None, :] & self.present[None]  # (M, Q, N) by task
        counts = np.take_along_axis(marked, np.broadcast_to(self.order, (m, k, n)), axis=2)
        before = np.zeros((m, k, n + 1), np.int64)
        np.cumsum(counts, axis=2, out=before[:, :, 1:])
        c = len(cols)
        below = np.take_along_axis(before, np.broadcast_to(self.start[:, cols], (m, k, c)), axis=2)
        upto = np.take_along_axis(before, np.broadcast_to(self.end[:, cols], (m, k, c)), axis=2)
        mine = marked[:, :, cols]
        ties = upto - below - mine
        total = before[:, :, -1:]
        rank = np.where(total > 1, (below + 0.5 * ties) / np.maximum(total - 1, 1), 1.0)
        return np.where(mine, rank, 0.0)


@dataclass(frozen=True)
class PartFeatures:
    """A TaskSet compiled for one FeatureSpec: the pair tensor and what the set terms need."""

    spec: FeatureSpec
    pair: np.ndarray  # (N, N, Fp)
    active: np.ndarray  # (N,) schedulable tasks
    precedence: np.ndarray  # (N, N) int, precedence[i, j] = 1: i before j
    adjacency: np.ndarray  # (N, N) float, edge neighbours
    weights: np.ndarray  # (N, N) float, edge weights
    corners: np.ndarray  # (N, N) float, corner neighbours
    dist: np.ndarray  # (N, N) metres
    diam: float
    positions: np.ndarray  # (N, 3)
    quantities: dict[str, Quantity]
    stats: np.ndarray  # (N, Q) the spec's stat quantities

    @property
    def n(self) -> int:
        return len(self.active)

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    @property
    def attr_set(self) -> np.ndarray:
        """(N, number of attr:<q> features) their quantities, missing as 0 (for beam bounds)."""
        cols = [
            self.quantities[arg or ""].filled
            for base, arg in map(split_name, self.spec.set_names)
            if base == "attr"
        ]
        return np.stack(cols, axis=-1) if cols else np.zeros((self.n, 0))

    def empty(self, m: int = 1) -> SetState:
        n, q = self.n, self.stats.shape[1]
        zeros = np.zeros((m, n))
        return SetState(
            done=np.zeros((m, n), dtype=bool),
            n_done=np.zeros(m, dtype=np.int64),
            nbr_count=zeros,
            nbr_weight=zeros,
            corner_count=zeros,
            mindist=np.full((m, n), np.inf),
            waiting=np.repeat(self.precedence.sum(axis=0)[None, :], m, axis=0),
            pos_sum=np.zeros((m, 3)),
            q_sum=np.zeros((m, q)),
            q_count=np.zeros((m, q)),
            q_max=np.full((m, q), np.nan),
            q_min=np.full((m, q), np.nan),
            nbr_q=np.zeros((m, n, q)),
            nbr_q_count=np.zeros((m, n, q)),
        )

    def allowed(self, sets: SetState) -> np.ndarray:
        """(M, N): tasks that may come next: schedulable, not done, all predecessors done."""
        return self.active & ~sets.done & (sets.waiting == 0)

    def frontier(self, sets: SetState, allowed: np.ndarray) -> np.ndarray:
        """(M, N) allowed tasks touching a done task, or all allowed where none touches one."""
        touching = allowed & (sets.nbr_count > 0)
        return np.where(touching.any(axis=1, keepdims=True), touching, allowed)

    def set_features(self, sets: SetState, tasks: np.ndarray | None = None) -> np.ndarray:
        """(M, C, Fs) set features g(S, a) for every set in the batch and every task a of
        `tasks` (C task indices; all N by default): a window of the refinement needs its
        few tasks' features, not the whole part's."""
        m, n = sets.done.shape
        tasks = np.arange(n) if tasks is None else np.asarray(tasks, dtype=np.int64)
        if not self.spec.set_names:
            return np.zeros((m, len(tasks), 0))
        context = _SetContext(self, sets, tasks)
        out = np.empty((m, len(tasks), len(self.spec.set_names)))
        ranked = set()
        for base, (cols, table) in self.rank_tables.items():  # every rank column at once
            among = context.allowed if base == "rank" else context.frontier
            out[:, :, cols] = table.ranks(among, tasks).transpose(0, 2, 1)
            ranked.update(cols)
        for i, name in enumerate(self.spec.set_names):
            if i not in ranked:
                out[:, :, i] = context.column(name)
        return out

    @cached_property
    def rank_tables(self) -> dict[str, tuple[list[int], RankTable]]:
        """The `rank` and `frontier_rank` set columns (indices), each base's with the
        RankTable of their quantities."""
        out = {}
        for base in ("rank", "frontier_rank"):
            named = [(i, arg) for i, (b, arg) in enumerate(map(split_name, self.spec.set_names))
                     if b == base and arg is not None]  # fmt: skip
            if named:
                table = RankTable.of([self.quantities[q] for _, q in named], self.n)
                out[base] = ([i for i, _ in named], table)
        return out


class _SetContext:
    """One batch of sets, with the shared intermediates (allowed, frontier) computed once;
    its columns are those of the tasks `tasks`."""

    def __init__(self, part: PartFeatures, sets: SetState, tasks: np.ndarray) -> None:
        self.part, self.sets, self.tasks = part, sets, tasks
        self.started = (sets.n_done > 0)[:, None]
        self._allowed: np.ndarray | None = None
        self._frontier: np.ndarray | None = None

    @property
    def allowed(self) -> np.ndarray:
        if self._allowed is None:
            self._allowed = self.part.allowed(self.sets)
        return self._allowed

    @property
    def frontier(self) -> np.ndarray:
        if self._frontier is None:
            self._frontier = self.part.frontier(self.sets, self.allowed)
        return self._frontier

    def column(self, name: str) -> np.ndarray:
        base, arg = split_name(name)
        part, sets = self.part, self.sets
        if arg is None:
            return self._structure(base)
        q = part.quantities[f"tool={arg}" if base == "tool_early" else arg]
        present, filled = q.present[None, self.tasks], q.filled[None, self.tasks]
        if base in ("attr", "tool_early"):
            steps = float(part.n_active - 1)
            remaining = _safe_div(steps - sets.n_done.astype(np.float64), steps)
            return filled * remaining[:, None]
        if base == "first":
            return np.where(self.started, 0.0, filled)
        if base == "value":
            return np.repeat(filled, len(sets.n_done), axis=0)
        if base.startswith("vs_rest"):
            return np.where(present, filled - self._rest_stat(base, q), 0.0)
        col = part.spec.stat_quantities.index(arg)
        if base == "nbr_mean":
            at = self.tasks
            return _safe_div(sets.nbr_q[:, at, col], sets.nbr_q_count[:, at, col])
        count = sets.q_count[:, col : col + 1]
        stat = {
            "vs_done_mean": _safe_div(sets.q_sum[:, col : col + 1], count),
            "vs_done_max": sets.q_max[:, col : col + 1],
            "vs_done_min": sets.q_min[:, col : col + 1],
        }[base]
        return np.where(present & (count > 0), filled - np.where(count > 0, stat, 0.0), 0.0)

    def _rest_stat(self, base: str, q: Quantity) -> np.ndarray:
        """(M, 1) mean, max or min of a quantity over the tasks not yet done (0 if none)."""
        rest = self.part.active & ~self.sets.done & q.present[None, :]
        filled = q.filled[None, :]
        if base == "vs_rest_mean":
            return _safe_div((rest * filled).sum(1, keepdims=True), rest.sum(1, keepdims=True))
        if base == "vs_rest_max":
            stat = np.where(rest, filled, -np.inf).max(axis=1, keepdims=True)
        else:
            stat = np.where(rest, filled, np.inf).min(axis=1, keepdims=True)
        return np.where(rest.any(axis=1, keepdims=True), stat, 0.0)

    def _structure(self, base: str) -> np.ndarray:
        part, sets, at = self.part, self.sets, self.tasks
        if base == "nbr_done_count":
            return _safe_div(sets.nbr_count[:, at], part.adjacency.sum(axis=0).max())
        if base == "nbr_done_frac":
            return _safe_div(sets.nbr_count[:, at], part.adjacency.sum(axis=0)[None, at])
        if base == "dist_to_done":
            mindist = sets.mindist[:, at]
            near = np.where(np.isinf(mindist), 0.0, mindist)
            return np.minimum(near / part.diam, 1.0)
        if base == "on_frontier":
            return (sets.nbr_count[:, at] > 0).astype(np.float64)
        if base == "edge_done_share":
            return _safe_div(sets.nbr_weight[:, at], part.weights.sum(axis=0)[None, at])
        if base == "corner_done_frac":
            return _safe_div(sets.corner_count[:, at], part.corners.sum(axis=0)[None, at])
        centroid = _safe_div(sets.pos_sum, sets.n_done[:, None].astype(np.float64))
        gap = np.linalg.norm(part.positions[None, at, :] - centroid[:, None, :], axis=-1)
        return np.where(self.started, np.minimum(gap / part.diam, 1.0), 0.0)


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
    names = {q for f in spec.set_names if (q := quantity_of(f)) is not None}
    quantities = {q: Quantity.of(quantity(taskset, q)) for q in sorted(names)}
    tools = np.asarray(taskset.tools)
    for base, arg in map(split_name, spec.set_names):
        if base == "tool_early":
            quantities[f"tool={arg}"] = Quantity.of((tools == arg).astype(np.float64))
    stats = [quantities[q].values for q in spec.stat_quantities]
    return PartFeatures(
        spec=spec,
        pair=pair,
        active=schedulable(taskset),
        precedence=taskset.precedence.astype(np.int64),
        adjacency=taskset.adjacency.astype(np.float64),
        weights=taskset.neighbour_weights,
        corners=taskset.corner_neighbours.astype(np.float64),
        dist=dist,
        diam=diam,
        positions=pos,
        quantities=quantities,
        stats=np.stack(stats, axis=-1) if stats else np.zeros((n, 0)),
    )
