"""How the demonstrator chose: planning the whole order, or taking the best next task.

The same features admit two readings of a demo. MaxEnt IRL reads it as a plan, near-optimal
for the summed reward, and the sequencer searches for the best whole order. Many people and
their rules choose step by step instead (the nearest hole next, the highest region on the
frontier, interior before edges), and such a greedy order is not the best whole order of any
simple return: the sequencer finds a shorter tour than the nearest-neighbour chain the
demonstrator drew. The step reading is the feature choice's own step model (its weights at
the chosen strength, `selection`), followed greedily: at each step the allowed task with the
highest w·φ(S, l, a), a conditional logit's most likely next task.

`train` decodes each demonstrated part both ways and keeps the one whose orders agree with
the demos at more positions: the step model refitted without that part (leave one part out;
a convex fit at the chosen strength, cheap), the plan with the model as trained (a MaxEnt
refit per part would cost a training run each). The plan has seen every demo, the steps
have not, so the steps must win against that head start. "plan" on a tie, with fewer than
two demonstrated parts, and for a model without a step model (named features). The held-out
effect is measured in docs/benchmarks.md ("Rule demonstrators").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from sequencing.features import PartFeatures
from sequencing.metrics import position_accuracy
from sequencing.model import Model
from sequencing.preferences import step_weights
from sequencing.rewards import DTYPE, LinearReward
from sequencing.rollout import advance, start, step_rewards
from sequencing.tasks import TaskSet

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


def choose(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Mapping[str, np.ndarray],
    weights: Mapping[str, float] | None,
    strength: float = 0.0,
) -> dict[str, object]:
    """The decoding that reproduces the demos better (module doc), with the figures.

    ``demos``: the demos stacked per part; ``weights``: the step model's, at L1 ``strength``."""
    from sequencing.sequencer import sequence_part  # the sequencer decodes with the model

    shown = [ts for ts in tasksets if ts.part_id in demos and len(demos[ts.part_id])]
    if not weights or len(shown) < 2:
        return {"policy": PLAN, "step_weights": dict(weights or {}) or None, "demo_accuracy": None}
    plan, steps = [], []
    for ts in shown:
        others = [o for o in shown if o is not ts]
        rest = {o.part_id: demos[o.part_id] for o in others}
        fold = step_weights(others, rest, (), model.spec, strength, 0.0, start=weights)
        planned = sequence_part(model, ts, decoding=PLAN).orders[0].order
        greedy = step_order(model, model.compile(ts), fold)
        plan += [position_accuracy(planned, d) for d in demos[ts.part_id]]
        steps += [position_accuracy(greedy, d) for d in demos[ts.part_id]]
    accuracy = {PLAN: float(np.mean(plan)), STEPS: float(np.mean(steps))}
    chosen = STEPS if accuracy[STEPS] > accuracy[PLAN] else PLAN
    return {"policy": chosen, "step_weights": dict(weights), "demo_accuracy": accuracy}
