"""How the demonstrator chose: planning the whole order, or taking the best next task.

The same features admit two readings of a demo. MaxEnt IRL reads it as a plan, near-optimal
for the summed reward, and the sequencer searches for the best whole order. Many people and
their rules choose step by step instead (the nearest hole next, the highest region on the
frontier, interior before edges), and such a greedy order is not the best whole order of any
simple return: the sequencer finds a shorter tour than the nearest-neighbour chain the
demonstrator drew. The step reading is the feature choice's own step model (its weights at
the chosen strength, `selection`), followed greedily: at each step the allowed task with the
highest w·φ(S, l, a), a conditional logit's most likely next task.

Training decodes each demonstrated part both ways and keeps the reading whose orders agree
with the demos at more positions (`training.choose_decoding`); the model carries that choice,
which `policy` reads and the sequencer follows.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from sequencing.features import PartFeatures
from sequencing.model import Model
from sequencing.rewards import DTYPE, LinearReward
from sequencing.rollout import advance, start, step_rewards

PLAN, STEPS = "plan", "steps"


def policy(model: Model) -> str:
    """The model's decoding: "steps" where training chose it, else "plan"."""
    chosen = (model.training or {}).get("decoding") or {}
    return STEPS if chosen.get("policy") == STEPS and chosen.get("step_weights") else PLAN


def step_reward(model: Model, weights: Mapping[str, float]) -> LinearReward:
    """A linear reward over the model's features with the step model's weights."""
    reward = LinearReward(len(model.spec.pair_names), len(model.spec.set_names))
    reward.set_weights(torch.tensor([weights[n] for n in model.spec.layout], dtype=DTYPE))
    return reward


def step_order(model: Model, part: PartFeatures, weights: Mapping[str, float]) -> np.ndarray:
    """The greedy order of the step model on a part the model compiled: the best allowed
    next task at every step (ties to the lowest index, so the caller's task order breaks
    them)."""
    reward = step_reward(model, weights)
    roll = start(part, 1)
    for _ in range(part.n_active):
        task = np.argmax(step_rewards(part, reward, roll), axis=1)
        roll = advance(part, roll, np.zeros(1, dtype=np.int64), task, np.zeros(1))
    return roll.orders[0]
