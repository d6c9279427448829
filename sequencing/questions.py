"""Active questions: the proposals whose answer is expected to teach the most.

The reward's uncertainty is the Laplace posterior stored with a trained linear model
(`posterior`). A question is the pair among the
part's diverse proposals that maximises the mutual information between the answer and the
weights (BALD): H(E_w[p]) − E_w[H(p)], p = σ(β w·(Φ(a) − Φ(b))) the Bradley–Terry chance
that a is preferred, over posterior samples of w, β the judge's rationality the model was
fitted with (1 before any answer). The random baseline picks a pair uniformly.

A question already answered is not asked again: pairs (or, for a ranking, sets) of orders
that an earlier answer about the part compared together are left out while others remain,
so that the next question differs from the last even where the refit changed little.

A ranking question is the same for k > 2 orders: the k proposals whose full ranking, a
Plackett–Luce draw with the same β, shares the most information with w (exact over the k!
rankings, so k ≤ MAX_RANKED). A ranking of 4 carries up to log2(24) ≈ 4.6 bits where a pick
carries one, at the cost of the engineer comparing four drawings instead of two.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sequencing.model import Model
from sequencing.posterior import posterior_samples
from sequencing.preferences import DEFAULT_RATIONALITY
from sequencing.proposals import Proposal, propose, returns
from sequencing.tasks import TaskSet

SAMPLES = 128  # posterior samples per question
PROPOSALS = 6  # proposals the pair is chosen among (15 pairs)
MAX_RANKED = 5  # orders a ranking question weighs exactly (120 rankings)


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


@dataclass(frozen=True)
class RankingQuestion:
    part_id: str
    proposals: tuple[Proposal, ...]  # best return first
    information: float  # expected information gain of the full ranking, nats
    strategy: str  # "active" or "random"


def _entropy(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, 1e-12, 1.0)
    return -(q * np.log(q)).sum(axis=-1)


def ranking_probabilities(
    samples: np.ndarray, phi: np.ndarray, rationality: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """((k!, k) every ranking of the k orders, best first; (S, k!) its Plackett–Luce
    probability under each sample of w)."""
    perms = np.array(list(itertools.permutations(range(len(phi)))))
    u = (rationality * (samples @ phi.T))[:, perms]  # (S, k!, k) utilities in ranked order
    below = np.logaddexp.accumulate(u[..., ::-1], axis=-1)[..., ::-1]
    return perms, np.exp((u - below).sum(axis=-1))


def ranking_information(samples: np.ndarray, phi: np.ndarray, rationality: float = 1.0) -> float:
    """Mutual information of the expert's ranking of the orders (rows of Φ) with w."""
    _, p = ranking_probabilities(samples, phi, rationality)
    return float(_entropy(p.mean(axis=0)) - _entropy(p).mean())


def information(
    samples: np.ndarray, phi_a: np.ndarray, phi_b: np.ndarray, rationality: float = 1.0
) -> tuple[float, float]:
    """(mutual information of the answer with w, predictive P(a ≻ b))."""
    perms, p = ranking_probabilities(samples, np.stack([phi_a, phi_b]), rationality)
    mean = p.mean(axis=0)
    return float(_entropy(mean) - _entropy(p).mean()), float(mean[perms[:, 0] == 0][0])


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
    answered: Sequence[Sequence[Sequence[int]]] = (),
) -> Question:
    """The question to put to the expert about this part (module doc); `answered`: the
    orders (task indices) of each earlier answer about it."""
    rng = np.random.default_rng(seed)
    offered, draws, phi = _pool(model, taskset, strategy, proposals, samples, rng, seed)
    pairs = _unasked(offered, itertools.combinations(range(len(offered)), 2), answered)
    beta = judge_rationality(model)
    scored = [(*information(draws, phi[i], phi[j], beta), i, j) for i, j in pairs]
    if strategy == "active":
        gain, p_first, i, j = max(scored, key=lambda s: s[0])
    else:
        gain, p_first, i, j = scored[int(rng.integers(len(scored)))]
    return Question(taskset.part_id, offered[i], offered[j], gain, p_first, strategy)


def ask_ranking(
    model: Model,
    taskset: TaskSet,
    k: int = 4,
    strategy: str = "active",
    proposals: int = PROPOSALS,
    samples: int = SAMPLES,
    seed: int = 0,
    answered: Sequence[Sequence[Sequence[int]]] = (),
) -> RankingQuestion:
    """The k proposals to put to the expert to rank (module doc): among `proposals` diverse
    ones (at least k), the k whose ranking is expected to teach the most, or k at random;
    sets an earlier answer (`answered`, as for `ask`) ranked are left out."""
    if not 2 <= k <= MAX_RANKED:
        raise QuestionError(f"orders to rank: 2 to {MAX_RANKED}, got {k}")
    rng = np.random.default_rng(seed)
    offered, draws, phi = _pool(model, taskset, strategy, max(proposals, k), samples, rng, seed)
    beta = judge_rationality(model)
    sets = _unasked(
        offered, itertools.combinations(range(len(offered)), min(k, len(offered))), answered
    )
    if strategy == "active":
        scored = [(ranking_information(draws, phi[list(s)], beta), s) for s in sets]
        gain, best = max(scored, key=lambda t: t[0])
    else:
        best = sets[int(rng.integers(len(sets)))]
        gain = ranking_information(draws, phi[list(best)], beta)
    # best return first (`propose` keeps its most distant order where none is far enough,
    # which need not come in return order)
    shown = tuple(sorted((offered[i] for i in best), key=lambda p: -p.reward))
    return RankingQuestion(taskset.part_id, shown, gain, strategy)


def _unasked(
    offered: Sequence[Proposal],
    choices: Iterable[tuple[int, ...]],
    answered: Sequence[Sequence[Sequence[int]]],
) -> list[tuple[int, ...]]:
    """The choices (tuples of indices into `offered`) whose orders no earlier answer
    compared all together; every choice when all were."""
    done = [{tuple(int(t) for t in o) for o in orders} for orders in answered]
    choices = list(choices)
    fresh = [
        c
        for c in choices
        if not any({tuple(int(t) for t in offered[i].order) for i in c} <= d for d in done)
    ]
    return fresh or choices


def _pool(
    model: Model,
    taskset: TaskSet,
    strategy: str,
    proposals: int,
    samples: int,
    rng: np.random.Generator,
    seed: int,
) -> tuple[list[Proposal], np.ndarray, np.ndarray]:
    """The diverse proposals a question is chosen among, posterior samples of w, and the
    proposals' summed features Φ."""
    if strategy not in ("active", "random"):
        raise QuestionError(f"strategy: 'active' or 'random', got {strategy!r}")
    offered = propose(model, taskset, k=proposals, seed=seed)
    if len(offered) < 2:
        raise QuestionError(f"part {taskset.part_id}: fewer than two orders to compare")
    draws = posterior_samples(model, samples, rng)
    _, phi = returns(model, model.compile(taskset), np.stack([p.order for p in offered]))
    return offered, draws, phi
