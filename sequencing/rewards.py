"""Rewards r_ψ(S, l, a) of the feature vector φ = (pair terms, set terms), in torch float64.

Both rewards take the pair and set features as separate tensors that broadcast against each
other (e.g. pair (1, N, N, Fp) with set (M, 1, N, Fs) gives rewards (M, N, N)), so the lattice
never materialises the full φ tensor for the linear reward.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

DTYPE = torch.float64
# A parameter as `state()` writes it (`Tensor.tolist`): nested lists of floats, or a float.
ParameterValues = float | list[Any]


class LinearReward(nn.Module):
    """r = w_pair · f(l, a) + w_set · g(S, a)."""

    kind = "linear"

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

    def set_weights(self, weights: torch.Tensor) -> None:
        n_pair = self.w_pair.numel()
        with torch.no_grad():
            self.w_pair.copy_(weights[:n_pair])
            self.w_set.copy_(weights[n_pair:])

    def state(self) -> dict[str, ParameterValues]:
        return {"w_pair": self.w_pair.tolist(), "w_set": self.w_set.tolist()}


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
        hidden = torch.tanh(pair @ self.w1_pair + set_ @ self.w1_set + self.b1)
        return hidden @ self.w2 + self.b2

    def state(self) -> dict[str, ParameterValues]:
        return {name: p.tolist() for name, p in self.named_parameters()}


Reward = LinearReward | MLPReward


def make_reward(kind: str, n_pair: int, n_set: int, hidden: int = 16, seed: int = 0) -> Reward:
    if kind == "linear":
        return LinearReward(n_pair, n_set)
    if kind == "mlp":
        return MLPReward(n_pair, n_set, hidden, seed)
    raise ValueError(f"unknown reward kind {kind!r}; expected 'linear' or 'mlp'")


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
