"""Helpers shared by the sequencing tests: hidden weights and brute-force enumeration.

Named seqtest (not conftest) so that it cannot be confused with tests/conftest.py.
"""

from __future__ import annotations

import itertools

import numpy as np
import torch

from sequencing.features import PartFeatures
from sequencing.rewards import ModelReward
from sequencing.rollout import order_features
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from sequencing.tasks import TaskSet, schedulable
from sequencing.trainable import as_module

HIDDEN = HIDDEN_WEIGHTS


def feasible_orders(taskset: TaskSet) -> np.ndarray:
    """Every order of the schedulable tasks that honours precedence (brute force)."""
    active = np.flatnonzero(schedulable(taskset))
    before, after = np.nonzero(taskset.precedence)
    keep = []
    for perm in itertools.permutations(active.tolist()):
        pos = np.full(taskset.n, -1)
        pos[list(perm)] = np.arange(len(perm))
        ok = (pos[before] < 0) | (pos[after] < 0) | (pos[before] < pos[after])
        if ok.all():
            keep.append(perm)
    return np.array(keep, dtype=np.int64)


def order_totals(part: PartFeatures, reward: ModelReward, orders: np.ndarray) -> torch.Tensor:
    """Total reward of each order by the reward's torch module, differentiable in its
    parameters (a linear model's weights copied into one)."""
    pair, set_ = order_features(part, orders)
    return as_module(reward)(torch.from_numpy(pair), torch.from_numpy(set_)).sum(dim=-1)
