"""LightGBM's C API scores (sequencing.lgbmtrees) against LightGBM's Python package."""

from __future__ import annotations

import subprocess
import sys

import lightgbm
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sequencing.lgbmtrees import Trees

COLUMNS = 6


@pytest.fixture(scope="module")
def booster() -> lightgbm.Booster:
    """A LambdaRank model over random queries, with a NaN column, as the ranker fits one."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(600, COLUMNS))
    x[rng.random(600) < 0.1, 2] = np.nan
    y = (x[:, 0] + 0.5 * np.nan_to_num(x[:, 2]) > 0.8).astype(float)
    params = {"objective": "lambdarank", "num_leaves": 7, "verbose": -1, "seed": 0}
    return lightgbm.train(params, lightgbm.Dataset(x, y, group=[20] * 30), num_boost_round=25)


@settings(max_examples=60, deadline=None)
@given(
    rows=arrays(
        np.float64,
        st.tuples(st.integers(1, 40), st.just(COLUMNS)),
        elements=st.one_of(st.floats(-5, 5), st.just(np.nan)),
    )
)
def test_scores_are_lightgbms_own(booster: lightgbm.Booster, rows: np.ndarray) -> None:
    trees = Trees(booster.model_to_string())
    assert np.array_equal(trees.predict(rows), booster.predict(rows, num_threads=1))


def test_a_model_reads_its_columns_and_scores_no_rows(booster: lightgbm.Booster) -> None:
    trees = Trees(booster.model_to_string())
    assert trees.num_feature() == booster.num_feature() == COLUMNS
    assert trees.predict(np.zeros((0, COLUMNS))).shape == (0,)
    fortran = np.asfortranarray(np.random.default_rng(1).normal(size=(9, COLUMNS)))
    assert np.array_equal(trees.predict(fortran), booster.predict(fortran))


def test_bad_input_is_a_value_error_with_lightgbms_reason(booster: lightgbm.Booster) -> None:
    with pytest.raises(ValueError, match=r"(?i)model"):
        Trees("not a model")
    trees = Trees(booster.model_to_string())
    with pytest.raises(ValueError, match="number of features"):
        trees.predict(np.zeros((3, COLUMNS + 1)))
    with pytest.raises(ValueError, match="rows × columns"):
        trees.predict(np.zeros(COLUMNS))


def test_a_model_of_several_classes_is_refused() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(90, 3)), np.arange(90) % 3
    params = {"objective": "multiclass", "num_class": 3, "verbose": -1}
    multi = lightgbm.train(params, lightgbm.Dataset(x, y), num_boost_round=2)
    with pytest.raises(ValueError, match="3 classes"):
        Trees(multi.model_to_string())


def test_scoring_imports_neither_lightgbms_package_nor_scipy(booster: lightgbm.Booster) -> None:
    code = (
        "import sys, numpy as np; from sequencing.lgbmtrees import Trees; "
        "t = Trees(sys.stdin.read()); t.predict(np.zeros((2, t.num_feature()))); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('lightgbm', 'scipy')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=booster.model_to_string(),
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "[]"
