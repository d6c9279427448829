"""Active questions: the pair of proposals whose answer is expected to teach the most.

The reward's uncertainty is the Laplace posterior stored with a trained linear model
(`posterior`). A question is the pair among the
part's diverse proposals that maximises the mutual information between the answer and the
weights (BALD): H(E_w[p]) − E_w[H(p)], p = σ(β w·(Φ(a) − Φ(b))) the Bradley–Terry chance
that a is preferred, over posterior samples of w, β the judge's rationality the model was
fitted with (1 before any answer). The random baseline picks a pair uniformly.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from sequencing.model import Model
from sequencing.posterior import posterior_samples
from sequencing.preferences import DEFAULT_RATIONALITY
from sequencing.proposals import Proposal, propose, returns
from sequencing.tasks import TaskSet

SAMPLES = 128  # posterior samples per question
PROPOSALS = 6  # proposals the pair is chosen among (15 pairs)


class QuestionError(ValueError):
    """No question can be asked (a part with one order, an unknown strategy)."""


@dataclass(frozen=True)
class Question:
    part_id: str
    first: Proposal
    second: Proposal
    information: float  # expected information gain of the answer, nats
    p_first: float  # predictive probability that the expert prefers `first`
    strategy: str  # "active" or "random"


def _entropy(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, 1e-12, 1 - 1e-12)
    return -(q * np.log(q) + (1 - q) * np.log(1 - q))


def information(
    samples: np.ndarray, phi_a: np.ndarray, phi_b: np.ndarray, rationality: float = 1.0
) -> tuple[float, float]:
    """(mutual information of the answer with w, predictive P(a ≻ b))."""
    p = 1.0 / (1.0 + np.exp(-rationality * (samples @ (phi_a - phi_b))))
    mean = float(p.mean())
    return float(_entropy(np.array(mean)) - _entropy(p).mean()), mean


def judge_rationality(model: Model) -> float:
    """β the model's preferences were fitted with; 1 (the demonstrator's) before any."""
    prefs = (model.training or {}).get("preferences") or {}
    return float(prefs.get("rationality") or DEFAULT_RATIONALITY)


def ask(
    model: Model,
    taskset: TaskSet,
    strategy: str = "active",
    proposals: int = PROPOSALS,
    samples: int = SAMPLES,
    seed: int = 0,
) -> Question:
    """The question to put to the expert about this part (module doc)."""
    if strategy not in ("active", "random"):
        raise QuestionError(f"strategy: 'active' or 'random', got {strategy!r}")
    rng = np.random.default_rng(seed)
    offered = propose(model, taskset, k=proposals, seed=seed)
    if len(offered) < 2:
        raise QuestionError(f"part {taskset.part_id}: fewer than two orders to compare")
    draws = posterior_samples(model, samples, rng)
    _, phi = returns(model, model.compile(taskset), np.stack([p.order for p in offered]))
    pairs = list(itertools.combinations(range(len(offered)), 2))
    beta = judge_rationality(model)
    scored = [(*information(draws, phi[i], phi[j], beta), i, j) for i, j in pairs]
    if strategy == "active":
        gain, p_first, i, j = max(scored, key=lambda s: s[0])
    else:
        gain, p_first, i, j = scored[int(rng.integers(len(scored)))]
    return Question(taskset.part_id, offered[i], offered[j], gain, p_first, strategy)
