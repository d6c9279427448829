"""ProposeOrders, AskPreference and SubmitPreference: the expert in the loop behind the API.

Run in the worker processes like the other jobs (proposals sample the reward's policy, a
refit is MaxEnt training). The work is `service.learning.feedback`'s; here requests become its
arguments and its errors become statuses naming request fields. An answer is checked in
full (the part, the model to refit) before it is stored, so a refused call stores nothing.
"""

from __future__ import annotations

import math
import re
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from robots.issues import FileError
from service.grpc import convert
from service.grpc import inputs as inp
from service.grpc.gen import planner_pb2 as pb
from service.grpc.storejobs import _model

if TYPE_CHECKING:
    from sequencing.model import Model

DEFAULT_COUNT, MAX_COUNT = 4, 20  # proposals per request, as `cellseq propose -k`
STRATEGIES = {
    pb.QUESTION_STRATEGY_UNSPECIFIED: "active",
    pb.QUESTION_STRATEGY_ACTIVE: "active",
    pb.QUESTION_STRATEGY_RANDOM: "random",
}
SOURCE = "grpc:SubmitPreference"  # the stored preference's source
# A preference or correction record's fields (service.store.preffile, correctfile) as
# SubmitPreferenceRequest names them.
_ORDER = re.compile(r"\borders\[(\d+)\](?:\[(\d+)\])?")
_CORRECTED = re.compile(r"\b(sequence|corrects\.order)\b(?:\[(\d+)\])?")
_RECORD_FIELDS = {
    "part": "part_id",
    "recorded_at": "record_time",
    "preferred": "ranking",
    "corrects": "correction.proposed",
    "corrects.model": "correction.proposed_by",
}


def propose_orders(data: bytes, budget: float | None, emit) -> bytes:
    from service.learning.feedback import proposals_for

    req = pb.ProposeOrdersRequest.FromString(data)
    count = req.count or DEFAULT_COUNT
    distance = req.min_distance if req.HasField("min_distance") else 0.1
    problems = []
    if count > MAX_COUNT:
        problems.append(("count", f"at most {MAX_COUNT}"))
    if not (math.isfinite(distance) and 0.0 <= distance <= 1.0):
        problems.append(("min_distance", "must lie in [0, 1]"))
    _refuse(problems)
    part, model = _part_and_model(req.part, req.model)
    began = time.perf_counter()
    orders = proposals_for(model, part, count, distance, req.seed)
    return pb.ProposeOrdersResponse(
        part_id=part.id,
        orders=[_proposed(o) for o in orders],
        timings=convert.timings(proposing=time.perf_counter() - began),
    ).SerializeToString()


def ask_preference(data: bytes, budget: float | None, emit) -> bytes:
    req = pb.AskPreferenceRequest.FromString(data)
    strategy = STRATEGIES[inp.enum_value(req.strategy, pb.QuestionStrategy, "strategy")]
    orders = _asked_orders(req.orders, "orders")
    part, model = _part_and_model(req.part, req.model)
    began = time.perf_counter()
    question = _question(model, part, strategy, req.seed, "model", orders)
    return pb.AskPreferenceResponse(
        question=question, timings=convert.timings(asking=time.perf_counter() - began)
    ).SerializeToString()


def submit_preference(data: bytes, budget: float | None, emit) -> bytes:
    from sequencing import TrainingError
    from service.learning.feedback import answered_orders, refit
    from service.store import modelstore
    from service.store.db import StoreError
    from service.store.parts import get_part

    req = pb.SubmitPreferenceRequest.FromString(data)
    strategy = STRATEGIES[inp.enum_value(req.strategy, pb.QuestionStrategy, "strategy")]
    next_orders = _asked_orders(req.next_orders, "next_orders")
    if not req.part_id.strip():
        raise inp.invalid("part_id", "required: the id of a stored part")
    if req.HasField("correction") and (req.orders or req.ranking):
        raise inp.invalid("correction", "give orders and ranking, or a correction, not both")
    judged = _record_time(req)
    with inp.job_store() as store:
        try:
            part = get_part(store, req.part_id)
        except StoreError as e:
            raise inp.RequestError("not_found", f"part_id: {e}") from e
        model, name = _refitted_model(store, req.model_ref) if req.model_ref else (None, None)
        began = time.perf_counter()
        new, digest = _store_answer(store, req, judged)
        stored = time.perf_counter()
        out = pb.SubmitPreferenceResponse(content_hash=digest, duplicate=not new)
        out.timings.extend(convert.timings(storing=stored - began))
        if model is None:
            return out.SerializeToString()
        try:
            updated_model, version = refit(model, store, name, digest)
        except (TrainingError, ValueError) as e:
            raise inp.RequestError(
                "failed_precondition", f"model_ref: the answer is stored ({digest}); refit: {e}"
            ) from e
        info = next(m for m in modelstore.list_models(store) if m.ref == f"{name}@{version}")
        updated = time.perf_counter()
        out.model.CopyFrom(_model(info))
        asked = answered_orders(store, part.id)
        out.next_question.CopyFrom(
            _question(updated_model, part, strategy, req.seed, "model_ref", next_orders, asked)
        )
        out.timings.extend(
            convert.timings(updating=updated - stored, asking=time.perf_counter() - updated)
        )
    return out.SerializeToString()


def _store_answer(store, req: pb.SubmitPreferenceRequest, judged: datetime | None):
    """Store the request's answer, or its correction: (whether new, content hash); a bad
    one is INVALID_ARGUMENT naming the request's fields, and nothing is stored."""
    from service.learning.feedback import answer, correct

    comment = req.comment or None
    try:
        if req.HasField("correction"):
            c = req.correction
            return correct(
                store, req.part_id, list(c.order.task_ids), list(c.proposed.task_ids),
                c.proposed_by or None, req.reviewer, comment, SOURCE, judged,
            )  # fmt: skip
        orders = [list(o.task_ids) for o in req.orders]
        ranking = list(req.ranking)
        return answer(store, req.part_id, orders, ranking, req.reviewer, comment, SOURCE, judged)
    except FileError as e:
        raise _answer_violations(e) from e


def _record_time(req: pb.SubmitPreferenceRequest) -> datetime | None:
    """When the answer was given, if the client says (else the server's clock)."""
    if not req.HasField("record_time"):
        return None
    try:
        return req.record_time.ToDatetime(tzinfo=UTC)
    except (ValueError, OverflowError) as e:
        raise inp.invalid("record_time", f"not a valid time: {e}") from e


def _refitted_model(store, ref: str) -> tuple[Model, str]:
    """The stored model an answer refits, and its name; a reward an answer cannot refit
    (nonlinear) is refused before the answer is stored."""
    from sequencing import ModelFileError
    from sequencing.rewards import LinearReward
    from service.store import modelstore
    from service.store.db import StoreError

    try:
        name, _ = modelstore.parse_ref(ref)
    except StoreError as e:
        raise inp.invalid("model_ref", str(e)) from e
    try:
        model = modelstore.load_model(store, ref)
    except StoreError as e:
        raise inp.RequestError("not_found", f"model_ref: {e}") from e
    except ModelFileError as e:  # its message names the store's URL: not for clients
        raise inp.RequestError(
            "failed_precondition", "model_ref: the stored model cannot be read"
        ) from e
    if not isinstance(model.reward, LinearReward):
        raise inp.RequestError(
            "failed_precondition",
            f"model_ref: {ref} has a nonlinear reward, which an answer does "
            "not refit (retrain it with Train); give no model_ref to store the answer",
        )
    return model, name


def _asked_orders(value: int, field: str) -> int:
    """How many orders a question shows (0: a pair), checked before anything is stored."""
    from sequencing.questions import MAX_RANKED

    if value == 1 or value > MAX_RANKED:
        raise inp.invalid(field, f"0 or 2 (a pair) or 3 to {MAX_RANKED} (a ranking), got {value}")
    return value or 2


def _part_and_model(part_source: pb.PartSource, model_source: pb.ModelSource):
    part = inp.part_from(part_source)
    if part is None:
        raise inp.invalid("part", "required: a part path, yaml or stored id")
    model = inp.model_from(model_source)
    if model is None:
        raise inp.invalid("model", "required: a model path or stored ref")
    return part, model


def _question(
    model, part, strategy: str, seed: int, field: str, orders: int = 2, answered=()
) -> pb.Question:
    from sequencing.posterior import PosteriorError
    from sequencing.questions import QuestionError
    from service.learning.feedback import question_json

    try:
        view = question_json(model, part, orders, strategy, seed, answered)
    except PosteriorError as e:
        raise inp.RequestError("failed_precondition", f"{field}: {e}") from e
    except QuestionError as e:
        raise inp.RequestError("failed_precondition", f"part: {e}") from e
    return pb.Question(
        part_id=view["part"],
        orders=[_proposed(o) for o in view["orders"]],
        information=view["information"],
        p_first=view.get("p_first", 0.0),
        strategy=pb.QUESTION_STRATEGY_RANDOM
        if strategy == "random"
        else pb.QUESTION_STRATEGY_ACTIVE,
    )


def _proposed(order: dict) -> pb.ProposedOrder:
    """`service.learning.feedback.proposal_json` as a message."""
    shares = order["contributions"] or {}
    return pb.ProposedOrder(
        task_ids=order["order"],
        reward=order["reward"],
        contributions=[pb.FeatureContribution(feature=f, value=v) for f, v in shares.items()],
    )


def _request_field(name: str) -> str:
    """A preference record's field path as the request names it: ``orders[1][3]`` is
    ``orders[1].task_ids[3]``, ``part`` is ``part_id``."""

    def task_ids(found: re.Match) -> str:
        at = f"[{found.group(2)}]" if found.group(2) is not None else ""
        return f"orders[{found.group(1)}].task_ids{at}"

    def corrected(found: re.Match) -> str:
        at = f"[{found.group(2)}]" if found.group(2) is not None else ""
        which = "order" if found.group(1) == "sequence" else "proposed"
        return f"correction.{which}.task_ids{at}"

    if name in _RECORD_FIELDS:
        return _RECORD_FIELDS[name]
    return _CORRECTED.sub(corrected, _ORDER.sub(task_ids, name))


def _answer_violations(error: FileError) -> inp.RequestError:
    violations = [(_request_field(i.field), _request_field(i.message)) for i in error.issues]
    message = "; ".join(f"{f}: {d}" for f, d in violations)
    return inp.RequestError("invalid_argument", message, violations)


def _refuse(problems: list[tuple[str, str]]) -> None:
    if problems:
        message = "; ".join(f"{f}: {d}" for f, d in problems)
        raise inp.RequestError("invalid_argument", message, problems)
