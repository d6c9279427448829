"""The cell file: what loads, and what a person is told when it does not."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import CellError, load_cell, load_part
from robots.robot import load_robot

EXAMPLE_CELLS = sorted(CELLS.glob("*.yaml"))

MINIMAL = {
    "name": "mini",
    "robot": {"model": "ur5", "base": {"xyz": [0, 0, 0]}, "home": [0, -1.9, 1.9, -1.57, -1.57, 0]},
    "tools": [{"name": "d5", "tcp": {"xyz": [0, 0, 0.15]}}],
    "part": {
        "id": "p",
        "pose": {"xyz": [0.5, 0, 0]},
        "geometry": {"type": "box", "size": [0.2, 0.2, 0.01]},
        "tasks": [
            {
                "id": "a",
                "kind": "drill",
                "tool": "d5",
                "position": [0, 0, 0.005],
                "normal": [0, 0, 1],
            },
            {
                "id": "b",
                "kind": "drill",
                "tool": "d5",
                "position": [0.05, 0, 0.005],
                "normal": [0, 0, 1],
            },
            {
                "id": "c",
                "kind": "drill",
                "tool": "d5",
                "position": [0.05, 0.05, 0.005],
                "normal": [0, 0, 1],
            },
        ],
    },
}


def write(tmp_path: Path, data: dict, name: str = "cell.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def errors_of(path: Path) -> list[str]:
    with pytest.raises(CellError) as e:
        load_cell(path)
    return [str(i) for i in e.value.issues]


def mutated(change) -> dict:
    data = copy.deepcopy(MINIMAL)
    change(data)
    return data


@pytest.mark.parametrize("path", EXAMPLE_CELLS, ids=lambda p: p.stem)
def test_shipped_cells_load_with_their_parts(path: Path) -> None:
    cell = load_cell(path)
    assert cell.part.tasks and cell.hidden and cell.sensors
    assert {t.tool for t in cell.part.tasks} <= {t.name for t in cell.tools}


def test_minimal_cell_loads(tmp_path: Path) -> None:
    cell = load_cell(write(tmp_path, MINIMAL))
    assert [t.id for t in cell.part.tasks] == ["a", "b", "c"]
    assert cell.unknown_space.policy == "conservative"


def test_normals_are_normalised(tmp_path: Path) -> None:
    data = mutated(lambda d: d["part"]["tasks"][0].update(normal=[0, 0, 5]))
    assert load_cell(write(tmp_path, data)).part.tasks[0].normal == (0.0, 0.0, 1.0)


def _set(path: tuple, value):
    def change(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return change


BAD_INPUTS = {
    "short vector": (
        _set(("part", "tasks", 2, "normal"), [0, 1]),
        "cell.yaml:",
        "part.tasks[2].normal: expected 3 numbers, got 2",
    ),
    "not a number": (
        _set(("part", "tasks", 1, "position"), [0, "x", 0]),
        "cell.yaml:",
        "part.tasks[1].position: expected 3 numbers, got 'x'",
    ),
    "zero normal": (
        _set(("part", "tasks", 0, "normal"), [0, 0, 0]),
        "cell.yaml:",
        "part.tasks[0].normal: zero-length normal",
    ),
    "unknown field": (
        _set(("part", "tasks", 0, "colour"), "red"),
        "cell.yaml:",
        "part.tasks[0].colour: unknown field",
    ),
    "missing field": (
        lambda d: d["part"]["tasks"][1].pop("tool"),
        "cell.yaml:",
        "part.tasks[1].tool: Field required",
    ),
    "duplicate task id": (
        _set(("part", "tasks", 2, "id"), "a"),
        "cell.yaml:",
        "part.tasks[2].id: duplicate task id 'a' (first at part.tasks[0])",
    ),
    "unknown neighbour": (
        _set(("part", "tasks", 0, "neighbors"), ["b", "zz"]),
        "cell.yaml:",
        "part.tasks[0].neighbors[1]: unknown task id 'zz'",
    ),
    "unknown precedence id": (
        _set(("part", "tasks", 1, "after"), ["q"]),
        "cell.yaml:",
        "part.tasks[1].after[0]: unknown task id 'q'",
    ),
    "precedence cycle": (
        lambda d: [
            d["part"]["tasks"][i].update(after=[a]) for i, a in ((0, "c"), (1, "a"), (2, "b"))
        ],
        "cell.yaml:",
        "part.tasks: precedence cycle: ",
    ),
    "unknown robot": (
        _set(("robot", "model"), "ur7"),
        "cell.yaml:",
        "robot.model: unknown robot 'ur7'; supported: panda, ur3, ur5, ur10, xarm7",
    ),
    "missing mesh": (
        _set(("part", "geometry"), {"type": "mesh", "file": "nowhere.stl"}),
        "cell.yaml:",
        "part.geometry.file: mesh file not found:",
    ),
    "unknown tool": (
        _set(("part", "tasks", 1, "tool"), "d9"),
        "cell.yaml:",
        "part.tasks[1].tool: unknown tool 'd9'; the cell's tools are d5",
    ),
    "unknown shape type": (
        _set(("part", "geometry"), {"type": "torus"}),
        "cell.yaml:",
        "part.geometry: Input tag 'torus' found using 'type' does not match",
    ),
    "bad scaling": (
        _set(("robot", "velocity_scaling"), 1.5),
        "cell.yaml:",
        "robot.velocity_scaling: Input should be less than or equal to 1",
    ),
    "both robot sources": (
        _set(("robot", "urdf"), "arm.urdf"),
        "cell.yaml:",
        "robot: give exactly one of 'model' (example-robot-data) or 'urdf'",
    ),
}


@pytest.mark.parametrize("case", BAD_INPUTS, ids=str)
def test_bad_input_names_file_and_field(tmp_path: Path, case: str) -> None:
    change, file_part, message = BAD_INPUTS[case]
    errors = errors_of(write(tmp_path, mutated(change)))
    assert any(e.startswith(file_part) and message in e for e in errors), errors


def test_errors_carry_the_line_of_the_field(tmp_path: Path) -> None:
    path = tmp_path / "cell.yaml"
    text = yaml.safe_dump(mutated(_set(("part", "tasks", 2, "normal"), [0, 1])), sort_keys=False)
    path.write_text(text)
    (error,) = errors_of(path)
    line = int(error.split(":")[1])
    assert text.splitlines()[line - 1].strip().startswith("normal:")


def test_every_problem_is_reported_not_just_the_first(tmp_path: Path) -> None:
    def change(d):
        d["part"]["tasks"][0]["normal"] = [0, 0, 0]
        d["part"]["tasks"][1]["position"] = [1, 2]

    errors = errors_of(write(tmp_path, mutated(change)))
    assert len(errors) == 2


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nrobot: {model: ur5\ntools: []\n")
    (error,) = errors_of(path)
    assert error.startswith("broken.yaml:") and "invalid YAML" in error


def test_unreadable_file(tmp_path: Path) -> None:
    (error,) = errors_of(tmp_path / "absent.yaml")
    assert "absent.yaml" in error and "cannot read file" in error


def test_part_file_errors_name_the_part_file(tmp_path: Path) -> None:
    part = copy.deepcopy(MINIMAL["part"])
    part["tasks"][1]["after"] = ["nope"]
    (tmp_path / "plate.yaml").write_text(yaml.safe_dump(part))
    data = mutated(_set(("part",), {"file": "plate.yaml", "pose": {"xyz": [0.5, 0, 0]}}))
    errors = errors_of(write(tmp_path, data))
    assert any(
        e.startswith("plate.yaml:") and "tasks[1].after[0]: unknown task id 'nope'" in e
        for e in errors
    )


def test_part_file_with_pose_override(tmp_path: Path) -> None:
    (tmp_path / "plate.yaml").write_text(yaml.safe_dump(MINIMAL["part"]))
    data = mutated(_set(("part",), {"file": "plate.yaml", "pose": {"xyz": [0.4, 0.1, 0]}}))
    assert load_cell(write(tmp_path, data)).part.pose.xyz == (0.4, 0.1, 0.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_set(("robot", "home"), [0, 0, 0]), "robot.home: expected 6 joint values, got 3"),
        (
            _set(("robot", "home"), [0, 0, 9, 0, 0, 0]),
            "robot.home: outside the joint position limits",
        ),
        (_set(("robot", "flange"), "nose"), "robot.flange: no frame 'nose' in ur5_robot.urdf"),
        (
            _set(("robot", "acceleration_limits"), [1, 2]),
            "robot.acceleration_limits: expected 6 values, got 2",
        ),
    ],
    ids=["home length", "home limits", "flange", "acceleration"],
)
def test_robot_errors_name_the_field_and_its_line(tmp_path: Path, change, message: str) -> None:
    """What only loading the robot finds is reported as the loader reports the file's own."""
    path = write(tmp_path, mutated(change))
    cell = load_cell(path)
    with pytest.raises(CellError) as e:
        load_robot(cell)
    key = message.split(":")[0].removeprefix("robot.")
    text = path.read_text().splitlines()
    robot = text.index("robot:")
    line = next(n for n, x in enumerate(text[robot:], robot + 1) if x.startswith(f"  {key}:"))
    assert str(e.value) == f"cell.yaml:{line}: {message}"


def test_part_families() -> None:
    for family in ("plates", "molds"):
        parts = [load_part(p) for p in sorted((CELLS / "parts" / family).glob("*.yaml"))]
        counts = [len(p.tasks) for p in parts]
        sizes = {p.geometry.size if hasattr(p.geometry, "size") else p.description for p in parts}
        assert len(parts) >= 8 and max(counts) > 50 and len(set(counts)) >= 6 and len(sizes) >= 6
        assert any(t.after for p in parts for t in p.tasks), "families carry precedence"
        assert all(any(t.neighbors for t in p.tasks) for p in parts), "families carry adjacency"


def test_an_unknown_field_names_the_one_it_likely_misspells(tmp_path: Path) -> None:
    def change(d):
        d["part"]["tasks"][0]["neighbours"] = ["b"]

    errors = errors_of(write(tmp_path, mutated(change)))
    assert "part.tasks[0].neighbours: unknown field; did you mean 'neighbors'?" in errors[0]


def test_errors_name_a_file_by_its_path_from_the_working_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "cells").mkdir()
    path = write(tmp_path / "cells", mutated(_set(("part", "tasks", 2, "normal"), [0, 1])))
    monkeypatch.chdir(tmp_path)
    (error,) = errors_of(path)
    assert error.startswith("cells/cell.yaml:")


def test_padding_grows_a_known_obstacle_for_the_planner_only(tmp_path: Path) -> None:
    import numpy as np

    from robots.bodies import environment_bodies

    def change(d):
        box = {"type": "box", "size": [0.1, 0.1, 0.1]}
        d["obstacles"] = [{"name": "post", "geometry": box, "pose": {"xyz": [0.4, 0.4, 0.3]}}]
        d["obstacles"][0]["padding"] = 0.05

    cell = load_cell(write(tmp_path, mutated(change)))
    assert cell.obstacles[0].padded().geometry.size == pytest.approx((0.2, 0.2, 0.2))

    def extents(include_hidden: bool) -> np.ndarray:
        (post,) = [b for b in environment_bodies(cell, include_hidden) if b.name == "post"]
        return post.mesh.extents

    assert extents(False) == pytest.approx([0.2] * 3) and extents(True) == pytest.approx([0.1] * 3)


@pytest.mark.parametrize(
    ("obstacle", "where", "message"),
    [
        ({"type": "mesh", "file": "x.stl"}, "obstacles[0]", "grow a mesh in CAD"),
        ({"type": "box", "size": [0.1, 0.1, 0.1]}, "hidden[0].padding", "not padded"),
    ],
)
def test_padding_where_it_cannot_be(tmp_path: Path, obstacle, where, message) -> None:
    import trimesh

    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "x.stl")
    kind = "hidden" if where.startswith("hidden") else "obstacles"

    def change(d):
        d[kind] = [{"name": "o", "geometry": obstacle, "padding": 0.01}]

    errors = errors_of(write(tmp_path, mutated(change)))
    assert any(where in e and message in e for e in errors), errors
