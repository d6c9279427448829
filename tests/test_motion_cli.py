"""cellseq plan-motion: a motion query from a scene file of a robot and obstacles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from service.cli.app import app

runner = CliRunner()
SCENE = """name: post
robot: {model: ur5}
planning: {time_limit: 2.0, seed: 3}
obstacles:
  - name: table
    geometry: {type: box, size: [1, 1, 0.02]}
    pose: {xyz: [0.5, 0, -0.011]}
  - name: post
    geometry: {type: cylinder, radius: 0.05, length: 1.0}
    pose: {xyz: [0.45, 0.25, 0.5]}
"""
START, GOAL = "0,-1.9,1.9,-1.57,-1.57,0", "1.2,-1.2,1.5,-1.57,-1.57,0"


@pytest.fixture
def scene(tmp_path: Path) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(SCENE)
    return path


def test_plan_motion_writes_a_path_from_start_to_goal(scene: Path, tmp_path: Path) -> None:
    out = tmp_path / "motion.json"
    result = runner.invoke(
        app, ["plan-motion", str(scene), "--start", START, "--goal", GOAL, "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    motion = json.loads(out.read_text())
    assert motion["ok"] and len(motion["joints"]) == 6
    path = np.array(motion["path"])
    assert np.allclose(path[0], [float(v) for v in START.split(",")])
    assert np.allclose(path[-1], [float(v) for v in GOAL.split(",")])


def test_plan_motion_time_gives_the_timed_path(scene: Path, tmp_path: Path) -> None:
    """Issue 29, item 8: as gRPC PlanMotion, a trajectory timed within the robot's limits."""
    args = ["plan-motion", str(scene), "--start", START, "--goal", GOAL, "--time", "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    timed = json.loads(result.stdout)["trajectory"]
    t, q = np.array(timed["t"]), np.array(timed["q"])
    assert t[0] == 0 and np.all(np.diff(t) > 0) and timed["duration"] == pytest.approx(t[-1])
    assert np.allclose(q[0], [float(v) for v in START.split(",")], atol=1e-9)
    assert np.allclose(timed["qd"][-1], 0, atol=1e-6)
    text = runner.invoke(app, args[:-1])
    assert "timed: " in text.stdout and " s of motion" in text.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--start", "0,0,nan,0,0,0", "--goal", GOAL], "--start[2]: must be a finite number"),
        (["--start", START, "--goal", "1,2"], "goal: expected 6 joint positions"),
        (["--start", START, "--goal", GOAL, "--time-limit", "0"], "--time-limit: must be a pos"),
        (["--start", START, "--goal", GOAL, "--tool", "drill"], "--tool: unknown 'drill'"),
        (["--start", START, "--goal", GOAL, "--goal-bias", "2"], "goal_bias: must be in [0, 1]"),
        (["--start", START, "--goal", GOAL, "--resolution", "1"], "resolution: must be in"),
        (["--start", START, "--goal", GOAL, "--simplify-time", "0"], "simplify_time: must be"),
        (["--start", START, "--goal", GOAL, "--time-limit", "1e9"], "time_limit: must be in"),
    ],
)
def test_bad_input_exits_2_naming_the_field(scene: Path, args: list[str], message: str) -> None:
    result = runner.invoke(app, ["plan-motion", str(scene), *args])
    assert result.exit_code == 2 and message in result.output


def test_an_end_in_collision_exits_1_naming_the_pair(scene: Path) -> None:
    into_table = "0,0.6,0,-1.57,-1.57,0"
    result = runner.invoke(app, ["plan-motion", str(scene), "--start", START, "--goal", into_table])
    assert result.exit_code == 1 and "goal in collision" in result.output
    assert "table" in result.output


def test_planner_parameters_reach_the_planner(scene: Path, tmp_path: Path) -> None:
    out = tmp_path / "motion.json"
    args = ["--start", START, "--goal", GOAL, "--planner", "RRT", "--goal-bias", "0.3"]
    args += ["--intermediate-states", "--resolution", "0.01", "--simplify-time", "0.2"]
    result = runner.invoke(app, ["plan-motion", str(scene), *args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    motion = json.loads(out.read_text())
    assert motion["ok"] and motion["planner"] == "RRT"  # the post blocks the straight segment
    chosen = {"planner": "RRT", "goal_bias": 0.3, "intermediate_states": True}
    chosen |= {"resolution": 0.01, "simplify_time": 0.2}
    assert {k: motion["options"][k] for k in chosen} == chosen

    # The options steer OMPL's search: with the same seed and a short simplification, the
    # same options find the same path, another goal bias or no intermediate states another.
    def path(*options: str) -> list:
        again = tmp_path / "again.json"
        args = ["plan-motion", str(scene), "--start", START, "--goal", GOAL, "--planner", "RRT"]
        args += ["--seed", "7", "--simplify-time", "0.001", *options, "--out", str(again)]
        assert runner.invoke(app, args).exit_code == 0
        return json.loads(again.read_text())["path"]

    first = path("--goal-bias", "0.3", "--intermediate-states")
    assert path("--goal-bias", "0.3", "--intermediate-states") == first
    assert path("--goal-bias", "0.9", "--intermediate-states") != first
    assert path("--goal-bias", "0.3") != first
