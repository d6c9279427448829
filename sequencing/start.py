"""The start model: which task comes first, and from which corner or datum.

An order's first task decides much of the rest (a row-by-row order begun at the wrong corner
is wrong at every position), and there is one first step a demo, so it has its own small
model rather than one step among many of the step model. It is a conditional logit over the
allowed tasks at the first step, on columns built from each quantity's first-task value
q_a (`first:<q>`): the value itself, whether it is the highest or the lowest of the allowed
tasks (`top:<q>`, `bottom:<q>`: "start at the highest curvature", ties then broken by the
other columns), and the nearness to each corner of the part's x-y extent in scaled
in metres (`datum:<corner>`: "start at the lower left corner"). An L1
path keeps it sparse. Beside the path, a decision list of at most two columns ("the highest
curvature, then the nearest to the lower left corner"), fitted by counting first tasks
right: with one first step a part, a handful of examples picks one column more reliably
than it weighs many. The path's strength or the list is chosen by leave-one-part-out
first-task hits (`families`); the list is kept as weights (the second key's small enough
to break only the first's ties), so a model file holds either the same way.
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


def start_names(first: Sequence[str]) -> tuple[str, ...]:
    """The start model's columns built from the `first:<q>` features named."""
    names: list[str] = []
    for name in first:
        q = name.partition(":")[2]
        names += [name, f"top:{q}", f"bottom:{q}"]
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


def start_columns(values: np.ndarray, datum: np.ndarray, first: Sequence[str]) -> np.ndarray:
    """(C, S) start columns of one first step's C candidates from their (C, Q) first-task
    values of the `first` features (0 where missing) and their (C, 4) `datums`."""
    cols = []
    for j in range(len(first)):
        v = values[:, j]
        cols += [v, (v >= v.max() - TIE).astype(float), (v <= v.min() + TIE).astype(float)]
    return np.concatenate([np.stack(cols, axis=1).reshape(len(values), -1), datum], axis=1)


def _first_rows(taskset: TaskSet, first: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The tasks that may come first on a part, and their start columns."""
    part = compile_part(taskset, FeatureSpec(first))
    x, ok = candidate_rows(part, start(part, 1), History.empty(1), ())
    allowed = np.flatnonzero(ok[0])
    return allowed, start_columns(x[0, allowed], datums(taskset)[allowed], first)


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
        """How many start models the folds compare: the path's strengths, then the list."""
        return len(self.path) + 1

    def fit_at(self, keys: Sequence[str], i: int) -> np.ndarray:
        """The i-th start model (`choices`) fitted on the first steps of `keys`."""
        return self.fit(keys, float(self.path[i])) if i < len(self.path) else self.fit_list(keys)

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
                top = scores >= scores.max() - TIE
                if top[c.chosen_rows[s] - c.starts[s]]:
                    right += 1.0 / int(top.sum())
                count += 1
        return right, count

    def record(self, w: np.ndarray, chosen: int, cv: Sequence[float]) -> dict[str, Any] | None:
        """training.decoding.start: the nonzero weights, what they are built from, which
        of the `choices` they are and the CV of each (the path's, then the list's)."""
        weights = {n: float(v) for n, v in zip(self.names, w, strict=True) if v}
        if not weights:
            return None
        on_path = chosen < len(self.path)
        return {
            "first": list(self.first),
            "weights": weights,
            "kind": "L1 path" if on_path else "decision list",
            "strength": float(self.path[chosen]) if on_path else 0.0,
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
