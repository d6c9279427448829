"""What `cellseq train` and `cellseq sequence` read from the store, and plans written back."""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
from sqlalchemy import select

from sequencing.preferences import Preference
from sequencing.tasks import TaskSet
from service.store.db import Store, StoreError
from service.store.modelstore import MODELS, parse_ref
from service.store.parts import stored_parts
from service.store.tables import DemoRow, PartRow, PlanRow, PreferenceRow
from service.tasksets import part_taskset


@dataclass(frozen=True)
class TrainingData:
    """Arguments for `sequencing.train`, and a summary to keep with the model."""

    tasksets: list[TaskSet]
    demos: dict[str, list[np.ndarray]]  # part id -> orders of task indices
    summary: dict[str, Any]
    preferences: list[Preference] = field(default_factory=list)


def load_training_data(store: Store, part_ids: list[str] | None = None) -> TrainingData:
    """Every stored demo and preference (of `part_ids`, or of all parts), as task indices.

    A correction (a demo with `corrects`, service.store.corrections) is a demo, and also
    the preference it implies: the corrected order over the proposed one, so that it counts
    as an answer does and not only as one demo among many. The summary names the parts,
    demo, demonstrator, correction and preference counts, and digests of their content
    hashes, so a stored model says exactly which data it was trained on.
    """
    with store.read() as conn:
        parts = stored_parts(conn, part_ids)
        missing = sorted(set(part_ids or ()) - set(parts))
        if missing:
            raise StoreError(f"parts not in the store: {', '.join(missing)}")
        query = (
            select(PartRow.part_id, DemoRow.sequence, DemoRow.demonstrator, DemoRow.content_hash)
            .add_columns(DemoRow.corrects)
            .join(PartRow, DemoRow.part == PartRow.id)
            .where(PartRow.part_id.in_(list(parts)))
            .order_by(DemoRow.id)
        )
        rows = conn.execute(query).all()
        judged = (
            select(PartRow.part_id, PreferenceRow.orders, PreferenceRow.ranking)
            .add_columns(PreferenceRow.content_hash)
            .join(PartRow, PreferenceRow.part == PartRow.id)
            .where(PartRow.part_id.in_(list(parts)))
            .order_by(PreferenceRow.id)
        )
        pref_rows = conn.execute(judged).all()
    tasksets = {pid: part_taskset(sp.part()) for pid, sp in sorted(parts.items())}
    demos: dict[str, list[np.ndarray]] = {}
    for r in rows:
        demos.setdefault(r.part_id, []).append(tasksets[r.part_id].index_of(json.loads(r.sequence)))
    prefs = [
        Preference(
            r.part_id,
            tuple(tuple(tasksets[r.part_id].index_of(o).tolist()) for o in json.loads(r.orders)),
            tuple(json.loads(r.ranking)),
        )
        for r in pref_rows
    ]
    corrected = [r for r in rows if r.corrects is not None]
    prefs += [
        Preference.pick(
            r.part_id,
            tasksets[r.part_id].index_of(json.loads(r.sequence)).tolist(),
            tasksets[r.part_id].index_of(json.loads(r.corrects)["order"]).tolist(),
        )
        for r in corrected
    ]
    digest = hashlib.sha256("".join(sorted(r.content_hash for r in rows)).encode()).hexdigest()
    summary = {
        "store": store.url,
        "demos": len(rows),
        "parts": {pid: len(v) for pid, v in sorted(demos.items())},
        "demonstrators": dict(sorted(Counter(r.demonstrator for r in rows).items())),
        "demos_digest": digest,
    }
    if corrected:
        summary["corrections"] = len(corrected)
    if pref_rows:
        hashes = "".join(sorted(r.content_hash for r in pref_rows))
        summary["preferences"] = len(pref_rows)
        summary["preferences_digest"] = hashlib.sha256(hashes.encode()).hexdigest()
    judged_parts = {p.part_id for p in prefs}
    used = [ts for pid, ts in tasksets.items() if pid in demos or pid in judged_parts]
    return TrainingData(used, demos, summary, prefs)


def save_plan(
    store: Store,
    part_id: str,
    sequence: list[str],
    model_ref: str | None = None,
    score: float | None = None,
    document: dict[str, Any] | None = None,
) -> int:
    """Record an order planned for a stored part (by a stored model, if given); its id."""
    with store.write() as conn:
        part = conn.scalar(select(PartRow.id).where(PartRow.part_id == part_id))
        if part is None:
            raise StoreError(f"part {part_id!r} is not in the store")
        model = None
        if model_ref is not None:
            name, version = parse_ref(model_ref)
            query = select(MODELS.c.id).where(MODELS.c.name == name)
            query = query.where(MODELS.c.version == version) if version else query
            model = conn.scalar(query.order_by(MODELS.c.version.desc()).limit(1))
            if model is None:
                raise StoreError(f"model {model_ref!r} is not in the store")
        row = {
            "part": part,
            "model": model,
            "sequence": sequence,
            "score": score,
            "document": document,
            "created_at": datetime.now(UTC),
        }
        return conn.execute(PlanRow.__table__.insert().returning(PlanRow.id), row).scalar_one()
