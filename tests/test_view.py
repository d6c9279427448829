"""The 3-D view's scene and inputs: robot meshes where pinocchio puts the collision model,
the closest approach found again equal to the validation's, the page self-contained, and
every bad input refused naming its file and field before anything is written.
(The real-browser test is tests/test_view_browser.py.)"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from typer.testing import CliRunner

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import Cell
from robots.collision import CollisionWorld
from robots.proximity import closest_approach, configuration_at, nearest_points
from robots.robot import Robot
from robots.sensors import robot_meshes
from robots.validation import validate_plan
from robots.visual import FACES_PER_LINK, frame_placements, robot_visuals
from service.planning.cellplan import plan_cell
from service.planning.planfile import PlanFileError, write_plan
from service.web.view3d.build import view_from_files, view_of_plan
from service.web.view3d.page import scene_of, write_html
from service.web.view3d.validation import ViewInputError, fit_issues, validation_from

VENDOR = Path(__file__).parents[1] / "service" / "web" / "view3d" / "vendor" / "three"
PLATE = CELLS / "ur5-drill-plate.yaml"
MOLD = CELLS / "panda-layup-mold.yaml"


def unpack(page: str) -> tuple[dict, bytes]:
    scene = scene_of(page)
    return scene.doc, scene.data


def array(buffer: bytes, ref: dict) -> np.ndarray:
    dtype = np.dtype(ref["dtype"]).newbyteorder("<")
    return np.frombuffer(buffer, dtype, ref["count"], ref["offset"])


def _planned(robot: Robot, cell: Cell, order: list[str]):
    plan = plan_cell(robot, cell, order)
    segments = [s.segment for s in plan.segments]
    return plan, segments, validate_plan(robot, cell, segments)


@pytest.fixture(scope="module")
def plate_plan(ur5: Robot, ur5_cell: Cell):
    """A short plan on CAD alone that meets nothing in the ground truth, and its validation
    (invalid only for the tasks it leaves out)."""
    planned = _planned(ur5, ur5_cell, ["t0", "g000", "g100"])
    assert not planned[2].collisions and planned[2].min_clearance > 0
    return planned


@pytest.fixture(scope="module")
def hitting_plan(ur5: Robot, ur5_cell: Cell):
    """A short plan on CAD alone whose transit meets the hidden cable."""
    planned = _planned(ur5, ur5_cell, ["t0", "t1", "t2"])
    assert planned[2].collisions
    return planned


@pytest.fixture(scope="module")
def plate_files(tmp_path_factory, plate_plan):
    plan, _, report = plate_plan
    folder = tmp_path_factory.mktemp("plate")
    write_plan(plan, folder / "plan.json")
    (folder / "validation.json").write_text(json.dumps(report.to_json()))
    return folder


@pytest.mark.parametrize("cell_fixture", ["ur5_cell", "panda_cell"])
def test_visual_meshes_sit_on_the_collision_model(request, cell_fixture: str) -> None:
    """At home and at a random configuration the decimated visual meshes fill the same box
    as the URDF's collision meshes, which the planner checks (within 1 cm: visual and
    collision meshes of one link differ a little), and decimation at least halves every link
    of more than twice the face budget (quadric decimation stops short of the target where
    a collapse would fold the surface, so the budget is a target)."""
    cell = request.getfixturevalue(cell_fixture)
    robot = request.getfixturevalue({"ur5_cell": "ur5", "panda_cell": "panda"}[cell_fixture])
    visuals = robot_visuals(cell, robot)
    frames = sorted({v.frame for v in visuals})
    world = CollisionWorld.for_cell(robot, cell, None)
    rng = np.random.default_rng(3)
    for q in (robot.home, rng.uniform(robot.lower, robot.upper)):
        placed = frame_placements(robot, frames, q[None])[0]
        seen = trimesh.util.concatenate(
            [
                trimesh.Trimesh(
                    v.vertices @ placed[frames.index(v.frame), :3, :3].T
                    + placed[frames.index(v.frame), :3, 3],
                    v.faces,
                )
                for v in visuals
            ]
        )
        collision = trimesh.util.concatenate(robot_meshes(world, q))
        assert np.abs(seen.bounds - collision.bounds).max() < 0.01
    full = robot_visuals(cell, robot, faces_per_link=10**9)
    for frame in frames:
        before = sum(len(v.faces) for v in full if v.frame == frame)
        after = sum(len(v.faces) for v in visuals if v.frame == frame)
        assert after <= (before / 2 if before > 2 * FACES_PER_LINK else before)


def test_closest_approach_is_the_validations_own(ur5, ur5_cell, plate_plan) -> None:
    """Along the replay's own samples the named pair comes exactly as close as the report
    says, and its witness points lie that far apart, as python-fcl finds on its own."""
    _, segments, report = plate_plan
    a, b = report.clearance_pair.split(" <-> ")
    worlds = {
        t: CollisionWorld.for_cell(ur5, ur5_cell, t, include_hidden=True)
        for t in {s.tool for s in segments}
    }
    found = closest_approach(worlds, segments, a, b)
    assert found.distance == pytest.approx(report.min_clearance, abs=1e-9)
    assert np.linalg.norm(found.a - found.b) == pytest.approx(found.distance, abs=1e-6)
    # A second checker: trimesh's closest points on the two bodies' meshes, placed.
    tool = next(s.tool for s in segments)
    meshes = _placed_meshes(worlds[tool], configuration_at_time(segments, found.t))
    for point, name in ((found.a, a), (found.b, b)):
        assert _distance_to(meshes[name], point) < 1e-4
    assert nearest_points(worlds[tool], ur5.home, a, b).distance >= found.distance


def test_contact_point_lies_on_both_bodies(ur5, ur5_cell, hitting_plan, tmp_path) -> None:
    plan, segments, report = hitting_plan
    write_plan(plan, tmp_path / "plan.json")
    (tmp_path / "validation.json").write_text(json.dumps(report.to_json()))
    doc, _ = unpack(view_from_files(PLATE, tmp_path / "plan.json", tmp_path / "validation.json"))
    marks = doc["validation"]
    assert not marks["valid"] and len(marks["collisions"]) == len(report.collisions)
    world = CollisionWorld.for_cell(ur5, ur5_cell, segments[0].tool, include_hidden=True)
    for mark, event in zip(marks["collisions"], report.collisions, strict=True):
        meshes = _placed_meshes(world, configuration_at_time(segments, event.t_start))
        for name in (event.a, event.b):
            assert _distance_to(meshes[name], np.array(mark["point"])) < 0.005


def configuration_at_time(segments, t: float) -> np.ndarray:
    offset = 0.0
    for seg in segments:
        if t <= offset + seg.trajectory.duration + 1e-12:
            return configuration_at(seg, t - offset)
        offset += seg.trajectory.duration
    raise AssertionError(t)


def _placed_meshes(world: CollisionWorld, q: np.ndarray) -> dict[str, trimesh.Trimesh]:
    """Every body of the world as a placed mesh, by the name reports give it."""
    robot = robot_meshes(world, q)
    out: dict[str, list] = {}
    for i, mesh in enumerate(robot):
        out.setdefault(world.body_name(i), []).append(mesh)
    for b in world.env_bodies:
        out.setdefault(b.name, []).append(b.mesh.copy().apply_transform(b.placement))
    return {k: trimesh.util.concatenate(v) for k, v in out.items()}


def _distance_to(mesh: trimesh.Trimesh, point: np.ndarray) -> float:
    """Distance from a point to a closed mesh (0 inside it), over every triangle."""
    if mesh.contains(point[None])[0]:
        return 0.0
    triangles = mesh.triangles
    nearest = trimesh.triangles.closest_point(triangles, np.repeat(point[None], len(triangles), 0))
    return float(np.linalg.norm(nearest - point, axis=1).min())


def test_view_of_files_carries_the_plan(plate_files, plate_plan, ur5) -> None:
    plan, _, report = plate_plan
    page = view_from_files(PLATE, plate_files / "plan.json", plate_files / "validation.json")
    doc, buffer = unpack(page)
    assert doc["cell"] == "ur5-drill-plate" and doc["robot"] == "ur5"
    times = array(buffer, doc["plan"]["times"])
    assert times[0] == 0 and times[-1] == pytest.approx(plan.cycle_time, abs=1e-5)
    assert np.all(np.diff(times) > 0)
    samples, frames = len(times), len(doc["frames"])
    assert array(buffer, doc["plan"]["positions"]).size == samples * frames * 3
    quats = array(buffer, doc["plan"]["quaternions"]).reshape(samples, frames, 4)
    assert np.allclose(np.linalg.norm(quats, axis=2), 1, atol=1e-5)
    assert [s["kind"] for s in doc["plan"]["segments"]] == [s.segment.kind for s in plan.segments]
    numbered = {t["id"]: t["number"] for t in doc["tasks"] if t["number"]}
    assert numbered == {tid: k + 1 for k, tid in enumerate(plan.order)}
    marks = doc["validation"]
    assert marks["valid"] == report.valid
    assert marks["closest"]["distance"] == pytest.approx(report.min_clearance, abs=1e-6)
    kinds = {b["kind"] for b in doc["bodies"]}
    assert {"part", "obstacle", "hidden"} <= kinds
    assert doc["voxels"] is None  # planned on CAD alone: no voxels to show


def test_view_of_a_cell_alone_shows_the_observed_voxels() -> None:
    doc, buffer = unpack(view_from_files(MOLD))
    assert doc["plan"]["samples"] == 1 and doc["plan"]["segments"] == []
    layers = {layer["name"]: layer for layer in doc["voxels"]["layers"]}
    assert layers["occupied"]["count"] > 0 and layers["unknown"]["avoided"]
    ijk = array(buffer, layers["occupied"]["ijk"]).reshape(-1, 3)
    assert len(ijk) == layers["occupied"]["shown"] and ijk.max() < 65535


def test_page_is_self_contained(plate_plan, ur5, ur5_cell) -> None:
    """No URL the browser would fetch: scripts and styles inline, modules as data: URLs."""
    _, segments, report = plate_plan
    page = view_of_plan(ur5, ur5_cell, segments, [], report)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    imports = json.loads(re.search(r'type="importmap">(.*?)</script>', page, re.S).group(1))
    assert set(imports["imports"]) == {
        "three",
        "three/core",
        "three/addons/OrbitControls.js",
        "three/addons/CSS2DRenderer.js",
    }
    assert all(u.startswith("data:text/javascript;base64,") for u in imports["imports"].values())


def test_vendored_three_is_the_release_unchanged() -> None:
    """The hashes in vendor/three/README.md are those of the files shipped."""
    table = (VENDOR / "README.md").read_text()
    rows = re.findall(r"^\| (\S+\.js) \| \S+ \| ([0-9a-f]{64}) \|$", table, re.M)
    assert len(rows) == 4
    for name, digest in rows:
        assert hashlib.sha256((VENDOR / name).read_bytes()).hexdigest() == digest


# ----------------------------------------------------------------------------- bad input


def test_plan_of_another_cell_is_refused_by_field(plate_files) -> None:
    with pytest.raises(PlanFileError) as e:
        view_from_files(MOLD, plate_files / "plan.json")
    text = str(e.value)
    for field in ("plan.json: robot:", "plan.json: cell:", "plan.json: joints:"):
        assert field in text
    # Every segment's tool is unknown there too: three named, the rest counted.
    assert text.count(": unknown tool") == 3 and "more segments like these" in text


def test_validation_needs_its_plan(plate_files) -> None:
    with pytest.raises(PlanFileError, match=r"validation.json: needs the plan"):
        view_from_files(PLATE, None, plate_files / "validation.json")


def _broken(folder: Path, name: str, change) -> Path:
    data = json.loads((folder / "validation.json").read_text())
    change(data)
    path = folder / name
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda d: d.pop("cycle_time"), "cycle_time: Field required"),
        (lambda d: d.update(valid="yes"), "valid: Input should be a valid boolean"),
        (lambda d: d.update(cycle_time=d["cycle_time"] + 5), "cycle_time: "),
        (lambda d: d.update(clearance_pair="wrist_1_link and riser"), "clearance_pair: expected"),
        (lambda d: d.update(clearance_pair="wrist_1_link <-> gantry"), "clearance_pair: no body"),
        (lambda d: d.update(min_clearance=d["min_clearance"] + 0.01), "min_clearance: "),
        (
            lambda d: d["collisions"].append(
                {"segment": 999, "t_start": 0, "t_end": 0, "a": "x", "b": "y", "hidden": False}
            ),
            "collisions[0].segment: segment 999",
        ),
    ],
)
def test_broken_validation_is_refused_by_field(plate_files, change, field) -> None:
    path = _broken(plate_files, "bad-validation.json", change)
    with pytest.raises(ViewInputError) as e:
        view_from_files(PLATE, plate_files / "plan.json", path)
    assert f"bad-validation.json: {field}" in str(e.value)


def test_report_of_the_plan_before_its_file_rounded_it_fits(plate_plan) -> None:
    """`make demo` validates the plan in memory and writes the file, which rounds each time
    stamp to 1e-7 s: over 200 segments the cycle times differ by microseconds, and still
    fit; a millisecond off does not."""
    _, _, report = plate_plan
    record = validation_from(report.to_json(), "validation.json")
    segments = 200
    rounded = [(record.cycle_time + 200 * 4e-8) / segments] * segments
    assert fit_issues(record, "validation.json", rounded) == []
    later = [(record.cycle_time + 1e-3) / segments] * segments
    assert [i.field for i in fit_issues(record, "validation.json", later)] == ["cycle_time"]


def test_validation_that_is_not_json(plate_files) -> None:
    path = plate_files / "garbled.json"
    path.write_text('{"valid": tru')
    with pytest.raises(ViewInputError, match=r"garbled.json:1: invalid JSON"):
        view_from_files(PLATE, plate_files / "plan.json", path)


def test_write_is_atomic(tmp_path: Path) -> None:
    target = tmp_path / "view.html"
    target.write_text("old")
    write_html("new page", target)
    assert target.read_text() == "new page"
    assert [p.name for p in tmp_path.iterdir()] == ["view.html"]


def test_cli_writes_nothing_on_bad_input(plate_files, tmp_path: Path) -> None:
    from service.cli.app import app

    out = tmp_path / "view.html"
    bad = _broken(plate_files, "late.json", lambda d: d.update(cycle_time=1.0))
    result = CliRunner().invoke(
        app,
        [
            "view",
            str(PLATE),
            "--plan",
            str(plate_files / "plan.json"),
            "--validation",
            str(bad),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 2, result.output
    assert "late.json: cycle_time:" in result.output
    assert not out.exists()
    result = CliRunner().invoke(
        app, ["view", str(MOLD), "--plan", str(plate_files / "plan.json"), "--out", str(out)]
    )
    assert result.exit_code == 2 and "plan.json: robot:" in result.output
    assert not out.exists()


def test_plan_writes_its_view(tmp_path: Path) -> None:
    """`cellseq plan --view`: a plan of plate-a cut to two tasks, and its page."""
    from service.cli.app import app

    doc = yaml.safe_load((CELLS / "parts" / "plates" / "plate-a.yaml").read_text())
    tasks = [
        {k: v for k, v in t.items() if k not in ("neighbors", "after")} for t in doc["tasks"][:2]
    ]
    part = tmp_path / "cut.yaml"
    part.write_text(yaml.safe_dump({**doc, "id": "plate-a-cut", "tasks": tasks}))
    plan, view = tmp_path / "plan.json", tmp_path / "view.html"
    args = ["plan", "--cell", str(PLATE), "--part", str(part), "--world", "cad"]
    result = CliRunner().invoke(app, [*args, "--out", str(plan), "--view", str(view)])
    assert result.exit_code == 0, result.output
    page, _ = unpack(view.read_text())
    record = json.loads(plan.read_text())
    numbers = {t["id"]: t["number"] for t in page["tasks"]}
    assert numbers == {tid: k + 1 for k, tid in enumerate(record["order"])}
    assert page["part"] == "plate-a-cut" and page["validation"] is not None
    assert page["plan"]["duration"] == pytest.approx(record["cycle_time"], abs=1e-5)
