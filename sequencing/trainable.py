"""Rewards as torch modules (float64), for the fits that differentiate them.

MaxEnt, the preferences' Plackett–Luce term and the conditional logit need a reward's
parameters as tensors with gradients; decoding does not (`rewards`). `TorchLinear` is the
linear reward's module (`as_numpy` gives the weights decoding evaluates) and `MLPReward` the
MLP's only form, which decoding evaluates through its forward pass. Importing this module
imports torch: training does, and inference only for an MLP model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import nn

from sequencing.rewards import LinearReward, LinearWeights, ModelReward, ParameterValues, Reward
from sequencing.threads import apply_torch_threads

DTYPE = torch.float64
UNITS_BLOCK = 1 << 18  # hidden units (of all rows) an MLP's numpy evaluation makes at once
apply_torch_threads()  # the count asked for before torch was loaded


class TorchLinear(nn.Module, LinearReward):
    """r = w_pair · f(l, a) + w_set · g(S, a), its weights torch parameters."""

    def __init__(self, n_pair: int, n_set: int) -> None:
        super().__init__()
        self.w_pair = nn.Parameter(torch.zeros(n_pair, dtype=DTYPE))
        self.w_set = nn.Parameter(torch.zeros(n_set, dtype=DTYPE))

    def forward(self, pair: torch.Tensor, set_: torch.Tensor) -> torch.Tensor:
        return pair @ self.w_pair + set_ @ self.w_set

    @property
    def weights(self) -> torch.Tensor:
        """All weights in φ layout (pair then set)."""
        return torch.cat([self.w_pair, self.w_set])

    def set_weights(self, weights: ArrayLike) -> None:
        values = torch.as_tensor(np.asarray(weights, dtype=np.float64))
        n_pair = self.w_pair.numel()
        with torch.no_grad():
            self.w_pair.copy_(values[:n_pair])
            self.w_set.copy_(values[n_pair:])

    def as_numpy(self) -> LinearWeights:
        weights = LinearWeights(self.w_pair.numel(), self.w_set.numel())
        weights.set_weights(self.weights.detach().numpy())
        return weights

    def state(self) -> dict[str, ParameterValues]:
        return self.as_numpy().state()


class MLPReward(nn.Module):
    """r = w2 · tanh(W1 φ + b1) + b2, with W1 split into its pair and set columns.

    The split first layer lets pair and set terms broadcast before the nonlinearity, so the
    hidden layer is the only (M, N, N, H) tensor.
    """

    kind = "mlp"

    def __init__(self, n_pair: int, n_set: int, hidden: int, seed: int = 0) -> None:
        super().__init__()
        gen = torch.Generator().manual_seed(seed)
        scale = 1.0 / max(1, n_pair + n_set) ** 0.5
        self.w1_pair = nn.Parameter(torch.randn(n_pair, hidden, generator=gen, dtype=DTYPE) * scale)
        self.w1_set = nn.Parameter(torch.randn(n_set, hidden, generator=gen, dtype=DTYPE) * scale)
        self.b1 = nn.Parameter(torch.zeros(hidden, dtype=DTYPE))
        self.w2 = nn.Parameter(torch.randn(hidden, generator=gen, dtype=DTYPE) / hidden**0.5)
        self.b2 = nn.Parameter(torch.zeros((), dtype=DTYPE))

    def forward(self, pair: torch.Tensor, set_: torch.Tensor) -> torch.Tensor:
        return self.head(pair @ self.w1_pair, set_ @ self.w1_set)

    def head(self, pair_units: torch.Tensor, set_units: torch.Tensor) -> torch.Tensor:
        """The reward from the first layer's pair and set terms (broadcast against each other)."""
        return torch.tanh(pair_units + set_units + self.b1) @ self.w2 + self.b2

    def as_numpy(self) -> MLPValues:
        return MLPValues(self)

    def state(self) -> dict[str, ParameterValues]:
        return {name: p.tolist() for name, p in self.named_parameters()}


class MLPValues:
    """An MLP's rewards of numpy features, as numpy (its forward pass without gradients).

    Without set features the reward of (S, l, a) is that of (l, a): the hidden layer is
    evaluated once per pair and the rewards broadcast over the sets. Otherwise it is
    evaluated a block of leading rows at a time: a 16-task lattice layer's (M, N, N, H)
    units are 400 MB in one piece, and written to memory and read back they took three
    times as long as in blocks that stay in the cache. The values are the same either way."""

    def __init__(self, module: MLPReward) -> None:
        self.module = module

    def __call__(self, pair: np.ndarray, set_: np.ndarray) -> np.ndarray:
        m = self.module
        with torch.no_grad():
            p = torch.from_numpy(pair) @ m.w1_pair
            s = torch.from_numpy(set_) @ m.w1_set
            shape = np.broadcast_shapes(pair.shape[:-1], set_.shape[:-1])
            if set_.shape[-1] == 0:
                return np.broadcast_to(m.head(p, torch.zeros((), dtype=DTYPE)), shape).copy()
            p = p.reshape((1,) * (len(shape) - p.dim() + 1) + p.shape)
            s = s.reshape((1,) * (len(shape) - s.dim() + 1) + s.shape)
            rows = max(1, UNITS_BLOCK // max(1, math.prod(shape[1:]) * len(m.b1)))
            if not shape or shape[0] <= rows:
                return m.head(p, s).numpy()
            blocks = [
                m.head(p if len(p) == 1 else p[i : i + rows], s if len(s) == 1 else s[i : i + rows])
                for i in range(0, shape[0], rows)
            ]
            return torch.cat(blocks).numpy()


def make_reward(kind: str, n_pair: int, n_set: int, hidden: int = 16, seed: int = 0) -> Reward:
    if kind == "linear":
        return TorchLinear(n_pair, n_set)
    if kind == "mlp":
        return MLPReward(n_pair, n_set, hidden, seed)
    raise ValueError(f"unknown reward kind {kind!r}; expected 'linear' or 'mlp'")


def as_module(reward: ModelReward) -> Reward:
    """The reward as a torch module: a linear model's weights copied into one, a module kept."""
    if isinstance(reward, TorchLinear | MLPReward):
        return reward
    weights = reward.as_numpy()
    module = TorchLinear(len(weights.w_pair), len(weights.w_set))
    module.set_weights(weights.weights)
    return module


def load_state(reward: Reward, state: Mapping[str, object]) -> None:
    """Fill a reward's parameters from `state()` output; raises KeyError/ValueError on mismatch."""
    params = dict(reward.named_parameters())
    if set(state) != set(params):
        raise ValueError(f"expected parameters {sorted(params)}, got {sorted(state)}")
    with torch.no_grad():
        for name, param in params.items():
            value = torch.tensor(state[name], dtype=DTYPE)
            if value.shape != param.shape:
                raise ValueError(
                    f"parameter {name!r}: expected shape {tuple(param.shape)}, "
                    f"got {tuple(value.shape)}"
                )
            param.copy_(value)
