"""Writes the simulated demonstrations shipped with the example part families.

``python -m service.demo.demogen`` writes ``robots/cells/demos/{plates,molds}.jsonl`` (training:
every part but the one in the family's example cell) and ``…-heldout.jsonl`` (that part, for
judging a model on a part it never saw), each with a ``.meta.json`` that records who made each
demo, by which habit (sequencing.simulate.habits) with which parameters, the swap noise and the
seed, and marks the demos as simulated. The habits are shop rules, not the learner's reward
(the Boltzmann demonstrator, linear in the learner's own features, is for tests only), and a
fixed seed and start time make the files reproducible: the tests hold the shipped ones to them.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from robots import EXAMPLE_CELLS
from sequencing.simulate.habits import (
    Person,
    centre_columns,
    crest_first,
    rows_by_tool,
    write_habit_demos,
)
from service.learning.training import load_parts
from service.tasksets import part_taskset

DEMOS = EXAMPLE_CELLS / "demos"
TRAIN_PER_PART = 20
HELDOUT_DEMOS = 20
NOISE = 0.1  # swap probability per adjacent pair: a task done one place early or late
START = datetime(2026, 12, 12, 10, 0, tzinfo=UTC)  # the first line's recorded_at

# Who demonstrates each family (module doc of sequencing.simulate.habits): two people each,
# three demos in four by the first; the part of the family's example cell is held out.
FAMILIES: dict[str, tuple[str, tuple[Person, ...]]] = {
    "plates": (
        "plate-a",
        (
            Person("sim-driller-rows", rows_by_tool, {"rows_along": "long"}, 3, NOISE),
            Person("sim-driller-columns", rows_by_tool, {"rows_along": "short"}, 1, NOISE),
        ),
    ),
    "molds": (
        "mold-a",
        (
            Person("sim-laminator-crest", crest_first, {"attribute": "height"}, 3, NOISE),
            Person("sim-laminator-centre", centre_columns, {}, 1, NOISE),
        ),
    ),
}


def write_all(root: Path = DEMOS) -> list[Path]:
    root.mkdir(parents=True, exist_ok=True)
    written = []
    for seed, (family, (heldout, people)) in enumerate(sorted(FAMILIES.items()), start=1):
        parts = load_parts(EXAMPLE_CELLS / "parts" / family)
        train = [part_taskset(p) for pid, p in parts.items() if pid != heldout]
        test = [part_taskset(parts[heldout])]
        for name, tasksets, count, offset in (
            (family, train, TRAIN_PER_PART, 0),
            (f"{family}-heldout", test, HELDOUT_DEMOS, 100),
        ):
            path = root / f"{name}.jsonl"
            write_habit_demos(people, tasksets, count, seed + offset, START, path)
            written += [path, path.with_suffix(".meta.json")]
    return written


if __name__ == "__main__":
    for p in write_all():
        print(p)
