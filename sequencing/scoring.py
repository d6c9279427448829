"""What a trained model says of demonstrated orders: the log-likelihood of each, and the score
of every candidate next task along them (the next-task accuracy of `evaluation`).

In numpy, but for log Z above the exact limit: the importance-sampled estimate is the fit's
own (`approx`, torch), imported only then.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sequencing.features import PartFeatures
from sequencing.model import Model
from sequencing.rewards import ModelReward, values
from sequencing.rollout import advance, order_features, start, step_rewards
from sequencing.softdp import compile_exact, log_z, next_task_values
from sequencing.tasks import TaskSet, check_orders


def log_likelihood(
    model: Model, taskset: TaskSet, orders: Sequence[np.ndarray], seed: int = 0
) -> np.ndarray:
    """Log-likelihood of each demo under the model (importance-sampled log Z above the limit)."""
    part = model.compile(taskset)
    stacked = check_orders(taskset, orders)
    if not len(stacked):
        return np.zeros(0)
    totals = values(model.reward, *order_features(part, stacked)).sum(axis=-1)
    if part.n_active <= model.exact_limit:
        return totals - log_z(model.reward, compile_exact(part))
    import torch

    from sequencing.approx import draw_samples, log_partition_is
    from sequencing.trainable import as_module

    samples = draw_samples(part, model.reward, model.is_samples, np.random.default_rng(seed))
    with torch.no_grad():
        return totals - float(log_partition_is(as_module(model.reward), samples))


def next_task_scores(model: Model, taskset: TaskSet, orders: Sequence[np.ndarray]) -> np.ndarray:
    """(D, K, N) scores of each candidate next task along each demo's prefixes (-inf: not allowed).

    Within the exact limit these are the MaxEnt soft Q-values (reward now plus soft value of
    the rest); above it, the immediate reward alone.
    """
    part = model.compile(taskset)
    stacked = check_orders(taskset, orders)
    if part.n_active <= model.exact_limit:
        return next_task_values(model.reward, compile_exact(part), stacked)
    return step_scores_along(part, model.reward, stacked)


def step_scores_along(part: PartFeatures, reward: ModelReward, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) immediate rewards of every allowed next task along the given orders."""
    d, k_max = orders.shape
    roll, rows, out = start(part, d), np.arange(d), np.empty((d, k_max, part.n))
    for t in range(k_max):
        out[:, t] = step_rewards(part, reward, roll)
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return out
