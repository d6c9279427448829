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
from sequencing.quantities import OUTLINE_NEIGHBOURS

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
    "long_rank": "rank of a's coordinate along the long side of the tasks' x-y bounding box "
    "among the tasks not yet done: 0 the lowest, 1 the highest (where the rest of the part "
    "lies along it: working from one end, or from both ends in turn).",
    "short_rank": "the same rank along the short side of the bounding box.",
    "long_end": "|2 long_rank - 1|: 1 at either end of what is left along the long side.",
    "last_long": "the last task's long_rank among the tasks not yet done and itself (the same "
    "for every candidate of a step: which end the order is at; 0 at the first step).",
    "d_long": "signed move from the last task to a along the long side of the bounding box, "
    "divided by the part diameter (0 at the first step): the direction of a sweep in the "
    "part's frame.",
    "d_short": "the same across, along the short side.",
    "rest_outline": "the widest angle around a in the x-y plane with none of its 8 nearest "
    "tasks not yet done in it, divided by 360°: 0.5 on the outline of what is left, 0.125 "
    "inside it (peeling a layout ring by ring).",
    "rest_corner": "1 minus the distance from a to the nearest corner of the x-y bounding "
    "box of the tasks not yet done, divided by the part diameter (the extremes of what is "
    "left).",
    "orbit": "signed angle about the centre of the tasks' bounding box from the last task to "
    "a, divided by pi, positive counter-clockwise (0 at the first step): going round.",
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


def _frame(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The x-y bounding box's centre and its long and short side directions (x first on a
    square box)."""
    xy = positions[:, :2]
    low, high = xy.min(axis=0), xy.max(axis=0)
    long = 0 if high[0] - low[0] >= high[1] - low[1] else 1
    axes = np.eye(3)
    return (low + high) / 2, axes[long], axes[1 - long]


def _open_angle_among(xy: np.ndarray, among: np.ndarray) -> np.ndarray:
    """(M, N) per row, each task's widest empty angle (degrees) to its OUTLINE_NEIGHBOURS
    nearest tasks marked in `among` (M, N) other than itself; 360 with none."""
    m, n = among.shape
    offsets = xy[None] - xy[:, None]  # (N, N, 2): from each task to each other
    dist = np.linalg.norm(offsets, axis=2)
    np.fill_diagonal(dist, np.inf)
    angles = np.degrees(np.arctan2(offsets[..., 1], offsets[..., 0]))
    out = np.full((m, n), 360.0)
    k = min(OUTLINE_NEIGHBOURS, n - 1)
    if k < 1:
        return out
    for j in range(m):
        d = np.where(among[j][None, :], dist, np.inf)
        nearest = np.argsort(d, axis=1)[:, :k]
        rows = np.arange(n)[:, None]
        live = np.isfinite(d[rows, nearest])
        a = np.sort(np.where(live, angles[rows, nearest], np.inf), axis=1)
        count = live.sum(axis=1)
        first = a[:, :1] + 360.0
        # the gap after each live angle, the last one wrapping round to the first
        nxt = np.concatenate([a[:, 1:], np.full((n, 1), np.inf)], axis=1)
        nxt = np.where(np.arange(k)[None, :] == (count - 1)[:, None], first, nxt)
        with np.errstate(invalid="ignore"):  # inf - inf past the live angles, masked
            gaps = np.where(live, nxt - a, 0.0)
        out[j] = np.where(count > 0, gaps.max(axis=1), 360.0)
    return out


def history_features(
    part: PartFeatures,
    hist: History,
    allowed: np.ndarray,
    names: tuple[str, ...],
    done: np.ndarray | None = None,
) -> np.ndarray:
    """(M, N, H) the named history features of every candidate next task; `done` (M, N) the
    done sets (the features of what is left need them; none done when not given)."""
    m, n = allowed.shape
    out = np.zeros((m, n, len(names)))
    if not names:
        return out
    pos, diam = part.positions, part.diam
    has_last = hist.last >= 0
    last = np.maximum(hist.last, 0)
    to = pos[None] - pos[last][:, None]  # (M, N, 3) l -> a
    u = _unit(to)
    has_move = (np.abs(hist.move).sum(axis=1) > 0)[:, None]
    rest = part.active[None, :] & ~(np.zeros((m, n), bool) if done is None else done)
    centre, long_axis, short_axis = _frame(pos)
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
        elif name in ("long_rank", "short_rank", "long_end"):
            axis = short_axis if name == "short_rank" else long_axis
            col = _ranks(np.broadcast_to(pos @ axis, (m, n)), rest)
            if name == "long_end":
                col = np.abs(2 * col - 1)
        elif name == "last_long":
            with_last = rest.copy()
            with_last[np.flatnonzero(has_last), hist.last[has_last]] = True
            ranks = _ranks(np.broadcast_to(pos @ long_axis, (m, n)), with_last)
            col = np.where(has_last, ranks[np.arange(m), last], 0.0)[:, None]
        elif name in ("d_long", "d_short"):
            axis = long_axis if name == "d_long" else short_axis
            col = np.where(has_last[:, None], (to @ axis) / diam, 0.0)
        elif name == "rest_outline":
            col = _open_angle_among(pos[:, :2], rest) / 360.0
        elif name == "rest_corner":
            col = 1.0 - _rest_corner_distance(pos[:, :2], rest) / diam
        elif name == "orbit":
            rel = pos[:, :2] - centre
            angle = np.arctan2(rel[:, 1], rel[:, 0])
            turn = angle[None, :] - angle[last][:, None]
            turn = (turn + np.pi) % (2 * np.pi) - np.pi
            col = np.where(has_last[:, None], turn / np.pi, 0.0)
        else:
            raise ValueError(f"unknown history feature {name!r}")
        out[:, :, i] = np.where(allowed, col, 0.0)
    return out


def _rest_corner_distance(xy: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(M, N) distance from each task to the nearest corner of the bounding box of the
    tasks marked in `rest` (M, N); 0 where none is marked."""
    big = np.where(rest[..., None], xy[None], np.nan)  # (M, N, 2)
    live = rest.sum(axis=1) > 0
    filled = np.where(live[:, None, None], big, 0.0)  # no all-NaN row left to reduce
    low, high = np.nanmin(filled, axis=1), np.nanmax(filled, axis=1)  # (M, 2)
    corners = np.stack(
        [low, high, np.stack([low[:, 0], high[:, 1]], 1), np.stack([high[:, 0], low[:, 1]], 1)],
        axis=1,
    )  # (M, 4, 2)
    d = np.linalg.norm(xy[None, :, None, :] - corners[:, None], axis=-1).min(axis=2)
    return np.where(live[:, None], d, 0.0)


# A scorer of candidates: (step index, (M, N, F) features, (M, N) allowed) -> (M, N) scores.
Scorer = Callable[[int, np.ndarray, np.ndarray], np.ndarray]
