"""What the stored demos cover: counts, agreement between demonstrators, and feature bins.

Agreement is Kendall's τ between two demos of the same part. With s(d) the ±1 vector of
"task i before task j" over all task pairs i < j, τ(d, e) = s(d)·s(e) / M (M pairs), so the
mean over all pairs of demos of two groups is a dot product of group sums: exact, and linear
in the number of demos rather than quadratic.

Feature coverage: each feature (all in [0, 1], scaled per part) is binned low / medium / high
at thirds. For every pair of features, a bin pair is *possible* where some allowed next task
along a demonstrated prefix has it, and *seen* where the demonstrated next task has it. MaxEnt
learns from the contrast between the two; a possible bin pair no demo ever chose is a part of
feature space the model has no evidence about. Parts without demos contribute their possible
bin pairs along a nearest-neighbour order, so they show up as the ones to demonstrate.
The first step of an order has no previous task (pair features are 0) and is left out.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import select

from sequencing.baselines import nearest_neighbour_order
from sequencing.features import BASE_FEATURES, FeatureSpec, compile_part
from sequencing.rollout import advance, start, step_features
from sequencing.tasks import TaskSet
from service.store.db import Store
from service.store.parts import stored_parts
from service.store.tables import DemoRow, PartRow
from service.tasksets import part_taskset

BINS = ("low", "medium", "high")


@dataclass(frozen=True)
class Agreement:
    part: str
    demos: int
    demonstrators: int
    between: float | None  # mean τ over pairs of demos by different demonstrators
    within: float | None  # mean τ over pairs of demos by the same demonstrator


def agreement(part: str, orders: np.ndarray, who: list[str]) -> Agreement:
    """Mean Kendall τ between and within demonstrators, for orders (D, N) of one part."""
    d, n = orders.shape
    groups = sorted(set(who))
    if n < 2 or d < 2:
        return Agreement(part, d, len(groups), None, None)
    pos = np.empty_like(orders)
    pos[np.arange(d)[:, None], orders] = np.arange(n)
    i, j = np.triu_indices(n, 1)
    signs = np.sign(pos[:, i] - pos[:, j]).astype(np.float64)  # (D, M)
    m = signs.shape[1]
    label = np.array([groups.index(w) for w in who])
    sums = np.stack([signs[label == g].sum(axis=0) for g in range(len(groups))])
    sizes = np.bincount(label, minlength=len(groups)).astype(np.float64)
    self_dots = (sums**2).sum(axis=1)  # Σ over ordered pairs within a group, incl. d with d
    total = sums.sum(axis=0)
    cross_pairs = (d * d - (sizes**2).sum()) / 2
    within_pairs = (sizes * (sizes - 1) / 2).sum()
    between = ((total**2).sum() - self_dots.sum()) / 2 / (cross_pairs * m) if cross_pairs else None
    within = (self_dots - sizes * m).sum() / 2 / (within_pairs * m) if within_pairs else None
    return Agreement(
        part,
        d,
        len(groups),
        None if between is None else float(between),
        None if within is None else float(within),
    )


def transition_bins(
    taskset: TaskSet, orders: np.ndarray, spec: FeatureSpec
) -> tuple[np.ndarray, np.ndarray]:
    """(seen, possible): bool (F, F, 9), bin pair b_i * 3 + b_j of features i and j."""
    part = compile_part(taskset, spec)
    orders = np.unique(orders, axis=0)  # repeats add no combination
    f = len(spec.layout)
    seen, possible = np.zeros((f, f, 9), bool), np.zeros((f, f, 9), bool)
    d, k = orders.shape
    rows = np.arange(d)
    roll = start(part, d)
    for t in range(k):
        if t:
            pair, set_ = step_features(part, roll)
            bins = np.minimum((np.concatenate([pair, set_], axis=-1) * 3).astype(int), 2)
            allowed = part.allowed(roll.sets)
            _mark(seen, bins[rows, orders[:, t]])
            _mark(possible, bins[allowed])
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return seen, possible


def _mark(flags: np.ndarray, bins: np.ndarray) -> None:
    """Set flags[i, j, b_i * 3 + b_j] for every row of bins (R, F).

    Rows are deduplicated first (as base-3 codes): only which bin combinations occur matters,
    and a few hundred distinct rows stand for the hundreds of thousands of candidates."""
    f = bins.shape[1]
    codes = np.unique(bins @ (3 ** np.arange(f)))
    rows = (codes[:, None] // 3 ** np.arange(f)) % 3  # (U, F)
    combos = rows[:, :, None] * 3 + rows[:, None, :]  # (U, F, F)
    i, j = np.indices((f, f))
    flags[np.broadcast_to(i, combos.shape), np.broadcast_to(j, combos.shape), combos] = True


def coverage(store: Store, features: tuple[str, ...] = BASE_FEATURES) -> dict[str, Any]:
    """The coverage report (JSON-ready): counts, agreement, feature bin pairs, what to demo."""
    spec = FeatureSpec(features)
    with store.read() as conn:
        parts = stored_parts(conn)
        rows = conn.execute(
            select(PartRow.part_id, DemoRow.demonstrator, DemoRow.sequence)
            .join(PartRow, DemoRow.part == PartRow.id)
            .order_by(DemoRow.id)
        ).all()
    by_part: dict[str, list[tuple[str, list[str]]]] = defaultdict(list)
    for r in rows:
        by_part[r.part_id].append((r.demonstrator, json.loads(r.sequence)))
    per_demonstrator: dict[str, int] = defaultdict(int)
    agreements, seen_by_part, possible_by_part = [], {}, {}
    for pid, sp in sorted(parts.items()):
        ts = part_taskset(sp.part())
        demos = by_part.get(pid, [])
        if demos:
            orders = np.stack([ts.index_of(seq) for _, seq in demos])
            who = [w for w, _ in demos]
            for w in who:
                per_demonstrator[w] += 1
            agreements.append(agreement(pid, orders, who))
            seen_by_part[pid], possible_by_part[pid] = transition_bins(ts, orders, spec)
        else:
            possible_by_part[pid] = transition_bins(ts, nearest_neighbour_order(ts)[None], spec)[1]
    return _report(
        spec, parts, by_part, per_demonstrator, agreements, seen_by_part, possible_by_part
    )


def _report(spec, parts, by_part, per_demonstrator, agreements, seen_by_part, possible_by_part):
    names = spec.layout
    f = len(names)
    seen = np.zeros((f, f, 9), bool)
    possible = np.zeros((f, f, 9), bool)
    for flags in seen_by_part.values():
        seen |= flags
    for flags in possible_by_part.values():
        possible |= flags
    pairs, gaps = [], defaultdict(int)
    for i in range(f):
        for j in range(i + 1, f):
            unseen = np.flatnonzero(possible[i, j] & ~seen[i, j])
            n_possible = int(possible[i, j].sum())
            missing = []
            for c in unseen:
                offering = sorted(p for p, fl in possible_by_part.items() if fl[i, j, c])
                for p in offering:
                    gaps[p] += 1
                missing.append({"bins": [BINS[c // 3], BINS[c % 3]], "parts": offering})
            pairs.append(
                {
                    "features": [names[i], names[j]],
                    "seen": int((possible[i, j] & seen[i, j]).sum()),
                    "possible": n_possible,
                    "share": float((possible[i, j] & seen[i, j]).sum() / n_possible)
                    if n_possible
                    else 1.0,
                    "missing": missing,
                }
            )
    total_possible = sum(p["possible"] for p in pairs)
    total_seen = sum(p["seen"] for p in pairs)
    pairs.sort(key=lambda p: (p["share"], p["features"]))
    undemonstrated = sorted(set(parts) - set(by_part))
    return {
        "demos": sum(len(v) for v in by_part.values()),
        "parts": len(parts),
        "per_part": {p: len(by_part.get(p, [])) for p in sorted(parts)},
        "per_demonstrator": dict(sorted(per_demonstrator.items())),
        "agreement": [a.__dict__ for a in agreements],
        "features": list(names),
        "bins": "each feature in thirds of [0, 1]: low < 1/3 <= medium < 2/3 <= high",
        "bin_pairs": {
            "seen": total_seen,
            "possible": total_possible,
            "share": total_seen / total_possible if total_possible else 1.0,
        },
        "feature_pairs": pairs,
        "undemonstrated_parts": undemonstrated,
        "demonstrate_next": [
            {"part": p, "unseen_bin_pairs": n, "demos": len(by_part.get(p, []))}
            for p, n in sorted(gaps.items(), key=lambda kv: (-kv[1], kv[0]))
        ],
    }
