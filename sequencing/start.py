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
open tasks"); beside them the nearness to each corner of the bounding box in metres
(`datum:<corner>`: "start at the lower left corner"). An L1 path keeps it sparse. Beside the
path, a decision list of at most two columns ("in the first column, then the nearest to the
lower left corner"), fitted by counting first tasks right: with one first step a part, a
handful of examples picks one column more reliably than it weighs many. The path's strength
or the list is chosen by leave-one-part-out first-task hits (`families`: the list where it is
within one standard error of the best, else the path's best strength); the list is kept
as weights (the second key's small enough to break only the first's ties), so a model file
holds either the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
BAND_SHARE = 0.2  # a quantity's band at an extreme: this share of the allowed tasks' range
BAND_PITCHES = 0.5  # a side's band at an extreme: this many pitches (a row, not the next)


def start_names(first: Sequence[str]) -> tuple[str, ...]:
    """The start model's columns built from the `first:<q>` features named, the sides and
    the corners."""
    names: list[str] = []
    for source, value in [
        *((n.partition(":")[2], n) for n in first),
        *((s, f"value:{s}") for s in SIDES),
    ]:
        names += [value, *(f"{kind}:{source}" for kind in KINDS)]
    return (*names, *(f"datum:{c}" for c in CORNERS))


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
    the sides' band widths, and their (C, 4) `datums`."""
    cols: list[np.ndarray] = []
    for j in range(values.shape[1]):
        v = values[:, j]
        cols += _source_columns(v, BAND_SHARE * (v.max() - v.min()))
    for j in range(side.shape[1]):
        cols += _source_columns(side[:, j], float(band[j]))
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
        by_id = {ts.part_id: ts for ts in tasksets}
        self.steps: dict[str, Choices] = {}
        for key in keys:
            part_id, _, j = key.partition("#")
            orders = demos[part_id][int(j) : int(j) + 1] if j else demos[part_id]
            allowed, x = _first_rows(by_id[part_id], self.first)
            blocks, chosen = [], []
            for o in orders:
                if len(allowed) > 1:
                    blocks.append(x)
                    chosen.append(int(np.searchsorted(allowed, o[0])))
            self.steps[key] = Choices.stack(part_id, blocks, chosen, len(self.names))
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

    def fit_at(self, keys: Sequence[str], i: int) -> np.ndarray:
        """The i-th start model (`choices`) fitted on the first steps of `keys`."""
        return self.fit_list(keys) if i == 0 else self.fit(keys, float(self.path[i - 1]))

    def fit_list(self, keys: Sequence[str]) -> np.ndarray:
        """(S,) the decision list (module doc) with the most first tasks right on `keys`, as
        weights: every pair of signed columns is tried (a first key alone where a second
        adds nothing; then the earlier columns, the highest value before the lowest)."""
        w = np.zeros(len(self.names))
        hits = np.zeros((2 * len(self.names),) * 2)
        for c in (self.steps[k] for k in keys):
            for s in range(c.steps):
                x = c.x[c.step_of == s]
                v = np.concatenate([x, -x], axis=1)  # (C, K): each column, highest or lowest
                first = v >= v.max(axis=0) - TIE  # (C, K) the first key's top
                second = np.where(first[:, :, None], v[:, None, :], -np.inf)  # (C, K, K)
                top = second >= second.max(axis=0) - TIE
                hits += top[c.chosen_rows[s] - c.starts[s]] / top.sum(axis=0)
        if not hits.any():
            return w
        hits[np.diag_indices_from(hits)] += TIE  # a single key on a tie
        # lists equally right: those with a corner of the part (a datum people measure from)
        # before those that happen to fit as well (say the lowest boundary distance)
        datum = np.array([n.startswith("datum:") for n in self.names] + [False] * len(self.names))
        hits += 0.5 * TIE * (datum[:, None] | datum[None, :])
        # then a source's value as the second key before its top, bottom or bands: where
        # "the nearest the centre of all" breaks the first key's ties, "the nearest the
        # centre among them" breaks them the same way, and it breaks them where the other
        # cannot (the nearest of all is not among them)
        graded = np.tile([n.partition(":")[0] not in KINDS for n in self.names], 2)
        hits += 0.25 * TIE * graded[None, :]
        k1, k2 = np.unravel_index(int(np.argmax(hits)), hits.shape)
        for k, size in ((k1, 1.0), (k2, SECOND_KEY)):
            if size == 1.0 or k2 != k1:
                w[k % len(self.names)] += size * (1.0 if k < len(self.names) else -1.0)
        return w

    def count(self, keys: Sequence[str]) -> int:
        return sum(self.steps[k].steps for k in keys)

    def fit(self, keys: Sequence[str], strength: float) -> np.ndarray:
        """(S,) weights on the first steps of `keys` at an L1 strength."""
        if not self.count(keys):
            return np.zeros(len(self.names))
        evidence = Evidence([self.steps[k] for k in keys])
        return fit_l1(evidence, strength, self.scale, np.zeros(len(self.names)))

    def hits(self, keys: Sequence[str], w: np.ndarray) -> tuple[float, int]:
        """(first tasks right, first steps) of weights on the parts `keys`; a first task
        tied with others at the top counts as the chance of picking it among them (all
        weights zero is a guess, not a hit)."""
        right, count = 0.0, 0
        for k in keys:
            c = self.steps[k]
            for s in range(c.steps):
                scores = c.x[c.step_of == s] @ w
                top = scores >= scores.max() - SCORE_TIE
                if top[c.chosen_rows[s] - c.starts[s]]:
                    right += 1.0 / int(top.sum())
                count += 1
        return right, count

    def record(self, w: np.ndarray, chosen: int, cv: Sequence[float]) -> dict[str, Any] | None:
        """training.decoding.start: the nonzero weights, what they are built from, which
        of the `choices` they are and the CV of each (the list's, then the path's)."""
        weights = {n: float(v) for n, v in zip(self.names, w, strict=True) if v}
        if not weights:
            return None
        on_path = chosen > 0
        return {
            "first": list(self.first),
            "weights": weights,
            "kind": "L1 path" if on_path else "decision list",
            "strength": float(self.path[chosen - 1]) if on_path else 0.0,
            "path": [float(s) for s in self.path],
            "cv_first_task": [float(v) for v in cv],
        }


def start_task(record: Mapping[str, Any] | None, taskset: TaskSet) -> int | None:
    """The start model's first task on a part (None without a start model)."""
    if not record:
        return None
    first = tuple(record["first"])
    allowed, x = _first_rows(taskset, first)
    if not len(allowed):
        return None
    w = np.array([record["weights"].get(n, 0.0) for n in start_names(first)])
    return int(allowed[int(np.argmax(x @ w))])
