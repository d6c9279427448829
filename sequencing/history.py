"""History features: what the last moves of an order say about the next one.

The lattice's state (done set S, last task l) cannot tell a row continued from a row turned
at its end, nor which way the last sweep ran. People's habits depend on exactly that:
continue along a row or column, turn at its end and sweep back (serpentine) or the same way
(raster), keep turning one way (spirals), go back to the pattern after a detour, take the
nearest task whatever the part's density. These features read the history of the order
(the task before last, the last move, the direction of the last sweep, the side of the last
turn) and so break the (S, l) Markov property: the step model (`steps`) and the ranker
(`ranker`) use them, decoded over full histories (`decode`); MaxEnt's exact lattice pass
does not.

A *run* is a stretch of moves each within RUN_COS of the one before; the *sweep* is the
direction of the last finished run of at least two moves (a row of a serpentine, not the
one-move step between rows). All directions are unit vectors of part-frame moves, so the
features do not change when a part is scaled or moved.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sequencing.features import PartFeatures

RUN_COS = 0.7  # consecutive moves within ~45° of each other belong to one run

HISTORY_FEATURES: dict[str, str] = {
    "straight": "(1 + cos) / 2 of the angle between the last move (task before last -> last) "
    "and the move to a: 1 straight on, 0 straight back; 0 before the second move.",
    "sweep_cos": "cos of the angle between the move to a and the last sweep (the direction of "
    "the last finished run of at least two moves): -1 sweeping back (serpentine), +1 the same "
    "way (raster); 0 before the first sweep.",
    "off_line": "distance of a from the line through the last task along the last move, "
    "divided by the part diameter: 0 on the line (the row continued); 0 before the second move.",
    "turn_same": "sine of the turn from the last move to the move to a, signed so that a turn "
    "to the side of the last turn is positive (spirals keep turning one way); 0 before a turn.",
    "resume": "(1 + cos) / 2 of the angle between the move before last and the move from the "
    "task before last to a: the pattern continued as if the last task were a detour; 0 before "
    "the third move.",
    "back_travel": "distance from the task before last to a, divided by the part diameter "
    "(going back to where the order was before a detour); 0 before the second move.",
    "travel_rank": "rank of the distance from the last task to a among the tasks that may come "
    "next: 0 the nearest, 1 the farthest (ties share the mean rank; 0 at the first step or "
    "when a is the only one): nearest-next whatever the density of the part.",
}
HISTORY_NAMES = tuple(HISTORY_FEATURES)


def is_history_feature(name: str) -> bool:
    return name in HISTORY_FEATURES


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


@dataclass(frozen=True)
class History:
    """Per order of a batch (M): the task before last, and the last moves' directions."""

    last: np.ndarray  # (M,) last task, -1 before the first
    prev: np.ndarray  # (M,) task before last, -1 before the second
    move: np.ndarray  # (M, 3) unit last move (zero before the second task)
    before: np.ndarray  # (M, 3) unit move before last
    run: np.ndarray  # (M, 3) direction of the current run's first move
    run_length: np.ndarray  # (M,) moves in the current run
    sweep: np.ndarray  # (M, 3) the last finished run of ≥ 2 moves (zero: none yet)
    turn: np.ndarray  # (M,) side of the last turn: +1 left, -1 right, 0 none

    @classmethod
    def empty(cls, m: int) -> History:
        zeros = np.zeros((m, 3))
        none = np.full(m, -1, dtype=np.int64)
        return cls(none, none, zeros, zeros, zeros, np.zeros(m, np.int64), zeros, np.zeros(m))

    def extend(self, rows: np.ndarray, tasks: np.ndarray, positions: np.ndarray) -> History:
        """The histories of rows, each extended by its task."""
        last = self.last[rows]
        has_last = last >= 0
        move = np.where(
            has_last[:, None], _unit(positions[tasks] - positions[np.maximum(last, 0)]), 0.0
        )
        old = self.move[rows]
        had_move = np.abs(old).sum(axis=1) > 0
        cos = (old * move).sum(axis=1)
        same_run = had_move & (cos >= RUN_COS)
        turned = had_move & ~same_run
        run_length = self.run_length[rows]
        finished = turned & (run_length >= 2)
        cross = old[:, 0] * move[:, 1] - old[:, 1] * move[:, 0]
        first_move = has_last & ~had_move
        return History(
            last=tasks.astype(np.int64),
            prev=last,
            move=move,
            before=old,
            run=np.where((turned | first_move)[:, None], move, self.run[rows]),
            run_length=np.where(same_run, run_length + 1, np.where(has_last, 1, 0)),
            sweep=np.where(finished[:, None], self.run[rows], self.sweep[rows]),
            turn=np.where(turned & (np.abs(cross) > 1e-9), np.sign(cross), self.turn[rows]),
        )


def _ranks(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Per row, the rank of each allowed entry among the allowed ones in [0, 1] (ties mean)."""
    out = np.zeros(values.shape)
    for j in range(len(values)):
        idx = np.flatnonzero(ok[j])
        if len(idx) < 2:
            continue
        v = values[j, idx]
        order = np.argsort(v, kind="stable")
        ranks = np.empty(len(idx))
        ranks[order] = np.arange(len(idx), dtype=float)
        _, inverse, counts = np.unique(v, return_inverse=True, return_counts=True)
        sums = np.bincount(inverse, weights=ranks)
        out[j, idx] = (sums / counts)[inverse] / (len(idx) - 1)
    return out


def history_features(
    part: PartFeatures, hist: History, allowed: np.ndarray, names: tuple[str, ...]
) -> np.ndarray:
    """(M, N, H) the named history features of every candidate next task."""
    m, n = allowed.shape
    out = np.zeros((m, n, len(names)))
    if not names:
        return out
    pos, diam = part.positions, part.diam
    has_last = hist.last >= 0
    to = pos[None] - pos[np.maximum(hist.last, 0)][:, None]  # (M, N, 3) l -> a
    u = _unit(to)
    has_move = (np.abs(hist.move).sum(axis=1) > 0)[:, None]
    for i, name in enumerate(names):
        if name == "straight":
            col = np.where(has_move, (1 + np.einsum("mk,mnk->mn", hist.move, u)) / 2, 0.0)
        elif name == "sweep_cos":
            col = np.einsum("mk,mnk->mn", hist.sweep, u)
        elif name == "off_line":
            along = np.einsum("mk,mnk->mn", hist.move, to)
            perp = np.linalg.norm(to - along[..., None] * hist.move[:, None], axis=-1)
            col = np.where(has_move, perp / diam, 0.0)
        elif name == "turn_same":
            cross = hist.move[:, None, 0] * u[..., 1] - hist.move[:, None, 1] * u[..., 0]
            col = cross * hist.turn[:, None]
        elif name == "resume":
            back = _unit(pos[None] - pos[np.maximum(hist.prev, 0)][:, None])
            has_before = (np.abs(hist.before).sum(axis=1) > 0)[:, None]
            dot = np.einsum("mk,mnk->mn", hist.before, back)
            col = np.where(has_before, (1 + dot) / 2, 0.0)
        elif name == "back_travel":
            back = np.linalg.norm(pos[None] - pos[np.maximum(hist.prev, 0)][:, None], axis=-1)
            col = np.where((hist.prev >= 0)[:, None], back / diam, 0.0)
        elif name == "travel_rank":
            dist = np.linalg.norm(to, axis=-1)
            col = np.where(has_last[:, None], _ranks(dist, allowed), 0.0)
        else:
            raise ValueError(f"unknown history feature {name!r}")
        out[:, :, i] = np.where(allowed, col, 0.0)
    return out


# A scorer of candidates: (step index, (M, N, F) features, (M, N) allowed) -> (M, N) scores.
Scorer = Callable[[int, np.ndarray, np.ndarray], np.ndarray]
