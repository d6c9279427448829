"""Nothing creates a store unless a command is asked to store something."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from robots import EXAMPLE_CELLS as CELLS
from service.cli.app import app
from service.store.db import default_path

runner = CliRunner()


def test_training_and_reading_leave_the_default_location_untouched(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.delenv("CELLSEQ_DB", raising=False)
    parts = tmp_path / "parts"
    parts.mkdir()
    plate = CELLS / "parts" / "plates" / "plate-b.yaml"
    (parts / plate.name).write_text(plate.read_text())
    lines = [x for x in (CELLS / "demos" / "plates.jsonl").read_text().splitlines()]
    demos = tmp_path / "demos.jsonl"
    demos.write_text("\n".join(x for x in lines if json.loads(x)["part"] == "plate-b") + "\n")
    model = tmp_path / "model.json"
    trained = runner.invoke(
        app,
        [
            "train",
            "--demos",
            str(demos),
            "--parts",
            str(parts),
            "--out",
            str(model),
            "--features",
            "travel,tool_change",
            "--no-cv",
        ],
    )
    assert trained.exit_code == 0, trained.output
    ordered = runner.invoke(app, ["sequence", "--part", str(plate), "--model", str(model)])
    assert ordered.exit_code == 0, ordered.output
    for command in (["models", "list"], ["train", "--out", str(tmp_path / "m.json")]):
        result = runner.invoke(app, command)
        assert result.exit_code == 2 and "no store at" in result.output, result.output
    assert not default_path().exists() and not (tmp_path / "data").exists()
