"""Baselines the learned model must beat: nearest-neighbour order and per-step behaviour cloning.

Both honour precedence and the reachability mask, like the MaxEnt model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from sequencing.features import BASE_FEATURES, FeatureSpec, PartFeatures, compile_part
from sequencing.model import Model
from sequencing.rollout import advance, start, step_features, step_rewards
from sequencing.scoring import step_scores_along
from sequencing.tasks import Demos, TaskSet, check_orders
from sequencing.trainable import TorchLinear


def _nn_scores(part: PartFeatures, taskset: TaskSet, roll_last: np.ndarray) -> np.ndarray:
    """Negative distance from the last task, or from the part's minimum corner at the start."""
    corner = taskset.positions.min(axis=0)
    from_corner = np.linalg.norm(taskset.positions - corner, axis=1)
    return -np.where(roll_last[:, None] >= 0, part.dist[np.maximum(roll_last, 0)], from_corner)


def nearest_neighbour_order(taskset: TaskSet) -> np.ndarray:
    """Greedy order: always the nearest allowed task (the first: nearest the min corner)."""
    part = compile_part(taskset, FeatureSpec(("travel",)))
    roll = start(part, 1)
    for _ in range(part.n_active):
        scores = np.where(part.allowed(roll.sets), _nn_scores(part, taskset, roll.last), -np.inf)
        task = np.argmax(scores, axis=1)
        roll = advance(part, roll, np.zeros(1, dtype=np.int64), task, np.zeros(1))
    return roll.orders[0]


def nearest_neighbour_scores(taskset: TaskSet, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) nearest-neighbour scores along demos, -inf where a task is not allowed."""
    part = compile_part(taskset, FeatureSpec(("travel",)))
    d, k_max = orders.shape
    roll, rows, out = start(part, d), np.arange(d), np.empty((d, k_max, part.n))
    for t in range(k_max):
        scores = _nn_scores(part, taskset, roll.last)
        out[:, t] = np.where(part.allowed(roll.sets), scores, -np.inf)
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return out


def _candidates(part: PartFeatures, orders: np.ndarray) -> tuple[np.ndarray, ...]:
    """Features of every candidate at every step of the orders: (D, K, N, F) and allowed."""
    d, k_max = orders.shape
    roll, rows = start(part, d), np.arange(d)
    pairs, sets, allowed = [], [], []
    for t in range(k_max):
        pair, set_ = step_features(part, roll)
        pairs.append(pair)
        sets.append(set_)
        allowed.append(part.allowed(roll.sets))
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return np.stack(pairs, 1), np.stack(sets, 1), np.stack(allowed, 1)


def train_conditional_logit(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    features: tuple[str, ...] = BASE_FEATURES,
    l2: float = 1e-3,
) -> Model:
    """Behaviour cloning: P(a | S, l) = softmax over allowed a of w·φ(S, l, a), fitted per step.

    The same features as MaxEnt, but no look-ahead: each step is a separate choice.
    """
    spec = FeatureSpec(features)
    batches = []
    for ts in tasksets:
        stacked = check_orders(ts, demos.get(ts.part_id, []))
        if len(stacked):
            pair, set_, allowed = _candidates(compile_part(ts, spec), stacked)
            batches.append(
                (
                    torch.from_numpy(pair),
                    torch.from_numpy(set_),
                    torch.from_numpy(allowed),
                    torch.from_numpy(stacked),
                )
            )
    if not batches:
        raise ValueError("no demos for the given parts")
    reward = TorchLinear(len(spec.pair_names), len(spec.set_names))
    steps = sum(int(b[3].numel()) for b in batches)
    optimiser = torch.optim.LBFGS(
        reward.parameters(),
        max_iter=200,
        line_search_fn="strong_wolfe",
        tolerance_grad=1e-10,
        tolerance_change=1e-13,
    )

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        nll = torch.zeros((), dtype=torch.float64)
        for pair, set_, allowed, orders in batches:
            logits = reward(pair, set_).masked_fill(~allowed, float("-inf"))
            logp = torch.log_softmax(logits, dim=-1)
            nll = nll - logp.gather(-1, orders[..., None]).sum()
        loss = nll / steps + l2 * (reward.weights**2).sum()
        loss.backward()
        return loss

    loss = float(optimiser.step(closure).detach())
    model = Model(spec=spec, reward=reward)
    model.training = {"objective": "conditional_logit", "l2": l2, "loss": loss, "steps": steps}
    return model


def conditional_logit_order(model: Model, taskset: TaskSet) -> np.ndarray:
    """The conditional-logit policy's own order: always its most likely next task."""
    part = model.compile(taskset)
    roll = start(part, 1)
    for _ in range(part.n_active):
        task = np.argmax(step_rewards(part, model.reward, roll), axis=1)
        roll = advance(part, roll, np.zeros(1, dtype=np.int64), task, np.zeros(1))
    return roll.orders[0]


def conditional_logit_scores(model: Model, taskset: TaskSet, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) per-step logits of a conditional-logit model along demos."""
    return step_scores_along(model.compile(taskset), model.reward, orders)
