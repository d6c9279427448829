"""A simulated demonstrator: Boltzmann-rational over whole orders with hidden weights.

For tests only: it is linear in the learner's own features, so a learner matching it shows
little; the shipped example demos come from shop habits (`sequencing.simulate.habits`).

P(τ) ∝ exp(w·Φ(τ) / T). Within the exact limit, demos are exact samples of this MaxEnt
distribution (forward filtering, backward sampling over the subset lattice). Above it they are
drawn step by step from softmax(w·φ(S, l, a) / T) over the allowed next tasks: a myopic
Boltzmann demonstrator, which ignores the soft value of the rest of the order. Every demo
line and the metadata file beside them say which sampler produced them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from sequencing.model import Model
from sequencing.rollout import sample_sequential
from sequencing.softdp import compile_exact, sample_orders
from sequencing.tasks import TaskSet


@dataclass(frozen=True)
class Demonstrator:
    weights: dict[str, float]
    temperature: float = 1.0
    name: str = "boltzmann"
    exact_limit: int = 16

    def __post_init__(self) -> None:
        if not self.temperature > 0:
            raise ValueError(f"temperature must be positive, got {self.temperature}")

    @property
    def label(self) -> str:
        return f"sim-{self.name}"

    def model(self) -> Model:
        """The hidden reward w / T as a linear model."""
        scaled = {k: v / self.temperature for k, v in self.weights.items()}
        return Model.linear(scaled, exact_limit=self.exact_limit)

    def sampler(self, taskset: TaskSet) -> str:
        part = self.model().compile(taskset)
        return "exact" if part.n_active <= self.exact_limit else "sequential"

    def sample(self, taskset: TaskSet, count: int, rng: np.random.Generator) -> np.ndarray:
        """(count, K) orders of the schedulable tasks of `taskset`."""
        model = self.model()
        part = model.compile(taskset)
        if part.n_active <= self.exact_limit:
            return sample_orders(model.reward, compile_exact(part), count, rng)
        return sample_sequential(part, model.reward, count, rng)[0]


def write_demos(
    demonstrator: Demonstrator,
    tasksets: Sequence[TaskSet],
    per_part: int,
    seed: int,
    jsonl_path: str | Path,
    metadata_path: str | Path | None = None,
) -> dict[str, Any]:
    """Write demo JSONL lines for each part, and a metadata JSON marked as simulated.

    metadata_path defaults to the JSONL path with suffix `.meta.json`. Returns the metadata.
    """
    jsonl_path = Path(jsonl_path)
    meta_path = Path(metadata_path) if metadata_path else jsonl_path.with_suffix(".meta.json")
    rng = np.random.default_rng(seed)
    start = datetime.now(UTC).replace(microsecond=0)
    now = start.isoformat().replace("+00:00", "Z")
    parts = []
    line_number = 0
    with jsonl_path.open("w") as out:
        for ts in tasksets:
            sampler = demonstrator.sampler(ts)
            for order in demonstrator.sample(ts, per_part, rng):
                # One second apart: a demo is identified by part, order, person and time, so
                # two equal sampled orders stay two demos.
                recorded = start + timedelta(seconds=line_number)
                line_number += 1
                line = {
                    "part": ts.part_id,
                    "sequence": [ts.ids[i] for i in order],
                    "demonstrator": demonstrator.label,
                    "recorded_at": recorded.isoformat().replace("+00:00", "Z"),
                    "simulated": True,
                    "sampler": sampler,
                }
                out.write(json.dumps(line) + "\n")
            parts.append({"part": ts.part_id, "demos": per_part, "sampler": sampler})
    metadata = {
        "simulated": True,
        "demonstrator": demonstrator.label,
        "demos_file": jsonl_path.name,
        "seed": seed,
        "weights": dict(demonstrator.weights),
        "temperature": demonstrator.temperature,
        "exact_limit": demonstrator.exact_limit,
        "created_at": now,
        "parts": parts,
    }
    meta_path.write_text(json.dumps(metadata, indent=2) + "\n")
    return metadata
