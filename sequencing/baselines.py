"""Baselines the learned model must beat: nearest-neighbour order and per-step behaviour cloning.

Both honour precedence and the reachability mask, like the MaxEnt model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from sequencing.choices import Evidence, nll_grad
from sequencing.features import BASE_FEATURES, FeatureSpec, PartFeatures, compile_part
from sequencing.model import Model
from sequencing.rewards import LinearWeights
from sequencing.rollout import advance, start, step_rewards
from sequencing.scoring import step_scores_along
from sequencing.selection import part_steps
from sequencing.tasks import Demos, TaskSet, check_orders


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


def train_conditional_logit(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    features: tuple[str, ...] = BASE_FEATURES,
    l2: float = 1e-3,
) -> Model:
    """Behaviour cloning: P(a | S, l) = softmax over allowed a of w·φ(S, l, a), fitted per step.

    The same features as MaxEnt, but no look-ahead: each step is a separate choice. The
    objective, the mean negative log-likelihood per demo position plus l2·‖w‖², is convex:
    L-BFGS on the demo steps (numpy, `choices`; within a training run's `cached_steps` each
    part's steps are computed once for every fold). No torch: it was torch's L-BFGS, whose
    first use imports torch._dynamo (1.8 s CPU idle) in every cross-validation.
    """
    from scipy.optimize import minimize

    spec = FeatureSpec(features)
    data, positions = [], 0
    for ts in tasksets:
        stacked = check_orders(ts, demos.get(ts.part_id, []))
        if len(stacked):
            data.append(part_steps(ts, stacked, spec))
            positions += stacked.size
    if not data:
        raise ValueError("no demos for the given parts")
    evidence = Evidence(data)
    per_position = evidence.count() / positions  # steps with one option: log-probability 0

    def objective(w: np.ndarray) -> tuple[float, np.ndarray]:
        loss, grad = nll_grad(evidence, w)
        return loss * per_position + l2 * float(w @ w), grad * per_position + 2 * l2 * w

    with threadpool_limits(limits=1, user_api="blas"):  # small products (`selection.fit_l1`)
        result = minimize(
            objective, np.zeros(len(spec.layout)), jac=True, method="L-BFGS-B",
            options={"maxiter": 200, "gtol": 1e-10, "ftol": 1e-13},
        )  # fmt: skip
    reward = LinearWeights(len(spec.pair_names), len(spec.set_names))
    reward.set_weights(result.x)
    model = Model(spec=spec, reward=reward)
    model.training = {
        "objective": "conditional_logit",
        "l2": l2,
        "loss": float(result.fun),
        "steps": positions,
    }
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
