"""The valid documents the fuzz tests start from: the shipped example files."""

from __future__ import annotations

import yaml

from robots import EXAMPLE_CELLS as CELLS

PLATE_A = CELLS / "parts" / "plates" / "plate-a.yaml"
MOLD_A = CELLS / "parts" / "molds" / "mold-a.yaml"


def cut_part(tasks: int) -> dict:
    """plate-a cut to its first tasks, without neighbours or precedence."""
    doc = yaml.safe_load(PLATE_A.read_text())
    kept = [
        {k: v for k, v in t.items() if k not in ("neighbors", "after")}
        for t in doc["tasks"][:tasks]
    ]
    return {**doc, "id": "plate-a-cut", "tasks": kept}
