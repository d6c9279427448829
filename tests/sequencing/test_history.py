"""History features, the step families decoded over full histories, the start model and the
family choice: what the (S, l) lattice cannot say about rows, sweeps and turns."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing import Model, ModelFileError, TaskSet, sequence_part, train
from sequencing.choices import step_choices
from sequencing.features import FeatureSpec, compile_part
from sequencing.history import HISTORY_NAMES, History, history_features
from sequencing.metrics import position_accuracy
from sequencing.ranker import fit_ranker
from sequencing.rollout import advance, start
from sequencing.simulate.rules import rule_order, serpentine
from sequencing.start import start_task


def grid(part_id: str, rows: int, cols: int, pitch: float = 1.0, jitter: float = 0.0,
         seed: int = 0) -> TaskSet:  # fmt: skip
    """A rows × cols grid of holes in the x-y plane, listed row by row."""
    rng = np.random.default_rng(seed)
    r, c = np.divmod(np.arange(rows * cols), cols)
    pos = np.stack([c * pitch, r * pitch, np.zeros(rows * cols)], axis=1)
    pos[:, :2] += rng.normal(0.0, jitter * pitch, (rows * cols, 2))
    n = rows * cols
    return TaskSet(
        part_id=part_id,
        ids=tuple(f"h{i}" for i in range(n)),
        positions=pos,
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=("drill",) * n,
        kinds=("drill",) * n,
        adjacency=np.zeros((n, n), dtype=bool),
        precedence=np.zeros((n, n), dtype=bool),
    )


def _after(ts: TaskSet, prefix: list[int], scale: float = 1.0, shift: float = 0.0) -> dict:
    """Every history feature of every candidate after `prefix`, on the part scaled/moved."""
    moved = TaskSet(**{**ts.__dict__, "positions": ts.positions * scale + shift})
    part = compile_part(moved, FeatureSpec(("travel",)))
    roll, hist = start(part, 1), History.empty(1)
    for task in prefix:
        rows, tasks = np.zeros(1, np.int64), np.array([task])
        hist = hist.extend(rows, tasks, part.positions)
        roll = advance(part, roll, rows, tasks, np.zeros(1))
    x = history_features(part, hist, part.allowed(roll.sets), HISTORY_NAMES, roll.sets.done)[0]
    return {name: x[:, i] for i, name in enumerate(HISTORY_NAMES)}


def test_history_features_by_hand_on_a_serpentine_turn():
    ts = grid("g", 2, 4)  # tasks 0-3 on y = 0, 4-7 on y = 1
    along = _after(ts, [0, 1, 2])  # moving +x along the first row, at task 2
    assert along["straight"][3] == pytest.approx(1.0)  # straight on
    assert along["straight"][6] == pytest.approx(0.5)  # a right angle
    assert along["off_line"][3] == 0.0 and along["off_line"][6] > 0.0
    # 3 and 6 tie as the nearest of the 5 allowed: the mean of ranks 0 and 1, over 4
    assert along["travel_rank"][3] == along["travel_rank"][6] == pytest.approx(0.125)
    assert along["travel_rank"][4] == pytest.approx(1.0)  # the farthest
    assert along["sweep_cos"][3] == 0.0  # no sweep finished yet
    turned = _after(ts, [0, 1, 2, 3, 7])  # the row ended, one move up to the next row
    assert turned["sweep_cos"][6] == pytest.approx(-1.0)  # back against the last sweep
    # resume: the move before last (+x, 2 to 3) against 3 -> 6, which is (-1, 1)/√2
    assert turned["resume"][6] == pytest.approx((1 - 1 / np.sqrt(2)) / 2)
    # the turn at 3 was to the left (+x to +y): going on to the left (-x) turns the same way
    assert turned["turn_same"][6] == pytest.approx(1.0)
    assert turned["back_travel"][6] == pytest.approx(np.sqrt(2) / np.sqrt(9 + 1))


def test_what_is_left_features_by_hand_on_a_grid():
    ts = grid("g", 3, 4)  # x is the long side: columns 0-3, rows y = 0, 1, 2
    start_ = _after(ts, [])
    # ranks among twelve, each column of three sharing its mean rank
    assert start_["long_rank"][0] == pytest.approx(1 / 11)
    assert start_["long_rank"][3] == pytest.approx(10 / 11)
    assert start_["long_end"][5] == pytest.approx(1 - 2 * 4 / 11)
    assert start_["short_rank"][8] == pytest.approx(9.5 / 11) and start_["last_long"][0] == 0.0
    # the inner two of the middle row are inside the outline of all twelve, the rest on it
    assert start_["rest_outline"][5] == pytest.approx(0.125)  # eight neighbours all round
    assert start_["rest_outline"][0] == pytest.approx(0.75)  # a corner: 270° open
    after = _after(ts, [0, 4, 8])  # the first column done: column 1 is now the low end
    assert after["long_rank"][1] == pytest.approx(1 / 8)  # three tied lowest of nine
    assert after["last_long"][1] == 0.0  # the last task (8) is the lowest of what is left
    assert after["rest_corner"][1] == pytest.approx(1.0)  # a corner of what is left
    assert after["rest_outline"][5] == pytest.approx(0.5)  # now on the outline
    assert after["d_long"][9] == pytest.approx(1 / np.sqrt(13))  # one pitch along x
    assert after["d_short"][5] == pytest.approx(-1 / np.sqrt(13))
    # 8 is at (0, 2), the centre at (1.5, 1): to 9 at (1, 2) turns clockwise about it, to
    # 1 at (1, 0) counter-clockwise
    assert after["orbit"][9] < 0 < after["orbit"][1]


def test_history_features_do_not_change_when_the_part_is_scaled_and_moved():
    ts = grid("g", 3, 4, jitter=0.1)
    prefix = [0, 1, 2, 3, 7, 6]
    here, there = _after(ts, prefix), _after(ts, prefix, scale=3.7, shift=-2.0)
    for name in HISTORY_NAMES:
        np.testing.assert_allclose(here[name], there[name], atol=1e-9, err_msg=name)


@pytest.fixture(scope="module")
def serpentine_model() -> tuple[Model, list[TaskSet], list[np.ndarray]]:
    """Grids of 3-4 rows × 4-5 columns, one serpentine demo each (rows along x, from the low
    side): a history habit, since the row's direction alternates."""
    parts = [
        grid(f"s{k}", 3 + k % 2, 4 + (k // 2) % 2, pitch=0.05 * (1 + k), jitter=0.03, seed=k)
        for k in range(8)
    ]
    rule = serpentine("x")
    demos = {ts.part_id: [rule_order(ts, rule)] for ts in parts[:5]}
    steps: list[tuple] = []
    model = train(parts[:5], demos, progress=lambda *a: steps.append(a))
    model.training["_progress"] = steps
    return model, parts[5:], [rule_order(ts, rule) for ts in parts[5:]]


def test_a_serpentine_is_learned_from_one_demo_a_part(serpentine_model):
    model, held, refs = serpentine_model
    decoding = model.training["decoding"]
    assert decoding["policy"] in ("steps", "ranker"), decoding["demo_accuracy"]
    assert set(decoding["demo_accuracy"]) == {"plan", "steps", "ranker"}
    accuracy = [
        position_accuracy(sequence_part(model, ts).orders[0].order, ref)
        for ts, ref in zip(held, refs, strict=True)
    ]
    assert np.mean(accuracy) >= 0.9, accuracy
    firsts = [start_task(decoding["start"], ts) for ts in held]
    assert firsts == [ref[0] for ref in refs]


def test_training_reports_its_progress(serpentine_model):
    model, _, _ = serpentine_model
    steps = model.training["_progress"]
    stages = {stage for stage, _, _ in steps}
    assert {"L1 path", "fold"} <= stages
    for stage in stages:
        done = [d for s, d, _ in steps if s == stage]
        total = {t for s, _, t in steps if s == stage}
        assert len(total) == 1 and done == sorted(done) and done[-1] == total.pop()


def _with_ranker(model: Model, parts: list[TaskSet], demos: dict) -> dict:
    """The model's file with its decoding switched to a ranker fitted on the demos."""
    names = tuple(model.spec.names)
    spec = FeatureSpec(names)
    data = [
        step_choices(ts.part_id, compile_part(ts, spec), np.stack(demos[ts.part_id]),
                     HISTORY_NAMES)
        for ts in parts
    ]  # fmt: skip
    record = dict(model.to_dict())
    record["training"] = dict(record["training"])
    record["training"]["decoding"] = {
        **record["training"]["decoding"],
        "policy": "ranker",
        "ranker": {"model": fit_ranker(data), "features": list(names),
                   "history": list(HISTORY_NAMES)},
    }  # fmt: skip
    return record


def test_a_ranker_model_file_round_trips_and_a_bad_one_is_named(serpentine_model, tmp_path):
    model, held, _ = serpentine_model
    rule = serpentine("x")
    parts = [grid(f"r{k}", 3, 4, jitter=0.03, seed=10 + k) for k in range(3)]
    demos = {ts.part_id: [rule_order(ts, rule)] for ts in parts}
    data = _with_ranker(model, parts, demos)
    loaded = Model.from_dict(data, source="m.json")
    result = sequence_part(loaded, held[0])
    assert result.method == "ranker"
    path = tmp_path / "m.json"
    loaded.save(path)
    again = Model.load(path)
    np.testing.assert_array_equal(
        sequence_part(again, held[0]).orders[0].order, result.orders[0].order
    )
    data["training"]["decoding"]["ranker"] = {**data["training"]["decoding"]["ranker"],
                                              "model": "not a tree"}  # fmt: skip
    with pytest.raises(ModelFileError, match=r"training\.decoding\.ranker\.model"):
        Model.from_dict(data, source="m.json")


def test_a_version_1_model_file_still_loads_and_an_unknown_version_is_named(serpentine_model):
    model, held, _ = serpentine_model
    data = model.to_dict()
    old = {**data, "format_version": 1, "training": {**data["training"], "decoding": {
        "policy": "plan", "step_weights": None, "demo_accuracy": None}}}  # fmt: skip
    loaded = Model.from_dict(old, source="old.json")
    assert sequence_part(loaded, held[0]).method in ("exact", "beam")
    with pytest.raises(ModelFileError, match="format_version"):
        Model.from_dict({**data, "format_version": 3}, source="new.json")


def test_the_start_decision_list_takes_the_first_key_and_breaks_its_ties_with_the_second():
    from sequencing.start import SECOND_KEY, StartData, StartWeights

    rng = np.random.default_rng(3)
    parts, demos = [], {}
    for k in range(4):  # start at the highest band, among its tasks at the lowest depth
        ts = grid(f"d{k}", 3, 3 + k)
        band, depth = rng.integers(0, 3, ts.n).astype(float), rng.random(ts.n)
        ts = TaskSet(**{**ts.__dict__, "attributes": {"band": band, "depth": depth}})
        top = np.flatnonzero(band == band.max())
        parts.append(ts)
        demos[ts.part_id] = np.array([[top[np.argmin(depth[top])]]])
    data = StartData(parts, demos, list(demos), ["band", "depth"])
    assert data.choices == len(data.path) + 1
    w = data.fit_list(list(demos))
    np.testing.assert_array_equal(data.fit_at(list(demos), 0).weights, w.weights)  # list first
    keys = {n: v for n, v in zip(data.names, w.weights, strict=True) if v}
    assert data.hits(list(demos), w) == (4.0, 4)
    assert len(keys) == 2 and sorted(map(abs, keys.values())) == [SECOND_KEY, 1.0], keys
    record = data.record(w, 0, [0.0] * data.choices)
    assert record["kind"] == "decision list"
    assert [start_task(record, ts) for ts in parts] == [int(demos[t.part_id][0, 0]) for t in parts]
    # all weights zero ties every task: a guess, counted as the chance of it
    right, count = data.hits(list(demos), StartWeights(np.zeros(len(data.names))))
    assert count == 4 and right == pytest.approx(sum(1 / ts.n for ts in parts))


def test_the_rankers_keys_learn_a_tool_band_then_the_nearest_and_order_a_new_part_by_it():
    """A weighted sum cannot keep a band first and the nearest within it; priority keys can."""
    from sequencing.decoding import decode
    from sequencing.ranker import Key, fit_keys, key_levels, load_ranker, ranker_scorer
    from sequencing.simulate.rules import tool_then_nearest

    rng = np.random.default_rng(5)
    parts = []
    for k in range(5):
        ts = grid(f"t{k}", 4, 5, jitter=0.2, seed=20 + k)
        tools = tuple(str(t) for t in rng.choice(["a-drill", "b-drill"], ts.n))
        parts.append(TaskSet(**{**ts.__dict__, "tools": tools}))
    spec, rule = FeatureSpec(("travel", "tool_change", "axis_sweep")), tool_then_nearest()
    data = [
        step_choices(ts.part_id, compile_part(ts, spec), rule_order(ts, rule)[None],
                     HISTORY_NAMES)
        for ts in parts[:4]
    ]  # fmt: skip
    keys = fit_keys(data)
    names = (*spec.layout, *HISTORY_NAMES)
    first = keys[0]
    assert (names[first.column], first.sign) == ("tool_change", -1.0), keys
    assert names[keys[1].column] in ("travel", "travel_rank") and keys[1].sign == -1.0, keys
    # in turn: the first key keeps the lowest values of its column, the next the nearest of them
    x = np.array([[[0.0, 0.5], [0.0, 0.2], [1.0, 0.1]]])
    levels = key_levels((Key(0, -1.0, 0.0), Key(1, -1.0, 0.0)), x, np.ones((1, 3), bool))
    np.testing.assert_array_equal(levels, [[1.0, 2.0, 0.0]])
    ranker = load_ranker(fit_ranker(data))
    assert ranker.keys == keys
    held = parts[4]
    part = compile_part(held, spec)
    ref = rule_order(held, rule)
    order = decode(part, HISTORY_NAMES, ranker_scorer(ranker, part.n_active), 1, int(ref[0]))
    np.testing.assert_array_equal(order, ref)


def test_the_key_searchs_hits_within_a_top_equal_those_over_every_row():
    """`hits_within` (the key search's shortcut) gives the figures of narrowing every row,
    on steps of random candidates with tied values, for tops of every key and tolerance."""
    from sequencing.choices import Choices
    from sequencing.ranker import _Steps

    rng = np.random.default_rng(3)
    blocks = [rng.integers(0, 4, (int(rng.integers(2, 9)), 5)) / 3.0 for _ in range(40)]
    chosen = [int(rng.integers(len(b))) for b in blocks]
    steps = _Steps.of([Choices.stack("p", blocks, chosen, 5)])
    every = np.arange(steps.values.shape[1])
    first = steps.narrow(np.ones(len(steps.values), bool), every)
    for k in every:
        expected = steps.hits(steps.narrow(first[:, k], every))
        np.testing.assert_array_equal(steps.hits_within(first[:, k]), expected)
