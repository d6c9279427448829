"""A nonlinear ranker of the next task in context: priority keys, then gradient-boosted trees.

A linear step model weighs its features against each other the same way at every step; a
rule often does not. People state an order as priorities: "the frontier first, among it the
highest curvature, then the nearest"; "this tool's tasks, then the nearest"; "the lowest row
left, then along it". That is a lexicographic order over a few candidate columns, which no
weighted sum reproduces when the first key comes in bands (a weight large enough to keep the
band first also overrides the nearness within it). So the ranker has two parts:

- *Keys*: up to MAX_KEYS signed columns, each with a tolerance: at each step the candidates
  within `tolerance` × the step's range of the best on the first key stay, then the best of
  those on the second, and so on (`Key`). They are fitted greedily by the expected share of
  demo steps whose task is picked (a pick among t tied candidates counts 1/t), the first two
  together (a band that only the second key resolves scores nothing alone). Keys equally
  right: one over the part's own frame (`frame_columns`: x, y, along the bounding box's
  sides) before one that happens to fit as well, as people break a tie from a datum (a
  mirror-symmetric pair of tasks the other keys tie is told apart by x, not by a height
  that one noisy demo step favours).
- *Trees*: LightGBM's LambdaRank over the candidate columns and the share of tasks done (each
  demo step a query whose one relevant item is the task done) ranks what the keys leave tied.

Whether the keys go first is chosen by leave-one-part-out next-task hits among the parts
(keys then trees, or the trees alone: `keys_help`), once a training on all its parts: the
families' folds (`families`), which choose the model family itself against the step model
and the plan, fit their rankers with that choice, as they take the features and the L1
strength chosen on all parts. The columns are the
step model's (S, l) features and the history features. LightGBM's package is imported only
here, to fit; a loaded ranker scores through its C API (`lgbmtrees`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sequencing.choices import Choices
from sequencing.decoding import Scorer
from sequencing.lgbmtrees import Trees
from sequencing.threads import fold_map

PARAMS: dict[str, Any] = {
    "objective": "lambdarank",
    "learning_rate": 0.1,
    "num_leaves": 15,
    "min_data_in_leaf": 5,
    "min_sum_hessian_in_leaf": 1e-3,
    "lambdarank_truncation_level": 3,
    "feature_fraction": 0.8,
    "bagging_fraction": 1.0,
    "num_threads": 1,  # the model text records it; folds run side by side (`threads`)
    "deterministic": True,
    "force_row_wise": True,
    "verbose": -1,
    "seed": 0,
}
ROUNDS = 80
MAX_KEYS = 4
TOLERANCES = (0.0, 0.25)  # a key's top: within this share of the step's range of the best
KEEP = 0.8  # a first key must keep the task done among its top at this share of steps
FIRST_KEYS = 24  # first keys tried in pairs (of those that KEEP, the ones picking most alone)
EPS = 1e-9
LEVEL = 1e3  # a score step per key passed: far above any tree score
MAX_CUTS = 2  # cuts of a band key: three bands, as "inside, then edges, then corners"
CUT_CANDIDATES = 48  # cut points tried per band column: midpoints of its values, thinned
SECOND_KEYS = 3  # a band is judged followed by the best of the keys picking most alone
FRAME_QUANTITIES = ("@x", "@y")  # columns over these measure from the part's own frame
FRAME_BASES = ("attr", "rank", "frontier_rank", "value")  # ... those that grade candidates by it
FRAME_HISTORY = ("long_rank", "short_rank", "d_long", "d_short")


def frame_columns(names: Sequence[str]) -> np.ndarray:
    """(columns,) which named columns grade a step's candidates by where they lie in the
    part's own frame: its x or y (`rank:@x`, `attr:@y`; not `first:@x`, which grades the
    first step only, nor a change from the last task) and their positions and moves along
    the bounding box's sides (history features); the keys prefer them among keys equally
    right."""
    return np.array(
        [
            n in FRAME_HISTORY
            or (n.partition(":")[0] in FRAME_BASES and n.partition(":")[2] in FRAME_QUANTITIES)
            for n in names
        ],
        bool,
    )


def band_columns(names: Sequence[str]) -> np.ndarray:
    """(columns,) which named columns band keys may cut: a quantity's own value at a task
    (`value:q`), the same at every step, so that a bound on it means the same throughout."""
    return np.array([n.partition(":")[0] == "value" for n in names], bool)


@dataclass(frozen=True)
class Key:
    """Prefer high sign × column; candidates within tolerance × the step's range tie. A band
    key has cuts: it grades a candidate by how many cuts its column exceeds, so with sign -1
    the candidates below the first cut go first, then those below the second, and so on."""

    column: int
    sign: float
    tolerance: float
    cuts: tuple[float, ...] = ()

    def values(self, x: np.ndarray) -> np.ndarray:
        """sign × the key's grade of every row of x (..., columns)."""
        v = x[..., self.column]
        if self.cuts:
            v = (v[..., None] > np.asarray(self.cuts)).sum(axis=-1).astype(np.float64)
        return self.sign * v


@dataclass(frozen=True)
class Ranker:
    """The keys (empty: the trees alone) and the trees that break their ties: a LightGBM
    booster while fitting, `lgbmtrees.Trees` once loaded (both score rows by `predict`)."""

    keys: tuple[Key, ...]
    booster: Any

    def num_feature(self) -> int:
        return int(self.booster.num_feature())


@dataclass(frozen=True)
class _Steps:
    """The steps of several parts' Choices stacked, over every signed column and tolerance."""

    raw: np.ndarray  # (C, F) the columns themselves
    values: np.ndarray  # (C, K) sign × column of every key
    tolerance: np.ndarray  # (K,)
    span: np.ndarray  # (T, K) each step's range of each key over its candidates
    step_of: np.ndarray  # (C,)
    starts: np.ndarray  # (T,)
    chosen: np.ndarray  # (T,) rows of the tasks done
    keys: np.ndarray  # (K,) each key's index among every signed column at every tolerance
    bands: tuple[Key, ...] = ()  # keys past the signed columns' (`with_bands`)

    @classmethod
    def of(cls, data: Sequence[Choices]) -> _Steps:
        used = [c for c in data if c.steps]
        x = np.concatenate([c.x for c in used])
        offsets = np.cumsum([0] + [len(c.x) for c in used[:-1]])
        step_offsets = np.cumsum([0] + [c.steps for c in used[:-1]])
        starts = np.concatenate([c.starts + o for c, o in zip(used, offsets, strict=True)])
        step_of = np.concatenate([c.step_of + o for c, o in zip(used, step_offsets, strict=True)])
        chosen = np.concatenate([c.chosen_rows + o for c, o in zip(used, offsets, strict=True)])
        signed = np.concatenate([x, -x], axis=1)
        high, low = np.maximum.reduceat(signed, starts), np.minimum.reduceat(signed, starts)
        # no key over a column constant within every step (it never narrows), nor a
        # tolerance over one with two values a step (its top is the exact key's)
        live = (high > low).any(axis=0)
        graded = ~((signed == high[step_of]) | (signed == low[step_of])).all(axis=0)
        keys = np.concatenate(
            [np.flatnonzero(live & (graded | (tol == 0))) + i * signed.shape[1]
             for i, tol in enumerate(TOLERANCES)]
        )  # fmt: skip
        column = keys % signed.shape[1]
        tolerance = np.array(TOLERANCES)[keys // signed.shape[1]]
        return cls(
            x, signed[:, column], tolerance, (high - low)[:, column], step_of, starts, chosen, keys
        )

    def key(self, k: int, columns: int) -> Key:
        if k >= len(self.keys):
            return self.bands[k - len(self.keys)]
        signed = int(self.keys[k]) % (2 * columns)
        return Key(signed % columns, -1.0 if signed >= columns else 1.0, self.tolerance[k])

    def with_bands(self, x: np.ndarray, bands: Sequence[Key]) -> _Steps:
        """These steps with band keys over x's columns after the others."""
        if not bands:
            return self
        v = np.stack([b.values(x) for b in bands], axis=1)
        span = np.maximum.reduceat(v, self.starts) - np.minimum.reduceat(v, self.starts)
        return replace(
            self,
            values=np.concatenate([self.values, v], axis=1),
            tolerance=np.concatenate([self.tolerance, np.zeros(len(bands))]),
            span=np.concatenate([self.span, span], axis=1),
            bands=tuple(bands),
        )

    def pair_hits(self, top: np.ndarray, second: np.ndarray) -> np.ndarray:
        """(B,) `hits` of each second key (S,) within each top (C, B): the best over them."""
        best = np.zeros(top.shape[1])
        for k in second:
            v = self.values[:, k][:, None]
            high = np.maximum.reduceat(np.where(top, v, -np.inf), self.starts)
            low = high - self.tolerance[k] * self.span[:, k][:, None] - EPS
            best = np.maximum(best, self.hits(top & (v >= low[self.step_of])))
        return best

    def narrow(self, current: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """(C, len(keys)) the candidates in `current` (C,) at the top of each key."""
        v = self.values[:, keys]
        best = np.maximum.reduceat(np.where(current[:, None], v, -np.inf), self.starts)
        low = best - self.tolerance[keys] * self.span[:, keys] - EPS
        return current[:, None] & (v >= low[self.step_of])

    def hits(self, top: np.ndarray) -> np.ndarray:
        """(K,) expected share of steps whose task done a uniform pick in each top picks."""
        size = np.add.reduceat(top, self.starts, axis=0, dtype=np.int64)
        return (top[self.chosen] / np.maximum(size, 1.0)).mean(axis=0)

    def hits_within(self, current: np.ndarray) -> np.ndarray:
        """(K,) `hits` of every key's top among the candidates in `current` (C,), as
        hits(narrow(current, every key)) but on current's rows alone: the same figures, with
        a fraction of the work where current is a key's top (most of the key search)."""
        rows = np.flatnonzero(current)
        step = self.step_of[rows]
        starts = np.flatnonzero(np.r_[True, step[1:] != step[:-1]])
        present = step[starts]  # steps with a row in current
        v = self.values[rows]
        low = np.maximum.reduceat(v, starts) - self.tolerance * self.span[present] - EPS
        top = v >= np.repeat(low, np.diff(np.r_[starts, len(rows)]), axis=0)
        size = np.zeros((len(self.chosen), v.shape[1]), dtype=np.int64)
        size[present] = np.add.reduceat(top, starts, axis=0, dtype=np.int64)
        at = np.minimum(np.searchsorted(rows, self.chosen), len(rows) - 1)
        picked = np.where((rows[at] == self.chosen)[:, None], top[at], False)
        return (picked / np.maximum(size, 1.0)).mean(axis=0)


def _best(hits: np.ndarray, frame: np.ndarray) -> int:
    """The key with the most hits; among those within EPS of it, the first over the frame."""
    tied = hits >= hits.max() - EPS
    return int(np.argmax(tied & frame)) if (tied & frame).any() else int(np.argmax(hits))


def _cut_hits(
    steps: _Steps, second: np.ndarray, x: np.ndarray, level: np.ndarray, cuts: np.ndarray,
    sign: float,
) -> np.ndarray:  # fmt: skip
    """(len(cuts),) `pair_hits` of the bands (as `Key.values`) of x (C,) over the cuts
    counted in `level` (C,) and each one of `cuts`."""
    grade = sign * (level[:, None] + (x[:, None] > cuts[None, :]))
    top = grade >= np.maximum.reduceat(grade, steps.starts)[steps.step_of] - EPS
    return steps.pair_hits(top, second)


def _band_keys(steps: _Steps, columns: np.ndarray, single: np.ndarray) -> list[Key]:
    """Per band column and sign, the cuts (at most MAX_CUTS, added greedily) whose bands, then
    the best of the SECOND_KEYS keys picking most alone, pick the most demo steps; none where
    no cut helps by half a step. A cut is a midpoint between two of the column's values: the
    best of CUT_CANDIDATES spread over them, then the best between that one's neighbours."""
    second = np.argsort(-single, kind="stable")[:SECOND_KEYS]
    everything = np.ones((len(steps.raw), 1), bool)
    floor = float(steps.pair_hits(everything, second)[0])  # the second key alone
    out = []
    for column in np.flatnonzero(columns):
        x = steps.raw[:, column]
        values = np.unique(x)
        mids = (values[1:] + values[:-1]) / 2
        coarse = np.unique(np.linspace(0, len(mids) - 1, CUT_CANDIDATES).round().astype(int))
        for sign in (-1.0, 1.0):
            cuts: list[float] = []
            best, level = floor, np.zeros(len(x))
            while len(cuts) < MAX_CUTS and len(mids):
                j = int(np.argmax(_cut_hits(steps, second, x, level, mids[coarse], sign)))
                fine = np.arange(coarse[max(j - 1, 0)], coarse[min(j + 1, len(coarse) - 1)] + 1)
                found = _cut_hits(steps, second, x, level, mids[fine], sign)
                if found.max() <= best + 0.5 / len(steps.chosen):
                    break
                b = int(fine[np.argmax(found)])
                best, level = float(found.max()), level + (x > mids[b])
                cuts.append(float(mids[b]))
            if cuts:
                out.append(Key(int(column), sign, 0.0, tuple(sorted(cuts))))
    return out


def fit_keys(
    data: Sequence[Choices], frame: np.ndarray | None = None, bands: np.ndarray | None = None
) -> tuple[Key, ...]:
    """The priority keys (module doc) over the steps of `data`; `frame` (columns,) the
    columns over the part's own frame (`frame_columns`; None: none preferred); `bands`
    (columns,) those band keys may cut (`band_columns`; None: none)."""
    steps = _Steps.of(data)
    columns = data[0].x.shape[1]
    over_frame = np.zeros(columns, bool) if frame is None else np.asarray(frame, bool)
    band_mask = np.zeros(columns, bool) if bands is None else np.asarray(bands, bool)
    for what, mask in (("frame", over_frame), ("bands", band_mask)):
        if mask.shape != (columns,):
            raise ValueError(f"{what} marks {mask.shape} columns, the steps have {columns}")
    all_rows = np.ones(len(steps.values), dtype=bool)
    plain = steps.hits(steps.narrow(all_rows, np.arange(steps.values.shape[1])))
    steps = steps.with_bands(steps.raw, _band_keys(steps, band_mask, plain))
    is_frame = np.concatenate(
        [over_frame[steps.keys % (2 * columns) % columns], np.zeros(len(steps.bands), bool)]
    )
    every = np.arange(steps.values.shape[1])
    first = steps.narrow(all_rows, every)
    keep = first[steps.chosen].mean(axis=0)
    single = steps.hits(first)
    kept = np.flatnonzero(keep >= KEEP)  # of those, the ones that narrow the most
    tried = [int(k) for k in kept[np.argsort(-single[kept], kind="stable")][:FIRST_KEYS]]
    tried += [k for k in range(len(steps.keys), len(every)) if k not in tried]  # every band
    best_hits, chosen = float(single.max()), [_best(single, is_frame)]
    for k1 in tried:
        pair = steps.hits_within(first[:, k1])
        if pair.max() > best_hits + EPS:
            best_hits, chosen = float(pair.max()), [k1, _best(pair, is_frame)]
    current = all_rows
    for k in chosen:
        current = steps.narrow(current, np.array([k]))[:, 0]
    while len(chosen) < MAX_KEYS:
        more = steps.hits_within(current)
        if more.max() <= best_hits + 0.5 / len(steps.chosen):  # not half a step better
            break
        best_hits = float(more.max())
        chosen.append(_best(more, is_frame))
        current = steps.narrow(current, np.array(chosen[-1:]))[:, 0]
    return tuple(steps.key(k, columns) for k in chosen)


def key_levels(keys: Sequence[Key], x: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(M, N) how many keys each allowed candidate stays at the top of, in turn."""
    current = ok.copy()
    level = np.zeros(ok.shape)
    allowed_values = [np.where(ok, key.values(x), np.nan) for key in keys]
    for key, v in zip(keys, allowed_values, strict=True):
        span = np.nanmax(v, axis=1, keepdims=True) - np.nanmin(v, axis=1, keepdims=True)
        best = np.max(np.where(current, v, -np.inf), axis=1, keepdims=True)
        current = current & (v >= best - key.tolerance * span - EPS)
        level += current
    return level


def _rows(c: Choices) -> np.ndarray:
    return np.concatenate([c.x, c.progress[c.step_of][:, None]], axis=1)


def _booster(data: Sequence[Choices], rounds: int) -> Any:
    import lightgbm

    used = [c for c in data if c.steps]
    x = np.concatenate([_rows(c) for c in used])
    y = np.concatenate([np.isin(np.arange(len(c.x)), c.chosen_rows).astype(float) for c in used])
    groups = np.concatenate([np.bincount(c.step_of, minlength=c.steps) for c in used])
    return lightgbm.train(PARAMS, lightgbm.Dataset(x, y, group=groups), num_boost_round=rounds)


def _next_task_hits(ranker: Ranker, data: Sequence[Choices]) -> float:
    """Steps of `data` whose task done the ranker scores highest (ties shared)."""
    hits = 0.0
    for c in data:
        if not c.steps:
            continue
        trees = ranker.booster.predict(_rows(c), num_threads=1)
        for s in range(c.steps):
            rows = np.flatnonzero(c.step_of == s)
            x = c.x[rows][None]
            score = (
                trees[rows] + LEVEL * key_levels(ranker.keys, x, np.ones((1, len(rows)), bool))[0]
            )
            top = score >= score.max() - EPS
            hits += top[c.chosen_rows[s] - c.starts[s]] / top.sum()
    return hits


def keys_help(
    data: Sequence[Choices],
    rounds: int = ROUNDS,
    frame: np.ndarray | None = None,
    bands: np.ndarray | None = None,
) -> bool:
    """Whether keys then trees pick more held-out demo steps than the trees alone, leaving
    out one part at a time (three folds at most); with fewer than two parts, yes. `frame`,
    `bands`: as `fit_keys`."""
    parts = sorted({c.part_id for c in data if c.steps})
    if len(parts) < 2:
        return True
    folds = [parts[i :: min(3, len(parts))] for i in range(min(3, len(parts)))]

    def fold(held: list[str]) -> tuple[float, float]:
        train = [c for c in data if c.part_id not in held and c.steps]
        test = [c for c in data if c.part_id in held]
        booster = _booster(train, rounds)
        with_keys = _next_task_hits(Ranker(fit_keys(train, frame, bands), booster), test)
        return with_keys, _next_task_hits(Ranker((), booster), test)

    hits = fold_map(fold, folds)  # on this thread within a family fold's (`threads`)
    return sum(h[0] for h in hits) >= sum(h[1] for h in hits)


def fit_ranker(
    data: Sequence[Choices],
    rounds: int = ROUNDS,
    keys: bool | None = None,
    frame: np.ndarray | None = None,
    bands: np.ndarray | None = None,
) -> str:
    """The ranker (module doc) over the steps of `data` (columns: theirs, then progress for
    the trees), as JSON text holding the keys and LightGBM's model text (what the model file
    keeps). `keys`: whether keys go first, as `keys_help` chose (None: chosen on `data`);
    `frame`, `bands`: as `fit_keys`."""
    if keys is None:
        keys = keys_help(data, rounds, frame, bands)
    fitted = fit_keys(data, frame, bands) if keys else ()
    booster = _booster(data, rounds)
    return json.dumps(
        {
            "keys": [
                {"column": k.column, "sign": k.sign, "tolerance": float(k.tolerance)}
                | ({"cuts": list(k.cuts)} if k.cuts else {})
                for k in fitted
            ],
            "trees": booster.model_to_string(),
        }
    )


def load_ranker(text: str) -> Ranker:
    """The ranker of a model text (`fit_ranker`; LightGBM's model text alone: trees without
    keys), its trees scored through LightGBM's C API (`lgbmtrees`: decoding does not import
    LightGBM's package); ValueError when it cannot be read."""
    try:
        record = json.loads(text)
    except ValueError:
        record = {"keys": [], "trees": text}
    try:
        keys = tuple(
            Key(
                int(k["column"]),
                float(k["sign"]),
                float(k["tolerance"]),
                tuple(sorted(float(c) for c in k.get("cuts", ()))),
            )
            for k in record["keys"]
        )
        if not isinstance(record["trees"], str):
            raise TypeError("its trees are not LightGBM's model text")
    except (KeyError, TypeError) as exc:
        raise ValueError(f"not a ranker (keys and trees): {exc}") from exc
    try:
        booster = Trees(record["trees"])
    except ValueError as exc:
        raise ValueError(f"not a LightGBM model ({exc})") from exc
    if any(not 0 <= k.column < booster.num_feature() - 1 for k in keys):
        raise ValueError("a key's column is not among the trees' columns")
    return Ranker(keys, booster)


def ranker_scorer(ranker: Ranker, n_active: int) -> Scorer:
    """Scores of every allowed candidate: LEVEL per key it stays at the top of, plus the
    trees on its columns and the step's progress (t / n_active)."""

    def score(t: int, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
        out = np.full(ok.shape, -np.inf)
        rows = x[ok]
        if len(rows):
            progress = np.full((len(rows), 1), t / max(n_active, 1))
            # one thread: LightGBM's pool costs more than a step's few dozen rows (12 -> 2 ms)
            trees = ranker.booster.predict(np.concatenate([rows, progress], axis=1), num_threads=1)
            out[ok] = trees + LEVEL * key_levels(ranker.keys, x, ok)[ok]
        return out

    return score
