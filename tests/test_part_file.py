"""A part file on its own: checked for sequencing, weighted and corner neighbours, meta."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from robots.cell import CellError, load_part
from service.cli.app import app
from service.tasksets import part_taskset

runner = CliRunner()


def _task(tid: str, x: float, **extra) -> dict:
    return {"id": tid, "kind": "drape", "tool": "roller", "position": [x, 0.0, 0.0],
            "normal": [0.0, 0.0, 1.0], **extra}  # fmt: skip


def _write(tmp_path, tasks: list[dict], **part) -> str:
    path = tmp_path / "part.yaml"
    path.write_text(yaml.safe_dump({"id": "p", "tasks": tasks, **part}, sort_keys=False))
    return str(path)


def test_a_sequencing_part_needs_no_geometry_and_keeps_its_meta(tmp_path):
    tasks = [
        _task("a", 0.0, neighbors=["b", {"id": "c", "kind": "corner"}], attributes={"ply": "A"}),
        _task("b", 0.1, neighbors=[{"id": "c", "weight": 2.5}], attributes={"curv": 3.0}),
        _task("c", 0.2, attributes={"curv": 1.0, "ply": "B"}),
    ]
    meta = {"author": "op-17", "cad_revision": "C", "source": "mold.step"}
    path = _write(tmp_path, tasks, meta=meta)
    part = load_part(path)
    assert part.geometry is None and part.meta == meta
    ts = part_taskset(part)
    assert ts.adjacency[0, 1] and ts.adjacency[1, 2] and not ts.adjacency[0, 2]
    assert ts.corner_neighbours[0, 2] and ts.edge_weight[1, 2] == 2.5 and ts.edge_weight[0, 1] == 1
    assert np.isnan(ts.attributes["curv"][0]) and ts.attributes["curv"][1] == 3.0
    assert ts.categories["ply"] == ("A", "", "B")
    result = runner.invoke(app, ["check", path, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["geometry"] is False and report["meta"] == meta
    assert report["corner_neighbors"] == 1 and report["weighted_edges"] is True
    assert report["attributes"] == {"curv": 2} and report["categories"] == {"ply": 2}


@pytest.mark.parametrize(
    ("neighbors", "message"),
    [
        ([{"id": "b", "weight": -1.0}], "tasks[0].neighbors[0].weight"),
        ([{"id": "b", "weight": float("inf")}], "tasks[0].neighbors[0].weight"),
        ([{"id": "b", "kind": "vertex"}], "tasks[0].neighbors[0].kind"),
        ([{"id": "zz"}], "tasks[0].neighbors[0]: unknown task id 'zz'"),
        ([{"id": "b", "weight": 2.0}], "b-a is edge of weight 1 here but edge of weight 2"),
    ],
)
def test_bad_neighbours_are_named(tmp_path, neighbors, message):
    tasks = [_task("a", 0.0, neighbors=neighbors), _task("b", 0.1, neighbors=["a"])]
    path = _write(tmp_path, tasks)
    with pytest.raises(CellError) as caught:
        load_part(path)
    assert message in str(caught.value) and "part.yaml:" in str(caught.value)
    result = runner.invoke(app, ["check", path])
    assert result.exit_code == 2 and message in result.output


def test_meta_must_be_plain_json(tmp_path):
    path = tmp_path / "part.yaml"
    path.write_text(
        "id: p\nmeta: {when: 2026-12-16}\ntasks:\n"
        "- {id: a, kind: k, tool: t, position: [0, 0, 0], normal: [0, 0, 1]}\n"
    )
    with pytest.raises(CellError, match=r"meta: .*plain JSON"):
        load_part(path)
