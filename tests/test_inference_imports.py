"""Inference of a linear model loads neither torch nor scipy nor LightGBM's package (issue 29,
item 2).

`cellseq sequence`, `propose` and `ask`, and the PlanSequence job a gRPC worker runs, each
in a fresh interpreter with the linear model trained for the feedback tests (a real fit:
step model, start model, decoding record, posterior) and with a model whose decoding is the
ranker; afterwards the interpreter reports which of those it imported (a ranker scores through
LightGBM's C API, `sequencing.lgbmtrees`). An MLP model must load torch (the check can fail).
The seconds and the memory are measured by tests/bench/bench_inference.py.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from robots import EXAMPLE_CELLS as CELLS

PLATE_F = CELLS / "parts" / "plates" / "plate-f.yaml"  # 60 tasks: beam search and refinement
HEAVY = ("torch", "scipy", "lightgbm")  # each costs 0.2-5 s to import
# Prints, at exit, which of HEAVY were imported.
REPORT = (
    "import atexit, sys\natexit.register(lambda: print('HEAVY=' + ','.join(sorted("
    f"{{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))))"
)
CLI = REPORT + "\nsys.argv = ['cellseq', *sys.argv[1:]]\nfrom service.cli.app import main\nmain()\n"


def heavy_loaded(code: str, args: list[str], env: dict[str, str] | None = None) -> set[str]:
    """Which of HEAVY running ``code`` with ``args`` imported; it must exit 0."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, env=env
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("HEAVY="), proc.stdout[-2000:]
    return set(filter(None, last.removeprefix("HEAVY=").split(",")))


@pytest.fixture(scope="module")
def stored(feedback_store, tmp_path_factory) -> tuple[Path, Path]:
    """A copy of the feedback store (the linear model plates@1, parts plate-b and plate-h)
    and that model as a file."""
    from service.store import load_model, open_store

    folder = tmp_path_factory.mktemp("inference")
    db = folder / "cellseq.db"
    shutil.copy(feedback_store, db)
    store = open_store(f"sqlite:///{db}")
    try:
        model = load_model(store, "plates")
    finally:
        store.close()
    assert model.reward.kind == "linear"
    path = folder / "plates.model.json"
    model.save(path)
    return db, path


@pytest.mark.parametrize("decoding", [[], ["--decoding", "plan"]], ids=["own", "plan"])
def test_sequence_of_a_60_task_part_loads_nothing_heavy(stored, decoding) -> None:
    _, model = stored
    args = ["sequence", "--part", str(PLATE_F), "--model", str(model), "--json", *decoding]
    assert not heavy_loaded(CLI, args)


@pytest.fixture(scope="module")
def ranker_model(stored, tmp_path_factory) -> Path:
    """The linear model with a ranker as its decoding: LightGBM LambdaRank trees over the
    model's candidate columns and the share done (what `fit_ranker` writes), fitted on random
    steps here: this measures imports, not orders."""
    import lightgbm
    import numpy as np

    record = json.loads(stored[1].read_text())
    names = list(record["features"]["names"])
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, len(names) + 1))
    y = (x[:, 0] > 0.5).astype(float)
    params = {"objective": "lambdarank", "num_leaves": 7, "verbose": -1, "seed": 0}
    booster = lightgbm.train(params, lightgbm.Dataset(x, y, group=[10] * 40), num_boost_round=10)
    trees = json.dumps({"keys": [], "trees": booster.model_to_string()})
    decoding = record["training"].setdefault("decoding", {})
    decoding.update(policy="ranker", ranker={"model": trees, "features": names, "history": []})
    path = tmp_path_factory.mktemp("ranker") / "ranker.model.json"
    path.write_text(json.dumps(record))
    return path


@pytest.mark.parametrize("decoding", [[], ["--decoding", "plan"]], ids=["ranker", "plan"])
def test_a_ranker_models_sequence_loads_nothing_heavy(ranker_model, decoding) -> None:
    args = ["sequence", "--part", str(PLATE_F), "--model", str(ranker_model), "--json"]
    assert not heavy_loaded(CLI, [*args, *decoding])


@pytest.mark.parametrize(
    "command", [["sequence"], ["propose", "-k", "3"], ["ask"]], ids=lambda c: c[0]
)
def test_stored_part_and_model_load_nothing_heavy(stored, command) -> None:
    db, _ = stored  # plate-b: 10 tasks, so the exact pass runs
    args = [*command, "--part", "plate-b", "--model", "plates", "--db", str(db), "--json"]
    assert not heavy_loaded(CLI, args)


def test_plan_sequence_job_loads_nothing_heavy(stored, tmp_path) -> None:
    """The job a worker runs for PlanSequence (the server's forkserver preloads the learner
    for training requests, so this is the job's own need, not the worker's)."""
    _, model = stored
    (tmp_path / "models").mkdir()
    shutil.copy(model, tmp_path / "models" / "plates.json")
    code = REPORT + (
        "\nfrom service.grpc.gen import planner_pb2 as pb\n"
        "from service.grpc.jobs import plan_sequence\n"
        "req = pb.PlanSequenceRequest(part=pb.PartSource(path=sys.argv[1]),\n"
        "    model=pb.ModelSource(path='plates.json'))\n"
        "reply = pb.PlanSequenceResponse.FromString(\n"
        "    plan_sequence(req.SerializeToString(), None, lambda _: None))\n"
        "assert len(reply.orders[0].task_ids) == 60, reply\n"
    )
    env = {
        "PATH": "/usr/bin:/bin",
        "CELLSEQ_PARTS_DIR": str(CELLS / "parts"),
        "CELLSEQ_MODELS_DIR": str(tmp_path / "models"),
        "CELLSEQ_DATA_DIR": str(tmp_path),
    }
    # the jobs module serves motion too (trimesh imports scipy), preloaded by every worker
    assert "torch" not in heavy_loaded(code, ["plates/plate-f.yaml"], env)


def test_an_mlp_model_loads_torch(stored, tmp_path) -> None:
    """The MLP is a torch module: reading its model file imports torch, so the check above
    sees torch when it is loaded."""
    from sequencing.model import Model
    from sequencing.trainable import MLPReward

    linear = Model.load(stored[1])
    n_pair, n_set = len(linear.spec.pair_names), len(linear.spec.set_names)
    path = tmp_path / "mlp.model.json"
    Model(spec=linear.spec, reward=MLPReward(n_pair, n_set, 4)).save(path)
    assert json.loads(path.read_text())["reward"]["kind"] == "mlp"
    args = ["sequence", "--part", str(PLATE_F), "--model", str(path), "--json"]
    assert "torch" in heavy_loaded(CLI, args)
