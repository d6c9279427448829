"""Approximate log Z above the exact size limit: importance sampling as in Guided Cost Learning.

Orders are drawn from a proposal q built from the current reward (step-by-step softmax of the
immediate reward, see `rollout.sample_sequential`), and

    log Ẑ(ψ) = logsumexp_i (R_ψ(τ_i) - log q(τ_i)) - log M.

Ẑ is unbiased for Z, so log Ẑ is biased low (Jensen); the bias and spread against the exact
pass are measured in tests/bench/bench_sequencing.py and reported in docs/benchmarks/sequencing.md.

With the samples held fixed, log Ẑ is a smooth function of ψ whose gradient is the
self-normalised importance-weighted feature expectation, so L-BFGS can run on it between
re-draws. Training adds the part's training demos to the samples (with their log q under
the same proposal), as Guided Cost Learning does: without them the optimiser can raise the
demos' reward in directions no sample covers and drive the estimated likelihood to +inf;
with them each demo's log-likelihood is bounded by log q(demo) + log(M + D).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from sequencing.features import PartFeatures
from sequencing.rewards import ModelReward, Reward
from sequencing.rollout import order_tensors, sample_sequential, sequential_log_prob


@dataclass(frozen=True)
class SampledPart:
    """Importance samples of one part: features along the sampled orders and their log q."""

    pair: torch.Tensor  # (M, K, Fp)
    set_: torch.Tensor  # (M, K, Fs)
    log_q: torch.Tensor  # (M,)


def draw_samples(
    part: PartFeatures,
    proposal: ModelReward,
    count: int,
    rng: np.random.Generator,
    demos: np.ndarray | None = None,
) -> SampledPart:
    """count orders from the proposal, plus the given demos (D, K) if any."""
    orders, log_q = sample_sequential(part, proposal, count, rng)
    if demos is not None and len(demos):
        orders = np.concatenate([orders, demos])
        log_q = np.concatenate([log_q, sequential_log_prob(part, proposal, demos)])
    return SampledPart(*order_tensors(part, orders), torch.from_numpy(log_q))


def log_partition_is(reward: Reward, samples: SampledPart) -> torch.Tensor:
    """Importance-sampled log Z, differentiable in the reward's parameters."""
    totals = reward(samples.pair, samples.set_).sum(dim=-1)
    return torch.logsumexp(totals - samples.log_q, dim=0) - math.log(len(samples.log_q))
