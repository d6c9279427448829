"""The habits of the simulated people behind the shipped example demos, and the files they write.

A habit is a rule (`sequencing.simulate.rules`) stated the way a driller or a laminator states
it; a `Person` follows one habit with swap noise. They were written from shop practice, not
from the learner's features, so that the demos test the learner rather than echo its model:

- drillers: the four tooling holes first (the plate is pinned on them), then tool by tool, the
  smallest diameter first (no tool goes back in the spindle), each tool's holes in serpentine
  rows from the datum corner, along the plate's long axis (or across it);
- laminators: the highest region of the mold first and then always the highest region touching
  what is laid (air and wrinkles pushed down and out), or the centre column across the mold
  first and then the columns beside it, alternating sides, each swept back and forth.

Each family's demos come from two people, three demos in four by the first, interleaved; every
line names its person, and the metadata file beside the demos records each habit with its
parameters, the noise, the seed and the count per part and person.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from sequencing.simulate import rules
from sequencing.simulate.rules import Keys, Rule
from sequencing.tasks import TaskSet


def tool_rank(taskset: TaskSet, attribute: str = "diameter") -> np.ndarray:
    """Per task, its tool's rank: tools by the mean `attribute` of their tasks, smallest first
    (by name where a part lacks the attribute or two tools tie)."""
    value = taskset.attributes.get(attribute, np.zeros(taskset.n))
    tools = sorted(
        set(taskset.tools),
        key=lambda t: (float(np.nanmean(value[[x == t for x in taskset.tools]])), t),
    )
    rank_of = {tool: i for i, tool in enumerate(tools)}
    return np.array([rank_of[t] for t in taskset.tools], dtype=float)


def _serpentine_within(group: np.ndarray, row: np.ndarray, along: np.ndarray) -> np.ndarray:
    """Sweep key per task: `along`, reversed on every other row of the task's own group (so a
    group that skips rows still turns at the end of each row it has)."""
    sweep = np.empty(len(group))
    for g in np.unique(group):
        mine = group == g
        rank = np.searchsorted(np.unique(row[mine]), row[mine])
        sweep[mine] = np.where(rank % 2 == 0, 1.0, -1.0) * along[mine]
    return sweep


def rows_by_tool(rows_along: str = "long") -> Rule:
    """Tooling holes first (the four nearest the corners, opposite corners in turn), then tool
    by tool, smallest diameter first; each tool's holes in serpentine rows from the datum
    corner (low x, low y), rows along the part's long axis (rows_along "long") or across it
    ("short"). Rows are bands half a pitch apart (`rules.bands`)."""
    if rows_along not in ("long", "short"):
        raise ValueError(f"rows_along must be 'long' or 'short', got {rows_along!r}")

    def prepare(taskset: TaskSet) -> Keys:
        long_axis = rules.long_axis(taskset)
        along = long_axis if rows_along == "long" else 1 - long_axis
        xy = taskset.positions[:, :2]
        tooling = rules.tack_tasks(taskset)
        tack = np.full(taskset.n, float(len(tooling)))
        tack[tooling] = np.arange(len(tooling))
        group = tool_rank(taskset)
        group[tooling] = -1.0  # done first: the rows of each tool start after them
        row = rules.bands(xy[:, 1 - along], 0.5 * rules.spacing(taskset))
        sweep = _serpentine_within(group, row, xy[:, along])
        return lambda done, last: (tack, group, row, sweep)

    return Rule(f"rows-by-tool-{rows_along}", prepare)


def crest_first(attribute: str = "height") -> Rule:
    """The highest region first, then always the highest region touching what is laid
    (`rules.greedy_attribute` on `attribute`)."""
    return rules.greedy_attribute(attribute)


def centre_columns() -> Rule:
    """The column across the mold nearest its centre first, then the columns beside it, the
    low side and the high side of the long axis in turn, moving outward; each column swept
    across the mold, back and forth from column to column (columns by `rules.columns_across`)."""

    def prepare(taskset: TaskSet) -> Keys:
        column, across = rules.columns_across(taskset)
        along = taskset.positions[:, rules.long_axis(taskset)]
        centre = (along.min() + along.max()) / 2
        middle = column[np.argmin(np.abs(along - centre))]
        offset = column - middle  # 0, -1, +1, -2, +2, ...: the visiting rank 2|o| - (o < 0)
        visit = 2 * np.abs(offset) - (offset < 0)
        sweep = np.where(np.searchsorted(np.unique(visit), visit) % 2 == 0, 1.0, -1.0) * across
        return lambda done, last: (visit, sweep)

    return Rule("centre-columns", prepare)


@dataclass(frozen=True)
class Person:
    """A simulated demonstrator: one habit (a rule factory and its parameters), swap noise."""

    label: str
    habit: Callable[..., Rule]
    parameters: dict[str, Any] = field(default_factory=dict)
    share: int = 1  # demos in each round of `interleave`
    noise: float = 0.1  # swap probability per adjacent pair (rules.demonstrate)

    def rule(self) -> Rule:
        return self.habit(**self.parameters)

    def describe(self) -> dict[str, Any]:
        doc = " ".join((self.habit.__doc__ or "").split())
        return {
            "demonstrator": self.label,
            "habit": self.rule().name,
            "made_by": f"{self.habit.__module__}.{self.habit.__name__}",
            "parameters": dict(self.parameters),
            "description": doc,
            "noise": {"model": "swap", "p": self.noise},
        }


def interleave(people: Sequence[Person], count: int) -> list[Person]:
    """Who makes each of `count` demos of a part: people in proportion to their shares, spread
    through the file (each next demo to the person furthest behind their share)."""
    total = sum(p.share for p in people)
    made = [0] * len(people)
    out = []
    for i in range(count):
        behind = [p.share * (i + 1) / total - m for p, m in zip(people, made, strict=True)]
        k = int(np.argmax(behind))
        made[k] += 1
        out.append(people[k])
    return out


def write_habit_demos(
    people: Sequence[Person],
    tasksets: Sequence[TaskSet],
    per_part: int,
    seed: int,
    start: datetime,
    jsonl_path: str | Path,
) -> dict[str, Any]:
    """Write `per_part` demos of each part (`interleave` says by whom) to `jsonl_path` and
    their metadata beside it (suffix ``.meta.json``); returns the metadata.

    Lines are one second apart from `start` (a demo is identified by part, order, person and
    time, so two equal orders stay two demos); a fixed start makes the files reproducible.
    """
    jsonl_path = Path(jsonl_path)
    rng = np.random.default_rng(seed)
    parts = []
    line_number = 0
    with jsonl_path.open("w") as out:
        for ts in tasksets:
            by: dict[str, int] = {p.label: 0 for p in people}
            ruled = {p.label: p.rule() for p in people}
            for person in interleave(people, per_part):
                order = rules.demonstrate(ts, ruled[person.label], rng, person.noise)
                recorded = start + timedelta(seconds=line_number)
                line_number += 1
                line = {
                    "part": ts.part_id,
                    "sequence": [ts.ids[i] for i in order],
                    "demonstrator": person.label,
                    "recorded_at": _iso(recorded),
                    "simulated": True,
                    "sampler": "rule",
                }
                out.write(json.dumps(line) + "\n")
                by[person.label] += 1
            parts.append({"part": ts.part_id, "demos": per_part, "by": by})
    metadata = {
        "simulated": True,
        "sampler": "rule: each demonstrator's habit, then swap noise (sequencing.simulate)",
        "demos_file": jsonl_path.name,
        "seed": seed,
        "demonstrators": [p.describe() for p in people],
        "created_at": _iso(start),
        "parts": parts,
    }
    jsonl_path.with_suffix(".meta.json").write_text(json.dumps(metadata, indent=2) + "\n")
    return metadata


def _iso(moment: datetime) -> str:
    return moment.isoformat().replace("+00:00", "Z")
