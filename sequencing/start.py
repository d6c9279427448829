"""The start model: which task comes first, and from which corner or datum.

An order's first task decides much of the rest (a row-by-row order begun at the wrong corner
is wrong at every position), and there is one first step a demo, so it has its own small
model rather than one step among many of the step model. It is a conditional logit over the
allowed tasks at the first step, on columns built from each quantity's first-task value
q_a (`first:<q>`): the value itself, whether it is the highest or the lowest of the allowed
tasks (`top:<q>`, `bottom:<q>`: "start at the highest curvature", ties then broken by the
other columns), and the nearness to each corner of the part's x-y extent in scaled
coordinates (`datum:<corner>`, from `@x` and `@y`: "start at the lower left corner"). An L1
path keeps it sparse, its strength chosen by leave-one-part-out first-task hits
(`families`).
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


def start_names(first: Sequence[str]) -> tuple[str, ...]:
    """The start model's columns built from the `first:<q>` features named."""
    names: list[str] = []
    for name in first:
        q = name.partition(":")[2]
        names += [name, f"top:{q}", f"bottom:{q}"]
    if "first:@x" in first and "first:@y" in first:
        names += [f"datum:{c}" for c in CORNERS]
    return tuple(names)


def start_columns(values: np.ndarray, first: Sequence[str]) -> np.ndarray:
    """(C, S) start columns of one first step's C candidates from their (C, Q) first-task
    values of the `first` features (0 where missing)."""
    cols = []
    for j in range(len(first)):
        v = values[:, j]
        cols += [v, (v >= v.max() - TIE).astype(float), (v <= v.min() + TIE).astype(float)]
    if "first:@x" in first and "first:@y" in first:
        xy = values[:, [list(first).index("first:@x"), list(first).index("first:@y")]]
        for c in CORNERS.values():
            cols.append(1.0 - np.linalg.norm(xy - np.array(c), axis=1) / np.sqrt(2))
    return np.stack(cols, axis=1) if cols else np.zeros((len(values), 0))


def first_steps(c: Choices, columns: np.ndarray, first: Sequence[str]) -> Choices:
    """A part's first steps over the start columns, from the `columns` (the `first`
    features) of its demo steps."""
    keep = np.flatnonzero(c.first)
    blocks = [start_columns(c.x[c.step_of == s][:, columns], first) for s in keep]
    chosen = c.chosen_rows[keep] - c.starts[keep]
    return Choices.stack(c.part_id, blocks, chosen, len(start_names(first)), np.zeros(len(keep)))


class StartData:
    """The first steps of every part's demos over the start columns, and the L1 path."""

    def __init__(self, data: Mapping[str, Choices], layout: Sequence[str]) -> None:
        cols = [i for i, n in enumerate(layout) if n.startswith("first:")]
        self.first = tuple(layout[i] for i in cols)
        self.names = start_names(self.first)
        index = np.array(cols, np.int64)
        self.steps = {k: first_steps(c, index, self.first) for k, c in data.items()}
        every = Evidence(list(self.steps.values()))
        self.scale = every.scale() if self.count(list(self.steps)) else np.zeros(len(self.names))
        top = lambda_max(every, self.scale) if self.count(list(self.steps)) else 0.0
        self.path = top * PATH

    def count(self, keys: Sequence[str]) -> int:
        return sum(self.steps[k].steps for k in keys)

    def fit(self, keys: Sequence[str], strength: float) -> np.ndarray:
        """(S,) weights on the first steps of `keys` at an L1 strength."""
        if not self.names or not self.count(keys):
            return np.zeros(len(self.names))
        evidence = Evidence([self.steps[k] for k in keys])
        return fit_l1(evidence, strength, self.scale, np.zeros(len(self.names)))

    def hits(self, keys: Sequence[str], w: np.ndarray) -> tuple[int, int]:
        """(first tasks right, first steps) of weights on the parts `keys`."""
        right = count = 0
        for k in keys:
            c = self.steps[k]
            for s in range(c.steps):
                scores = c.x[c.step_of == s] @ w
                right += int(scores[c.chosen_rows[s] - c.starts[s]] >= scores.max() - TIE)
                count += 1
        return right, count

    def record(self, w: np.ndarray, strength: float, cv: Sequence[float]) -> dict[str, Any] | None:
        """training.decoding.start: the nonzero weights, what they are built from, the CV."""
        weights = {n: float(v) for n, v in zip(self.names, w, strict=True) if v}
        if not weights:
            return None
        return {
            "first": list(self.first),
            "weights": weights,
            "strength": strength,
            "path": [float(s) for s in self.path],
            "cv_first_task": [float(v) for v in cv],
        }


def start_task(record: Mapping[str, Any] | None, taskset: TaskSet) -> int | None:
    """The start model's first task on a part (None without a start model)."""
    if not record:
        return None
    first = tuple(record["first"])
    part = compile_part(taskset, FeatureSpec(first))
    x, ok = candidate_rows(part, start(part, 1), History.empty(1), ())
    allowed = np.flatnonzero(ok[0])
    if not len(allowed):
        return None
    names = start_names(first)
    w = np.array([record["weights"].get(n, 0.0) for n in names])
    scores = start_columns(x[0, allowed], first) @ w
    return int(allowed[int(np.argmax(scores))])
