"""The shipped example files are exactly what the generator writes."""

from __future__ import annotations

from pathlib import Path

from robots import EXAMPLE_CELLS as CELLS
from robots.examples.cells import write_all


def test_shipped_examples_are_current(tmp_path: Path) -> None:
    for path in write_all(tmp_path):
        shipped = CELLS / path.relative_to(tmp_path)
        assert shipped.is_file(), f"{shipped} is missing: run python -m robots.examples.cells"
        assert shipped.read_bytes() == path.read_bytes(), f"{shipped} differs from the generator"
