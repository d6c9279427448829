"""Certifying a straight joint-space segment collision-free everywhere, not only where checked.

Checking states a fixed joint step apart misses contacts between them (thin shelves, fingers
grazing a can). The certificate here bounds how far any point of the robot can move along a
segment and compares that with the clearance at its ends (Quinlan's free bubbles):

* for a revolute joint j, a point p beyond it moves at speed ≤ |q̇_j|·dist(p, axis_j), and
  dist(p, axis_j) ≤ ``r[g, j]``, a bound over all configurations for every point of body g
  (``reach_radii``); along a straight segment body g therefore moves at most
  ``D_g = Σ_j r[g, j]·|Δq_j|``;
* a pair (g, h) cannot touch on the segment when ``d_a + d_b > D_g + D_h`` (``D = 0`` for
  obstacles), d_a and d_b its distances at the two ends: every intermediate point is within
  t·D of where it was at one end and (1 − t)·D of where it is at the other;
* where that fails the segment is bisected, the midpoint checked and the halves certified in
  turn, down to ``MIN_STEP``; a segment still not certified there is refused.

Distances need not be exact: any lower bound that is large enough will do, so each pair's
world-aligned box gap is used first and python-fcl's exact distance only where the box gap
falls short (``CollisionWorld.distance_bounds``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

# rad: segments shorter than this on every joint are not bisected further (refused).
MIN_STEP = 1e-5
# m: the certificate demands this much more clearance than the motion bound, against the
# tolerance of fcl's distance (GJK) and round-off.
SLACK = 1e-4
# m: exact distances are computed only for pairs whose box gap is below this (or below what
# the segment needs, if less); farther pairs are certified by their box gap once the
# segment is cut short enough, which is cheaper than exact distances for every pair.
EXACT_WITHIN = 0.1
_UNIT = {"X": 0, "Y": 1, "Z": 2}


def reach_radii(
    model: pin.Model, joints: list[int], corners: list[np.ndarray], lower, upper
) -> np.ndarray:
    """(G, nq): for body g (on pinocchio joint ``joints[g]``, its box ``corners[g]`` (8, 3) in
    that joint's frame), a bound on the distance of any of its points from joint j's axis
    (revolute) or 1 (prismatic: a point moves as far as the joint), in any configuration.

    Beyond the joint's own offset to its child, every link offset along the chain and the
    body's own extent add in full (triangle inequality); the first offset and a body on the
    joint itself count only their part off the axis.
    """
    r = np.zeros((len(joints), model.nq))
    for g, k in enumerate(joints):
        chain = _chain(model, k)  # joint ids from the root to k
        far = np.max(np.linalg.norm(corners[g], axis=1))
        for pos, j in enumerate(chain):
            axis, revolute = _axis(model, j)
            idx = model.joints[j].idx_q
            if not revolute:
                r[g, idx] = 1.0
                continue
            if j == k:
                r[g, idx] = np.max(np.linalg.norm(_off_axis(corners[g], axis), axis=1))
                continue
            child = chain[pos + 1]
            first = np.linalg.norm(_off_axis(model.jointPlacements[child].translation, axis))
            rest = sum(_offset(model, i, lower, upper) for i in chain[pos + 2 :])
            r[g, idx] = first + rest + far
    return r


def _chain(model: pin.Model, k: int) -> list[int]:
    out = []
    while k > 0:
        out.append(k)
        k = int(model.parents[k])
    return out[::-1]


def _axis(model: pin.Model, j: int) -> tuple[np.ndarray, bool]:
    joint = model.joints[j]
    kind = joint.shortname().removeprefix("JointModel")
    if kind in ("RX", "RY", "RZ", "PX", "PY", "PZ"):
        axis = np.zeros(3)
        axis[_UNIT[kind[1]]] = 1.0
        return axis, kind[0] == "R"
    if kind in ("RevoluteUnaligned", "PrismaticUnaligned"):
        return np.asarray(joint.extract().axis, dtype=float), kind.startswith("R")
    raise ValueError(f"joint {model.names[j]!r}: type {kind} is not supported")


def _off_axis(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return v - np.outer(np.atleast_2d(v) @ axis, axis).reshape(np.shape(v))


def _offset(model: pin.Model, i: int, lower, upper) -> float:
    """The farthest joint i's origin can be from its parent's: its placement, plus the whole
    travel of a prismatic parent."""
    length = float(np.linalg.norm(model.jointPlacements[i].translation))
    parent = int(model.parents[i])
    if parent > 0 and not _axis(model, parent)[1]:
        idx = model.joints[parent].idx_q
        length += max(abs(lower[idx]), abs(upper[idx]))
    return length


def certify(world, a: np.ndarray, b: np.ndarray) -> bool:
    """True when the straight segment from ``a`` to ``b`` is collision-free at every point.

    ``world`` is a ``CollisionWorld``; ``a`` and ``b`` must be collision-free states (the
    caller's discrete check establishes it; a contact at either end fails here too).
    """
    reach, pair_bodies = world.reach, world.distance_pairs
    pending = [(np.asarray(a, float), np.asarray(b, float))]
    known: dict[bytes, np.ndarray] = {}
    while pending:
        need = np.array([_need(reach, pair_bodies, a, b) for a, b in pending])
        asked = np.minimum(need, EXACT_WITHIN)
        ends = [(q, n) for (a, b), n in zip(pending, asked, strict=True) for q in (a, b)]
        _bound(world, known, ends)
        split = []
        for (a, b), n in zip(pending, need, strict=True):
            da, db = known[a.tobytes()], known[b.tobytes()]
            if np.min(da) <= 0 or np.min(db) <= 0:
                return False
            if np.all(da + db > n + SLACK):
                continue
            if np.max(np.abs(b - a)) < MIN_STEP:
                return False
            m = (a + b) / 2
            split += [(a, m), (m, b)]
        pending = split
    return True


def _need(reach: np.ndarray, pair_bodies: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Per distance pair, how far its two bodies may approach each other along a → b."""
    moves = np.append(reach @ np.abs(b - a), 0.0)  # the last slot: obstacles do not move
    return moves[pair_bodies[:, 0]] + moves[pair_bodies[:, 1]]


def _bound(world, known: dict[bytes, np.ndarray], ends) -> None:
    """Distance lower bounds for the states not yet bounded well enough, in one batch.

    A bound computed for a larger need stays good for a smaller one, so each state is
    bounded once, for the need of the first segment it ends.
    """
    fresh: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    for q, n in ends:
        key = q.tobytes()
        if key not in known:
            old = fresh.get(key)
            fresh[key] = (q, n if old is None else np.maximum(old[1], n))
    if not fresh:
        return
    qs = np.array([q for q, _ in fresh.values()])
    needs = np.array([n for _, n in fresh.values()])
    for key, d in zip(fresh, world.distance_bounds(qs, needs), strict=True):
        known[key] = d
