"""plate-b and plate-h cut to their first tasks, with two of the shipped demos of each cut
alike: a real training set (the shop-habit demonstrators' orders, not a model's) that fits in
seconds. The feedback tests' store and the inference benchmark's model are trained on it."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

CELLS = Path(__file__).resolve().parents[2] / "robots" / "cells"
PARTS = ("plate-b", "plate-h")


def write_small_plates(folder: Path, tasks: int = 10, demos_each: int = 2) -> list[Path]:
    """The cut part files in ``folder`` and their demos in ``folder``/demos.jsonl (neighbours
    and precedences to tasks cut away dropped); the part files."""
    kept: dict[str, list[str]] = {}
    for part_id in PARTS:
        doc = yaml.safe_load((CELLS / "parts" / "plates" / f"{part_id}.yaml").read_text())
        cut = doc["tasks"][:tasks]
        kept[part_id] = [t["id"] for t in cut]
        for t in cut:
            for relation in ("neighbors", "after"):
                t[relation] = [n for n in t.get(relation, []) if n in kept[part_id]]
        (folder / f"{part_id}.yaml").write_text(yaml.safe_dump({**doc, "tasks": cut}))
    demos: list[dict] = []
    for line in (CELLS / "demos" / "plates.jsonl").read_text().splitlines():
        demo = json.loads(line)
        ids = kept.get(demo["part"], [])
        if ids and sum(d["part"] == demo["part"] for d in demos) < demos_each:
            demos.append({**demo, "sequence": [t for t in demo["sequence"] if t in ids]})
    (folder / "demos.jsonl").write_text("".join(json.dumps(d) + "\n" for d in demos))
    return [folder / f"{part_id}.yaml" for part_id in PARTS]
