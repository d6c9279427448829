"""Models and plans in the store: versions, references, export, and training from stored demos."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from storetest import PLATES, counts, demo_lines, plates, write_jsonl
from typer.testing import CliRunner

from sequencing.beam import beam_search
from sequencing.model import Model
from sequencing.tasks import check_order
from sequencing.threads import set_torch_threads
from sequencing.trainconfig import TrainConfig
from sequencing.training import train
from service.cli.app import app
from service.store import (
    StoreError,
    get_part,
    list_models,
    load_model,
    load_training_data,
    open_store,
    save_model,
    save_plan,
)
from service.store.ingest import ingest
from service.tasksets import part_taskset

runner = CliRunner()
WEIGHTS = {"travel": -4.0, "tool_change": -1.5, "dist_to_done": -1.0}


def test_versions_are_never_overwritten(db_url: str):
    store = open_store(db_url)
    first, second = Model.linear(WEIGHTS), Model.linear({**WEIGHTS, "travel": -2.0})
    assert save_model(store, first, "plates", {"demos": 10}) == 1
    assert save_model(store, second, "plates", {"demos": 20}) == 2
    assert save_model(store, first, "molds") == 1
    assert load_model(store, "plates").weights == second.weights  # latest
    assert load_model(store, "plates@1").weights == first.weights
    assert [m.ref for m in list_models(store)] == ["molds@1", "plates@1", "plates@2"]
    with pytest.raises(StoreError, match=r"model 'plates@3' is not in the store \(versions: 1, 2"):
        load_model(store, "plates@3")
    for ref in ("plates@latest", "plates@²", "plates@" + "9" * 5000):  # int() refuses both
        with pytest.raises(StoreError, match="expected NAME or NAME@VERSION"):
            load_model(store, ref)
    store.close()


def test_train_from_the_store_then_sequence_a_stored_part(sqlite_url: str, tmp_path: Path):
    set_torch_threads()
    parts = [p for p in plates(8) if p.id in ("plate-b", "plate-h")]  # 16 tasks each: exact
    demos = write_jsonl(tmp_path / "d.jsonl", demo_lines(parts, 8))
    store = open_store(sqlite_url)
    ingest(store, demos, [PLATES[1], PLATES[7]])
    data = load_training_data(store)
    assert sorted(data.demos) == ["plate-b", "plate-h"] and data.summary["demos"] == 16
    assert data.summary["demonstrators"] == {"op-1": 8, "op-2": 8}
    for ts in data.tasksets:
        for order in data.demos[ts.part_id]:
            check_order(ts, order)
    config = TrainConfig(max_rounds=1, iters_per_round=3, seed=1)
    model = train(data.tasksets, data.demos, config)
    version = save_model(store, model, "plates", data.summary)
    loaded = load_model(store, f"plates@{version}")
    assert loaded.to_dict() | {"created_at": 0} == model.to_dict() | {"created_at": 0}
    ts = part_taskset(get_part(store, "plate-h"))
    best = beam_search(loaded, ts, width=8).orders[0]
    assert np.array_equal(best.order, beam_search(model, ts, width=8).orders[0].order)
    plan = save_plan(store, "plate-h", list(best.ids), "plates", best.score)
    assert plan == 1 and counts(sqlite_url)["plans"] == 1
    with pytest.raises(StoreError, match="part 'plate-x' is not in the store"):
        save_plan(store, "plate-x", [])
    store.close()


def test_models_commands(sqlite_url: str, tmp_path: Path):
    store = open_store(sqlite_url)
    save_model(store, Model.linear(WEIGHTS), "plates", {"demos": 3})
    save_model(store, Model.linear({**WEIGHTS, "travel": -1.0}), "plates", {"demos": 4})
    store.close()
    listed = runner.invoke(app, ["models", "list", "--db", sqlite_url, "--json"])
    assert [m["ref"] for m in json.loads(listed.stdout)] == ["plates@1", "plates@2"]
    shown = runner.invoke(app, ["models", "show", "plates@1", "--db", sqlite_url, "--json"])
    assert json.loads(shown.stdout)["training_summary"] == {"demos": 3}
    out = tmp_path / "m.json"
    exported = runner.invoke(
        app, ["models", "export", "plates", "--out", str(out), "--db", sqlite_url]
    )
    assert exported.exit_code == 0 and "plates@2 -> " in exported.stdout
    assert Model.load(out).weights["travel"] == -1.0
    missing = runner.invoke(app, ["models", "show", "boxes", "--db", sqlite_url])
    assert missing.exit_code == 2 and "model 'boxes' is not in the store" in missing.stderr
