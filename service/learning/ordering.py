"""Where a task order comes from: ``nearest``, ``learned`` or ``given:ID,ID,…``.

``nearest`` is the baseline a user compares a learned order against, so it is a fair one:
one tool at a time (each tool change costs a trip home and a dwell), the nearest allowed
task next within it, the first task the one nearest the part's lowest corner. It needs
no learner: planning with it never imports torch.

``learned`` is the model's order (`service.learning.training.order_part`). ``given:``
lists task ids; a prefix of the part's tasks is completed with the model's order of the
rest where a model is given, else with ``nearest`` from the last given task.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from robots.cell import Part

if TYPE_CHECKING:
    from sequencing import Model

LEARNED_BEAM = 32


class OrderError(ValueError):
    """An order that is not a usable permutation of the part's tasks."""


def resolve_order(
    spec: str,
    part: Part,
    model: Model | None = None,
    decoding: str | None = None,
    allow_missing: bool = False,
) -> list[str]:
    """The order ``spec`` names, checked: every task exactly once, precedence kept."""
    if spec == "nearest":
        return nearest_order(part)
    if spec == "learned":
        if model is None:
            raise OrderError("--order learned needs --model MODEL")
        return _learned(part, model, decoding, allow_missing)
    if spec.startswith("given:"):
        given = [t.strip() for t in spec.removeprefix("given:").split(",") if t.strip()]
        check_prefix(given, part)
        if len(given) < len(part.tasks):
            given += _completion(part, given, model, decoding, allow_missing)
        check_order(given, part)
        return given
    raise OrderError(f"--order: expected 'nearest', 'learned' or 'given:ID,ID,...', got {spec!r}")


def nearest_order(part: Part, done: list[str] | None = None) -> list[str]:
    """The part's tasks after ``done`` (ids already ordered), one tool at a time: the
    nearest allowed task with the tool in hand next, another tool only when none is left
    that precedence allows, then the nearest allowed task of any tool."""
    tasks = part.tasks
    position = np.array([t.position for t in tasks], dtype=float)
    index = {t.id: k for k, t in enumerate(tasks)}
    finished = {index[t] for t in done or []}
    order: list[int] = []
    last = index[done[-1]] if done else None
    while len(finished) < len(tasks):
        allowed = [
            k
            for k, t in enumerate(tasks)
            if k not in finished and all(index[b] in finished for b in t.after)
        ]
        if not allowed:  # a precedence cycle: the part's own check reports it
            raise OrderError(f"part {part.id}: no task may come next (a cycle in 'after')")
        if last is not None:
            same = [k for k in allowed if tasks[k].tool == tasks[last].tool]
            pool, origin = same or allowed, position[last]
        else:
            pool, origin = allowed, position.min(axis=0)
        nearest = min(pool, key=lambda k: (np.linalg.norm(position[k] - origin), k))
        order.append(nearest)
        finished.add(nearest)
        last = nearest
    return [tasks[k].id for k in order]


def _learned(
    part: Part,
    model: Model,
    decoding: str | None,
    allow_missing: bool,
    done: tuple[str, ...] | list[str] = (),
) -> list[str]:
    """The model's order of the part's tasks after ``done``."""
    from service.learning.training import order_part

    if done:
        part = _rest_of(part, list(done))
    found = order_part(model, part, LEARNED_BEAM, 1, decoding=decoding, allow_missing=allow_missing)
    return list(found.orders[0].ids)


def _completion(
    part: Part, given: list[str], model: Model | None, decoding: str | None, allow_missing: bool
) -> list[str]:
    """The tasks ``given`` leaves out, in the model's order, else nearest's."""
    if model is None:
        return nearest_order(part, given)
    return _learned(part, model, decoding, allow_missing, given)


def _rest_of(part: Part, done: list[str]) -> Part:
    """The part without the tasks in ``done``; precedence on them is met already."""
    gone = set(done)
    rest = [
        t.model_copy(
            update={
                "after": [b for b in t.after if b not in gone],
                "neighbors": [n for n in t.neighbors if n.id not in gone],
            }
        )
        for t in part.tasks
        if t.id not in gone
    ]
    return part.model_copy(update={"tasks": rest})


def check_prefix(given: list[str], part: Part) -> None:
    """The given ids are the part's, each once, and precedence holds among them."""
    ids = {t.id for t in part.tasks}
    unknown = [t for t in given if t not in ids]
    repeated = sorted({t for t in given if given.count(t) > 1})
    problems = []
    if unknown:
        problems.append(f"unknown task ids {unknown}")
    if repeated:
        problems.append(f"repeated {repeated}")
    seen = set(given)
    for k, task_id in enumerate(given):
        task = next((t for t in part.tasks if t.id == task_id), None)
        if task is None:
            continue
        missing = [b for b in task.after if b not in given[:k]]
        if missing:
            how = "which it must follow" if set(missing) <= seen else "which must come first"
            problems.append(f"{task_id} comes before {', '.join(missing)}, {how}")
    if problems:
        raise OrderError(f"order for part {part.id}: " + "; ".join(problems))


def check_order(order: list[str], part: Part) -> None:
    """The order is every task of the part once, precedence kept."""
    check_prefix(order, part)
    missing = [t.id for t in part.tasks if t.id not in order]
    if missing:
        raise OrderError(f"order for part {part.id}: missing {missing}")
