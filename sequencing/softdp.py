"""Exact dynamic programmes over the subset lattice (soft and max Held–Karp), in numpy.

α_k[S, l] is the log-sum of exp(reward) over all prefixes that do the set S (|S| = k) and end
at l; β_k[S, l] the log-sum over all completions from (S, l). log Z = logsumexp_l α_K[all, l].
All sums are logsumexp, so large rewards neither overflow nor produce NaN. A fit's gradient
of log Z is the expected feature counts: `log_partition` gives it to torch as the edge
marginals exp(α + r + β - log Z) times each edge reward's own gradient, so the passes
themselves are numpy and decoding a linear model never imports torch.

Arrays are over the lattice's own tasks (`cols`, local indices), so a window of 8 tasks of a
250-task part costs what an 8-task part does; functions take and return global task indices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from sequencing.features import PartFeatures, SetState
from sequencing.lattice import Lattice, build_lattice
from sequencing.rewards import ModelReward, NumpyReward, Reward, numpy_reward

if TYPE_CHECKING:
    import torch

NEG_INF = float("-inf")
FEATURE_BATCH = 4096  # sets whose features are computed in one call


@dataclass(frozen=True)
class ExactPart:
    """A lattice with its features, reused across gradient steps."""

    part: PartFeatures
    lattice: Lattice
    cols: np.ndarray  # (K,) global index of each local task
    pair: np.ndarray  # (K, K, Fp)
    sets: list[np.ndarray]  # layer k: (M_k, K, Fs)
    parent: list[np.ndarray]  # layer k: (M_k, K) row in layer k-1 of S minus a, or -1
    from_parent: list[np.ndarray]  # layer k: flat index into layer k-1's (M, K) values
    from_child: list[np.ndarray]  # layer k: flat index into layer k+1's (M, K) values
    first_pair: np.ndarray  # (1, K, Fp) pair features of the first step (zero at a start)
    next_step: tuple[np.ndarray, np.ndarray] | None  # features into the task after, if any

    @property
    def depth(self) -> int:
        return self.lattice.depth

    def local(self, orders: np.ndarray) -> np.ndarray:
        lookup = np.full(self.part.n, -1, dtype=np.int64)
        lookup[self.cols] = np.arange(len(self.cols))
        return lookup[orders]


def _layer_features(
    part: PartFeatures, layers: list[SetState], cols: np.ndarray, next_: int
) -> tuple[list[np.ndarray], np.ndarray | None]:
    """Each layer's (M_k, K, Fs) set features over cols (computed for those tasks alone),
    and the full set's (Fs,) features for the task next_ after it (None if next_ < 0).
    Layers are joined into batches of up to FEATURE_BATCH sets: a window's nine small layers
    cost one pass of the per-feature numpy work instead of nine (two thirds of a 60-task
    part's refinement), while a whole part's large layers stay apart."""
    out: list[np.ndarray] = []
    into: np.ndarray | None = None
    batch: list[SetState] = []
    for k, layer in enumerate(layers):
        batch.append(layer)
        rows = sum(len(s.done) for s in batch)
        if k + 1 < len(layers) and rows + len(layers[k + 1].done) <= FEATURE_BATCH:
            continue
        last = k + 1 == len(layers) and next_ >= 0  # the full set's features into next_
        tasks = np.append(cols, next_) if last else cols
        feats = part.set_features(batch[0] if len(batch) == 1 else _joined(batch), tasks)
        if last:
            into, feats = feats[-1, -1], feats[:, :-1]
        out += np.split(feats, np.cumsum([len(s.done) for s in batch])[:-1])
        batch = []
    return out, into


def _joined(layers: list[SetState]) -> SetState:
    """The sets of several layers as one batch (rows in layer order)."""
    return SetState(
        **{f.name: np.concatenate([getattr(s, f.name) for s in layers]) for f in fields(SetState)}
    )


def _flat_index(links: np.ndarray, rows_from: int) -> np.ndarray:
    k = links.shape[1]
    cols = np.arange(k)[None, :]
    return np.where(links >= 0, links * k + cols, rows_from * k)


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
    fp = part.pair.shape[-1]
    first = part.pair[prev, cols][None] if prev >= 0 else np.zeros((1, len(cols), fp))
    sets, into = _layer_features(part, lattice.sets, cols, next_)
    next_step = None if into is None else (part.pair[cols, next_], into[None])
    return ExactPart(
        part=part,
        lattice=lattice,
        cols=cols,
        pair=part.pair[np.ix_(cols, cols)],
        sets=sets,
        parent=parent,
        from_parent=[_flat_index(parent[k], sizes[k - 1] if k else 1) for k in range(depth + 1)],
        from_child=[
            _flat_index(child[k], sizes[k + 1] if k < depth else 1) for k in range(depth + 1)
        ],
        first_pair=first,
        next_step=next_step,
    )


def _gather(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """values (M, K) looked up at flat indices, -inf where the index is the padding slot."""
    return np.append(values.ravel(), NEG_INF)[index]


@dataclass(frozen=True)
class Steps:
    """The rewards of the lattice's steps, each layer's computed when it is asked for."""

    first: np.ndarray  # (1, K) rewards of the first step (pair features from the task before)
    layer: Callable[[int], np.ndarray]  # k ≥ 1 -> (M_k, K, K) rewards r(S, l, a), S of layer k
    into: np.ndarray | None  # (K,) rewards of the step into the task after, if any

    @classmethod
    def of(cls, reward: NumpyReward, ex: ExactPart) -> Steps:
        return cls(
            first=reward(ex.first_pair, ex.sets[0]),
            layer=lambda k: reward(ex.pair[None], ex.sets[k][:, None]),
            into=None if ex.next_step is None else reward(*ex.next_step),
        )

    def final(self, alpha: np.ndarray) -> np.ndarray:
        """(K,) values of the complete set by last task, plus the step into the next task."""
        return alpha[0] if self.into is None else alpha[0] + self.into


def logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    """log Σ exp(x) along axis, -inf where every term is. By hand: scipy.special.logsumexp's
    checks and copies took two thirds of a fit's pass."""
    return _soft(x, axis)[0]


def _soft(x: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """`logsumexp` along axis, and the softmax weights of x along it (0 where all are -inf)."""
    top = x.max(axis=axis, keepdims=True)
    top[~np.isfinite(top)] = 0.0  # every term -inf (rewards are finite: never +inf)
    e = np.subtract(x, top)
    np.exp(e, out=e)
    s = e.sum(axis=axis, keepdims=True)
    with np.errstate(divide="ignore"):
        lse = np.log(s) + top
    np.divide(e, s, out=e, where=s > 0)  # where s is 0, e is too
    return np.squeeze(lse, axis), e


def _forward(steps: Steps, ex: ExactPart) -> list[np.ndarray]:
    return _forward_soft(steps, ex, keep=False)[0]


def _forward_soft(
    steps: Steps, ex: ExactPart, keep: bool
) -> tuple[list[np.ndarray], dict[int, np.ndarray]]:
    """α_k, and with `keep` each layer's softmax weights over the last task l (M_k, K, K),
    which the gradient of log Z is made of (`log_partition`)."""
    alphas = [np.zeros((1, 0))]
    soft: dict[int, np.ndarray] = {}
    if ex.depth == 0:
        return alphas, soft
    alphas.append(_gather(steps.first, ex.from_parent[1]))
    for k in range(1, ex.depth):
        total = alphas[-1][:, :, None] + steps.layer(k)
        if keep:
            lse, soft[k] = _soft(total, axis=1)
        else:
            lse = logsumexp(total, axis=1)
        alphas.append(_gather(lse, ex.from_parent[k + 1]))
    return alphas, soft


def _backward(steps: Steps, ex: ExactPart) -> list[np.ndarray]:
    last = np.zeros((1, len(ex.cols))) if steps.into is None else steps.into[None]
    betas = [last]
    for layer in range(ex.depth - 1, 0, -1):
        ahead = _gather(betas[0], ex.from_child[layer])
        betas.insert(0, logsumexp(steps.layer(layer) + ahead[:, None, :], axis=2))
    if ex.depth:
        ahead = _gather(betas[0], ex.from_child[0])
        betas.insert(0, logsumexp(steps.first + ahead, axis=1)[:, None])
    return betas


def forward(reward: ModelReward, ex: ExactPart) -> list[np.ndarray]:
    """α_k for k = 1..K (index 0, the empty set without a last task, is an empty array)."""
    return _forward(Steps.of(numpy_reward(reward), ex), ex)


def backward(reward: ModelReward, ex: ExactPart) -> list[np.ndarray]:
    """β_k for k = 0..K: soft value of completing from (S, l); β_0 (1, 1) equals log Z."""
    return _backward(Steps.of(numpy_reward(reward), ex), ex)


def log_z(reward: ModelReward, ex: ExactPart) -> float:
    """Exact log Z over all precedence-feasible orders of the lattice's tasks."""
    if ex.depth == 0:
        return 0.0
    steps = Steps.of(numpy_reward(reward), ex)
    return float(logsumexp(steps.final(_forward(steps, ex)[-1]), axis=0))


def _scatter(adjoint: np.ndarray, index: np.ndarray, rows: int, k: int) -> np.ndarray:
    """The adjoint of `_gather(values, index)` for values (rows, k): sums back per entry."""
    flat = np.bincount(index.ravel(), weights=adjoint.ravel(), minlength=rows * k + 1)
    return flat[:-1].reshape(rows, k)


def log_partition(reward: Reward, ex: ExactPart) -> torch.Tensor:
    """Exact log Z as a torch scalar, differentiable in the reward's parameters.

    The module computes the step rewards; the forward pass runs in numpy on their values,
    keeping each layer's softmax weights, and a reverse sweep turns these into each edge's
    probability P(edge) (the adjoint of the pass, as autograd would compute it). log Z's
    gradient is Σ P(edge) ∂r(edge)/∂ψ, so the scalar returned is log Z + Σ P r - Σ P r with
    the second sum detached: log Z's value, that gradient (first derivatives, as L-BFGS needs).
    """
    import torch

    if ex.depth == 0:
        return torch.zeros((), dtype=torch.float64)
    t = torch.from_numpy
    first = reward(t(ex.first_pair), t(ex.sets[0]))
    layers = {k: reward(t(ex.pair)[None], t(ex.sets[k])[:, None]) for k in range(1, ex.depth)}
    into = None if ex.next_step is None else reward(t(ex.next_step[0]), t(ex.next_step[1]))
    steps = Steps(
        first=first.detach().numpy(),
        layer=lambda k: layers[k].detach().numpy(),
        into=None if into is None else into.detach().numpy(),
    )
    alphas, soft = _forward_soft(steps, ex, keep=True)
    total, last = _soft(steps.final(alphas[-1]), axis=0)
    k = len(ex.cols)
    weighted = torch.zeros((), dtype=torch.float64) if into is None else (t(last) * into).sum()
    adjoint = last[None]  # ∂ log Z / ∂ α_K
    for layer in range(ex.depth - 1, 0, -1):
        edges = soft.pop(layer)  # the softmax weights become the edges' probabilities
        edges *= _scatter(adjoint, ex.from_parent[layer + 1], len(edges), k)[:, None]
        weighted = weighted + torch.dot(t(edges).ravel(), layers[layer].reshape(-1))
        adjoint = edges.sum(axis=2)
    weighted = weighted + (t(_scatter(adjoint, ex.from_parent[1], 1, k)) * first).sum()
    return weighted - weighted.detach() + float(total)


def best_order(reward: ModelReward, ex: ExactPart) -> tuple[np.ndarray, float]:
    """The highest-reward order (global indices) by max-product Held–Karp, and its reward."""
    k_max = ex.depth
    if k_max == 0:
        return np.zeros(0, dtype=np.int64), 0.0
    steps = Steps.of(numpy_reward(reward), ex)
    alpha = _gather(steps.first, ex.from_parent[1])
    argbest = []
    for k in range(1, k_max):
        total = alpha[:, :, None] + steps.layer(k)
        arg = total.argmax(axis=1)
        argbest.append(arg)
        best = np.take_along_axis(total, arg[:, None, :], axis=1)[:, 0]
        alpha = _gather(best, ex.from_parent[k + 1])
    final = steps.final(alpha)
    last = int(np.argmax(final))
    score = float(final[last])
    order = [last]
    row = 0
    for k in range(k_max, 1, -1):
        row = int(ex.parent[k][row, last])
        last = int(argbest[k - 2][row, last])
        order.append(last)
    return ex.cols[np.array(order[::-1], dtype=np.int64)], score


def path_value(reward: ModelReward, ex: ExactPart, order: np.ndarray) -> float:
    """Total reward of one order (global indices) of the lattice's tasks."""
    score = numpy_reward(reward)
    local = ex.local(order)
    masks = ex.lattice.prefix_masks(order[None])[0]
    total = float(score(ex.first_pair, ex.sets[0])[0, local[0]])
    for t in range(1, len(local)):
        row = int(ex.lattice.index(t, masks[t : t + 1])[0])
        total += float(score(ex.pair[local[t - 1], local[t]], ex.sets[t][row, local[t]]))
    if ex.next_step is not None:
        into, set_ = ex.next_step
        total += float(score(into[local[-1]], set_[0]))
    return total


def sample_orders(
    reward: ModelReward, ex: ExactPart, count: int, rng: np.random.Generator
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
    score = numpy_reward(reward)
    steps = Steps.of(score, ex)
    alphas = _forward(steps, ex)
    rows = np.zeros(count, dtype=np.int64)
    final = steps.final(alphas[-1])
    task = _categorical(np.broadcast_to(final, (count, len(final))), rng)
    orders[:, -1] = task
    for k in range(k_max - 1, 0, -1):
        rows = ex.parent[k + 1][rows, task]
        pair = ex.pair[:, task].transpose(1, 0, 2)  # (count, K, Fp): f(l, task)
        set_ = ex.sets[k][rows, task][:, None, :]
        task = _categorical(alphas[k][rows] + score(pair, set_), rng)
        orders[:, k - 1] = task
    return ex.cols[orders]


def _categorical(logits: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw per row from softmax(logits) by the Gumbel-max trick (-inf never drawn)."""
    return np.argmax(logits + rng.gumbel(size=logits.shape), axis=1)


def next_task_values(reward: ModelReward, ex: ExactPart, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) soft Q-values r(S_t, l_t, a) + β(S_t ∪ a, a) along each order's prefixes.

    orders are global task indices; -inf marks tasks that may not come next. argmax over the
    last axis is the MaxEnt model's prediction of the next task given the demonstrated prefix.
    """
    d, k_max = orders.shape
    score = numpy_reward(reward)
    steps = Steps.of(score, ex)
    betas = _backward(steps, ex)
    masks = ex.lattice.prefix_masks(orders)
    local = ex.local(orders)
    out = np.full((d, k_max, ex.part.n), NEG_INF)
    for t in range(k_max):
        rows = ex.lattice.index(t, masks[:, t])
        ahead = _gather(betas[t + 1], ex.from_child[t])[rows]
        if t == 0:
            now = np.broadcast_to(steps.first, (d, len(ex.cols)))
        else:
            now = score(ex.pair[local[:, t - 1]], ex.sets[t][rows])
        out[:, t, ex.cols] = now + ahead
    return out
