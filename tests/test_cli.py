"""``cellseq check`` and ``cellseq demo`` as a user runs them."""

from __future__ import annotations

import json
import re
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
    # a position never out of its range in words, the other limits as a share (issue 29)
    limits = {x.split()[0]: x for x in result.stdout.splitlines() if x.strip()}
    assert "inside the range" in limits["position"], result.stdout
    assert re.search(r"velocity +\d+\.\d % of the limit", limits["velocity"]), result.stdout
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


def test_a_padding_grows_an_obstacle_by_as_much_for_the_planner(tmp_path: Path) -> None:
    """Issue 29, item 8: each drill tip is 12 mm from the riser under the plate; padded by
    4 mm, `cellseq check` finds it 8 mm away."""
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")

    def clearances(padding: float) -> dict[str, float]:
        for o in data["obstacles"]:
            if o["name"] == "riser":
                o["padding"] = padding
        path = tmp_path / "cell.yaml"
        path.write_text(yaml.safe_dump(data))
        result = runner.invoke(app, ["check", str(path), "--json"])
        assert result.exit_code == 0, result.output
        tasks = json.loads(result.stdout)["tasks"]
        return {t["id"]: t["clearance"] for t in tasks if t["closest"].endswith("<-> riser")}

    bare, padded = clearances(0.0), clearances(0.004)
    assert len(bare) >= 20 and set(padded) == set(bare)
    assert all(padded[t] == pytest.approx(bare[t] - 0.004, abs=2e-6) for t in bare)


def test_a_misspelt_field_names_the_file_its_line_and_the_likely_spelling(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 29, item 8: the cell and the part file it names, each by its path from the
    working folder, with the line and the field a mistyped key most likely meant."""
    part = yaml.safe_load((CELLS / "parts" / "plates" / "plate-b.yaml").read_text())
    part["tasks"][0]["neighbours"] = part["tasks"][0].pop("neighbors")
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["robot"]["velocity_scalling"] = data["robot"].pop("velocity_scaling", 1.0)
    data["part"]["file"] = "plate.yaml"
    (tmp_path / "cells").mkdir()
    monkeypatch.chdir(tmp_path)
    Path("cells/plate.yaml").write_text(yaml.safe_dump(part, sort_keys=False))
    Path("cells/cell.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    line = Path("cells/plate.yaml").read_text().splitlines().index("  neighbours:") + 1
    result = runner.invoke(app, ["check", "cells/cell.yaml"])
    assert result.exit_code == 2, result.output
    assert (
        f"cells/plate.yaml:{line}: tasks[0].neighbours: unknown field; did you mean 'neighbors'?"
        in result.stderr
    ), result.stderr
    del part["tasks"][0]["neighbours"]
    Path("cells/plate.yaml").write_text(yaml.safe_dump(part, sort_keys=False))
    text = Path("cells/cell.yaml").read_text().splitlines()
    line = next(n for n, x in enumerate(text, 1) if x.startswith("  velocity_scalling:"))
    result = runner.invoke(app, ["check", "cells/cell.yaml"])
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == (
        f"cells/cell.yaml:{line}: robot.velocity_scalling: unknown field; "
        "did you mean 'velocity_scaling'?"
    )


def test_a_given_prefix_is_completed_by_the_nearest_order(tmp_path: Path) -> None:
    """Issue 29, item 6: `--order given:` takes the first tasks, nearest does the rest."""
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    part = yaml.safe_load((CELLS / "parts" / "plates" / "plate-a.yaml").read_text())
    tasks = [{k: v for k, v in t.items() if k not in ("neighbors", "after")} for t in part["tasks"]]
    data["part"] = {**part, "tasks": tasks[:4], "pose": data["part"]["pose"]}
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump(data))
    ids = [t["id"] for t in tasks[:4]]
    plan = tmp_path / "plan.json"
    args = ["plan", "--cell", str(cell), "--world", "cad", "--out", str(plan), "--json"]
    result = runner.invoke(app, [*args, "--order", f"given:{ids[2]}"])
    assert result.exit_code == 0, result.output
    order = json.loads(result.stdout)["order"]
    assert order[0] == ids[2] and sorted(order) == sorted(ids), order
