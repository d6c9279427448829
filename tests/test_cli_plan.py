"""`cellseq plan` as a user meets it (issue 29, items 1, 6 and 7): the verdict and the
validation file from its one replay, a timing line that accounts for the wall time, the
tool-grouped nearest order, and progress on stderr (a line a stage in a pipe, live on a
terminal, none with --quiet), no ANSI codes where the output is not a terminal."""

from __future__ import annotations

import json
import os
import pty
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from robots import EXAMPLE_CELLS as CELLS

CELL = CELLS / "ur5-drill-plate.yaml"
CELLSEQ = str(Path(sys.executable).with_name("cellseq"))


def cellseq(*args: str) -> subprocess.CompletedProcess:
    """The installed script with its output in pipes, as in a script or a log."""
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_INTERACTIVE")}
    return subprocess.run(
        [CELLSEQ, *args], capture_output=True, text=True, timeout=600, env={**env, "COLUMNS": "80"}
    )


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess, float]:
    """The shipped UR5 plate planned on its CAD model with --validation, and the seconds
    the command took from outside."""
    folder = tmp_path_factory.mktemp("plan")
    began = time.perf_counter()
    proc = cellseq(
        "plan",
        "--cell",
        str(CELL),
        "--world",
        "cad",
        "--out",
        str(folder / "plan.json"),
        "--validation",
        str(folder / "validation.json"),
    )
    assert proc.returncode == 0, proc.stderr
    return folder, proc, time.perf_counter() - began


@pytest.fixture(scope="module")
def validated_quietly(planned) -> subprocess.CompletedProcess:
    """`cellseq validate` of the plan with --quiet (one replay for the tests that read it)."""
    folder, _, _ = planned
    return cellseq("validate", str(folder / "plan.json"), "--cell", str(CELL), "--quiet")


def test_plan_prints_the_verdict_and_writes_the_validation_of_its_replay(planned) -> None:
    folder, proc, _ = planned
    validation = json.loads((folder / "validation.json").read_text())
    verdict = "valid" if validation["valid"] else "invalid"
    assert f"in the ground-truth cell: {verdict}" in proc.stdout
    plan = json.loads((folder / "plan.json").read_text())
    cycle = sum(s["duration"] for s in plan["segments"])
    assert validation["cycle_time"] == pytest.approx(cycle, abs=1e-3)
    # `cellseq view` takes it as it takes `cellseq validate --json`'s document
    view = folder / "view.html"
    args = ["--plan", str(folder / "plan.json"), "--validation", str(folder / "validation.json")]
    shown = cellseq("view", str(CELL), *args, "--out", str(view))
    assert shown.returncode == 0 and view.stat().st_size > 10_000, shown.stderr


def test_the_timing_line_accounts_for_the_whole_wall_time(planned) -> None:
    _, proc, outside = planned
    line = next(x for x in proc.stdout.splitlines() if x.startswith("wall "))
    wall = float(re.match(r"wall ([\d.]+) s: ", line).group(1))
    laps = [float(x) for x in re.findall(r" ([\d.]+)(?:,|$)", line)]
    assert {"imports", "loading", "motion planning", "timing", "validation", "writing"} <= {
        name.strip() for name in re.findall(r"[:,] ([a-zA-Z ,]+?) [\d.]+", line)
    }, line
    assert sum(laps) == pytest.approx(wall, abs=0.05)
    # all of the command but the interpreter's start and the CLI's own import
    assert 0.6 * outside < wall <= outside, (wall, outside)


def test_nearest_does_one_tool_at_a_time(planned) -> None:
    folder, proc, _ = planned
    plan = json.loads((folder / "plan.json").read_text())
    tools = {s["tool"] for s in plan["segments"]}
    changes = sum(s["kind"] == "tool_change" for s in plan["segments"])
    assert len(tools) == 2 and changes == 1
    assert "1 tool change)" in proc.stdout


def test_progress_in_a_pipe_is_one_line_a_stage_without_ansi(planned) -> None:
    _, proc, _ = planned
    stages = [re.sub(r"^\[\s*[\d.]+ s\] ", "", x) for x in proc.stderr.splitlines()]
    assert stages[:2] == ["IK (24)", "planning (24)"] and stages[2].startswith("replay ("), stages
    assert "\x1b[" not in proc.stdout + proc.stderr


def test_quiet_shows_no_progress(planned, validated_quietly) -> None:
    folder, _, _ = planned
    quiet = validated_quietly
    assert quiet.returncode in (0, 1) and quiet.stderr == ""
    loud = cellseq("validate", str(folder / "plan.json"), "--cell", str(CELL))
    assert re.fullmatch(r"\[\s*[\d.]+ s\] replay \(\d+\)\n", loud.stderr), loud.stderr


def test_progress_on_a_terminal_shows_the_stage_and_its_count(planned) -> None:
    """Under a pseudo-terminal: rich's live display with the count done of the total."""
    folder, _, _ = planned
    segments = len(json.loads((folder / "plan.json").read_text())["segments"])
    main, sub = pty.openpty()
    proc = subprocess.Popen(
        [CELLSEQ, "validate", str(folder / "plan.json"), "--cell", str(CELL)],
        stdin=sub,
        stdout=sub,
        stderr=sub,
    )
    os.close(sub)
    seen = b""
    while True:
        try:
            chunk = os.read(main, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    proc.wait(timeout=600)
    os.close(main)
    text = seen.decode(errors="replace")
    assert f"{segments}/{segments}" in text and "replay" in text, text[-2000:]


def test_transit_and_task_clearance_are_reported_apart(planned, validated_quietly) -> None:
    """Issue 29, item 8: the least clearance on the motions between tasks apart from the one
    at the tasks (where the drill tip is next to the riser), in the validation file and in
    `plan`'s and `validate`'s printouts; the transit figure recomputed on the python-fcl
    route over the transits' own samples."""
    from robots.cell import load_cell
    from robots.collision import CollisionWorld
    from robots.robot import load_robot
    from robots.validation import resample
    from service.planning.planfile import plan_segments, read_plan

    folder, proc, _ = planned
    v = json.loads((folder / "validation.json").read_text())
    assert v["min_clearance"] == min(v["transit_clearance"], v["task_clearance"])
    assert v["task_clearance_pair"].startswith("tool:"), v["task_clearance_pair"]
    cell = load_cell(CELL)
    robot = load_robot(cell)
    record = read_plan(folder / "plan.json")
    segments = plan_segments(record, robot, cell, "plan.json")
    truth = {
        tool: CollisionWorld.for_cell(robot, cell, tool, include_hidden=True, native=False)
        for tool in {s.tool for s in segments}
    }
    transit, at_tasks = [], []
    for seg in segments:
        world = truth[seg.tool]
        skip = world.tool_part_pairs()
        if seg.kind == "approach":  # its last state is the task pose
            at_tasks.append(world.clearance(seg.trajectory.q[-1], skip).distance)
        elif seg.kind == "transit":
            _, q, _ = resample(seg.trajectory, 0.001, 0.005)
            transit += [world.clearance(c, skip).distance for c in q[::50]]
    assert v["transit_clearance"] == pytest.approx(min(transit), abs=1e-6)
    assert v["task_clearance"] <= min(at_tasks) + 1e-6  # the file rounds q to 1e-7 rad
    line = (
        f"min clearance on transits {v['transit_clearance'] * 1000:.1f} mm "
        f"({v['transit_clearance_pair']}), at tasks {v['task_clearance'] * 1000:.1f} mm "
        f"({v['task_clearance_pair']})"
    )
    assert line in proc.stdout
    shown = validated_quietly
    assert line in shown.stdout, shown.stdout
    summary = cellseq("validate", str(folder / "plan.json"), "--cell", str(CELL), "--json")
    replayed = json.loads(summary.stdout)  # from the file's q, rounded to 1e-7 rad
    assert replayed["transit_clearance"] == pytest.approx(v["transit_clearance"], abs=1e-6)
