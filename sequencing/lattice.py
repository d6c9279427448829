"""The subset lattice of a part: every precedence-feasible done set, layer by layer over |S|.

Sets are int64 bitmasks over the lattice's own tasks (so at most 62 of them), each layer
sorted so that a set's index is found by binary search. `parent[k][j, a]` is the index in
layer k-1 of S_j minus {a} (-1 when a cannot have been the last task of S_j) and
`child[k][m, a]` the index in layer k+1 of S_m plus {a} (-1 when a may not follow S_m). The DP
passes in `softdp` gather along these. A lattice may sit on top of a fixed done set (`base`)
and span only some tasks, for the windowed refinement in `beam`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sequencing.features import PartFeatures, SetState

MAX_BITS = 62


class LatticeTooLarge(ValueError):
    """The lattice would exceed the configured number of sets."""


@dataclass(frozen=True)
class Lattice:
    masks: list[np.ndarray]
    parent: list[np.ndarray]
    child: list[np.ndarray]
    sets: list[SetState]
    bit: np.ndarray  # (N,) each task's bit, 0 for tasks outside the lattice

    @property
    def depth(self) -> int:
        """Number of steps of a complete order (the schedulable tasks)."""
        return len(self.masks) - 1

    @property
    def size(self) -> int:
        return int(sum(len(m) for m in self.masks))

    def index(self, k: int, masks: np.ndarray) -> np.ndarray:
        """Indices in layer k of the given bitmasks, which must be feasible sets."""
        return np.searchsorted(self.masks[k], masks)

    def prefix_masks(self, orders: np.ndarray) -> np.ndarray:
        """(D, T+1) bitmasks of the done sets before each step of each order (D, T)."""
        d, t = orders.shape
        out = np.zeros((d, t + 1), dtype=np.int64)
        out[:, 1:] = np.bitwise_or.accumulate(self.bit[orders], axis=1)
        return out


def _more_sets_than(part: PartFeatures, tasks: np.ndarray, max_sets: int) -> bool:
    """Whether the whole part's lattice holds more than max_sets sets, counted without
    building it where precedence splits the tasks into independent groups: a feasible set is
    one feasible set of each group, so the counts multiply (k unconstrained tasks alone make
    2^k). Building a lattice far too large only to refuse it took 0.18 s of a 0.21 s
    sequencing call on a 24-hole plate."""
    idx = np.flatnonzero(tasks)
    links = part.precedence[np.ix_(idx, idx)] > 0
    label = _group_of(links | links.T)
    groups = np.unique(label)
    if len(groups) == 1:
        return False  # one group: only building it counts its sets
    total = 1
    for g in groups:
        members = np.zeros_like(tasks)
        members[idx[label == g]] = True
        try:
            size = sum(len(m) for m in build_lattice(part, max_sets // total, None, members).masks)
        except LatticeTooLarge:
            return True
        total *= size
        if total > max_sets:
            return True
    return False


def _group_of(links: np.ndarray) -> np.ndarray:
    """(K,) each task's connected group of the symmetric (K, K) links, named by its lowest
    task: the reachability closure by repeated boolean squaring (log K products of a part's
    few hundred tasks at most). scipy.sparse.csgraph would do it, but its import took a third
    of `cellseq sequence`'s second."""
    reach = links | np.eye(len(links), dtype=bool)
    while True:
        grown = reach @ reach
        if np.array_equal(grown, reach):
            return np.argmax(reach, axis=1)
        reach = grown


def build_lattice(
    part: PartFeatures,
    max_sets: int = 2_000_000,
    base: SetState | None = None,
    tasks: np.ndarray | None = None,
) -> Lattice:
    """Enumerate the feasible sets of `tasks` (default: all schedulable) done after `base`.

    Returns them with their parent/child maps and set states (which include `base`).
    """
    n = part.n
    tasks = part.active if tasks is None else tasks
    count = int(tasks.sum())
    if count > MAX_BITS:
        raise LatticeTooLarge(f"{count} tasks exceed the {MAX_BITS}-bit set encoding")
    if base is None and _more_sets_than(part, tasks, max_sets):
        raise LatticeTooLarge(f"more than {max_sets} feasible sets; use the approximation")
    bit = np.zeros(n, dtype=np.int64)
    bit[tasks] = np.int64(1) << np.arange(count, dtype=np.int64)
    masks = [np.zeros(1, dtype=np.int64)]
    sets = [part.empty(1) if base is None else base]
    parent = [np.full((1, n), -1, dtype=np.int64)]
    child: list[np.ndarray] = []
    total = 1
    for _ in range(count):
        cur, state = masks[-1], sets[-1]
        allowed = part.allowed(state) & tasks
        cand = cur[:, None] | bit[None, :]
        nxt = np.unique(cand[allowed])
        total += nxt.size
        if total > max_sets:
            raise LatticeTooLarge(f"more than {max_sets} feasible sets; use the approximation")
        child.append(np.where(allowed, np.searchsorted(nxt, cand), -1))
        done = (nxt[:, None] & bit[None, :]) != 0
        without = nxt[:, None] & ~bit[None, :]
        pos = np.minimum(np.searchsorted(cur, without), cur.size - 1)
        par = np.where(done & (cur[pos] == without), pos, -1)
        first = np.argmax(par >= 0, axis=1)
        rows = par[np.arange(nxt.size), first]
        masks.append(nxt)
        parent.append(par)
        sets.append(state.extend(rows, first, part))
    child.append(np.full((1, n), -1, dtype=np.int64))
    return Lattice(masks=masks, parent=parent, child=child, sets=sets, bit=bit)
