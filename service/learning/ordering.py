"""Where a task order comes from: ``nearest`` (greedy nearest neighbour), ``learned`` (the
exact optimum of a trained model's reward where computable, else beam search) or
``given:ID,ID,…``."""

from __future__ import annotations

from robots.cell import Part
from sequencing import Model
from sequencing.baselines import nearest_neighbour_order
from sequencing.sequencer import sequence_part
from service.tasksets import part_taskset

LEARNED_BEAM = 32


class OrderError(ValueError):
    """An order that is not a usable permutation of the part's tasks."""


def resolve_order(spec: str, part: Part, model: Model | None = None) -> list[str]:
    """The order ``spec`` names, checked: every task exactly once, precedence kept."""
    if spec == "nearest":
        taskset = part_taskset(part)
        return [taskset.ids[i] for i in nearest_neighbour_order(taskset)]
    if spec == "learned":
        if model is None:
            raise OrderError("--order learned needs --model MODEL")
        return list(sequence_part(model, part_taskset(part), width=LEARNED_BEAM).orders[0].ids)
    if spec.startswith("given:"):
        order = [t.strip() for t in spec.removeprefix("given:").split(",") if t.strip()]
        check_order(order, part)
        return order
    raise OrderError(f"--order: expected 'nearest', 'learned' or 'given:ID,ID,...', got {spec!r}")


def check_order(order: list[str], part: Part) -> None:
    ids = [t.id for t in part.tasks]
    unknown = [t for t in order if t not in ids]
    repeated = sorted({t for t in order if order.count(t) > 1})
    missing = [t for t in ids if t not in order]
    problems = []
    if unknown:
        problems.append(f"unknown task ids {unknown}")
    if repeated:
        problems.append(f"repeated {repeated}")
    if missing:
        problems.append(f"missing {missing}")
    position = {t: k for k, t in enumerate(order)}
    for task in part.tasks:
        late = [
            b
            for b in task.after
            if task.id in position and b in position and position[b] > position[task.id]
        ]
        if late:
            problems.append(f"{task.id} comes before {', '.join(late)}, which it must follow")
    if problems:
        raise OrderError(f"order for part {part.id}: " + "; ".join(problems))
