"""Shared fixtures for the sequencing tests: threads, hidden weights, brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from sequencing.features import PartFeatures
from sequencing.rewards import Reward
from sequencing.rollout import order_features
from sequencing.tasks import TaskSet, schedulable

# The machine is shared with other work; one thread keeps timings and load predictable.
torch.set_num_threads(1)

HIDDEN = {
    "travel": -6.0,
    "tool_change": -2.0,
    "kind_change": -0.5,
    "approach_change": -1.0,
    "height_change": -1.0,
    "axis_sweep": 1.0,
    "nbr_done_frac": 1.0,
    "dist_to_done": -2.0,
    "attr:diameter": 1.5,
}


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


def order_totals(part: PartFeatures, reward: Reward, orders: np.ndarray) -> torch.Tensor:
    """Total reward of each order, differentiable in the reward's parameters."""
    pair, set_ = order_features(part, orders)
    return reward(torch.from_numpy(pair), torch.from_numpy(set_)).sum(dim=-1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
