"""Partial orders in batch: the state (S, l) of many orders advanced together one step at a time.

Beam search, sequential sampling (the importance-sampling proposal, the large-N demonstrator)
and the per-step baselines all walk orders forward; this module is their shared step, in
numpy (the reward's `values`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sequencing.features import PartFeatures, SetState
from sequencing.rewards import ModelReward, values

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class Rollout:
    sets: SetState
    last: np.ndarray  # (M,) last task, -1 before the first step
    orders: np.ndarray  # (M, t) tasks so far
    score: np.ndarray  # (M,) accumulated total (reward or log-probability)


def start(part: PartFeatures, m: int = 1) -> Rollout:
    return Rollout(
        sets=part.empty(m),
        last=np.full(m, -1, dtype=np.int64),
        orders=np.zeros((m, 0), dtype=np.int64),
        score=np.zeros(m),
    )


def step_features(part: PartFeatures, roll: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """Pair (M, N, Fp) and set (M, N, Fs) features of every candidate next task."""
    pair = part.pair[np.maximum(roll.last, 0)]
    pair[roll.last < 0] = 0.0
    return pair, part.set_features(roll.sets)


def step_rewards(part: PartFeatures, reward: ModelReward, roll: Rollout) -> np.ndarray:
    """(M, N) rewards r(S, l, a), -inf for tasks that may not come next."""
    pair, set_ = step_features(part, roll)
    return np.where(part.allowed(roll.sets), values(reward, pair, set_), -np.inf)


def advance(
    part: PartFeatures, roll: Rollout, rows: np.ndarray, tasks: np.ndarray, gains: np.ndarray
) -> Rollout:
    """Rollouts rows extended by tasks, their scores increased by gains."""
    return Rollout(
        sets=roll.sets.extend(rows, tasks, part),
        last=tasks.astype(np.int64),
        orders=np.concatenate([roll.orders[rows], tasks[:, None]], axis=1),
        score=roll.score[rows] + gains,
    )


def order_features(part: PartFeatures, orders: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features along complete orders (D, K): pair (D, K, Fp) and set (D, K, Fs) of each step."""
    d, k_max = orders.shape
    roll = start(part, d)
    rows = np.arange(d)
    pairs, sets = [], []
    for t in range(k_max):
        pair, set_ = step_features(part, roll)
        task = orders[:, t]
        pairs.append(pair[rows, task])
        sets.append(set_[rows, task])
        roll = advance(part, roll, rows, task, np.zeros(d))
    fp, fs = part.pair.shape[-1], len(part.spec.set_names)
    if not k_max:
        return np.zeros((d, 0, fp)), np.zeros((d, 0, fs))
    return np.stack(pairs, axis=1), np.stack(sets, axis=1)


def order_tensors(part: PartFeatures, orders: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """`order_features` as the torch tensors a fit differentiates the reward on."""
    import torch

    pair, set_ = order_features(part, orders)
    return torch.from_numpy(pair), torch.from_numpy(set_)


def sequential_log_prob(part: PartFeatures, reward: ModelReward, orders: np.ndarray) -> np.ndarray:
    """(D,) log-probability of given orders under step-by-step softmax of the reward."""
    d, k_max = orders.shape
    roll, rows, total = start(part, d), np.arange(d), np.zeros(d)
    for t in range(k_max):
        logits = step_rewards(part, reward, roll)
        total += (logits - np.logaddexp.reduce(logits, axis=1, keepdims=True))[rows, orders[:, t]]
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return total


def sample_sequential(
    part: PartFeatures, reward: ModelReward, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Orders drawn step by step from softmax of the immediate reward, with their log q."""
    roll = start(part, count)
    rows = np.arange(count)
    for _ in range(part.n_active):
        logits = step_rewards(part, reward, roll)
        logp = logits - np.logaddexp.reduce(logits, axis=1, keepdims=True)
        task = np.argmax(logits + rng.gumbel(size=logits.shape), axis=1)
        roll = advance(part, roll, rows, task, logp[rows, task])
    return roll.orders, roll.score
