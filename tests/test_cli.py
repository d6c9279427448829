"""``cellseq check`` and ``cellseq demo`` as a user runs them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import yaml
from typer.testing import CliRunner

from robots.examplegen import CELLS
from service.cli import app

runner = CliRunner()


def test_check_reports_every_task_as_json() -> None:
    result = runner.invoke(app, ["check", str(CELLS / "ur5-drill-plate.yaml"), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["valid"] and report["robot"] == "ur5" and report["task_count"] == 24
    assert report["reachable"] == 24
    for task in report["tasks"]:
        assert task["reachable"] and len(task["q"]) == 6 and task["clearance"] > 0


def test_check_table_names_robot_and_counts() -> None:
    result = runner.invoke(app, ["check", str(CELLS / "panda-layup-mold.yaml")])
    assert result.exit_code == 0, result.output
    assert "robot panda (7 joints)" in result.stdout and "24 tasks" in result.stdout


def test_check_invalid_file_exits_2_and_names_the_field(tmp_path: Path) -> None:
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["robot"]["base"]["xyz"] = [0, 0]
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")
    bad = tmp_path / "plate.yaml"
    bad.write_text(yaml.safe_dump(data))
    result = runner.invoke(app, ["check", str(bad)])
    assert result.exit_code == 2
    assert (
        "plate.yaml:" in result.stderr
        and "robot.base.xyz: expected 3 numbers, got 2" in result.stderr
    )


def test_check_invalid_file_as_json(tmp_path: Path) -> None:
    bad = tmp_path / "empty.yaml"
    bad.write_text("- just a list\n")
    result = runner.invoke(app, ["check", str(bad), "--json"])
    assert result.exit_code == 2
    assert json.loads(result.stdout) == {
        "valid": False,
        "errors": ["empty.yaml:1: expected a mapping at the top level"],
    }


def test_missing_argument_is_a_usage_error() -> None:
    assert runner.invoke(app, ["check"]).exit_code == 2


def test_console_script_runs_the_demo() -> None:
    """The installed entry point, as `make demo` calls it."""
    exe = Path(sys.executable).with_name("cellseq")
    result = subprocess.run(
        [str(exe), "demo"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "120"},
    )
    assert result.returncode == 0, result.stderr
    assert "ur5-drill-plate" in result.stdout and "panda-layup-mold" in result.stdout
    assert "24 reachable without collision" in result.stdout
