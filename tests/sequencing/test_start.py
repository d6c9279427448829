"""The start model's columns: the part's own frame (long and short side), the bands at a
source's extremes, and the decision list that reads them on parts turned either way."""

from __future__ import annotations

import numpy as np

from sequencing import TaskSet
from sequencing.start import SECOND_KEY, StartData, StartWeights, sides, start_names, start_task


def _holes(part_id: str, xy: np.ndarray) -> TaskSet:
    n = len(xy)
    return TaskSet(
        part_id=part_id,
        ids=tuple(f"h{i}" for i in range(n)),
        positions=np.column_stack([xy, np.zeros(n)]),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=("drill",) * n,
        kinds=("drill",) * n,
        adjacency=np.zeros((n, n), dtype=bool),
        precedence=np.zeros((n, n), dtype=bool),
    )


def _short_first_column(part_id: str, cols: int, rows: int, missing: int, turned: bool) -> TaskSet:
    """A cols × rows grid of unit pitch, long along x (along y when `turned`), whose first
    column (lowest along the long side) lacks its `missing` lowest holes: the task nearest
    the box's lower left corner is then in the second column, not the first."""
    c, r = np.divmod(np.arange(cols * rows), rows)
    keep = ~((c == 0) & (r < missing))
    xy = np.column_stack([c, r])[keep].astype(float)
    return _holes(part_id, xy[:, ::-1] if turned else xy)


def _first_column_lowest(ts: TaskSet) -> int:
    """The demonstrator: the first column along the long side, its lowest hole across."""
    coords, _ = sides(ts)
    column = np.flatnonzero(coords[:, 0] <= coords[:, 0].min() + 1e-9)
    return int(column[np.argmin(coords[column, 1])])


def test_sides_are_the_boxs_long_and_short_side_whichever_way_the_part_is_turned():
    ts = _short_first_column("a", 6, 3, 0, turned=False)
    coords, band = sides(ts)
    turned, turned_band = sides(_short_first_column("b", 6, 3, 0, turned=True))
    np.testing.assert_allclose(coords, turned)  # the same holes in the part's own frame
    np.testing.assert_allclose(band, turned_band)
    # half a unit pitch on sides of 5 and 2 pitches
    np.testing.assert_allclose(band, [0.5 / 5, 0.5 / 2])
    assert coords[:, 0].max() == 1.0 and coords[:, 1].max() == 1.0


def test_the_start_learns_the_first_column_along_the_long_side_on_parts_turned_either_way():
    shapes = ((5, 4, 1), (6, 5, 3), (7, 6, 2), (8, 4, 3), (6, 3, 2))  # cols, rows, missing
    parts = [
        _short_first_column(f"p{k}", c, r, m, turned=k % 2 == 1)
        for k, (c, r, m) in enumerate(shapes)
    ]
    demos = {ts.part_id: np.array([[_first_column_lowest(ts)]]) for ts in parts}
    data = StartData(parts, demos, list(demos), ["@x", "@y"])
    w = data.fit_list(list(demos))
    assert data.hits(list(demos), w) == (5.0, 5)
    record = data.record(w, 0, [0.0] * data.choices)
    assert record is not None and record["kind"] == "decision list"
    assert set(record["weights"]) <= set(start_names(record["first"]))
    # neither the corner nearest the box's origin nor x or y alone: the long side's band
    for k, turned in ((7, False), (8, True)):
        held = _short_first_column(f"h{k}", k, 5, 2, turned)
        assert start_task(record, held) == _first_column_lowest(held)
        xy = held.positions[:, :2]
        assert int(np.argmin(np.linalg.norm(xy - xy.min(axis=0), axis=1))) != start_task(
            record, held
        )


def test_a_band_holds_the_tasks_within_its_width_of_the_extreme_and_a_lone_task_is_its_own():
    from sequencing.start import start_columns

    values = np.array([[0.0], [0.2], [0.5], [1.0]])
    side = np.zeros((4, 2))
    cols = start_columns(values, side, np.zeros(2), np.zeros((4, 4)))
    names = start_names(["first:q"])
    col = dict(zip(names, cols.T, strict=True))
    np.testing.assert_array_equal(col["lower:q"], [1, 1, 0, 0])  # within a fifth of the range
    np.testing.assert_array_equal(col["upper:q"], [0, 0, 0, 1])
    np.testing.assert_array_equal(col["bottom:q"], [1, 0, 0, 0])
    lone = start_columns(values[:1], side[:1], np.zeros(2), np.zeros((1, 4)))
    assert lone[0, names.index("top:q")] == lone[0, names.index("upper:q")] == 1.0


def _ring_part(part_id: str, rng: np.random.Generator, band_holds: str) -> TaskSet:
    """Points round the box's centre (0.5, 0.5), one at it (task 0); the next two at radii
    0.2 and 0.2 + 1e-5 (a gap a second key must still tell), then seven farther out. `band`
    is 1 on the centre's point and those two ("centre"), on the two and the farthest
    ("ring": the nearest of all is out of the band), or on the farthest alone ("lone")."""
    angles = rng.uniform(0, 2 * np.pi, 9)
    radii = np.r_[0.2, 0.2 + 1e-5, rng.uniform(0.25, 0.45, 7)]
    xy = np.r_[[[0.5, 0.5]], 0.5 + radii[:, None] * np.c_[np.cos(angles), np.sin(angles)]]
    xy = np.r_[xy, [[0.0, 0.0], [1.0, 1.0]]]  # the box's corners: its centre stays (0.5, 0.5)
    far = 2 + int(np.argmax(radii[2:]))
    band = np.zeros(len(xy))
    band[{"centre": [0, 1, 2], "ring": [1, 2, far], "lone": [far]}[band_holds]] = 1.0
    ts = _holes(part_id, xy)
    return TaskSet(**{**ts.__dict__, "attributes": {"band": band}})


def test_a_lists_second_key_tells_tasks_a_hair_apart_and_is_the_value_not_its_extreme():
    """Start in the band, nearest the centre among it. On the training parts the band holds
    one task, or the nearest of all: 'the nearest of all' (bottom:@centre) fits as well as
    'the nearest among them' (the value) as the second key; the value is kept, right on a
    part whose nearest of all is out of the band, where it tells two tasks 1e-5 apart (a
    score tie scaled to the second key's weight)."""
    rng = np.random.default_rng(7)
    parts = [_ring_part(f"r{k}", rng, "lone" if k % 2 else "centre") for k in range(4)]
    demos = {ts.part_id: np.array([[int(np.argmax(ts.attributes["band"]))]]) for ts in parts}
    data = StartData(parts, demos, list(demos), ["band", "@centre"])
    w = data.fit_list(list(demos))
    assert data.hits(list(demos), w) == (4.0, 4)
    keys = {n: float(v) for n, v in zip(data.names, w.weights, strict=True) if v}
    assert len(keys) == 2 and keys["first:@centre"] == -SECOND_KEY, keys
    record = data.record(w, 0, [0.0] * data.choices)
    held = _ring_part("held", rng, "ring")
    assert start_task(record, held) == 1  # the band's nearest to the centre, by 1e-5
    tight = StartData([held], {"held": np.array([[1]])}, ["held"], ["band", "@centre"])
    assert tight.hits(["held"], w) == (1.0, 1)  # a hit, not half of one


def _open_part(part_id: str, rng: np.random.Generator) -> tuple[TaskSet, int]:
    """Random points and an `open` attribute; the demonstrator starts among the tasks with
    `open` at most 0.4 (the habit's bound, neither the part's least open task nor a fixed
    share of its range), at the one nearest the box's centre: (part, its first task)."""
    n = 30
    xy = rng.uniform(0, 1, (n, 2))
    xy[:2] = [[0.0, 0.0], [1.0, 1.0]]  # the box is the unit square on every part
    openness = np.r_[0.0, 1.0, rng.uniform(0, 1, n - 2)]  # its range 0 to 1: unscaled
    ts = TaskSet(**{**_holes(part_id, xy).__dict__, "attributes": {"open": openness}})
    inside = np.flatnonzero(openness <= 0.4)
    centre = np.linalg.norm(xy - 0.5, axis=1)
    return ts, int(inside[np.argmin(centre[inside])])


def test_a_bounded_first_key_learns_the_demos_bound_and_the_nearest_the_centre_within_it():
    rng = np.random.default_rng(11)
    made = [_open_part(f"o{k}", rng) for k in range(6)]
    parts = [ts for ts, _ in made]
    demos = {ts.part_id: np.array([[first]]) for ts, first in made}
    quantities = ["open", "@centre"]
    data = StartData(parts, demos, list(demos), quantities)
    keys = list(demos)
    w = data.fit_list(keys)
    assert data.hits(keys, w) == (6.0, 6)
    weights = {n: float(v) for n, v in zip(data.names, w.weights, strict=True) if v}
    assert weights == {"atmost:open": 1.0, "first:@centre": -SECOND_KEY}, weights
    # the bound is a demo's own first-task value, the loosest that fits them all
    assert w.bounds["atmost:open"] == max(ts.attributes["open"][f] for ts, f in made)
    # no list of unbounded columns gets them all: the lowest `open`, the nearest the centre
    plain = StartData(parts, demos, keys, quantities)
    for name in ("bottom:open", "first:@centre"):
        v = np.zeros(len(plain.names))
        v[plain.names.index(name)] = -1.0 if name.startswith("first:") else 1.0
        assert plain.hits(keys, StartWeights(v))[0] < 6
    record = data.record(w, 0, [0.0] * data.choices)
    assert record is not None and record["bounds"] == w.bounds
    held = [_open_part(f"h{k}", rng) for k in range(8)]
    right = sum(start_task(record, ts) == first for ts, first in held)
    assert right >= 7, right  # a held-out part whose tasks all lie far from 0.4 may miss


def test_a_bounded_column_without_its_bound_is_named():
    import pytest

    rng = np.random.default_rng(2)
    ts, _ = _open_part("o", rng)
    record = {"first": ["first:open"], "weights": {"atmost:open": 1.0}, "kind": "decision list"}
    with pytest.raises(ValueError, match=r"training\.decoding\.start\.bounds.*atmost:open"):
        start_task(record, ts)
    with pytest.raises(ValueError, match=r"training\.decoding\.start\.bounds"):
        start_task({**record, "bounds": {"atmost:open": "high"}}, ts)
    assert start_task({**record, "bounds": {"atmost:open": 2.0}}, ts) is not None


def test_a_folds_refit_of_a_bounded_list_fits_its_own_bound():
    from sequencing.foldfit import refit_decoders

    rng = np.random.default_rng(11)
    made = [_open_part(f"o{k}", rng) for k in range(6)]
    parts = [ts for ts, _ in made]
    demos = {ts.part_id: np.array([[first]]) for ts, first in made}
    data = StartData(parts, demos, list(demos), ["open", "@centre"])
    record = data.record(data.fit_list(list(demos)), 0, [0.0] * data.choices)
    assert record is not None
    few = parts[:3]  # the first three parts' demos alone: their own loosest bound
    orders = {  # whole orders, as a model's demos are: the first task, then the rest
        ts.part_id: np.array([[f, *(j for j in range(ts.n) if j != f)]]) for ts, f in made[:3]
    }
    refit = refit_decoders({"start": record}, few, orders)
    bound = max(ts.attributes["open"][f] for ts, f in made[:3])
    assert refit["start"]["bounds"] == {"atmost:open": bound} != record["bounds"]
    assert [start_task(refit["start"], ts) for ts in few] == [f for _, f in made[:3]]


# training.decoding.start as the code before `StartWeights` became a dataclass wrote it (the
# ndarray subclass, commit f580875), for `_open_part`'s six parts of default_rng(11): a
# decision list with a bound, in a model file of format_version 2 (`Model.save`'s indent)
OLD_START_RECORD = """{
  "first": [
    "first:open",
    "first:@centre"
  ],
  "weights": {
    "atmost:open": 1.0,
    "first:@centre": -1e-06
  },
  "bounds": {
    "atmost:open": 0.3722558832875904
  },
  "kind": "decision list",
  "strength": 0.0,
  "path": [
    1.2998673672393635,
    0.3750637056816174,
    0.10822087457921604,
    0.03122604911452627,
    0.009009963623876216,
    0.0025997347344787268
  ],
  "cv_first_task": [
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0
  ]
}"""


def test_a_model_file_written_before_start_weights_were_a_dataclass_loads_and_starts_the_same(
    tmp_path,
):
    import json

    from sequencing.model import Model

    rng = np.random.default_rng(11)
    made = [_open_part(f"o{k}", rng) for k in range(6)]
    file = tmp_path / "old.json"
    model = Model.linear({"travel": 1.0}).to_dict()
    model["training"] = {"decoding": {"policy": "plan", "start": json.loads(OLD_START_RECORD)}}
    file.write_text(json.dumps(model, indent=2) + "\n")
    loaded = Model.load(file).training["decoding"]["start"]
    assert [start_task(loaded, ts) for ts, _ in made] == [f for _, f in made]
    # the same demos fitted now write the same record: the fields the weights and bounds
    # make byte for byte, in the same order (the path's strengths are the L1 path's numbers,
    # not this module's: close, to the last bits a machine's BLAS may round differently)
    demos = {ts.part_id: np.array([[first]]) for ts, first in made}
    data = StartData([ts for ts, _ in made], demos, list(demos), ["open", "@centre"])
    record = data.record(data.fit_list(list(demos)), 0, [0.0] * data.choices)
    assert record is not None and list(record) == list(loaded)
    exact = ("first", "weights", "bounds", "kind", "strength", "cv_first_task")
    assert json.dumps({k: record[k] for k in exact}, indent=2) == json.dumps(
        {k: loaded[k] for k in exact}, indent=2
    )
    np.testing.assert_allclose(record["path"], loaded["path"], rtol=1e-12)


def test_start_weights_keep_their_bounds_through_a_pickle_and_do_not_share_the_callers_array():
    import pickle

    import pytest

    w = np.array([1.0, 0.0, -1e-6])
    fitted = StartWeights(w, {"atmost:open": 0.25})
    w[0] = 5.0  # the caller's array, not the model's
    again = pickle.loads(pickle.dumps(fitted))
    np.testing.assert_array_equal(again.weights, [1.0, 0.0, -1e-6])
    assert again.bounds == {"atmost:open": 0.25}
    assert StartWeights(np.zeros(2)).bounds == {}
    with pytest.raises(ValueError, match="read-only"):
        fitted.weights[0] = 2.0
    with pytest.raises(ValueError, match="one weight a column"):
        StartWeights(np.zeros((2, 2)))
