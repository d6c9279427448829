"""The cell plan end to end: planned on a world, validated on the ground truth."""

from __future__ import annotations

import dataclasses
import itertools
import json
import os

import numpy as np
import pytest
from planpoints import ball, on_the_path

from robots import validation
from robots.motion import densify
from robots.reachability import worlds_for
from robots.trajectory import Trajectory
from robots.validation import Segment, validate_plan
from service.learning.ordering import OrderError, resolve_order
from service.planning.alongside import ReplayAlongside, ReplayFailed
from service.planning.cellplan import plan_cell
from service.planning.planfile import PlanFileError, plan_segments, read_plan, write_plan


@pytest.fixture(scope="module")
def order(ur5_cell) -> list[str]:
    return resolve_order("nearest", ur5_cell.part)


@pytest.fixture(scope="module")
def truth_plan(ur5, ur5_cell, order):
    """Planned with the hidden obstacles known: what a fully observed cell gives."""
    return plan_cell(ur5, ur5_cell, order, worlds=worlds_for(ur5, ur5_cell, include_hidden=True))


@pytest.fixture(scope="module")
def cad_plan(ur5, ur5_cell, order):
    """Planned on the CAD model only: blind to the cable across the cell."""
    return plan_cell(ur5, ur5_cell, order)


def segments(plan) -> list[Segment]:
    return [s.segment for s in plan.segments]


def test_plan_visits_every_task_once_in_order(truth_plan, order) -> None:
    approaches = [s.segment.end for s in truth_plan.segments if s.segment.kind == "approach"]
    assert approaches == order
    kinds = [s.segment.kind for s in truth_plan.segments]
    assert kinds[0] == "transit" and kinds[-1] == "transit" and kinds.count("tool_change") >= 1
    assert truth_plan.cycle_time == pytest.approx(
        sum(s.segment.trajectory.duration for s in truth_plan.segments)
    )


def test_fully_observed_plan_validates(ur5, ur5_cell, truth_plan) -> None:
    report = validate_plan(ur5, ur5_cell, segments(truth_plan))
    assert report.valid, report.to_json()
    assert report.step == 0.001 and report.samples > truth_plan.cycle_time / 0.001
    assert report.min_clearance > 0 and not report.missing_tasks
    assert all(c.worst_ratio <= 1.01 for c in report.limits)


def test_planned_trajectories_pass_an_independent_dense_check(
    ur5, ur5_cell, truth_plan, coal_oracle, coal_free
) -> None:
    oracles = {}
    for planned in truth_plan.segments:
        seg = planned.segment
        gm = oracles.setdefault(seg.tool, coal_oracle(ur5, ur5_cell, seg.tool, True))
        assert coal_free(ur5, gm, densify(seg.trajectory.q, 0.005)).all(), (
            f"{seg.kind} {seg.start}->{seg.end}"
        )


def test_a_plan_through_a_hidden_obstacle_fails_and_names_it(ur5, ur5_cell, cad_plan) -> None:
    """The CAD-only plan, with a hidden ball added on its way (so whatever way it took)."""
    across = ball("unseen-ball", on_the_path(ur5, cad_plan))
    cell = ur5_cell.model_copy(update={"hidden": [*ur5_cell.hidden, across]})
    report = validate_plan(ur5, cell, segments(cad_plan))
    assert not report.valid
    assert report.collisions and all(c.hidden for c in report.collisions)
    assert "unseen-ball" in {c.b for c in report.collisions}
    assert {c.b for c in report.collisions} <= {o.name for o in cell.hidden}
    first = report.collisions[0]
    assert 0 <= first.t_start <= first.t_end <= report.cycle_time


def test_the_replay_measures_tied_clearance_samples_once(ur5, ur5_world, monkeypatch) -> None:
    """Samples the compiled checker ranks alike (a robot at rest; a pair no joint moves) are
    one python-fcl measurement, with that measurement's figure."""
    skip = ur5_world.tool_part_pairs()
    expected = ur5_world.clearance(ur5.home, skip)
    measured, clearance = [], ur5_world.clearance
    monkeypatch.setattr(
        ur5_world, "clearance", lambda q, skip=frozenset(): measured.append(q) or clearance(q, skip)
    )
    near, still = validation._Nearest(), np.repeat(ur5.home[None], 20, axis=0)
    for _ in range(3):  # three segments at rest at home
        near.rank(ur5_world, ur5_world.clearances(still, skip), still, skip)
    assert len(near.near) == 60
    assert near.measure() == (expected.distance, str(expected)) and len(measured) == 1


def test_precedence_and_completeness_are_checked(ur5, ur5_cell, truth_plan) -> None:
    segs = segments(truth_plan)
    first_task = next(k for k, s in enumerate(segs) if s.kind == "approach")
    dropped = segs[:first_task] + segs[first_task + 2 :]  # the first task's approach and retreat
    report = validate_plan(ur5, ur5_cell, dropped)
    missing = segs[first_task].end
    assert report.missing_tasks == [missing] and not report.valid
    followers = [t.id for t in ur5_cell.part.tasks if missing in t.after]
    assert report.precedence_violations == [f"{t} done before {missing}" for t in followers]


def test_limit_violation_is_reported_with_its_ratio(ur5, ur5_cell, truth_plan) -> None:
    segs = segments(truth_plan)
    k = next(i for i, s in enumerate(segs) if s.kind == "transit" and s.trajectory.duration > 0.5)
    tr = segs[k].trajectory
    fast = Trajectory(tr.t / 2, tr.q, tr.qd * 2, tr.qdd * 4)  # the same path twice as fast
    segs[k] = Segment(segs[k].kind, segs[k].start, segs[k].end, segs[k].tool, fast)
    report = validate_plan(ur5, ur5_cell, segs)
    velocity = next(c for c in report.limits if c.quantity == "velocity")
    assert not report.valid and velocity.worst_ratio > 1.5


def test_plan_file_round_trip(tmp_path, ur5, ur5_cell, truth_plan) -> None:
    path = tmp_path / "plan.json"
    write_plan(truth_plan, path)
    record = read_plan(path)
    assert record.order == truth_plan.order and record.schema_ == "cellseq.plan/v1"
    back = plan_segments(record, ur5, ur5_cell, path.name)
    report = validate_plan(ur5, ur5_cell, back)
    assert report.valid and report.cycle_time == pytest.approx(truth_plan.cycle_time, abs=1e-5)


@pytest.fixture()
def plan_json(tmp_path, truth_plan):
    path = tmp_path / "plan.json"
    write_plan(truth_plan, path)
    return path, json.loads(path.read_text())


def edited(path, data) -> str:
    path.write_text(json.dumps(data))
    with pytest.raises(PlanFileError) as e:
        read_plan(path)
    return str(e.value)


def test_corrupt_plan_files_get_clear_errors(plan_json) -> None:
    path, data = plan_json
    path.write_text(path.read_text()[:5000])
    with pytest.raises(PlanFileError, match=r"plan.json:1: invalid JSON"):
        read_plan(path)
    assert "schema: Input should be 'cellseq.plan/v1'" in edited(
        path, {**data, "schema": "cellseq.plan/v0"}
    )
    bad = json.loads(json.dumps(data))
    del bad["segments"][2]["qd"]
    assert "segments[2].qd: Field required" in edited(path, bad)
    bad = json.loads(json.dumps(data))
    bad["segments"][1]["q"][3] = bad["segments"][1]["q"][3][:-1]
    assert "segments[1].q[3]: expected 6 numbers (one per joint), got 5" in edited(path, bad)
    bad = json.loads(json.dumps(data))
    bad["segments"][0]["t"][2] = bad["segments"][0]["t"][1]
    assert "segments[0]: t must increase strictly" in edited(path, bad)
    bad = json.loads(json.dumps(data))
    bad["segments"][0]["q"][1][0] = "NaN"
    assert "segments[0].q[1][0]: Input should be a finite number" in edited(path, bad)


def test_plan_for_another_cell_is_refused(plan_json, ur5, ur5_cell, panda, panda_cell) -> None:
    path, _ = plan_json
    with pytest.raises(PlanFileError) as e:
        plan_segments(read_plan(path), panda, panda_cell, path.name)
    assert "plan.json: cell: plan is for cell 'ur5-drill-plate', not 'panda-layup-mold'" in str(
        e.value
    )


def test_hand_edited_jump_is_caught_by_validation(plan_json, ur5, ur5_cell) -> None:
    path, data = plan_json
    data["segments"][3]["q"][10][0] += 0.5  # a hand edit: one sample half a radian off
    path.write_text(json.dumps(data))
    report = validate_plan(ur5, ur5_cell, plan_segments(read_plan(path), ur5, ur5_cell, path.name))
    assert not report.valid


def test_given_order_is_completed_and_must_respect_precedence(ur5_cell) -> None:
    ids = [t.id for t in ur5_cell.part.tasks]
    completed = resolve_order("given:t3,t1", ur5_cell.part)  # a prefix: nearest does the rest
    assert completed[:2] == ["t3", "t1"] and sorted(completed) == sorted(ids)
    with pytest.raises(OrderError, match="comes before t0, which must come first"):
        resolve_order("given:" + ",".join(ids[1:]), ur5_cell.part)  # t0 is what the rest follow
    bolt = next(t for t in ur5_cell.part.tasks if t.after)
    early = [bolt.id] + [i for i in ids if i != bolt.id]
    with pytest.raises(OrderError, match=f"{bolt.id} comes before"):
        resolve_order("given:" + ",".join(early), ur5_cell.part)
    with pytest.raises(OrderError, match=r"expected 'nearest', 'learned' or 'given:ID,ID,\.\.\.'"):
        resolve_order("shortest", ur5_cell.part)


def test_timed_trajectories_are_continuous(truth_plan) -> None:
    segs = segments(truth_plan)
    for a, b in itertools.pairwise(segs):
        assert np.allclose(a.trajectory.q[-1], b.trajectory.q[0], atol=1e-9)


def test_the_replay_alongside_reports_what_the_replay_in_process_does(
    ur5, ur5_cell, truth_plan
) -> None:
    """Segments sent as planned, one replaced after it was sent (as a view's hold replaces
    the last), one never sent: the report is the finished plan's, as validate_plan gives it."""
    first, *rest = truth_plan.segments
    tr, zero = first.segment.trajectory, np.zeros((1, len(ur5.home)))
    longer = Trajectory(  # held 0.5 s at its end: 500 samples more to replay
        np.append(tr.t, tr.t[-1] + 0.5),
        np.vstack([tr.q, tr.q[-1:]]),
        np.vstack([tr.qd, zero]),
        np.vstack([tr.qdd, zero]),
    )
    held = dataclasses.replace(first, segment=dataclasses.replace(first.segment, trajectory=longer))
    final = [held, *rest]
    with ReplayAlongside(ur5, ur5_cell) as replay:
        for planned in truth_plan.segments[:-1]:
            replay.send(planned)
        report = replay.report(final)
    expected = validate_plan(ur5, ur5_cell, [p.segment for p in final])
    assert report.to_json() == expected.to_json()
    assert report.samples > validate_plan(ur5, ur5_cell, segments(truth_plan)).samples


def test_a_failed_replay_alongside_says_why_and_leaves_no_process(ur5, ur5_cell, truth_plan):
    broken = dataclasses.replace(
        truth_plan.segments[0], segment=dataclasses.replace(segments(truth_plan)[0], tool="nope")
    )
    with ReplayAlongside(ur5, ur5_cell) as replay:
        replay.send(broken)
        with pytest.raises(ReplayFailed, match="in tool_bodies"):
            replay.report([broken])
    with pytest.raises(ChildProcessError):
        os.waitpid(replay.pid, os.WNOHANG)  # reaped
    with ReplayAlongside(ur5, ur5_cell) as unused:  # a plan that failed: nothing to report
        unused.send(truth_plan.segments[0])
    with pytest.raises(ChildProcessError):
        os.waitpid(unused.pid, os.WNOHANG)


def test_each_retreat_is_its_approach_reversed_in_time(truth_plan) -> None:
    planned = truth_plan.segments
    pairs = [(a, r) for a, r in itertools.pairwise(planned) if a.segment.kind == "approach"]
    assert len(pairs) == len(truth_plan.order) and all(
        r.segment.kind == "retreat" for _, r in pairs
    )
    for approach, retreat in pairs:
        back = approach.segment.trajectory.reversed()
        there = retreat.segment.trajectory
        assert np.array_equal(there.t, back.t) and np.array_equal(there.q, back.q)
        assert np.array_equal(there.qd, back.qd) and np.array_equal(there.qdd, back.qdd)
        assert (retreat.segment.start, retreat.segment.end) == (
            approach.segment.end,
            approach.segment.start,
        )
