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


def _with_step_records(model) -> dict:
    """The model's file with a step model, its posterior and one part's offset, as a refit
    writes them (`offsets.shared_record`, `PartOffset.record`)."""
    data = model.to_dict()
    names = list(model.spec.layout)
    data["training"]["decoding"] = {
        "policy": "steps",
        "step_weights": {**model.weights, "straight": 0.5},
        "step_posterior": {
            "method": "test",
            "names": names[:2],
            "precision": [[1.0, 0.0], [0.0, 1.0]],
            "rationality": 1.0,
        },
        "step_offsets": {
            "p0": {
                "fingerprint": "abc",
                "weights": {names[0]: 0.1, "straight": -0.2},
                "preference_weight": 8.0,
                "honoured": {"factors": 1, "decidable": 1},
                "precision": [[2.0, 0.0], [0.0, 2.0]],
            }
        },
    }
    return data


def test_stored_step_posterior_and_offsets_are_read_and_checked(trained, tmp_path):
    """What a refit stores for the step model's decoding and questions is checked when the
    file is read, each problem naming its field."""
    good = _with_step_records(trained[1])
    assert Model.from_dict(good).training["decoding"]["step_offsets"]["p0"]["fingerprint"]
    at = "training.decoding"
    edits = [
        (lambda d: d["step_posterior"].update(names=["nope"]), f"{at}.step_posterior.names"),
        (lambda d: d["step_posterior"].update(precision=[[1.0]]), f"{at}.step_posterior.precision"),
        (lambda d: d["step_posterior"].update(rationality=0), f"{at}.step_posterior.rationality"),
        (lambda d: d.update(step_offsets=[1]), f"{at}.step_offsets"),
        (lambda d: d["step_offsets"]["p0"].pop("fingerprint"), f"{at}.step_offsets.p0.fingerprint"),
        (
            lambda d: d["step_offsets"]["p0"]["weights"].update(straight=float("nan")),
            f"{at}.step_offsets.p0.weights",
        ),
        (
            lambda d: d["step_offsets"]["p0"]["weights"].update(travle=1.0),
            f"{at}.step_offsets.p0.weights",
        ),
        (
            lambda d: d["step_offsets"]["p0"].update(precision=[[1.0, "x"], [0.0, 1.0]]),
            f"{at}.step_offsets.p0.precision",
        ),
        (
            lambda d: d["step_offsets"]["p0"].pop("preference_weight"),
            f"{at}.step_offsets.p0.preference_weight",
        ),
        (lambda d: d.update(policy="plan", step_weights=None), f"{at}.step_posterior"),
    ]
    for edit, field in edits:
        data = _with_step_records(trained[1])
        edit(data["training"]["decoding"])
        path = tmp_path / "bad.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ModelFileError, match=re.escape(f"bad.json: field '{field}'")):
            Model.load(path)
