"""Nothing creates a store unless a command is asked to store something."""

from __future__ import annotations

import sys
from pathlib import Path

from typer.testing import CliRunner

from service.cli.app import app
from service.store.db import default_path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from smallplates import write_small_plates

runner = CliRunner()


def test_training_and_reading_leave_the_default_location_untouched(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.delenv("CELLSEQ_DB", raising=False)
    parts = tmp_path / "parts"
    parts.mkdir()
    # plate-b and plate-h cut to their first 10 holes, two demos each: what is tested is
    # where the commands write, not the learner
    plate = write_small_plates(parts)[0]
    demos = parts / "demos.jsonl"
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
