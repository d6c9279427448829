"""Simulated demonstrators: the Boltzmann one of the tests (demo JSONL lines and metadata,
Boltzmann-rational samples) and the habits behind the shipped example demos."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import numpy as np
import pytest
from seqtest import HIDDEN

from sequencing.scoring import log_likelihood
from sequencing.simulate import habits
from sequencing.simulate.demonstrator import Demonstrator, write_demos
from sequencing.simulate.rules import rule_order
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import TaskSet, check_order


def test_jsonl_lines_and_metadata_are_written(rng, tmp_path):
    parts = [random_plate(rng, 2, 3, "small"), random_plate(rng, 4, 5, "large")]
    demonstrator = Demonstrator(HIDDEN, temperature=0.5, name="t05", exact_limit=12)
    meta = write_demos(demonstrator, parts, 3, seed=11, jsonl_path=tmp_path / "demos.jsonl")
    lines = [json.loads(x) for x in (tmp_path / "demos.jsonl").read_text().splitlines()]
    assert len(lines) == 6
    for line in lines:
        part = parts[0] if line["part"] == "small" else parts[1]
        check_order(part, part.index_of(line["sequence"]))
        assert line["demonstrator"] == "sim-t05" and line["simulated"] is True
        datetime.fromisoformat(line["recorded_at"])
    assert {x["sampler"] for x in lines if x["part"] == "large"} == {"sequential"}
    saved = json.loads((tmp_path / "demos.meta.json").read_text())
    assert saved == meta
    assert saved["simulated"] is True and saved["seed"] == 11
    assert saved["weights"] == HIDDEN and saved["temperature"] == 0.5


def test_same_seed_same_demos(rng, tmp_path):
    parts = [random_plate(rng, 2, 4, "p")]
    for name in ("a", "b"):
        write_demos(Demonstrator(HIDDEN), parts, 4, seed=3, jsonl_path=tmp_path / f"{name}.jsonl")
    seqs = [
        [json.loads(x)["sequence"] for x in (tmp_path / f"{n}.jsonl").read_text().splitlines()]
        for n in ("a", "b")
    ]
    assert seqs[0] == seqs[1]


def test_colder_demonstrators_are_more_predictable(rng):
    part = random_plate(rng, 3, 3)
    means = []
    for temperature in (0.25, 4.0):
        demonstrator = Demonstrator(HIDDEN, temperature=temperature)
        demos = demonstrator.sample(part, 50, rng)
        means.append(log_likelihood(demonstrator.model(), part, demos).mean())
    assert means[0] > means[1] + 3
    with pytest.raises(ValueError, match="temperature"):
        Demonstrator(HIDDEN, temperature=0.0)


def test_large_parts_are_sampled_step_by_step_and_honour_precedence(rng):
    part = random_plate(rng, 5, 8, precedence_edges=10)
    demos = Demonstrator(HIDDEN).sample(part, 5, rng)
    assert demos.shape == (5, 40)
    for order in demos:
        check_order(part, order)


# --- the habit demonstrators of the shipped demos (sequencing.simulate.habits) ------------------


def drilled_plate() -> TaskSet:
    """Four tooling holes at the corners of a 6 × 4 plate (unit pitch), two rows of 5 mm holes
    at y = 0 and 1 (x = 0..3) and two 8 mm holes at y = 2, x = 1 and 2."""
    xy = [(-1, -1), (5, 3), (-1, 3), (5, -1)]  # tooling, in tack order
    xy += [(x, y) for y in (0, 1) for x in range(4)] + [(1, 2), (2, 2)]
    n = len(xy)
    diameter = np.array([5.0] * 12 + [8.0] * 2)
    return TaskSet(
        part_id="drilled",
        ids=tuple(f"h{i}" for i in range(n)),
        positions=np.array([(x, y, 0.0) for x, y in xy]),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=tuple(f"drill-{d:g}" for d in diameter),
        kinds=("drill",) * n,
        adjacency=np.zeros((n, n), dtype=bool),
        precedence=np.zeros((n, n), dtype=bool),
        attributes={"diameter": diameter},
    )


def test_drillers_pin_the_tooling_holes_then_go_tool_by_tool_in_serpentine_rows():
    ts = drilled_plate()
    rows = rule_order(ts, habits.rows_by_tool("long"))
    assert rows.tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 11, 10, 9, 8, 12, 13]
    columns = rule_order(ts, habits.rows_by_tool("short"))
    assert columns.tolist() == [0, 1, 2, 3, 4, 8, 9, 5, 6, 10, 11, 7, 12, 13]
    with pytest.raises(ValueError, match="rows_along"):
        habits.rows_by_tool("diagonal")


def test_laminators_start_at_the_crest_or_the_centre_column():
    height = [0, 1, 3, 1, 0, 1, 2, 5, 2, 1]  # 2 × 5 grid, the crest at index 7
    ts = grid_mold(height)
    assert rule_order(ts, habits.crest_first()).tolist()[:3] == [7, 2, 6]
    # centre column x = 2 up, x = 1 down, x = 3 up, x = 0 down, x = 4 up
    order = rule_order(ts, habits.centre_columns())
    assert order.tolist() == [2, 7, 6, 1, 3, 8, 5, 0, 4, 9]


def grid_mold(height: list[float]) -> TaskSet:
    """A 2 × 5 grid of regions (index = row * 5 + col, x = col, y = row) with heights."""
    n = len(height)
    r, c = np.divmod(np.arange(n), 5)
    return TaskSet(
        part_id="mold",
        ids=tuple(f"r{i}" for i in range(n)),
        positions=np.stack([c, r, np.zeros(n)], axis=1).astype(float),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=("pad",) * n,
        kinds=("drape",) * n,
        adjacency=np.abs(r[:, None] - r[None]) + np.abs(c[:, None] - c[None]) == 1,
        precedence=np.zeros((n, n), dtype=bool),
        attributes={"height": np.asarray(height, dtype=float)},
    )


def test_people_share_the_demos_and_the_metadata_says_who_made_which(tmp_path):
    people = (
        habits.Person("sim-a", habits.rows_by_tool, {"rows_along": "long"}, 3, 0.1),
        habits.Person("sim-b", habits.rows_by_tool, {"rows_along": "short"}, 1, 0.0),
    )
    assert [p.label for p in habits.interleave(people, 8)] == ["sim-a", "sim-a", "sim-b"] + [
        "sim-a"
    ] * 3 + ["sim-b", "sim-a"]
    ts = drilled_plate()
    start = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
    meta = habits.write_habit_demos(people, [ts], 8, 5, start, tmp_path / "d.jsonl")
    lines = [json.loads(x) for x in (tmp_path / "d.jsonl").read_text().splitlines()]
    assert [x["recorded_at"] for x in lines[:2]] == ["2026-01-02T03:04:05Z", "2026-01-02T03:04:06Z"]
    clean_b = [ts.ids[i] for i in rule_order(ts, habits.rows_by_tool("short"))]
    assert all(x["sequence"] == clean_b for x in lines if x["demonstrator"] == "sim-b")
    for x in lines:
        check_order(ts, ts.index_of(x["sequence"]))
        assert x["simulated"] is True and x["sampler"] == "rule"
    assert json.loads((tmp_path / "d.meta.json").read_text()) == meta
    assert meta["seed"] == 5 and meta["parts"] == [
        {"part": "drilled", "demos": 8, "by": {"sim-a": 6, "sim-b": 2}}
    ]
    first = meta["demonstrators"][0]
    assert first["habit"] == "rows-by-tool-long" and first["parameters"] == {"rows_along": "long"}
    assert first["noise"] == {"model": "swap", "p": 0.1} and "Tooling holes" in first["description"]
    again = habits.write_habit_demos(people, [ts], 8, 5, start, tmp_path / "e.jsonl")
    assert again == {**meta, "demos_file": "e.jsonl"}
    assert (tmp_path / "d.jsonl").read_text() == (tmp_path / "e.jsonl").read_text()
