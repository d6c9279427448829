"""cellseq demos coverage: counts, agreement (Kendall τ) and feature bin pairs."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from storetest import PLATES, demo_lines, plates, write_jsonl
from typer.testing import CliRunner

from sequencing.features import FeatureSpec
from sequencing.metrics import kendall_tau
from sequencing.tasks import TaskSet
from service.cli.app import app
from service.store.coverage import agreement, transition_bins

runner = CliRunner()


def test_agreement_equals_mean_pairwise_kendall_tau():
    rng = np.random.default_rng(3)
    orders = np.stack([rng.permutation(9) for _ in range(7)])
    who = ["a", "b", "a", "c", "b", "a", "c"]
    pairs = list(itertools.combinations(range(7), 2))
    between = [kendall_tau(orders[i], orders[j]) for i, j in pairs if who[i] != who[j]]
    within = [kendall_tau(orders[i], orders[j]) for i, j in pairs if who[i] == who[j]]
    result = agreement("p", orders, who)
    assert result.between == pytest.approx(np.mean(between), abs=1e-12)
    assert result.within == pytest.approx(np.mean(within), abs=1e-12)
    same = agreement("p", np.stack([orders[0]] * 3), ["a", "b", "c"])
    assert same.between == pytest.approx(1.0) and same.within is None


def test_coverage_report(sqlite_url: str, tmp_path: Path):
    records = demo_lines(plates(2), 6, demonstrators=("op-1", "op-2", "op-3"))
    demos = write_jsonl(tmp_path / "d.jsonl", [r for r in records if r["part"] == "plate-a"])
    parts = ["--part", str(PLATES[0]), "--part", str(PLATES[1])]
    assert runner.invoke(app, ["ingest", str(demos), *parts, "--db", sqlite_url]).exit_code == 0
    result = runner.invoke(app, ["demos", "coverage", "--db", sqlite_url, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["per_part"] == {"plate-a": 6, "plate-b": 0}
    assert report["per_demonstrator"] == {"op-1": 2, "op-2": 2, "op-3": 2}
    (agree,) = report["agreement"]
    assert agree["part"] == "plate-a" and agree["demonstrators"] == 3
    assert -1.0 <= agree["between"] <= 1.0
    assert report["undemonstrated_parts"] == ["plate-b"]
    n = len(report["features"])
    assert len(report["feature_pairs"]) == n * (n - 1) // 2
    for pair in report["feature_pairs"]:
        assert 0 <= pair["seen"] <= pair["possible"] <= 9
        assert len(pair["missing"]) == pair["possible"] - pair["seen"]
    # plate-b has no demos, so every bin pair only it offers is unseen, and it is named
    assert any(s["part"] == "plate-b" for s in report["demonstrate_next"])
    table = runner.invoke(app, ["demos", "coverage", "--db", sqlite_url])
    assert "plate-a" in table.stdout and "demonstrate next" in table.stdout


def test_bin_pairs_seen_and_possible_on_a_row_of_three():
    """Tasks at x = 0, 1, 2 (diameter 2), one tool; the demo goes 0, 1, 2. At its second step
    it chose travel 0.5 (medium) over 1.0 (high); the third step is forced (medium)."""
    n = 3
    ts = TaskSet(
        part_id="row",
        ids=("a", "b", "c"),
        positions=np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]),
        normals=np.tile([0.0, 0, 1], (n, 1)),
        tools=("t",) * n,
        kinds=("k",) * n,
        adjacency=np.zeros((n, n), bool),
        precedence=np.zeros((n, n), bool),
        attributes={},
    )
    seen, possible = transition_bins(
        ts, np.array([[0, 1, 2]]), FeatureSpec(("travel", "tool_change"))
    )
    medium_low, high_low = 1 * 3 + 0, 2 * 3 + 0  # (travel bin, tool_change bin)
    assert np.flatnonzero(seen[0, 1]).tolist() == [medium_low]
    assert np.flatnonzero(possible[0, 1]).tolist() == [medium_low, high_low]
