"""Model file format: JSON round trip, and errors that name the file and the field."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch
from seqtest import HIDDEN, order_totals

from sequencing.model import FORMAT_VERSION, Model, ModelFileError
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.simulate.synthetic import random_plate
from sequencing.trainconfig import TrainConfig
from sequencing.training import train


@pytest.fixture(scope="module")
def trained():
    rng = np.random.default_rng(8)
    parts = [random_plate(rng, 2, 4, f"p{i}") for i in range(2)]
    demos = {p.part_id: list(Demonstrator(HIDDEN).sample(p, 6, rng)) for p in parts}
    linear = train(parts, demos, TrainConfig(features=tuple(HIDDEN), max_rounds=2))
    mlp = train(
        parts,
        demos,
        TrainConfig(
            features=tuple(HIDDEN), reward="mlp", hidden=4, max_rounds=1, iters_per_round=3
        ),
    )
    return parts[0], linear, mlp


@pytest.mark.parametrize("kind", ["linear", "mlp"])
def test_save_load_round_trip_gives_the_same_rewards(trained, kind, tmp_path):
    part, linear, mlp = trained
    model = linear if kind == "linear" else mlp
    path = tmp_path / "model.json"
    model.save(path)
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    assert data["features"]["names"] == list(HIDDEN)
    assert set(data["scaling"]) == set(HIDDEN)
    assert data["data"]["train_demos"] + data["data"]["validation_demos"] == 12
    assert data["training"]["rounds"] >= 1
    loaded = Model.load(path)
    orders = np.stack([np.random.default_rng(i).permutation(part.n) for i in range(5)])
    with torch.no_grad():
        before = order_totals(model.compile(part), model.reward, orders)
        after = order_totals(loaded.compile(part), loaded.reward, orders)
    torch.testing.assert_close(before, after, rtol=0, atol=0)
    assert loaded.training == model.training and loaded.data == model.data


def _corrupt(tmp_path, model, edit):
    data = model.to_dict()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.pop("reward"), "reward"),
        (lambda d: d.update(format_version=99), "format_version"),
        (lambda d: d["reward"]["weights"].pop("travel"), "reward.weights"),
        (lambda d: d["reward"].update(kind="tree"), "reward.kind"),
        (lambda d: d["features"].update(names=["travle"]), "features.names"),
        (lambda d: d["features"]["config"].pop("exact_limit"), "features.config.exact_limit"),
    ],
)
def test_bad_file_names_the_file_and_field(trained, tmp_path, edit, field):
    path = _corrupt(tmp_path, trained[1], edit)
    with pytest.raises(ModelFileError, match=re.escape(f"bad.json: field '{field}'")):
        Model.load(path)


def test_bad_mlp_parameters_and_non_json_are_reported(trained, tmp_path):
    path = _corrupt(tmp_path, trained[2], lambda d: d["reward"]["parameters"].pop("b1"))
    with pytest.raises(ModelFileError, match=re.escape("field 'reward.parameters'")):
        Model.load(path)
    path.write_text("{not json")
    with pytest.raises(ModelFileError, match=re.escape("bad.json: not JSON")):
        Model.load(path)
    with pytest.raises(ModelFileError, match="cannot read"):
        Model.load(tmp_path / "missing.json")
