"""MaxEnt inverse reinforcement learning (Ziebart 2008) across the demos of many parts.

P(τ | part) = exp(R_ψ(τ)) / Z_ψ(part), R_ψ(τ) the sum of step rewards. Training maximises the
mean log-likelihood per demo minus an L2 penalty with L-BFGS (float64). log Z is exact (soft
Held–Karp over the subset lattice) for parts with at most `exact_limit` schedulable tasks and
importance-sampled (`approx`) above it. Training runs in rounds; after each, the held-out demos'
log-likelihood decides early stopping, and importance samples are re-drawn from the current
reward.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from sequencing.approx import SampledPart, draw_samples, log_partition_is
from sequencing.candidates import candidate_features
from sequencing.features import FeatureSpec, PartFeatures, compile_part, quantity_of, split_name
from sequencing.model import Model
from sequencing.rewards import DTYPE, LinearReward, Reward, make_reward
from sequencing.rollout import advance, order_features, start, step_rewards
from sequencing.selection import Selection, select_features
from sequencing.softdp import ExactPart, compile_exact, log_partition, next_task_values
from sequencing.tasks import TaskSet, check_order

Demos = Mapping[str, Sequence[np.ndarray | Sequence[int]]]


class TrainingError(ValueError):
    """The training data cannot be used (no demos, unknown part, unknown feature, ...)."""


@dataclass(frozen=True)
class TrainConfig:
    """Training options.

    features None: build every candidate the parts support and choose among them
    (`selection`); a tuple names the features. holdout: share of the demos held out for
    early stopping (0: train on every demo). refit_rounds: MaxEnt rounds after an automatic
    choice, which starts from the step-model weights (more importance-sampled rounds
    lowered held-out accuracy on the rule benchmark). exact_limit None means 16 for the
    linear reward, 12 for the MLP, lower with many features (`limit`).
    """

    features: tuple[str, ...] | None = None
    reward: str = "linear"
    hidden: int = 16
    l2: float = 1e-3
    max_rounds: int = 30
    iters_per_round: int = 20
    patience: int = 2
    holdout: float = 0.0
    exact_limit: int | None = None
    is_samples: int = 512
    max_folds: int = 10
    refit_rounds: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.holdout < 1.0:
            raise TrainingError(f"holdout: must be in [0, 1), got {self.holdout}")
        if self.l2 < 0 or not np.isfinite(self.l2):
            raise TrainingError(f"l2: must be a finite number ≥ 0, got {self.l2}")
        if self.max_folds < 2:
            raise TrainingError(f"max_folds: must be ≥ 2, got {self.max_folds}")

    def limit(self, features: int) -> int:
        """The exact limit for a reward over `features` features: `exact_limit`, else the
        largest N ≤ 16 (12 for the MLP) whose lattice pass, O(2^N N² F), costs at most what
        N = 16 with the 8 base features does."""
        if self.exact_limit is not None:
            return self.exact_limit
        top = 16 if self.reward == "linear" else 12
        budget = 2**16 * 16**2 * 8
        return max(n for n in range(2, top + 1) if 2**n * n * n * max(features, 1) <= budget)


@dataclass
class _Part:
    taskset: TaskSet
    features: PartFeatures
    exact: ExactPart | None
    train: tuple[torch.Tensor, torch.Tensor] | None
    val: tuple[torch.Tensor, torch.Tensor] | None
    train_orders: np.ndarray
    samples: SampledPart | None = None


def _stack(taskset: TaskSet, orders: Sequence[np.ndarray | Sequence[int]]) -> np.ndarray:
    checked = [check_order(taskset, np.asarray(o)) for o in orders]
    return np.stack(checked) if checked else np.zeros((0, 0), dtype=np.int64)


def _tensors(part: PartFeatures, orders: np.ndarray) -> tuple[torch.Tensor, torch.Tensor] | None:
    if not len(orders):
        return None
    pair, set_ = order_features(part, orders)
    return torch.from_numpy(pair), torch.from_numpy(set_)


def _split(demos: Demos, fraction: float, rng: np.random.Generator) -> tuple[Demos, Demos]:
    pairs = [(pid, i) for pid, orders in demos.items() for i in range(len(orders))]
    n_val = round(fraction * len(pairs)) if len(pairs) > 1 else 0
    held = {pairs[i] for i in rng.permutation(len(pairs))[:n_val]}
    train = {p: [o for i, o in enumerate(v) if (p, i) not in held] for p, v in demos.items()}
    val = {p: [o for i, o in enumerate(v) if (p, i) in held] for p, v in demos.items()}
    return train, val


def _log_z(reward: Reward, part: _Part) -> torch.Tensor:
    if part.exact is not None:
        return log_partition(reward, part.exact)
    assert part.samples is not None
    return log_partition_is(reward, part.samples)


def _mean_ll(reward: Reward, parts: list[_Part], which: str) -> tuple[torch.Tensor, int]:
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


def _lbfgs_step(
    optimiser: torch.optim.LBFGS, reward: Reward, parts: list[_Part], l2: float
) -> float:
    """One L-BFGS call on −(mean train log-likelihood) + l2·‖θ‖²; returns the starting loss."""

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        penalty = sum((p**2).sum() for p in reward.parameters())
        loss = -_mean_ll(reward, parts, "train")[0] + l2 * penalty
        loss.backward()
        return loss

    return float(optimiser.step(closure).detach())


def _prepare(
    tasksets: Sequence[TaskSet], train: Demos, val: Demos, spec: FeatureSpec, limit: int
) -> list[_Part]:
    by_id = {t.part_id: t for t in tasksets}
    unknown = sorted((set(train) | set(val)) - set(by_id))
    if unknown:
        raise TrainingError(f"demos for unknown parts {unknown}")
    parts = []
    for ts in tasksets:
        tr, va = _stack(ts, train.get(ts.part_id, [])), _stack(ts, val.get(ts.part_id, []))
        if not len(tr) and not len(va):
            continue
        feats = compile_part(ts, spec)
        exact = compile_exact(feats) if feats.n_active <= limit else None
        parts.append(_Part(ts, feats, exact, _tensors(feats, tr), _tensors(feats, va), tr))
    if not any(p.train is not None for p in parts):
        raise TrainingError("no training demos")
    return parts


def _named_quantities_exist(spec: FeatureSpec, tasksets: Sequence[TaskSet]) -> None:
    """A named attribute that no training part carries is a typo, not a missing value."""
    have = {name for ts in tasksets for name in ts.attributes}
    cats = {name for ts in tasksets for name in ts.categories}
    for name in spec.names:
        q = quantity_of(name)
        if q is not None and not q.startswith("@") and q not in have:
            raise TrainingError(
                f"feature {name!r}: no training part has attribute {q!r} (they have {sorted(have)})"
            )
        base, arg = split_name(name)
        if base == "cat_change" and arg not in cats:
            raise TrainingError(f"feature {name!r}: no training part has category {arg!r}")


def _choose(
    tasksets: Sequence[TaskSet], demos: Demos, config: TrainConfig
) -> tuple[FeatureSpec, Selection | None]:
    if config.features is not None:
        spec = FeatureSpec(tuple(config.features))
        _named_quantities_exist(spec, tasksets)
        return spec, None
    used = [ts for ts in tasksets if demos.get(ts.part_id)]
    stacked = {ts.part_id: _stack(ts, demos[ts.part_id]) for ts in used}
    selection = select_features(used, stacked, candidate_features(used), config.max_folds)
    return FeatureSpec(selection.features), selection


def train(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    config: TrainConfig = TrainConfig(),
    validation: Demos | None = None,
) -> Model:
    """Fit a reward to demos (part_id -> orders of task indices) of the given parts.

    Features are `config.features`, or chosen among the candidates the parts support
    (`selection.select_features`), whose step-model weights start the MaxEnt fit. Held-out
    demos for early stopping are `validation` if given, else a random `config.holdout` share
    of `demos` (none by default).
    """
    rng = np.random.default_rng(config.seed)
    if not any(len(v) for v in demos.values()):
        raise TrainingError("no training demos")
    unknown = sorted(set(demos) - {t.part_id for t in tasksets})
    if unknown:
        raise TrainingError(f"demos for unknown parts {unknown}")
    spec, selection = _choose(tasksets, demos, config)
    if validation is None:
        demos, validation = _split(demos, config.holdout, rng)
    limit = config.limit(len(spec.names))
    parts = _prepare(tasksets, demos, validation, spec, limit)
    reward = make_reward(
        config.reward, len(spec.pair_names), len(spec.set_names), config.hidden, config.seed
    )
    if selection is not None and isinstance(reward, LinearReward):
        reward.set_weights(torch.tensor([selection.weights[n] for n in spec.layout], dtype=DTYPE))
        config = replace(config, max_rounds=config.refit_rounds)
    history = _fit(reward, parts, config, rng)
    with torch.no_grad():
        train_ll, n_train = _mean_ll(reward, parts, "train")
        val_ll, n_val = _mean_ll(reward, parts, "val")
    model = Model(spec=spec, reward=reward, exact_limit=limit, is_samples=config.is_samples)
    n_approx = sum(p.exact is None for p in parts)
    model.training = {
        "reward": config.reward,
        "l2": config.l2,
        "holdout": config.holdout,
        "rounds": len(history),
        "train_log_likelihood_per_demo": float(train_ll),
        "validation_log_likelihood_per_demo": float(val_ll) if n_val else None,
        "estimator": {"exact_parts": len(parts) - n_approx, "importance_sampled_parts": n_approx},
        "selection": selection.summary() if selection is not None else None,
        "history": history,
    }
    model.data = {
        "train_demos": n_train,
        "validation_demos": n_val,
        "parts": [_part_summary(p) for p in parts],
    }
    return model


def _fit(
    reward: Reward, parts: list[_Part], config: TrainConfig, rng: np.random.Generator
) -> list[dict[str, float | None]]:
    """Rounds of L-BFGS with early stopping on the held-out demos; leaves the best parameters.

    Importance samples are re-drawn from the current reward at the start of each round, and
    the optimiser restarted, since the objective changes with them.
    """
    approximate = [p for p in parts if p.exact is None]
    best_state, best_val, stale = copy.deepcopy(reward.state_dict()), -np.inf, 0
    history: list[dict[str, float | None]] = []
    optimiser = None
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
        loss = _lbfgs_step(optimiser, reward, parts, config.l2)
        with torch.no_grad():
            val_ll, n_val = _mean_ll(reward, parts, "val")
        history.append({"loss": loss, "validation_ll": float(val_ll) if n_val else None})
        if n_val and float(val_ll) > best_val + 1e-9:
            best_state, best_val, stale = copy.deepcopy(reward.state_dict()), float(val_ll), 0
        elif n_val:
            stale += 1
            if stale >= config.patience:
                break
        if not n_val and len(history) > 1 and abs(history[-2]["loss"] - loss) < 1e-10:
            break
    if best_val > -np.inf:
        reward.load_state_dict(best_state)
    return history


def _part_summary(part: _Part) -> dict[str, object]:
    return {
        "part_id": part.taskset.part_id,
        "tasks": part.taskset.n,
        "schedulable": part.features.n_active,
        "train_demos": 0 if part.train is None else int(part.train[0].shape[0]),
        "validation_demos": 0 if part.val is None else int(part.val[0].shape[0]),
        "estimator": "exact" if part.exact is not None else "importance_sampling",
    }


def log_likelihood(
    model: Model, taskset: TaskSet, orders: Sequence[np.ndarray], seed: int = 0
) -> np.ndarray:
    """Log-likelihood of each demo under the model (importance-sampled log Z above the limit)."""
    part = model.compile(taskset)
    stacked = _stack(taskset, orders)
    feats = _tensors(part, stacked)
    if feats is None:
        return np.zeros(0)
    with torch.no_grad():
        if part.n_active <= model.exact_limit:
            log_z = log_partition(model.reward, compile_exact(part))
        else:
            samples = draw_samples(
                part, model.reward, model.is_samples, np.random.default_rng(seed)
            )
            log_z = log_partition_is(model.reward, samples)
        return (model.reward(*feats).sum(dim=-1) - log_z).numpy()


def next_task_scores(model: Model, taskset: TaskSet, orders: Sequence[np.ndarray]) -> np.ndarray:
    """(D, K, N) scores of each candidate next task along each demo's prefixes (-inf: not allowed).

    Within the exact limit these are the MaxEnt soft Q-values (reward now plus soft value of
    the rest); above it, the immediate reward alone.
    """
    part = model.compile(taskset)
    stacked = _stack(taskset, orders)
    if part.n_active <= model.exact_limit:
        return next_task_values(model.reward, compile_exact(part), stacked)
    return step_scores_along(part, model.reward, stacked)


def step_scores_along(part: PartFeatures, reward: Reward, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) immediate rewards of every allowed next task along the given orders."""
    d, k_max = orders.shape
    roll, rows, out = start(part, d), np.arange(d), np.empty((d, k_max, part.n))
    for t in range(k_max):
        out[:, t] = step_rewards(part, reward, roll)
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return out
