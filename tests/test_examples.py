"""The shipped example files are exactly what their generators write."""

from __future__ import annotations

from pathlib import Path

from robots import EXAMPLE_CELLS as CELLS
from robots.examples.cells import write_all
from service.demo import demogen


def test_shipped_examples_are_current(tmp_path: Path) -> None:
    for path in write_all(tmp_path):
        shipped = CELLS / path.relative_to(tmp_path)
        assert shipped.is_file(), f"{shipped} is missing: run python -m robots.examples.cells"
        assert shipped.read_bytes() == path.read_bytes(), f"{shipped} differs from the generator"


def test_shipped_demos_are_current_and_made_by_habits(tmp_path: Path) -> None:
    """The demo sets and their metadata are the habit demonstrators' (not the learner's
    Boltzmann demonstrator's), byte for byte: `python -m service.demo.demogen` remakes them."""
    written = demogen.write_all(tmp_path)
    assert len(written) == 8
    for path in written:
        shipped = demogen.DEMOS / path.name
        assert shipped.read_bytes() == path.read_bytes(), (
            f"{shipped} differs from the generator: run python -m service.demo.demogen"
        )
    meta = (demogen.DEMOS / "plates.meta.json").read_text()
    assert '"sampler": "rule' in meta and "weights" not in meta and "temperature" not in meta
