"""The main job end to end on a reduced family: ingest, train, sequence, plan, validate."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from robots import EXAMPLE_CELLS as CELLS
from service.cli import render
from service.demo.run import DEMOS, METHODS, TARGET_LEAD, Family, comparison_lines, run_demo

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
    assert agreement.demos == 20 and set(agreement.methods) == set(METHODS)
    learned, nearest = agreement.methods["learned"], agreement.methods["nearest_neighbour"]
    assert learned["next_task_accuracy"] > nearest["next_task_accuracy"], agreement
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
    assert cv["folds"] == 2 and set(cv["methods"]) >= set(METHODS)
    # the verdicts are the figures': each lead is learned's position accuracy minus the
    # baseline's, met exactly when it reaches the target, on both scopes, as printed
    leads = summary["leads"]
    assert {(x["scope"], x["baseline"]) for x in leads} == {
        (scope, b)
        for scope in ("unseen part", "cross-validation")
        for b in ("nearest_neighbour", "conditional_logit")
    }
    for x in leads:
        methods = agreement.methods if x["scope"] == "unseen part" else cv["methods"]
        assert x["learned"] == methods["learned"]["position_accuracy"]
        assert x["baseline_value"] == methods[x["baseline"]]["position_accuracy"]
        assert x["met"] == (x["learned"] - x["baseline_value"] >= TARGET_LEAD)
    lines = comparison_lines(run)
    unseen = [x for x in leads if x["scope"] == "unseen part"]
    verdict = next(line for line in lines if "learned's lead" in line)
    assert f"NN {unseen[0]['lead']:+.2f}" in verdict and f"CL {unseen[1]['lead']:+.2f}" in verdict
    assert verdict.endswith(": met" if all(x["met"] for x in unseen) else ": NOT met")
    row = next(line for line in lines if "position accuracy" in line).split()
    assert float(row[2]) == round(learned["position_accuracy"], 2)
    with render.out.capture() as printed:  # what cellseq demo prints after the runs
        render.print_demo([run])
    shown = " ".join(printed.get().split())  # the console wraps long lines
    assert " ".join(verdict.split()) in shown and "reports: " in shown
