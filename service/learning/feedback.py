"""The expert in the loop: orders to review, the next question, an answer, the model updated.

The pipeline stage behind `cellseq propose`, `cellseq ask`, `cellseq review`, `cellseq correct`
and the gRPC ProposeOrders / AskPreference / SubmitPreference calls. Parts and preferences are
the store's; an answer is stored through `store.preferences.add_preference`, whose validation is
the same as a preference file's, a correction (the engineer's own order in place of a proposed
one) through `store.corrections.add_correction`, as a demo of the part; the model is then
refitted (`sequencing.refit.update`) on the store's demos and preferences with its features kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from robots.cell import Part
from sequencing.model import Model
from sequencing.proposals import Proposal, propose
from sequencing.questions import Question, ask, ask_ranking
from sequencing.trainconfig import TrainConfig
from service.store import Store, load_training_data
from service.store.preferences import add_preference, load_preferences
from service.tasksets import part_taskset

TOP_CONTRIBUTIONS = 5  # features listed per proposal, by the size of their share


def proposal_json(part: Part, proposal: Proposal) -> dict[str, Any]:
    """A proposal as the CLI, the page and the API show it: task ids, return, the features
    that drive it most (w_f · Φ_f, largest first; None for a nonlinear reward)."""
    ids = [part.tasks[i].id for i in proposal.order]
    drivers = None
    if proposal.contributions is not None:
        ranked = sorted(proposal.contributions.items(), key=lambda kv: -abs(kv[1]))
        drivers = {name: round(value, 6) for name, value in ranked[:TOP_CONTRIBUTIONS]}
    return {"order": ids, "reward": round(proposal.reward, 6), "contributions": drivers}


def proposals_for(
    model: Model, part: Part, k: int = 4, min_distance: float = 0.1, seed: int = 0
) -> list[dict[str, Any]]:
    """The k best meaningfully different orders of the part (`sequencing.proposals`)."""
    found = propose(model, part_taskset(part), k=k, min_distance=min_distance, seed=seed)
    return [proposal_json(part, p) for p in found]


# The orders (task ids) of each earlier answer about a part
Answered = Sequence[Sequence[Sequence[str]]]


def answered_orders(store: Store, part_id: str) -> Answered:
    """The orders each stored answer about the part compared, a correction's with the order
    it corrected: questions not to ask again (`sequencing.questions`)."""
    from service.store.corrections import load_corrections

    answers: list[list[list[str]]] = [p.orders for p in load_preferences(store, [part_id])]
    return answers + [[c.sequence, c.proposed] for c in load_corrections(store, [part_id])]


def _indices(part: Part, answered: Answered) -> list[list[list[int]]]:
    ts = part_taskset(part)
    return [[ts.index_of(list(o)).tolist() for o in orders] for orders in answered]


def ranking_for(
    model: Model,
    part: Part,
    k: int = 4,
    strategy: str = "active",
    seed: int = 0,
    answered: Answered = (),
) -> dict[str, Any]:
    """The k of the part's proposals to rank (`sequencing.questions.ask_ranking`), as the
    CLI, the page and the API show them; sets an earlier answer ranked are not asked again."""
    q = ask_ranking(
        model, part_taskset(part), k, strategy, seed=seed, answered=_indices(part, answered)
    )
    return {
        "part": q.part_id,
        "orders": [proposal_json(part, p) for p in q.proposals],
        "information": round(q.information, 6),
        "strategy": q.strategy,
    }


@dataclass(frozen=True)
class QuestionView:
    """A question about a part: two proposals, how much the answer should teach."""

    part_id: str
    first: dict[str, Any]
    second: dict[str, Any]
    information: float
    p_first: float
    strategy: str

    @classmethod
    def of(cls, part: Part, q: Question) -> QuestionView:
        first, second = proposal_json(part, q.first), proposal_json(part, q.second)
        return cls(q.part_id, first, second, q.information, q.p_first, q.strategy)

    def to_json(self) -> dict[str, Any]:
        return {
            "part": self.part_id,
            "orders": [self.first, self.second],
            "information": round(self.information, 6),
            "p_first": round(self.p_first, 6),
            "strategy": self.strategy,
        }


def question_for(
    model: Model,
    part: Part,
    strategy: str = "active",
    seed: int = 0,
    answered: Answered = (),
) -> QuestionView:
    """The pair of the part's proposals to put to the expert (`sequencing.questions`), not
    one an earlier answer compared."""
    ts = part_taskset(part)
    q = ask(model, ts, strategy=strategy, seed=seed, answered=_indices(part, answered))
    return QuestionView.of(part, q)


def question_json(
    model: Model,
    part: Part,
    orders: int = 2,
    strategy: str = "active",
    seed: int = 0,
    answered: Answered = (),
) -> dict[str, Any]:
    """The question as the CLI, the page and the API show it: a pair to pick from
    (`question_for`), or 3 to 5 orders to rank (`ranking_for`); `answered`: the orders of
    the part's earlier answers (`answered_orders`), not asked again."""
    if orders == 2:
        return question_for(model, part, strategy, seed, answered).to_json()
    return ranking_for(model, part, orders, strategy, seed, answered)


def answer(
    store: Store,
    part_id: str,
    orders: list[list[str]],
    ranking: list[int],
    reviewer: str,
    comment: str | None,
    source: str,
    recorded_at: datetime | None = None,
) -> tuple[bool, str]:
    """Store an expert's answer, judged at `recorded_at` (default now); (whether it was new,
    its content hash: the same answer at the same time is stored once, so a retry adds
    nothing). A bad answer (unknown part or task, not a permutation, an order against
    itself) raises FileError with the field named, and nothing is stored."""
    record: dict[str, Any] = {
        "part": part_id,
        "orders": orders,
        "ranking": ranking,
        "reviewer": reviewer,
        "recorded_at": (recorded_at or datetime.now(UTC)).isoformat(),
    }
    if comment:
        record["comment"] = comment
    return add_preference(store, record, source)


def correct(
    store: Store,
    part_id: str,
    sequence: list[str],
    proposed: list[str],
    model_ref: str | None,
    reviewer: str,
    comment: str | None,
    source: str,
    recorded_at: datetime | None = None,
) -> tuple[bool, str]:
    """Store an engineer's correction of a proposed order (by `model_ref`), judged at
    `recorded_at` (default now), as a demo of the part; (whether it was new, its content
    hash: a retry with the same time adds nothing). A bad correction (unknown part or task,
    not every task once, precedence broken, the proposed order unchanged) raises FileError
    with the field named, and nothing is stored."""
    from service.store.corrections import add_correction

    corrects: dict[str, Any] = {"order": proposed}
    if model_ref:
        corrects["model"] = model_ref
    record: dict[str, Any] = {
        "part": part_id,
        "sequence": sequence,
        "reviewer": reviewer,
        "recorded_at": (recorded_at or datetime.now(UTC)).isoformat(),
        "corrects": corrects,
    }
    if comment:
        record["comment"] = comment
    return add_correction(store, record, source)


def updated_model(model: Model, store: Store, config: TrainConfig | None = None) -> Model:
    """The model refitted on every stored demo and preference, its features kept."""
    from sequencing.refit import update  # the fit imports torch; proposing and asking do not

    data = load_training_data(store)
    known = {ts.part_id for ts in data.tasksets}
    if not known:
        return model
    return update(model, data.tasksets, data.demos, data.preferences, config or TrainConfig())


def refit(
    model: Model, store: Store, name: str | None, answer: str | None = None
) -> tuple[Model, int | None]:
    """After an answer: the model refitted on everything stored and, for a stored model's
    ``name``, saved as that name's next version (returned; None for a model from a file).
    With ``answer`` (the stored answer's content hash), a refit of ``name`` already stored
    for it is returned as it is: a retried call refits and stores once."""
    from service.store.modelstore import load_model, refit_version, save_model

    if name is not None and answer is not None:
        done = refit_version(store, name, answer)
        if done is not None:
            return load_model(store, f"{name}@{done}"), done
    updated = updated_model(model, store)
    if name is None:
        return updated, None
    summary = load_training_data(store).summary
    return updated, save_model(store, updated, name, summary, refit_for=answer)
