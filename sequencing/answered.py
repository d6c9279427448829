"""The order an answered part is shown: the best order its answers rank.

A refit's correction (a ranker's `correction`, a step model's `offsets`) is fitted at the
step where each answer's orders part, and the order it decodes can leave the chosen one
anywhere else. On the rule bench's tool-grouped cell an answer confirming a part's order
(itself the chosen order of an earlier answer, all tasks in place) put the part back at the
τ and tasks in place of the order that earlier answer had rejected (the escalation keeps the
least weight that honours the most answers at their steps, and a correction that honours the
two confirmations there need not decode the chosen order). An answer preferring B to A gave
an order that was neither, further from the expert's than both. Later answers undid earlier
ones, and ten answers gained nothing. An engineer who said "B over A" and is then shown a
third order, or A again, has been ignored.

So a part's answers bind the order it is shown: the best order they rank, an order some
answer chose and no answer ranked below another (the latest such; where every chosen order
was ranked below another, the latest answer's choice), until a later answer prefers another
(`sequencer` shows it first, whatever the family; a refit given answers worth nothing,
`preference_weight=0`, binds nothing). What the model learnt from the answers
(the correction, its posterior) is what questions offer against it (`questions`): each
answer can only keep the part's order or move it to an order the engineer chose over it.
Answers teach other parts through what is stored: a corrected order is a demo of its part.

The record, training.decoding.answered, is per part its fingerprint (task positions,
`correction.fingerprint`) and the order as task ids, so that it is found whatever order the
part's tasks are listed in, and left out where the part has changed since.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from sequencing.correction import fingerprint, record_of_part
from sequencing.preferences import Preference, by_part
from sequencing.tasks import TaskSet, TaskSetError, check_order

Fail = Callable[[str, str], Exception]


def best_answered(prefs: Sequence[Preference]) -> tuple[int, ...]:
    """Of one part's answers (oldest first), the latest chosen order no answer ranked below
    another; where there is none, the latest answer's choice (module doc)."""
    if not prefs:
        raise ValueError("best_answered: no answers")
    beaten: set[tuple[int, ...]] = set()
    chosen: list[tuple[int, ...]] = []
    for pref in prefs:
        for best, among in pref.factors():
            chosen.append(pref.orders[best])
            beaten.update(pref.orders[i] for i in among if i != best)
    unbeaten = [o for o in chosen if o not in beaten]
    return unbeaten[-1] if unbeaten else prefs[-1].orders[prefs[-1].ranking[0]]


def answered_record(
    tasksets: Sequence[TaskSet], prefs: Sequence[Preference]
) -> dict[str, dict[str, Any]]:
    """training.decoding.answered: each answered part's fingerprint, best answered order
    (`best_answered`) and its answers' choices (each chosen order and the orders it was
    chosen over, `Preference.factors`), orders as task ids."""
    by_id = {ts.part_id: ts for ts in tasksets}
    out = {}
    for part_id, of_part in by_part(prefs).items():
        ts = by_id[part_id]

        def ids(order: Sequence[int], ts: TaskSet = ts) -> list[str]:
            return [ts.ids[i] for i in order]

        choices = [
            {"chosen": ids(p.orders[best]), "over": [ids(p.orders[i]) for i in among if i != best]}
            for p in of_part
            for best, among in p.factors()
        ]
        out[part_id] = {
            "fingerprint": fingerprint(ts),
            "order": ids(best_answered(of_part)),
            "choices": choices,
        }
    return out


def answered_order(decoding: Mapping[str, Any] | None, taskset: TaskSet) -> np.ndarray | None:
    """The part's best answered order in its own task indices, or None: no answer is about
    it, or it has changed since (other tasks, an order its precedence now refuses)."""
    record = record_of_part(decoding, "answered", taskset)
    return None if record is None else _indices(taskset, record["order"])


def answered_choices(
    decoding: Mapping[str, Any] | None, taskset: TaskSet
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The part's answers as (chosen order, an order it was chosen over) pairs in its own
    task indices; none where no answer is about it or it has changed since."""
    record = record_of_part(decoding, "answered", taskset)
    out = []
    for choice in (record or {}).get("choices", []):
        chosen = _indices(taskset, choice["chosen"])
        for rejected in choice["over"]:
            other = _indices(taskset, rejected)
            if chosen is not None and other is not None:
                out.append((chosen, other))
    return out


def _indices(taskset: TaskSet, ids: Sequence[str]) -> np.ndarray | None:
    """The order of task ids in the part's indices, None where it is not one of its orders."""
    index = {t: i for i, t in enumerate(taskset.ids)}
    if not all(t in index for t in ids):
        return None
    try:
        return check_order(taskset, np.array([index[t] for t in ids], dtype=np.int64))
    except TaskSetError:
        return None


def check_answered(record: Any, fail: Fail) -> None:
    """training.decoding.answered as a model file gives it: per part id a fingerprint (a
    string) and an order (distinct task ids)."""
    field = "training.decoding.answered"
    if not isinstance(record, dict):
        raise fail(field, "expected each answered part's fingerprint and order by part id")
    for part_id, entry in record.items():
        at = f"{field}.{part_id}"
        if not isinstance(entry, dict) or not isinstance(entry.get("fingerprint"), str):
            raise fail(f"{at}.fingerprint", "expected the part's hash (a string)")
        if not _is_order(entry.get("order")):
            raise fail(f"{at}.order", "expected the order as distinct task ids")
        choices = entry.get("choices", [])
        if not isinstance(choices, list):
            raise fail(f"{at}.choices", "expected a list of chosen orders and the orders below")
        for k, choice in enumerate(choices):
            if (
                not isinstance(choice, dict)
                or not _is_order(choice.get("chosen"))
                or not isinstance(choice.get("over"), list)
                or not all(_is_order(o) for o in choice["over"])
            ):
                raise fail(f"{at}.choices[{k}]", "expected chosen and over: orders of task ids")


def _is_order(order: Any) -> bool:
    return (
        isinstance(order, list)
        and bool(order)
        and all(isinstance(t, str) for t in order)
        and len(set(order)) == len(order)
    )
