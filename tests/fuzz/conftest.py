"""Valid documents for the fuzz tests to break: a small UR5 cell with its part inline, the
shipped parts and demos, a trained model, and a plan of that cell."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from fuzzdocs import CELLS, MOLD_A, cut_part

from robots.robot import load_robot


@pytest.fixture(scope="session")
def work_dir(tmp_path_factory) -> Path:
    """A folder with the mold part and its mesh beside it, for documents to be written in."""
    folder = tmp_path_factory.mktemp("fuzz")
    shutil.copy(MOLD_A.with_suffix(".stl"), folder / "mold-a.stl")
    return folder


@pytest.fixture(scope="session")
def small_cell_doc() -> dict:
    """The UR5 cell with a two-task cut of plate-a inline."""
    doc = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    doc["part"] = {**cut_part(2), "pose": doc["part"]["pose"]}
    return doc


@pytest.fixture(scope="session")
def small_cell(small_cell_doc, work_dir):
    from robots.cell import load_cell

    path = work_dir / "small-cell.yaml"
    path.write_text(yaml.safe_dump(small_cell_doc, sort_keys=False))
    return load_cell(path)


@pytest.fixture(scope="session")
def small_robot(small_cell):
    """The small cell's robot, built once: the cases fuzz the documents read against it, not
    its URDF (test_fuzz_files.py's cell cases build theirs)."""
    return load_robot(small_cell)


@pytest.fixture(scope="session")
def small_plan_doc(small_cell, small_robot) -> dict:
    """A plan of the small cell (CAD world), as its JSON document."""
    from service.planning.cellplan import plan_cell
    from service.planning.planfile import plan_record

    order = [t.id for t in small_cell.part.tasks]
    return json.loads(json.dumps(plan_record(plan_cell(small_robot, small_cell, order))))
