"""The start model: which task comes first, and from which corner or datum.

An order's first task decides much of the rest (a row-by-row order begun at the wrong corner
is wrong at every position), and there is one first step a demo, so it has its own small
model rather than one step among many of the step model. It is a conditional logit over the
allowed tasks at the first step, on columns built from *sources*: each quantity's first-task
value q_a (`first:<q>`) and the task's coordinate along the long and the short side of the
part's x-y bounding box (`value:@long-side`, `value:@short-side`: the part's own frame, so
"the low end of the long side" transfers between parts turned either way). Per source: the
value itself, whether it is the highest or the lowest of the allowed tasks (`top:`,
`bottom:`: "start at the highest curvature"), and whether it lies in the band at either
extreme (`upper:`, `lower:`: within BAND_SHARE of the allowed tasks' range of a quantity, or
within half the part's pitch of a side's extreme: "in the first column", "among the least
open tasks"), and whether it lies within a bound learned from the demos (`atmost:`,
`atleast:`: "among the tasks at most this open", the bound one of the demos' own first-task
values, fitted with the list below); beside them the nearness to each corner of the bounding
box in metres (`datum:<corner>`: "start at the lower left corner"). An L1 path keeps it sparse
(it leaves the bounded columns out: their bound is the list's). Beside the path, a decision
list of at most two columns ("in the first column, then the nearest to the lower left
corner"; "among the tasks at most so open, the nearest the centre"), fitted by counting
first tasks right: with one first step a part, a handful of examples picks one column more
reliably than it weighs many. The path's strength
or the list is chosen by leave-one-part-out first-task hits (`families`: the list where it is
within one standard error of the best, else the path's best strength); the list is kept
as weights (the second key's small enough to break only the first's ties), so a model file
holds either the same way, with the bounds beside the weights (`StartWeights`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sequencing.choices import Choices, Evidence, candidate_rows
from sequencing.features import FeatureSpec, compile_part
from sequencing.history import History
from sequencing.rollout import start
from sequencing.selection import fit_l1, lambda_max
from sequencing.tasks import TaskSet

PATH = np.geomspace(0.5, 1e-3, 6)  # L1 strengths / λ_max
CORNERS = {"x0y0": (0.0, 0.0), "x1y1": (1.0, 1.0), "x0y1": (0.0, 1.0), "x1y0": (1.0, 0.0)}
TIE = 1e-9
SECOND_KEY = 1e-6  # a decision list's second key as a weight: it breaks the first's ties only
# scores within this tie: the second key's TIE at its weight (a list's second key told two
# tasks 1e-4 apart on its scale from each other, but a score tie of TIE called them level)
SCORE_TIE = TIE * SECOND_KEY


SIDES = ("@long-side", "@short-side")
KINDS = ("top", "bottom", "upper", "lower")  # the columns of a source beside its value
BOUNDED = ("atmost", "atleast")  # a source's columns within a learned bound (module doc)
MAX_BOUNDS = 8  # bounds tried per bounded column: the demos' first-task values, thinned
BAND_SHARE = 0.2  # a quantity's band at an extreme: this share of the allowed tasks' range
BAND_PITCHES = 0.5  # a side's band at an extreme: this many pitches (a row, not the next)


@dataclass(frozen=True, eq=False)
class StartWeights:
    """A fitted start model: (S,) weights over `start_names` and the bound of each bounded
    column they weigh (`bounds`, by column name). A plain value, not an ndarray subclass: the
    bounds cannot be dropped by numpy arithmetic, and it pickles as its two fields. No ``==``:
    arrays compare elementwise (compare `weights` and `bounds`)."""

    weights: np.ndarray
    bounds: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.array(self.weights, dtype=np.float64)  # a copy: the caller's array stays its own
        if w.ndim != 1:
            raise ValueError(f"start weights: expected one weight a column, got shape {w.shape}")
        w.flags.writeable = False
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "bounds", {n: float(b) for n, b in self.bounds.items()})


def start_names(first: Sequence[str]) -> tuple[str, ...]:
    """The start model's columns built from the `first:<q>` features named, the sides and
    the corners."""
    names: list[str] = []
    for source, value in [
        *((n.partition(":")[2], n) for n in first),
        *((s, f"value:{s}") for s in SIDES),
    ]:
        names += [value, *(f"{kind}:{source}" for kind in (*KINDS, *BOUNDED))]
    return (*names, *(f"datum:{c}" for c in CORNERS))


def _value_of(names: Sequence[str]) -> dict[int, int]:
    """Each bounded column's index -> its source's value column (`start_names`' blocks)."""
    out: dict[int, int] = {}
    value = 0
    for i, n in enumerate(names):
        kind = n.partition(":")[0]
        if kind in BOUNDED:
            out[i] = value
        elif kind not in KINDS:
            value = i
    return out


def _within(v: np.ndarray, kind: str, bound: float) -> np.ndarray:
    """1 where a value lies within a bound: at most it (`atmost`), at least it (`atleast`)."""
    return (v <= bound + TIE if kind == "atmost" else v >= bound - TIE).astype(float)


def bounded_columns(x: np.ndarray, names: Sequence[str], bounds: Mapping[str, float]) -> np.ndarray:
    """The start columns `x` (C, S) with each bounded column of `bounds` filled in from its
    source's value (0 where it has no bound)."""
    if not bounds:
        return x
    out = x.copy()
    for i, value in _value_of(names).items():
        if names[i] in bounds:
            out[:, i] = _within(x[:, value], names[i].partition(":")[0], bounds[names[i]])
    return out


def datums(taskset: TaskSet) -> np.ndarray:
    """(N, 4) nearness of each task to each corner of the tasks' x-y bounding box, in metres:
    1 - distance / the largest such distance (1 at the corner)."""
    xy = taskset.positions[:, :2]
    low, high = xy.min(axis=0), xy.max(axis=0)
    cols = []
    for cx, cy in CORNERS.values():
        corner = np.array([low[0] if cx == 0 else high[0], low[1] if cy == 0 else high[1]])
        d = np.linalg.norm(xy - corner, axis=1)
        cols.append(1.0 - d / d.max() if d.max() > 0 else np.ones(len(d)))
    return np.stack(cols, axis=1)


def sides(taskset: TaskSet) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) each task's coordinate along the long and the short side of the tasks' x-y
    bounding box (x first on a square box), 0 at its low end and 1 at its high end; and (2,)
    the side bands' widths on that scale (BAND_PITCHES of the part's pitch, the median
    distance from a task to its nearest other)."""
    xy = taskset.positions[:, :2]
    low, high = xy.min(axis=0), xy.max(axis=0)
    long = 0 if high[0] - low[0] >= high[1] - low[1] else 1
    span = (high - low)[[long, 1 - long]]
    coords = np.divide(xy - low, high - low, out=np.zeros_like(xy), where=high > low)
    if len(xy) < 2:
        return coords[:, [long, 1 - long]], np.zeros(2)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    np.fill_diagonal(d, np.inf)
    pitch = float(np.median(d.min(axis=1)))
    band = np.divide(BAND_PITCHES * pitch, span, out=np.zeros(2), where=span > 0)
    return coords[:, [long, 1 - long]], band


def _source_columns(v: np.ndarray, band: float) -> list[np.ndarray]:
    """A source's columns over one first step's candidates: value, top, bottom, upper and
    lower band (`band` wide, in the value's units)."""
    high, low = v.max(), v.min()
    return [
        v,
        (v >= high - TIE).astype(float),
        (v <= low + TIE).astype(float),
        (v >= high - band - TIE).astype(float),
        (v <= low + band + TIE).astype(float),
    ]


def start_columns(
    values: np.ndarray, side: np.ndarray, band: np.ndarray, datum: np.ndarray
) -> np.ndarray:  # fmt: skip
    """(C, S) start columns of one first step's C candidates from their (C, Q) first-task
    values of the `first` features (0 where missing), their (C, 2) `sides` coordinates with
    the sides' band widths, and their (C, 4) `datums`; the bounded columns are 0 (their
    bounds are a fitted model's, `bounded_columns`)."""
    cols: list[np.ndarray] = []
    unbound = [np.zeros(len(values))] * len(BOUNDED)
    for j in range(values.shape[1]):
        v = values[:, j]
        cols += [*_source_columns(v, BAND_SHARE * (v.max() - v.min())), *unbound]
    for j in range(side.shape[1]):
        cols += [*_source_columns(side[:, j], float(band[j])), *unbound]
    return np.concatenate([np.stack(cols, axis=1), datum], axis=1)


def _first_rows(taskset: TaskSet, first: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The tasks that may come first on a part, and their start columns."""
    part = compile_part(taskset, FeatureSpec(first))
    x, ok = candidate_rows(part, start(part, 1), History.empty(1), ())
    allowed = np.flatnonzero(ok[0])
    side, band = sides(taskset)
    return allowed, start_columns(x[0, allowed], side[allowed], band, datums(taskset)[allowed])


class StartData:
    """The first steps of the demos over the start columns, and the L1 path. Keys are the
    feature choice's folds' (a part, or part#demo for a single part)."""

    def __init__(
        self, tasksets: Sequence[TaskSet], demos: Mapping[str, np.ndarray], keys: Sequence[str],
        quantities: Sequence[str],
    ) -> None:  # fmt: skip
        self.first = tuple(f"first:{q}" for q in quantities)
        self.names = start_names(self.first)
        self.value_of = _value_of(self.names)
        by_id = {ts.part_id: ts for ts in tasksets}
        self.steps: dict[str, Choices] = {}
        # per key: its part's one first step's candidates and each demo's row among them
        self.blocks: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for key in keys:
            part_id, _, j = key.partition("#")
            orders = demos[part_id][int(j) : int(j) + 1] if j else demos[part_id]
            allowed, x = _first_rows(by_id[part_id], self.first)
            chosen = (
                [int(np.searchsorted(allowed, o[0])) for o in orders] if len(allowed) > 1 else []
            )
            self.steps[key] = Choices.stack(part_id, [x] * len(chosen), chosen, len(self.names))
            self.blocks[key] = (x, np.array(chosen, dtype=np.int64))
        every = Evidence(list(self.steps.values()))
        live = self.count(keys) > 0
        self.scale = every.scale() if live else np.zeros(len(self.names))
        self.path = (lambda_max(every, self.scale) if live else 0.0) * PATH

    @property
    def choices(self) -> int:
        """How many start models the folds compare: the list, then the path's strengths from
        the strongest (the folds take the list within one standard error of the best: with
        a handful of first steps, two columns that fit are likelier to transfer than a
        weighing of many that fits a fold more)."""
        return len(self.path) + 1

    def fit_at(self, keys: Sequence[str], i: int) -> StartWeights:
        """The i-th start model (`choices`) fitted on the first steps of `keys`."""
        return self.fit_list(keys) if i == 0 else self.fit(keys, float(self.path[i - 1]))

    def fit_list(self, keys: Sequence[str]) -> StartWeights:
        """(S,) the decision list (module doc) with the most first tasks right on `keys`, as
        weights: every pair of signed columns is tried (a first key alone where a second
        adds nothing; then the earlier columns, the highest value before the lowest); then
        every bounded first key (`_bounded_list`), kept where it gets more right."""
        s = len(self.names)
        w = np.zeros(s)

        hits = np.zeros((2 * s, 2 * s))
        for key in keys:  # (K, K): the top of key 1, then of key 2 among it
            x, chosen = self.blocks[key]
            if not len(chosen):
                continue
            v = np.concatenate([x, -x], axis=1)
            first = v >= v.max(axis=0) - TIE
            second = np.where(first[:, :, None], v[:, None, :], -np.inf)
            top = second >= second.max(axis=0) - TIE
            hits += (top[chosen] / top.sum(axis=0)).sum(axis=0)
        if not hits.any():
            return StartWeights(w)
        best = float(hits.max())
        hits[np.diag_indices_from(hits)] += TIE  # a single key on a tie
        # lists equally right: those with a datum of the part (one people measure from)
        # before those that happen to fit as well (say the lowest boundary distance)
        datum = self._datums()
        hits += 0.5 * TIE * (datum[:, None] | datum[None, :])
        # then a source's value as the second key before its top, bottom or bands: where
        # "the nearest the centre of all" breaks the first key's ties, "the nearest the
        # centre among them" breaks them the same way, and it breaks them where the other
        # cannot (the nearest of all is not among them)
        hits += 0.25 * TIE * np.tile(self._graded(), 2)[None, :]
        bounded = self._bounded_list(keys, best)
        if bounded is not None:
            return bounded
        k1, k2 = np.unravel_index(int(np.argmax(hits)), hits.shape)
        for k, size in ((k1, 1.0), (k2, SECOND_KEY)):
            if size == 1.0 or k2 != k1:
                w[k % s] += size * (1.0 if k < s else -1.0)
        return StartWeights(w)

    def _datums(self) -> np.ndarray:
        """(2S,) the signed columns that measure from a datum of the part's bounding box: the
        nearness to a corner, and the lowest distance from its centre (`@centre`)."""
        s = len(self.names)
        near = np.array([n.startswith("datum:") for n in self.names])
        centre = np.array([n == "first:@centre" for n in self.names])
        return np.concatenate([near, centre]) if s else np.zeros(0, dtype=bool)

    def _graded(self) -> np.ndarray:
        """(S,) the columns that grade tasks (values, datums), not pick a top or a band."""
        return np.array([n.partition(":")[0] not in (*KINDS, *BOUNDED) for n in self.names])

    def _bounded_list(self, keys: Sequence[str], plain: float) -> StartWeights | None:
        """The best list whose first key is a bounded column at one of the `keys`' demos'
        first-task values of its source (at most MAX_BOUNDS of them, evenly among the
        sorted values), whose second key is a graded column (`_graded`, either sign): None
        unless it gets more first tasks right than `plain`, the best unbounded list's. Lists
        equally right: a datum (`_datums`) as the second key first, then the loosest bound
        (the band holding the most of the demos' first tasks)."""
        cols = list(self.value_of.items())
        candidates: list[tuple[int, int, float, float]] = []  # (column, value, bound, looseness)
        for i, value in cols:
            kind = self.names[i].partition(":")[0]
            seen = np.unique(np.concatenate(
                [np.zeros(0), *(self.blocks[k][0][self.blocks[k][1], value] for k in keys)]
            ))  # fmt: skip
            if len(seen) > MAX_BOUNDS:
                seen = seen[
                    np.unique(np.linspace(0, len(seen) - 1, MAX_BOUNDS).round().astype(int))
                ]
            for r, b in enumerate(seen if kind == "atmost" else seen[::-1]):
                candidates.append((i, value, float(b), r / max(len(seen), 1)))
        if not candidates:
            return None
        graded = np.flatnonzero(self._graded())
        second_cols = np.concatenate([graded, graded + len(self.names)])

        def tops(x: np.ndarray) -> np.ndarray:
            inside = np.stack(
                [
                    _within(x[:, v], self.names[i].partition(":")[0], b) > 0
                    for i, v, b, _ in candidates
                ],
                axis=1,
            )
            return inside | ~inside.any(axis=0)  # none within: every task ties on the key

        hits = np.zeros((len(candidates), len(second_cols)))
        for key in keys:
            x, chosen = self.blocks[key]
            if not len(chosen):
                continue
            v = np.concatenate([x, -x], axis=1)[:, second_cols]
            second = np.where(tops(x)[:, :, None], v[:, None, :], -np.inf)
            top = second >= second.max(axis=0) - TIE
            hits += (top[chosen] / top.sum(axis=0)).sum(axis=0)
        if float(hits.max()) <= plain + TIE:
            return None
        datum = self._datums()[second_cols]
        loose = np.array([c[3] for c in candidates])
        score = hits + 0.5 * TIE * datum[None, :] + 0.25 * TIE * loose[:, None]
        c1, c2 = np.unravel_index(int(np.argmax(score)), score.shape)
        i, _, bound, _ = candidates[c1]
        w = np.zeros(len(self.names))
        w[i] = 1.0
        k = int(second_cols[c2])
        w[k % len(self.names)] += SECOND_KEY * (1.0 if k < len(self.names) else -1.0)
        return StartWeights(w, {self.names[i]: bound})

    def count(self, keys: Sequence[str]) -> int:
        return sum(self.steps[k].steps for k in keys)

    def fit(self, keys: Sequence[str], strength: float) -> StartWeights:
        """(S,) weights on the first steps of `keys` at an L1 strength (no bounded columns:
        their columns are 0 here, so the path leaves them out)."""
        if not self.count(keys):
            return StartWeights(np.zeros(len(self.names)))
        evidence = Evidence([self.steps[k] for k in keys])
        return StartWeights(fit_l1(evidence, strength, self.scale, np.zeros(len(self.names))))

    def hits(self, keys: Sequence[str], w: StartWeights) -> tuple[float, int]:
        """(first tasks right, first steps) of weights on the parts `keys`; a first task
        tied with others at the top counts as the chance of picking it among them (all
        weights zero is a guess, not a hit)."""
        right, count = 0.0, 0
        for k in keys:
            x, chosen = self.blocks[k]
            if not len(chosen):
                continue
            scores = bounded_columns(x, self.names, w.bounds) @ w.weights
            top = scores >= scores.max() - SCORE_TIE
            right += float((top[chosen] / int(top.sum())).sum())
            count += len(chosen)
        return right, count

    def record(self, w: StartWeights, chosen: int, cv: Sequence[float]) -> dict[str, Any] | None:
        """training.decoding.start: the nonzero weights, what they are built from, the bounds
        of the bounded columns they weigh, which of the `choices` they are and the CV of each
        (the list's, then the path's)."""
        weights = {n: float(v) for n, v in zip(self.names, w.weights, strict=True) if v}
        if not weights:
            return None
        on_path = chosen > 0
        bounds = {n: b for n, b in w.bounds.items() if n in weights}
        return {
            "first": list(self.first),
            "weights": weights,
            **({"bounds": bounds} if bounds else {}),
            "kind": "L1 path" if on_path else "decision list",
            "strength": float(self.path[chosen - 1]) if on_path else 0.0,
            "path": [float(s) for s in self.path],
            "cv_first_task": [float(v) for v in cv],
        }


def record_bounds(record: Mapping[str, Any]) -> dict[str, float]:
    """A start record's bounds, one finite number for each bounded column it weighs."""
    bounds = record.get("bounds") or {}
    if not isinstance(bounds, Mapping) or not all(
        isinstance(b, (int, float)) and np.isfinite(b) for b in bounds.values()
    ):
        raise ValueError("training.decoding.start.bounds: expected a number by column name")
    weighed = {n for n in record["weights"] if n.partition(":")[0] in BOUNDED}
    if weighed - set(bounds):
        missing = ", ".join(sorted(weighed - set(bounds)))
        raise ValueError(f"training.decoding.start.bounds: no bound for {missing}")
    return {n: float(b) for n, b in bounds.items()}


def start_task(record: Mapping[str, Any] | None, taskset: TaskSet) -> int | None:
    """The start model's first task on a part (None without a start model)."""
    if not record:
        return None
    first = tuple(record["first"])
    allowed, x = _first_rows(taskset, first)
    if not len(allowed):
        return None
    names = start_names(first)
    w = np.array([record["weights"].get(n, 0.0) for n in names])
    x = bounded_columns(x, names, record_bounds(record))
    return int(allowed[int(np.argmax(x @ w))])
