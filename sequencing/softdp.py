"""Exact dynamic programmes over the subset lattice (soft and max Held–Karp), in torch.

α_k[S, l] is the log-sum of exp(reward) over all prefixes that do the set S (|S| = k) and end
at l; β_k[S, l] the log-sum over all completions from (S, l). log Z = logsumexp_l α_K[all, l].
All sums are logsumexp, so large rewards neither overflow nor produce NaN. The gradient of
log Z (the expected feature counts) comes from torch autograd through the forward pass.

Tensors are over the lattice's own tasks (`cols`, local indices), so a window of 8 tasks of a
250-task part costs what an 8-task part does; functions take and return global task indices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sequencing.features import PartFeatures, SetState
from sequencing.lattice import Lattice, build_lattice
from sequencing.rewards import DTYPE, Reward

NEG_INF = float("-inf")


@dataclass(frozen=True)
class ExactPart:
    """A lattice with its features as torch tensors, reused across gradient steps."""

    part: PartFeatures
    lattice: Lattice
    cols: np.ndarray  # (K,) global index of each local task
    pair: torch.Tensor  # (K, K, Fp)
    sets: list[torch.Tensor]  # layer k: (M_k, K, Fs)
    parent: list[np.ndarray]  # layer k: (M_k, K) row in layer k-1 of S minus a, or -1
    from_parent: list[torch.Tensor]  # layer k: flat index into layer k-1's (M, K) values
    from_child: list[torch.Tensor]  # layer k: flat index into layer k+1's (M, K) values
    first_pair: torch.Tensor  # (1, K, Fp) pair features of the first step (zero at a start)
    next_step: tuple[torch.Tensor, torch.Tensor] | None  # features into the task after, if any

    @property
    def depth(self) -> int:
        return self.lattice.depth

    def local(self, orders: np.ndarray) -> np.ndarray:
        lookup = np.full(self.part.n, -1, dtype=np.int64)
        lookup[self.cols] = np.arange(len(self.cols))
        return lookup[orders]


def _flat_index(links: np.ndarray, rows_from: int) -> torch.Tensor:
    k = links.shape[1]
    cols = np.arange(k)[None, :]
    return torch.from_numpy(np.where(links >= 0, links * k + cols, rows_from * k))


def compile_exact(
    part: PartFeatures,
    max_sets: int = 2_000_000,
    base: SetState | None = None,
    tasks: np.ndarray | None = None,
    prev: int = -1,
    next_: int = -1,
) -> ExactPart:
    """The lattice of a whole part, or of a window of `tasks` done after `base`.

    prev is the task done just before the window (-1: the order starts here), next_ the task
    done just after it (-1: the order ends here).
    """
    lattice = build_lattice(part, max_sets, base, tasks)
    cols = np.flatnonzero(part.active if tasks is None else tasks)
    sizes = [len(m) for m in lattice.masks]
    depth = lattice.depth
    parent = [p[:, cols] for p in lattice.parent]
    child = [c[:, cols] for c in lattice.child]
    set_feats = [torch.from_numpy(part.set_features(s)[:, cols]) for s in lattice.sets]
    pair = torch.from_numpy(part.pair[np.ix_(cols, cols)])
    fp = part.pair.shape[-1]
    first = part.pair[prev, cols][None] if prev >= 0 else np.zeros((1, len(cols), fp))
    next_step = None
    if next_ >= 0:
        into = torch.from_numpy(part.pair[cols, next_])
        next_step = (into, torch.from_numpy(part.set_features(lattice.sets[-1])[0, next_][None]))
    return ExactPart(
        part=part,
        lattice=lattice,
        cols=cols,
        pair=pair,
        sets=set_feats,
        parent=parent,
        from_parent=[_flat_index(parent[k], sizes[k - 1] if k else 1) for k in range(depth + 1)],
        from_child=[
            _flat_index(child[k], sizes[k + 1] if k < depth else 1) for k in range(depth + 1)
        ],
        first_pair=torch.from_numpy(first),
        next_step=next_step,
    )


def _gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """values (M, K) looked up at flat indices, -inf where the index is the padding slot."""
    pad = torch.full((1,), NEG_INF, dtype=values.dtype)
    return torch.cat([values.reshape(-1), pad])[index]


def first_rewards(reward: Reward, ex: ExactPart) -> torch.Tensor:
    """(1, K) rewards of the first step (pair features from the task before, or zero)."""
    return reward(ex.first_pair, ex.sets[0])


def layer_rewards(reward: Reward, ex: ExactPart, k: int) -> torch.Tensor:
    """(M_k, K, K) rewards r(S, l, a) for every set S of layer k ≥ 1."""
    return reward(ex.pair[None], ex.sets[k][:, None])


def final_values(reward: Reward, ex: ExactPart, alpha: torch.Tensor) -> torch.Tensor:
    """(K,) values of the complete set by last task, plus the step into the next task if any."""
    if ex.next_step is None:
        return alpha[0]
    return alpha[0] + reward(*ex.next_step)


def forward(reward: Reward, ex: ExactPart) -> list[torch.Tensor]:
    """α_k for k = 1..K (index 0, the empty set without a last task, is an empty tensor)."""
    alphas = [torch.zeros(1, 0, dtype=DTYPE)]
    if ex.depth == 0:
        return alphas
    alphas.append(_gather(first_rewards(reward, ex), ex.from_parent[1]))
    for k in range(1, ex.depth):
        total = alphas[-1][:, :, None] + layer_rewards(reward, ex, k)
        alphas.append(_gather(torch.logsumexp(total, dim=1), ex.from_parent[k + 1]))
    return alphas


def log_partition(reward: Reward, ex: ExactPart) -> torch.Tensor:
    """Exact log Z over all precedence-feasible orders of the lattice's tasks."""
    if ex.depth == 0:
        return torch.zeros((), dtype=DTYPE)
    return torch.logsumexp(final_values(reward, ex, forward(reward, ex)[-1]), dim=0)


def backward(reward: Reward, ex: ExactPart) -> list[torch.Tensor]:
    """β_k for k = 0..K: soft value of completing from (S, l); β_0 (1, 1) equals log Z."""
    k_max = ex.depth
    k = len(ex.cols)
    last = torch.zeros(1, k, dtype=DTYPE)
    if ex.next_step is not None:
        last = reward(*ex.next_step)[None]
    betas: list[torch.Tensor] = [last]
    for layer in range(k_max - 1, 0, -1):
        ahead = _gather(betas[0], ex.from_child[layer])
        betas.insert(0, torch.logsumexp(layer_rewards(reward, ex, layer) + ahead[:, None, :], 2))
    if k_max:
        ahead = _gather(betas[0], ex.from_child[0])
        betas.insert(0, torch.logsumexp(first_rewards(reward, ex) + ahead, dim=1, keepdim=True))
    return betas


@torch.no_grad()
def best_order(reward: Reward, ex: ExactPart) -> tuple[np.ndarray, float]:
    """The highest-reward order (global indices) by max-product Held–Karp, and its reward."""
    k_max = ex.depth
    if k_max == 0:
        return np.zeros(0, dtype=np.int64), 0.0
    alpha = _gather(first_rewards(reward, ex), ex.from_parent[1])
    argbest = []
    for k in range(1, k_max):
        best, arg = (alpha[:, :, None] + layer_rewards(reward, ex, k)).max(dim=1)
        argbest.append(arg.numpy())
        alpha = _gather(best, ex.from_parent[k + 1])
    final = final_values(reward, ex, alpha)
    last = int(torch.argmax(final))
    score = float(final[last])
    order = [last]
    row = 0
    for k in range(k_max, 1, -1):
        row = int(ex.parent[k][row, last])
        last = int(argbest[k - 2][row, last])
        order.append(last)
    return ex.cols[np.array(order[::-1], dtype=np.int64)], score


@torch.no_grad()
def path_value(reward: Reward, ex: ExactPart, order: np.ndarray) -> float:
    """Total reward of one order (global indices) of the lattice's tasks."""
    local = ex.local(order)
    masks = ex.lattice.prefix_masks(order[None])[0]
    total = first_rewards(reward, ex)[0, local[0]]
    for t in range(1, len(local)):
        row = int(ex.lattice.index(t, masks[t : t + 1])[0])
        total = total + reward(ex.pair[local[t - 1], local[t]], ex.sets[t][row, local[t]])
    if ex.next_step is not None:
        into, set_ = ex.next_step
        total = total + reward(into[local[-1]], set_[0])
    return float(total)


@torch.no_grad()
def sample_orders(
    reward: Reward, ex: ExactPart, count: int, rng: np.random.Generator
) -> np.ndarray:
    """Exact samples (global indices) from P(τ) ∝ exp(R(τ)) over a whole part's orders.

    Forward filtering, then sampling backwards: the last task is drawn from exp(α_K), each
    earlier one from exp(α_k[S, l] + r(S, l, a)) given the later choice, which is the exact
    conditional of the MaxEnt distribution.
    """
    k_max = ex.depth
    orders = np.zeros((count, k_max), dtype=np.int64)
    if k_max == 0:
        return orders
    alphas = forward(reward, ex)
    rows = np.zeros(count, dtype=np.int64)
    task = _categorical(final_values(reward, ex, alphas[-1]).expand(count, -1).numpy(), rng)
    orders[:, -1] = task
    for k in range(k_max - 1, 0, -1):
        rows = ex.parent[k + 1][rows, task]
        pair = ex.pair[:, torch.from_numpy(task)].transpose(0, 1)  # (count, K, Fp): f(l, task)
        set_ = ex.sets[k][torch.from_numpy(rows), torch.from_numpy(task)][:, None, :]
        logits = alphas[k][torch.from_numpy(rows)] + reward(pair, set_)
        task = _categorical(logits.numpy(), rng)
        orders[:, k - 1] = task
    return ex.cols[orders]


def _categorical(logits: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw per row from softmax(logits) by the Gumbel-max trick (-inf never drawn)."""
    return np.argmax(logits + rng.gumbel(size=logits.shape), axis=1)


@torch.no_grad()
def next_task_values(reward: Reward, ex: ExactPart, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) soft Q-values r(S_t, l_t, a) + β(S_t ∪ a, a) along each order's prefixes.

    orders are global task indices; -inf marks tasks that may not come next. argmax over the
    last axis is the MaxEnt model's prediction of the next task given the demonstrated prefix.
    """
    d, k_max = orders.shape
    betas = backward(reward, ex)
    masks = ex.lattice.prefix_masks(orders)
    local = ex.local(orders)
    out = np.full((d, k_max, ex.part.n), NEG_INF)
    for t in range(k_max):
        rows = torch.from_numpy(ex.lattice.index(t, masks[:, t]))
        ahead = _gather(betas[t + 1], ex.from_child[t])[rows]
        if t == 0:
            now = first_rewards(reward, ex).expand(d, -1)
        else:
            now = reward(ex.pair[torch.from_numpy(local[:, t - 1])], ex.sets[t][rows])
        out[:, t, ex.cols] = (now + ahead).numpy()
    return out
