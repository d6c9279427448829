"""Writes the simulated demonstrations shipped with the example part families.

``python -m service.demo.demogen`` writes ``robots/cells/demos/{plates,molds}.jsonl`` (training:
every part but the one in the family's example cell) and ``…-heldout.jsonl`` (that part, for
judging a model on a part it never saw), each with a ``.meta.json`` that records the
demonstrator's hidden weights, temperature and seed and marks the demos as simulated.
"""

from __future__ import annotations

from pathlib import Path

from robots import EXAMPLE_CELLS
from sequencing.simulate.demonstrator import Demonstrator, write_demos
from service.learning.training import load_parts
from service.tasksets import part_taskset

DEMOS = EXAMPLE_CELLS / "demos"
TRAIN_PER_PART = 20
HELDOUT_DEMOS = 20

# What the simulated people prefer: short hops, few tool changes, rows swept along the
# part, holes next to done ones (plates); outward from the crest, neighbours first, little
# change of approach angle and height (molds).
FAMILIES = {
    "plates": (
        "plate-a",
        Demonstrator(
            weights={
                "travel": -6.0,
                "tool_change": -4.0,
                "axis_sweep": 1.5,
                "nbr_done_frac": 1.0,
                "dist_to_done": -2.0,
            },
            temperature=1.0,
            name="driller",
        ),
    ),
    "molds": (
        "mold-a",
        Demonstrator(
            weights={
                "travel": -4.0,
                "tool_change": -3.0,
                "approach_change": -2.0,
                "height_change": -2.0,
                "nbr_done_frac": 2.5,
                "dist_to_done": -3.0,
            },
            temperature=1.0,
            name="laminator",
        ),
    ),
}


def write_all(root: Path = DEMOS) -> list[Path]:
    root.mkdir(parents=True, exist_ok=True)
    written = []
    for seed, (family, (heldout, demonstrator)) in enumerate(sorted(FAMILIES.items()), start=1):
        parts = load_parts(EXAMPLE_CELLS / "parts" / family)
        train = [part_taskset(p) for pid, p in parts.items() if pid != heldout]
        test = [part_taskset(parts[heldout])]
        for name, tasksets, count, offset in (
            (family, train, TRAIN_PER_PART, 0),
            (f"{family}-heldout", test, HELDOUT_DEMOS, 100),
        ):
            path = root / f"{name}.jsonl"
            write_demos(demonstrator, tasksets, count, seed + offset, path)
            written += [path, path.with_suffix(".meta.json")]
    return written


if __name__ == "__main__":
    for p in write_all():
        print(p)
