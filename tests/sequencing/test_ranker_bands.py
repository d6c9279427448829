"""Band keys: the ranker's keys may cut a quantity's own value into bands (`ranker`)."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing.choices import Choices
from sequencing.ranker import Key, band_columns, fit_keys, fit_ranker, key_levels, load_ranker

BANDS = ((0.1, 0.35), (0.45, 0.65), (0.75, 0.95))  # column 0's values, band by band


def _banded_steps(seed: int) -> list[Choices]:
    """Steps whose task done is the nearest (column 1, higher is nearer) among the candidates
    of the lowest band present on column 0: 'the inner tasks, then edges, then corners'."""
    rng = np.random.default_rng(seed)
    blocks, chosen = [], []
    for step in range(60):
        present = BANDS[step % 3 :]  # steps from every phase: all bands left, two, one
        rows = np.array([[rng.uniform(*band), rng.uniform()] for band in present for _ in range(4)])
        lowest = np.flatnonzero(rows[:, 0] < present[0][1] + 1e-9)
        blocks.append(rows)
        chosen.append(int(lowest[np.argmax(rows[lowest, 1])]))
    return [Choices.stack("p", blocks, chosen, 2)]


def test_a_band_key_finds_the_bands_then_the_nearest_breaks_ties():
    data = _banded_steps(0)
    keys = fit_keys(data, bands=np.array([True, False]))
    band, near = keys[0], keys[1]
    assert (band.column, band.sign) == (0, -1.0)
    assert len(band.cuts) == 2
    assert BANDS[0][1] < band.cuts[0] < BANDS[1][0] and BANDS[1][1] < band.cuts[1] < BANDS[2][0]
    assert (near.column, near.sign, near.cuts) == (1, 1.0, ())
    # every step's task done is the one candidate at the top of both keys
    for c in data:
        for s in range(c.steps):
            rows = c.x[c.starts[s] : c.starts[s + 1] if s + 1 < c.steps else len(c.x)]
            level = key_levels(keys, rows[None], np.ones((1, len(rows)), bool))[0]
            assert np.flatnonzero(level == level.max()).tolist() == [c.chosen_rows[s] - c.starts[s]]
    # without band columns no key has cuts, and none gets every step right
    assert not any(k.cuts for k in fit_keys(data))


def test_band_keys_survive_the_model_text_and_masks_are_checked():
    data = _banded_steps(1)
    bands = np.array([True, False])
    text = fit_ranker(data, rounds=5, keys=True, bands=bands)
    assert load_ranker(text).keys == fit_keys(data, bands=bands)
    with pytest.raises(ValueError, match="bands marks"):
        fit_keys(data, bands=np.array([True]))
    assert Key(0, -1.0, 0.0, (0.4,)).values(np.array([[0.3, 0.0], [0.5, 0.0]])).tolist() == [
        -0.0,
        -1.0,
    ]


def test_band_columns_are_the_quantities_own_values():
    names = ["value:@outline", "attr:@outline", "rank:curvature", "value:curvature", "travel"]
    assert band_columns(names).tolist() == [True, False, False, True, False]
