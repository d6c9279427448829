"""The inputs that crashed or hung in issue 13's fuzzing, each now a clear error naming the
file, line and field (or, for a plan, an invalid verdict naming the task)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import yaml
from fuzzdocs import PLATE_A
from mutations import alias_bomb
from typer.testing import CliRunner

from robots.cell import CellError, load_cell, load_part
from robots.robot import load_robot
from robots.validation import validate_plan
from sequencing.model import Model, ModelFileError
from service.cli.app import app
from service.planning.planfile import PlanFileError, plan_segments, read_plan
from service.store.demofile import check_record, read_records

runner = CliRunner()


def _cell_error(doc_or_text, tmp_path: Path, name: str = "cell.yaml") -> str:
    path = tmp_path / name
    text = doc_or_text if isinstance(doc_or_text, str) else yaml.safe_dump(doc_or_text)
    path.write_text(text)
    with pytest.raises(CellError) as caught:
        load_robot(load_cell(path))
    return str(caught.value)


def test_an_alias_bomb_is_refused_at_once_with_its_line(tmp_path) -> None:
    began = time.perf_counter()
    message = _cell_error(alias_bomb(), tmp_path)
    assert time.perf_counter() - began < 0.5
    assert "cell.yaml:2: l1[0]: YAML aliases are not allowed (anchor on line 1)" in message


def test_duplicate_keys_are_refused_with_both_lines(tmp_path, small_cell_doc) -> None:
    text = yaml.safe_dump(small_cell_doc, sort_keys=False).replace(
        "name: ur5-drill-plate\n", "name: ur5-drill-plate\nname: other\n", 1
    )
    assert "cell.yaml:2: name: duplicate key 'name' (first on line 1)" in _cell_error(
        text, tmp_path
    )


def test_deep_yaml_nesting_is_refused(tmp_path) -> None:
    deep = "name: " + "[" * 80 + "]" * 80 + "\n"
    assert "nested deeper than 64 levels" in _cell_error(deep, tmp_path)


@pytest.mark.parametrize(
    ("edit", "field", "message"),
    [
        (lambda d: d["robot"].update(velocity_scaling=True), "robot.velocity_scaling", "number"),
        (lambda d: d["robot"].update(home=[float("nan")] * 6), "robot.home[0]", "finite"),
        (lambda d: d["robot"]["base"].update(xyz=[0, 0, 10**400]), "robot.base.xyz", "±100"),
        (
            lambda d: d["part"]["tasks"][0].update(position=[1e308, 0, 0]),
            "part.tasks[0].position",
            "±100",
        ),
        (lambda d: d["unknown_space"].update(voxel_size=1e-6), "unknown_space.voxel_size", "0.005"),
        (lambda d: d["unknown_space"].update(voxel_size=1e308), "unknown_space.voxel_size", "0.5"),
        (lambda d: d["sensors"][0].update(range=[0.2, 1e5]), "sensors[0]", "20.0 m"),
        (lambda d: d["sensors"][0].update(resolution=[4096, 4096]), "sensors[0]", "pixels"),
        (lambda d: d["sensors"][0].update(type=99), "sensors[0].type", "'depth'"),
        (lambda d: d["unknown_space"].update(policy=99), "unknown_space.policy", "conservative"),
        (lambda d: d["tools"][0]["shapes"][0]["geometry"].update(radius=0), "radius", "0.0001"),
    ],
)
def test_numbers_are_bounded_where_physics_bounds_them(
    edit, field, message, small_cell_doc, tmp_path
) -> None:
    doc = json.loads(json.dumps(small_cell_doc))
    edit(doc)
    found = _cell_error(doc, tmp_path)
    line = next(x for x in found.splitlines() if field in x)
    assert line.startswith("cell.yaml:") and message in line, found


def test_a_nan_home_fails_cellseq_check_with_exit_2(small_cell_doc, tmp_path) -> None:
    doc = json.loads(json.dumps(small_cell_doc))
    doc["robot"]["home"][2] = float("nan")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["check", str(path)])
    assert result.exit_code == 2 and "robot.home[2]: Input should be a finite number" in (
        result.stderr
    )


def test_a_mesh_of_an_unsupported_type_or_unreadable_is_a_field_problem(tmp_path) -> None:
    doc = yaml.safe_load(PLATE_A.read_text())
    doc["geometry"] = {"type": "mesh", "file": "part.step"}
    (tmp_path / "part.step").write_text("ISO-10303-21;")
    (tmp_path / "part.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(CellError, match=r"geometry.file: unsupported mesh type '.step'"):
        load_part(tmp_path / "part.yaml")
    doc["geometry"]["file"] = "part.stl"
    (tmp_path / "part.stl").write_bytes(b"\x00\x01 not a mesh")
    (tmp_path / "part.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(CellError, match=r"geometry.file: .*part.stl"):
        load_part(tmp_path / "part.yaml")


def test_deeply_nested_json_is_a_clear_error_in_plans_demos_and_models(tmp_path) -> None:
    deep = "[" * 100_000 + "]" * 100_000
    (tmp_path / "plan.json").write_text(deep)
    with pytest.raises(PlanFileError, match=r"plan\.json: nested deeper than 64 levels"):
        read_plan(tmp_path / "plan.json")
    (tmp_path / "demos.jsonl").write_text('{"part": ' + deep + "}\n")
    [(line, issue)] = list(read_records(tmp_path / "demos.jsonl"))
    assert line == 1 and "nested deeper than 64 levels" in str(issue)
    (tmp_path / "model.json").write_text(deep)
    with pytest.raises(ModelFileError, match=r"model\.json: not a model file"):
        Model.load(tmp_path / "model.json")


def test_a_recorded_at_past_the_calendar_is_a_field_problem() -> None:
    record = {
        "part": "p",
        "sequence": ["a"],
        "demonstrator": "d",
        "recorded_at": "0001-01-01T00:00:00+05:00",
    }
    issues = check_record(record, "demos.jsonl", 1, lambda _: None)
    assert any(i.field == "recorded_at" and "years 1 to 9999" in i.message for i in issues)


def test_a_model_asking_for_a_huge_network_or_exact_search_is_refused() -> None:
    doc = Model.linear({"travel": -1.0, "tool_change": -1.0}).to_dict()
    doc["reward"] = {"kind": "mlp", "hidden": 10**9, "parameters": {}}
    with pytest.raises(ModelFileError, match=r"reward\.hidden"):
        Model.from_dict(doc)
    doc = Model.linear({"travel": -1.0, "tool_change": -1.0}).to_dict()
    doc["features"]["config"]["exact_limit"] = 60
    with pytest.raises(ModelFileError, match="exact_limit"):
        Model.from_dict(doc)
    doc = Model.linear({"travel": -1.0, "tool_change": -1.0}).to_dict()
    doc["reward"]["weights"]["travel"] = 10**400
    with pytest.raises(ModelFileError, match="finite numbers"):
        Model.from_dict(doc)


def _plan_file(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_plan_claiming_a_5000_s_segment_is_refused_at_once(small_plan_doc, tmp_path) -> None:
    doc = json.loads(json.dumps(small_plan_doc))
    seg = doc["segments"][0]
    seg["t"], seg["duration"] = [0.0, 5000.0], 5000.0
    for name in ("q", "qd", "qdd"):
        seg[name] = [seg[name][0], seg[name][-1]]
    began = time.perf_counter()
    with pytest.raises(PlanFileError, match=r"segments\[0\].duration: .*less than or equal to 300"):
        read_plan(_plan_file(tmp_path, doc))
    assert time.perf_counter() - began < 1.0


def test_a_huge_velocity_is_refused_not_resampled_into_memory(small_plan_doc, tmp_path) -> None:
    doc = json.loads(json.dumps(small_plan_doc))
    doc["segments"][0]["qd"][3][0] = 1e300
    with pytest.raises(PlanFileError, match=r"segments\[0\].qd\[3\]\[0\]"):
        read_plan(_plan_file(tmp_path, doc))


@pytest.mark.parametrize(
    ("order", "expected"),
    [
        (["t0", "t1", "nope"], "order[2]: unknown task id 'nope'"),
        (["t0"], "order: task 't1' missing"),
        (["t0", "t1", "t0"], "order[2]: task 't0' repeated (first at order[0])"),
        (["t1", "t0"], "order[0]: the segments do the tasks in another order than stated"),
    ],
)
def test_validate_checks_the_stated_order_against_the_part(
    order, expected, small_plan_doc, small_cell, tmp_path
) -> None:
    doc = json.loads(json.dumps(small_plan_doc))
    doc["order"] = order
    path = _plan_file(tmp_path, doc)
    robot = load_robot(small_cell)
    record = read_plan(path)
    report = validate_plan(
        robot, small_cell, plan_segments(record, robot, small_cell, path.name), order=order
    )
    assert not report.valid and expected in report.order_errors


def test_cellseq_validate_reports_an_unknown_order_id_as_invalid(
    small_plan_doc, small_cell, tmp_path
) -> None:
    doc = json.loads(json.dumps(small_plan_doc))
    doc["order"] = [*doc["order"], "t99"]
    path = _plan_file(tmp_path, doc)
    result = runner.invoke(app, ["validate", str(path), "--cell", small_cell.source])
    assert result.exit_code == 1, result.output
    assert "order[2]: unknown task id 't99'" in result.stdout


def test_a_5000_digit_integer_is_a_clear_error_in_every_format(small_cell_doc, tmp_path) -> None:
    digits = "9" * 5000
    text = yaml.safe_dump(small_cell_doc).replace("voxel_size: 0.02", f"voxel_size: {digits}")
    assert "unknown_space.voxel_size: an integer of 5000 digits" in _cell_error(text, tmp_path)
    (tmp_path / "plan.json").write_text('{"cycle_time": ' + digits + "}")
    with pytest.raises(PlanFileError, match="an integer of 5000 digits"):
        read_plan(tmp_path / "plan.json")
    (tmp_path / "demos.jsonl").write_text('{"part": ' + digits + "}\n")
    [(_, issue)] = list(read_records(tmp_path / "demos.jsonl"))
    assert "an integer of 5000 digits" in str(issue)
    (tmp_path / "model.json").write_text(digits)
    with pytest.raises(ModelFileError, match="not JSON"):
        Model.load(tmp_path / "model.json")


def test_file_names_no_file_system_takes_are_not_found(small_cell_doc, tmp_path) -> None:
    doc = json.loads(json.dumps(small_cell_doc))
    doc["part"]["geometry"] = {"type": "mesh", "file": "m" * 5000 + ".stl"}
    assert "part.geometry.file: mesh file not found" in _cell_error(doc, tmp_path)
    doc = json.loads(json.dumps(small_cell_doc))
    doc["robot"] = {"urdf": "r" * 5000 + ".urdf", "home": [0.0] * 6}
    assert "robot.urdf: file not found" in _cell_error(doc, tmp_path)


def test_nesting_is_refused_past_the_limit_whether_or_not_the_brackets_are_counted():
    """load_json walks a parsed document only where it has more opening brackets than the
    limit: a document at the limit, one past it, and one with many brackets side by side."""
    from robots.safejson import MAX_DEPTH, BadDocument, load_json

    assert load_json("[" * MAX_DEPTH + "]" * MAX_DEPTH) is not None
    with pytest.raises(BadDocument, match="nested deeper than"):
        load_json(("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)).encode())
    wide = "[" + ",".join(["[{}]"] * (2 * MAX_DEPTH)) + "]"
    assert len(load_json(wide)) == 2 * MAX_DEPTH  # 257 openings, three levels deep
    assert load_json('{"a": "[[[[", "b": [1]}')["a"] == "[[[["  # brackets in strings
