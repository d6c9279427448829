"""Inference of a linear model loads no torch (issue 29, item 2).

`cellseq sequence`, `propose` and `ask`, and the PlanSequence job a gRPC worker runs, each
in a fresh interpreter with the linear model trained for the feedback tests (a real fit:
step model, start model, decoding record, posterior); afterwards the interpreter reports
whether torch was imported. An MLP model must load it (the check can fail). The seconds
and the memory are measured by tests/bench/bench_inference.py.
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
# Prints, at exit, whether torch was imported.
REPORT = "import atexit, sys\natexit.register(lambda: print(f\"TORCH={'torch' in sys.modules}\"))"
CLI = REPORT + "\nsys.argv = ['cellseq', *sys.argv[1:]]\nfrom service.cli.app import main\nmain()\n"


def torch_loaded(code: str, args: list[str], env: dict[str, str] | None = None) -> bool:
    """Whether running ``code`` with ``args`` imported torch; it must exit 0."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, env=env
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout.strip().splitlines()[-1] == "TORCH=True"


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
def test_sequence_of_a_60_task_part_loads_no_torch(stored, decoding) -> None:
    _, model = stored
    args = ["sequence", "--part", str(PLATE_F), "--model", str(model), "--json", *decoding]
    assert not torch_loaded(CLI, args)


@pytest.mark.parametrize(
    "command", [["sequence"], ["propose", "-k", "3"], ["ask"]], ids=lambda c: c[0]
)
def test_stored_part_and_model_load_no_torch(stored, command) -> None:
    db, _ = stored  # plate-b: 10 tasks, so the exact pass runs
    args = [*command, "--part", "plate-b", "--model", "plates", "--db", str(db), "--json"]
    assert not torch_loaded(CLI, args)


def test_plan_sequence_job_loads_no_torch(stored, tmp_path) -> None:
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
    assert not torch_loaded(code, ["plates/plate-f.yaml"], env)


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
    assert torch_loaded(CLI, args)
