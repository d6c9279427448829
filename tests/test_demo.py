"""The main job end to end on a reduced family: ingest, train, sequence, plan, validate."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from robots import EXAMPLE_CELLS as CELLS
from service.demo.run import DEMOS, Family, run_demo

PLATES = CELLS / "parts" / "plates"


def lines_of(path: Path, part: str) -> str:
    return "".join(
        line + "\n" for line in path.read_text().splitlines() if json.loads(line)["part"] == part
    )


def reduced_family(tmp: Path) -> Family:
    """Demos of plate-h and plate-j (16 and 21 holes: two parts, so that the feature choice has
    parts to cross-validate on); plate-b, never demonstrated to the model, is the part of the
    cell, with its own demos held out to judge the model."""
    parts = tmp / "parts"
    parts.mkdir()
    for pid in ("plate-b", "plate-h", "plate-j"):
        (parts / f"{pid}.yaml").write_text((PLATES / f"{pid}.yaml").read_text())
    demos = DEMOS / "plates.jsonl"
    (tmp / "train.jsonl").write_text(lines_of(demos, "plate-h") + lines_of(demos, "plate-j"))
    (tmp / "heldout.jsonl").write_text(lines_of(DEMOS / "plates.jsonl", "plate-b"))
    cell = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    cell["part"]["file"] = str(parts / "plate-b.yaml")
    (tmp / "cell.yaml").write_text(yaml.safe_dump(cell))
    return Family("reduced", tmp / "cell.yaml", parts, tmp / "train.jsonl", tmp / "heldout.jsonl")


def test_pipeline_end_to_end_beats_nearest_neighbour(tmp_path: Path) -> None:
    family = reduced_family(tmp_path)
    messages: list[str] = []
    (run,) = run_demo(tmp_path / "out", messages.append, (family,))
    assert run.failure == "" and run.demos_stored == 40 and run.part == "plate-b"
    assert run.result.validation.valid, run.result.validation.to_json()
    assert sorted(run.order) == sorted(run.result.plan.order) and len(run.order) == 16
    agreement = run.agreement
    assert agreement.demos == 20
    assert agreement.next_task_learned > agreement.next_task_nearest, agreement
    folder = run.folder
    assert {p.name for p in folder.iterdir()} >= {
        "plan.json",
        "validation.json",
        "summary.json",
        "joints.png",
        "task_order.png",
        "observation.png",
        "view.html",
        "cellseq.db",
    }
    assert (folder / "view.html").stat().st_size <= 20 << 20  # issue 15: a reasonable file
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["valid"] and summary["unseen_part"] == "plate-b"
    assert any("training on 40 demos" in m for m in messages), messages
    cv = summary["cross_validation"]
    assert cv["folds"] == 2 and set(cv["methods"]) >= {"learned", "nearest_neighbour"}
