"""One engineer's review of one part: the model as it stands, the question put, the answers.

The server process keeps the model: each answer is stored at once
(`service.learning.feedback.answer`, validated as a preference file's line is; a correction,
the engineer's own order in place of a proposed one, by `correct`, as a demo), then the model is
refitted on every stored demo and preference (`updated_model`) and the next question is asked under
the refit. A model that came from the store has each refit stored as the next version of its name,
so the engineer's answers survive the server; a model file's refits live in the server alone (the
answers are in the store, and `cellseq train` learns from them).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from robots.cell import Part
from sequencing.model import Model
from sequencing.questions import MAX_RANKED as MAX_ASKED
from service.learning.feedback import (
    answer,
    answered_orders,
    correct,
    proposals_for,
    question_json,
    refit,
)
from service.store import Store
from service.web.review.drawing import PartPlan

SOURCE = "review page"  # the stored preferences' source
MAX_RANKED = 8  # orders on the page at once (a preference compares at most 8)


@dataclass
class ReviewSession:
    store: Store
    part: Part
    plan: PartPlan
    model: Model
    model_label: str  # NAME@VERSION of a stored model, else the file it was read from
    model_name: str | None  # a stored model's name: refits are stored as its next versions
    reviewer: str = ""
    strategy: str = "active"
    updates: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _shown: dict[int, dict[str, Any]] = field(default_factory=dict)  # by count of orders

    def shown(self, count: int = 2) -> dict[str, Any]:
        """What the page shows: the question (two orders), or `count` proposals to rank
        (up to MAX_ASKED the ones whose ranking should teach most, beyond that the best),
        each order with its drawing; computed once per model."""
        if not 2 <= count <= MAX_RANKED:
            raise ValueError(f"orders: 2 to {MAX_RANKED}, got {count}")
        with self._lock:
            if count not in self._shown:
                self._shown[count] = self._ask(count)
            return self._shown[count]

    def _ask(self, count: int) -> dict[str, Any]:
        if count <= MAX_ASKED:
            asked = answered_orders(self.store, self.part.id)
            extra = question_json(self.model, self.part, count, self.strategy, answered=asked)
            orders = extra.pop("orders")
            if count > 2:  # the page tells a ranking by its strategy
                extra.update(asked=extra["strategy"], strategy="ranking")
        else:
            orders, extra = proposals_for(self.model, self.part, count), {"strategy": "ranking"}
        for k, o in enumerate(orders):
            o["svg"] = self.plan.svg(o["order"], f"order {chr(65 + k)} of part {self.part.id}")
        agreed = _common_start([o["order"] for o in orders])
        return {
            "part": self.part.id,
            "model": self.model_label,
            "orders": orders,
            "common_start": agreed,
            **extra,
        }

    def submit(
        self, orders: list[list[str]], ranking: list[int], reviewer: str, comment: str | None
    ) -> tuple[bool, str]:
        """Store the answer; FileError (fields named) when it is not a valid preference."""
        return answer(self.store, self.part.id, orders, ranking, reviewer, comment, SOURCE)

    def submit_correction(
        self, order: list[str], proposed: list[str], reviewer: str, comment: str | None
    ) -> tuple[bool, str]:
        """Store the engineer's `order` in place of the `proposed` one (by this session's
        model) as a demo of the part; FileError (fields named) when it is not a valid one."""
        return correct(
            self.store, self.part.id, order, proposed, self.model_label, reviewer, comment, SOURCE
        )

    def update(self) -> dict[str, Any]:
        """Refit on everything stored, store the refit where the model came from the store,
        and forget the questions asked under the old model."""
        began = time.perf_counter()
        with self._lock:
            self.model, version = refit(self.model, self.store, self.model_name)
            if version is not None:
                self.model_label = f"{self.model_name}@{version}"
            self.updates += 1
            self._shown.clear()
        return {
            "model": self.model_label,
            "stored": self.model_name is not None,
            "seconds": round(time.perf_counter() - began, 3),
        }

    def answered(self) -> int:
        """Answers and corrections stored for this part (by anyone, from anywhere)."""
        return len(answered_orders(self.store, self.part.id))


def _common_start(orders: list[list[str]]) -> int:
    """How many first tasks all the orders share: where the engineer's eye should start."""
    n = 0
    while all(len(o) > n and o[n] == orders[0][n] for o in orders):
        n += 1
    return n
