"""Rewards r_ψ(S, l, a) of the feature vector φ = (pair terms, set terms), evaluated in numpy.

Every decoder (beam search, the exact passes, sampling, proposals) evaluates a reward through
`values`, in numpy: a linear reward's own weights (`LinearWeights`, which is what a linear
model file holds), so ordering a part with a linear model never imports torch (seconds and
most of a gigabyte). The fits that differentiate a reward use it as a torch module
(`sequencing.trainable`: `TorchLinear`, and `MLPReward`, the MLP's only form); a module turns
into numpy at this boundary (`as_numpy`).

The pair and set features come as separate arrays that broadcast against each other (e.g.
pair (1, N, N, Fp) with set (M, 1, N, Fs) gives rewards (M, N, N)), so the lattice never
materialises the full φ tensor for the linear reward.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from sequencing.trainable import MLPReward, TorchLinear

# A parameter as `state()` writes it (`tolist`): nested lists of floats, or a float.
ParameterValues = float | list[Any]
# (pair, set) features -> rewards, in numpy.
NumpyReward = Callable[[np.ndarray, np.ndarray], np.ndarray]


class LinearReward(ABC):
    """r = w_pair · f(l, a) + w_set · g(S, a), in either form: numpy weights
    (`LinearWeights`) or the torch module a fit differentiates (`TorchLinear`)."""

    kind = "linear"

    @abstractmethod
    def as_numpy(self) -> LinearWeights:
        """The weights as numpy arrays, which decoding evaluates."""

    @abstractmethod
    def set_weights(self, weights: ArrayLike) -> None:
        """Set all weights, given in φ layout (pair then set)."""

    @abstractmethod
    def state(self) -> dict[str, ParameterValues]:
        """The parameters as a model file writes them."""


class LinearWeights(LinearReward):
    """A linear reward's weights as numpy arrays."""

    def __init__(self, n_pair: int, n_set: int) -> None:
        self.w_pair = np.zeros(n_pair)
        self.w_set = np.zeros(n_set)

    def __call__(self, pair: np.ndarray, set_: np.ndarray) -> np.ndarray:
        return pair @ self.w_pair + set_ @ self.w_set

    @property
    def weights(self) -> np.ndarray:
        """All weights in φ layout (pair then set)."""
        return np.concatenate([self.w_pair, self.w_set])

    def as_numpy(self) -> LinearWeights:
        return self

    def set_weights(self, weights: ArrayLike) -> None:
        values = np.array(weights, dtype=np.float64)
        n_pair = len(self.w_pair)
        if values.shape != (n_pair + len(self.w_set),):
            raise ValueError(f"expected {n_pair + len(self.w_set)} weights, got {values.shape}")
        self.w_pair, self.w_set = values[:n_pair], values[n_pair:]

    def state(self) -> dict[str, ParameterValues]:
        return {"w_pair": self.w_pair.tolist(), "w_set": self.w_set.tolist()}


# What a fit differentiates (torch modules), and what a model holds (either form).
Reward: TypeAlias = "TorchLinear | MLPReward"
ModelReward: TypeAlias = "LinearReward | MLPReward"


def values(reward: ModelReward, pair: np.ndarray, set_: np.ndarray) -> np.ndarray:
    """Rewards of the given features in numpy, without gradients (module doc)."""
    return numpy_reward(reward)(pair, set_)


def numpy_reward(reward: ModelReward) -> NumpyReward:
    """The reward as a numpy function: a linear reward's weights, an MLP's forward pass."""
    return reward.as_numpy()
