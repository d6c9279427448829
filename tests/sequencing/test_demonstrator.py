"""Simulated demonstrator: demo JSONL lines and metadata, Boltzmann-rational samples."""

from __future__ import annotations

import json
from datetime import datetime

import pytest
from seqtest import HIDDEN

from sequencing.scoring import log_likelihood
from sequencing.simulate.demonstrator import Demonstrator, write_demos
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import check_order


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
