"""MaxEnt inverse reinforcement learning (Ziebart 2008) across the demos of many parts: the
objective, and the rounds of L-BFGS that maximise it.

P(τ | part) = exp(R_ψ(τ)) / Z_ψ(part), R_ψ(τ) the sum of step rewards. The fit maximises the
mean log-likelihood per demo minus an L2 penalty with L-BFGS (float64). log Z is exact (soft
Held–Karp over the subset lattice) for parts with at most the exact limit of schedulable
tasks and importance-sampled (`approx`) above it. The fit runs in rounds; after each, the
held-out demos' log-likelihood decides early stopping, and importance samples are re-drawn
from the current reward. Expert preferences add their Plackett–Luce log-likelihood under the
same reward (`preferences.preference_log_likelihood`), each factor worth `preference_weight`
demo steps; a part with preferences and no demos needs no log Z.

Torch is imported where a fit runs, not with this module: a training whose family is the
step model or the ranker prepares its parts here and runs no MaxEnt (`training.train`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Literal

import numpy as np

from sequencing.errors import TrainingError
from sequencing.features import FeatureSpec, PartFeatures, compile_part
from sequencing.preferences import Compared, preference_log_likelihood
from sequencing.rewards import Reward
from sequencing.rollout import order_tensors
from sequencing.softdp import ExactPart, compile_exact, log_partition
from sequencing.tasks import Demos, TaskSet, check_orders
from sequencing.trainconfig import TrainConfig

if TYPE_CHECKING:
    import torch

    from sequencing.approx import SampledPart


@dataclass
class FitPart:
    """A part as the fit scores it: its exact lattice or, above the limit, the importance
    samples of the current round, and the features of its train and held-out demos (each
    computed when a fit first reads it)."""

    taskset: TaskSet
    features: PartFeatures
    is_exact: bool  # log Z by the lattice (at most the exact limit of schedulable tasks)
    train_orders: np.ndarray
    val_orders: np.ndarray
    samples: SampledPart | None = None

    @cached_property
    def exact(self) -> ExactPart | None:
        return compile_exact(self.features) if self.is_exact else None

    @cached_property
    def train(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        return order_tensors(self.features, self.train_orders) if len(self.train_orders) else None

    @cached_property
    def val(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        return order_tensors(self.features, self.val_orders) if len(self.val_orders) else None


def split_holdout(demos: Demos, fraction: float, rng: np.random.Generator) -> tuple[Demos, Demos]:
    """(train, held out): a random `fraction` of the demos held out, none of a single demo."""
    pairs = [(pid, i) for pid, orders in demos.items() for i in range(len(orders))]
    n_val = round(fraction * len(pairs)) if len(pairs) > 1 else 0
    held = {pairs[i] for i in rng.permutation(len(pairs))[:n_val]}
    train = {p: [o for i, o in enumerate(v) if (p, i) not in held] for p, v in demos.items()}
    val = {p: [o for i, o in enumerate(v) if (p, i) in held] for p, v in demos.items()}
    return train, val


def prepare_parts(
    tasksets: Sequence[TaskSet], train: Demos, val: Demos, spec: FeatureSpec, limit: int
) -> list[FitPart]:
    """The parts with train or held-out demos, each exact up to `limit` schedulable tasks."""
    by_id = {t.part_id: t for t in tasksets}
    unknown = sorted((set(train) | set(val)) - set(by_id))
    if unknown:
        raise TrainingError(f"demos for unknown parts {unknown}")
    parts = []
    for ts in tasksets:
        tr = check_orders(ts, train.get(ts.part_id, []))
        va = check_orders(ts, val.get(ts.part_id, []))
        if not len(tr) and not len(va):
            continue
        feats = compile_part(ts, spec)
        parts.append(FitPart(ts, feats, feats.n_active <= limit, tr, va))
    return parts


def _log_z(reward: Reward, part: FitPart) -> torch.Tensor:
    if part.exact is not None:
        return log_partition(reward, part.exact)
    from sequencing.approx import log_partition_is

    assert part.samples is not None
    return log_partition_is(reward, part.samples)


def mean_log_likelihood(
    reward: Reward, parts: list[FitPart], which: Literal["train", "val"]
) -> tuple[torch.Tensor, int]:
    """Mean log-likelihood of the train or the held-out demos, and their count."""
    import torch

    total = torch.zeros((), dtype=torch.float64)
    count = 0
    for part in parts:
        feats = part.train if which == "train" else part.val
        if feats is None:
            continue
        n = feats[0].shape[0]
        total = total + reward(*feats).sum() - n * _log_z(reward, part)
        count += n
    return total / max(count, 1), count


def _objective(
    reward: Reward, parts: list[FitPart], compared: list[Compared], weight: float
) -> torch.Tensor:
    """Mean train log-likelihood per demo plus `weight` × the preference log-likelihood per
    demo (per preference factor when there are no demos)."""
    demo_ll, demos = mean_log_likelihood(reward, parts, "train")
    if not compared:
        return demo_ll
    pref_ll, factors = preference_log_likelihood(reward, compared)
    if not demos:
        return pref_ll / factors
    return demo_ll + weight * pref_ll / demos


def _lbfgs_step(
    optimiser: torch.optim.LBFGS,
    reward: Reward,
    parts: list[FitPart],
    compared: list[Compared],
    config: TrainConfig,
) -> float:
    """One L-BFGS call on −objective + l2·‖θ‖²; returns the starting loss."""
    weight = config.preference_weight or 0.0

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        penalty = sum((p**2).sum() for p in reward.parameters())
        loss = -_objective(reward, parts, compared, weight) + config.l2 * penalty
        loss.backward()
        return loss

    return float(optimiser.step(closure).detach())


def fit(
    reward: Reward,
    parts: list[FitPart],
    compared: list[Compared],
    config: TrainConfig,
    rng: np.random.Generator,
) -> list[dict[str, float | None]]:
    """Rounds of L-BFGS with early stopping on the held-out demos; leaves the best parameters.

    Importance samples are re-drawn from the current reward at the start of each round, and
    the optimiser restarted, since the objective changes with them.
    """
    import torch

    from sequencing.approx import draw_samples

    approximate = [p for p in parts if not p.is_exact]
    best_state, best_val, stale = copy.deepcopy(reward.state_dict()), -np.inf, 0
    history: list[dict[str, float | None]] = []
    optimiser = None
    previous: float | None = None  # the last round's loss
    for _ in range(config.max_rounds):
        for part in approximate:
            part.samples = draw_samples(
                part.features, reward, config.is_samples, rng, part.train_orders
            )
        if optimiser is None or approximate:
            optimiser = torch.optim.LBFGS(
                reward.parameters(),
                max_iter=config.iters_per_round,
                history_size=20,
                line_search_fn="strong_wolfe",
                tolerance_grad=1e-10,
                tolerance_change=1e-13,
            )
        loss = _lbfgs_step(optimiser, reward, parts, compared, config)
        with torch.no_grad():
            val_ll, n_val = mean_log_likelihood(reward, parts, "val")
        history.append({"loss": loss, "validation_ll": float(val_ll) if n_val else None})
        if n_val and float(val_ll) > best_val + 1e-9:
            best_state, best_val, stale = copy.deepcopy(reward.state_dict()), float(val_ll), 0
        elif n_val:
            stale += 1
            if stale >= config.patience:
                break
        if not n_val and previous is not None and abs(previous - loss) < 1e-10:
            break
        previous = loss
    if best_val > -np.inf:
        reward.load_state_dict(best_state)
    return history


def part_summary(part: FitPart) -> dict[str, object]:
    """The part's entry in the model's record of its training data."""
    return {
        "part_id": part.taskset.part_id,
        "tasks": part.taskset.n,
        "schedulable": part.features.n_active,
        "train_demos": len(part.train_orders),
        "validation_demos": len(part.val_orders),
        "estimator": "exact" if part.is_exact else "importance_sampling",
    }
