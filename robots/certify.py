"""Certifying a straight joint-space segment collision-free everywhere, not only where checked.

Checking states a fixed joint step apart misses contacts between them (thin shelves, fingers
grazing a can). The certificate here bounds how far any point of the robot can move along a
segment and compares that with the clearance at its ends (Quinlan's free bubbles):

* for a revolute joint j, a point p beyond it moves at speed ≤ |q̇_j|·dist(p, axis_j), and
  dist(p, axis_j) ≤ ``r[g, j]``, a bound over all configurations for every point of body g
  (``reach_radii``); along a straight segment body g therefore moves at most
  ``D_g = Σ_j r[g, j]·|Δq_j|``;
* a pair (g, h) cannot come nearer than m on the segment when ``d_a + d_b > D_g + D_h + 2m``
  (``D = 0`` for obstacles), d_a and d_b its distances at the two ends: every intermediate
  point is within t·D of where it was at one end and (1 − t)·D of where it is at the other.
  m is ``MARGIN``, the compiled state checker's own: a certified segment keeps the clearance
  a checked state must have (a path on a public benchmark was certified 0.073 mm from a
  panel, inside the 0.1 mm a state needs);
* where that fails the segment is bisected, the midpoint checked and the halves certified in
  turn, down to ``MIN_STEP``; a segment still not certified there is refused.

Distances need not be exact: any lower bound that is large enough will do, so each pair's
world-aligned box gap is used first, then the convex hulls' distance (GJK), and python-fcl's
exact mesh distance only where both fall short (``CollisionWorld.pair_bound``). The compiled
checker skips the exact distance also where the hulls' nearest points lie on both bodies'
surfaces: the bodies are then as near as their hulls (on the UR5's links, three times in four).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

# rad: segments shorter than this on every joint are not bisected further (refused).
MIN_STEP = 1e-5
# m: the certificate demands this much more clearance than the motion bound, against the
# tolerance of fcl's distance (GJK) and round-off.
SLACK = 1e-4
# m: the clearance a certified segment keeps everywhere: the compiled state checker's margin
# (robots.statecheck.MARGIN), so that no point of a certified segment is a state it refuses.
MARGIN = 1e-4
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
            axis, revolute = joint_axis(model, j)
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


def joint_axis(model: pin.Model, j: int) -> tuple[np.ndarray, bool]:
    """Joint j's axis in its own frame, and whether it turns (else it slides)."""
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
    if parent > 0 and not joint_axis(model, parent)[1]:
        idx = model.joints[parent].idx_q
        length += max(abs(lower[idx]), abs(upper[idx]))
    return length


def certify(world, a: np.ndarray, b: np.ndarray) -> bool:
    """True when the straight segment from ``a`` to ``b`` is collision-free at every point.

    ``world`` is a ``CollisionWorld``; ``a`` and ``b`` should be collision-free states (the
    caller's discrete check establishes it; a contact found at any state fails here). Its
    compiled checker, where it has one, runs the same steps on coal's distances, but takes
    an end's hull distance where it makes up the need with the other end's bound (measuring
    that end exactly if a shorter segment asks more of it).
    """
    if world.native is not None:
        return world.native.certify(np.asarray(a, float), np.asarray(b, float))
    reach, pair_bodies = world.reach, world.distance_pairs
    states: dict[bytes, _State] = {}
    pending = [(np.asarray(a, float), np.asarray(b, float))]
    while pending:
        _add_states(world, states, [q for segment in pending for q in segment])
        split = []
        for a, b in pending:
            verdict = _segment(
                world, states[a.tobytes()], states[b.tobytes()], reach, pair_bodies, a, b
            )
            if verdict is False:
                return False
            if verdict is None:
                if np.max(np.abs(b - a)) < MIN_STEP:
                    return False
                m = (a + b) / 2
                split += [(a, m), (m, b)]
        pending = split
    return True


class _State:
    """One configuration's body poses, per-pair distance lower bounds (refined lazily) and
    per body and joint the farthest the body reaches from the joint's origin."""

    def __init__(self, rot: np.ndarray, pos: np.ndarray, lower: np.ndarray, spans: np.ndarray):
        self.rot, self.pos, self.lower, self.spans = rot, pos, lower, spans
        self.refined = np.zeros(len(lower), dtype=bool)


def _add_states(world, states: dict[bytes, _State], qs: list[np.ndarray]) -> None:
    """Cheap bounds for the states not seen yet, in one batch."""
    fresh = {q.tobytes(): q for q in qs if q.tobytes() not in states}
    if fresh:
        rot, pos, lower, spans = world.cheap_bounds(np.array(list(fresh.values())))
        for i, key in enumerate(fresh):
            states[key] = _State(rot[i], pos[i], lower[i], spans[i])


def _segment(world, sa: _State, sb: _State, reach, pair_bodies, a, b) -> bool | None:
    """True: certified; None: not with these ends (bisect); False: an end is in contact
    (nearer than MARGIN).

    Pairs whose cheap bounds fall short are refined at both ends, closest first, and the
    first that still falls short settles it: most segments that must be cut are cut after a
    distance or two, not after every pair's.
    """
    need = _need(reach, np.minimum(sa.spans, sb.spans), pair_bodies, a, b) + SLACK + 2 * MARGIN
    total = sa.lower + sb.lower
    short = np.flatnonzero(total <= need)
    for k in short[np.argsort(total[short])].tolist():
        for s in (sa, sb):
            if not s.refined[k]:
                s.lower[k] = max(s.lower[k], world.pair_bound(s.rot, s.pos, k, need[k]))
                s.refined[k] = True
                if s.lower[k] <= MARGIN:
                    return False
        if sa.lower[k] + sb.lower[k] <= need[k]:
            return None
    return True


def _need(reach, spans, pair_bodies, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per distance pair, how far its two bodies may approach each other along a → b."""
    moves = np.append(body_motion(reach, spans, a, b), 0.0)  # the last slot: obstacles stay
    return moves[pair_bodies[:, 0]] + moves[pair_bodies[:, 1]]


def body_motion(reach: np.ndarray, spans: np.ndarray, a: np.ndarray, b: np.ndarray):
    """How far any point of each body (G,) can move along the straight segment a → b.

    Body g moves at most Σ_j |Δq_j|·M[g, j], M[g, j] bounding its points' distance from
    joint j's axis along the whole segment: ``reach`` in any configuration, or the distance
    from the joint's origin at an end (``spans``, the smaller of both ends) plus what the
    joints beyond j can add (their |Δq|·reach), which is far tighter when the arm is folded.
    The compiled checker's spans are the distances from the joint's axis, tighter still (a
    link above the base is near the base joint's axis, far from its origin).
    """
    dq = np.abs(b - a)
    w = reach * dq
    beyond = np.cumsum(w[:, ::-1], axis=1)[:, ::-1] - w  # Σ over later joints of the chain
    return np.minimum(reach, spans + beyond) @ dq
