"""``cellseq check`` and ``cellseq demo`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_cell
from sequencing.baselines import nearest_neighbour_order
from service.cli.app import app
from service.tasksets import part_taskset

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


def test_a_robot_error_names_the_cell_by_its_path_and_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """robot.home and robot.locked_joints are checked only once the robot's model is loaded,
    yet reported as the loader reports the file's own problems (issue 29)."""
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")
    (tmp_path / "cells").mkdir()
    monkeypatch.chdir(tmp_path)
    for field, value, key, message in (
        (
            "home",
            [0.0, -1.9, 1.9, -1.571, -1.571],
            "  home:",
            "robot.home: expected 6 joint values, got 5",
        ),
        (
            "locked_joints",
            {"elbow": 0.0},
            "    elbow: 0.0",
            "robot.locked_joints.elbow: no such joint",
        ),
    ):
        bad = {**data, "robot": {**data["robot"], field: value}}
        text = yaml.safe_dump(bad, sort_keys=False)
        Path("cells/cell.yaml").write_text(text)
        line = text.splitlines().index(key) + 1  # the field's own line
        result = runner.invoke(app, ["check", "cells/cell.yaml"])
        assert result.exit_code == 2, result.output
        assert result.stderr.strip() == f"cells/cell.yaml:{line}: {message}"


def test_check_invalid_file_as_json(tmp_path: Path) -> None:
    bad = tmp_path / "empty.yaml"
    bad.write_text("- just a list\n")
    result = runner.invoke(app, ["check", str(bad), "--json"])
    assert result.exit_code == 2
    assert json.loads(result.stdout) == {
        "ok": False,
        "errors": ["empty.yaml:1: expected a mapping at the top level"],
    }


def test_missing_argument_is_a_usage_error() -> None:
    assert runner.invoke(app, ["check"]).exit_code == 2


def test_console_script_answers() -> None:
    """The installed entry point, as `make demo` calls it."""
    exe = Path(sys.executable).with_name("cellseq")
    result = subprocess.run(
        [str(exe), "demo", "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "Run the main job end to end" in result.stdout


def open_cell(tmp_path: Path) -> Path:
    """The UR5 cell with nothing hidden: what the planner sees is all there is."""
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["hidden"] = []
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-b.yaml")
    path = tmp_path / "open.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_plan_then_validate(tmp_path: Path) -> None:
    cell = open_cell(tmp_path)
    plan = tmp_path / "plan.json"
    result = runner.invoke(app, ["plan", "--cell", str(cell), "--out", str(plan), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert len(summary["order"]) == 16 and summary["cycle_time"] > 0 and plan.is_file()
    plots = tmp_path / "plots"
    result = runner.invoke(app, ["validate", str(plan), "--cell", str(cell), "--plots", str(plots)])
    assert result.exit_code == 0, result.output
    assert "VALID" in result.stdout and (plots / "joints.png").stat().st_size > 10_000
    other_part = runner.invoke(
        app, ["validate", str(plan), "--cell", str(CELLS / "ur5-drill-plate.yaml")]
    )
    assert (
        other_part.exit_code == 2
        and "part: plan is for part 'plate-b', not 'plate-a'" in other_part.stderr
    )
    # The open cell with plate-a in the part's place: --part plate-b puts the plan's part back,
    # and the plan that was valid in the open cell is valid again.
    data = yaml.safe_load(cell.read_text())
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")
    plate_a_cell = tmp_path / "open-plate-a.yaml"
    plate_a_cell.write_text(yaml.safe_dump(data))
    plate_b = CELLS / "parts" / "plates" / "plate-b.yaml"
    args = ["validate", str(plan), "--cell", str(plate_a_cell), "--part", str(plate_b), "--json"]
    same_part = runner.invoke(app, args)
    assert same_part.exit_code == 0, same_part.output
    assert json.loads(same_part.stdout)["valid"] is True


def test_validate_exit_codes(tmp_path: Path) -> None:
    cell = CELLS / "ur5-drill-plate.yaml"
    plan = tmp_path / "plan.json"
    # The Euclidean nearest-neighbour order, tools ignored: its CAD-only plan crosses the
    # hidden cable the CAD model lacks (the tool-grouped `nearest` happens not to).
    part = load_cell(cell).part
    taskset = part_taskset(part)
    order = "given:" + ",".join(taskset.ids[i] for i in nearest_neighbour_order(taskset))
    args = ["plan", "--cell", str(cell), "--world", "cad", "--order", order, "--out", str(plan)]
    assert runner.invoke(app, args).exit_code == 0
    blind = runner.invoke(app, ["validate", str(plan), "--cell", str(cell), "--json"])
    assert blind.exit_code == 1 and json.loads(blind.stdout)["collisions"][0]["hidden"]
    plan.write_text("{not json")
    broken = runner.invoke(app, ["validate", str(plan), "--cell", str(cell)])
    assert broken.exit_code == 2 and "plan.json:1: invalid JSON" in broken.stderr


def test_plan_rejects_a_bad_order(tmp_path: Path) -> None:
    cell = CELLS / "ur5-drill-plate.yaml"
    result = runner.invoke(
        app,
        ["plan", "--cell", str(cell), "--order", "given:t0,zz", "--out", str(tmp_path / "p.json")],
    )
    assert result.exit_code == 2 and "unknown task ids ['zz']" in result.stderr
    assert not (tmp_path / "p.json").exists()
