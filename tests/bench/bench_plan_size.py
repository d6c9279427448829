"""Plan sizes against the API's limits: the example plates planned by PlanCell (CAD and
observed) and by ``cellseq plan``, each plan then sent to Validate as it is.

Prints one line per plan: tasks, result, plan_json and CellPlan sizes, whether Validate
took it and its cycle time beside the plan's (docs/api.md, "Responses" and "Limits").

Run: .venv/bin/python tests/bench/bench_plan_size.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "grpc"))
from grpctest import CELLS, UR5_CELL, running

from service.grpc.gen import planner_pb2 as pb

PLATES = ("plate-a", "plate-f")  # 24 and 60 tasks: the first and the largest plate
CELLSEQ = Path(sys.executable).parent / "cellseq"


def inline(part: Path) -> pb.CellSource:
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**yaml.safe_load(part.read_text()), "pose": doc["part"]["pose"]}
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def validated(client, part: Path, plan_json: str) -> str:
    reply = client.validate(pb.ValidateRequest(cell=inline(part), plan_json=plan_json), 600)
    return f"Validate valid={reply.valid} cycle {reply.cycle_time:.2f} s"


def main() -> None:
    with running(workers=1, queue_size=2) as (_, client), tempfile.TemporaryDirectory() as tmp:
        for name in PLATES:
            part = CELLS / "parts" / "plates" / f"{name}.yaml"
            for world in (pb.WORLD_MODEL_CAD, pb.WORLD_MODEL_OBSERVED):
                began = time.perf_counter()
                request = pb.PlanCellRequest(
                    cell=pb.CellSource(path=str(UR5_CELL)),
                    part=pb.PartSource(path=str(part)),
                    world=world,
                )
                plan = client.final_plan(request, timeout=900)
                took = time.perf_counter() - began
                print(
                    f"PlanCell {name} {pb.WorldModel.Name(world)}: {len(plan.order)} tasks, "
                    f"{pb.ResultCode.Name(plan.result_code)}, plan_json "
                    f"{len(plan.plan_json.encode()) / 1e6:.2f} MB, CellPlan "
                    f"{plan.ByteSize() / 1e6:.2f} MB ({took:.0f} s), cycle "
                    f"{plan.cycle_time:.2f} s; {validated(client, part, plan.plan_json)}",
                    flush=True,
                )
            out = Path(tmp) / f"{name}.plan.json"
            args = ["plan", "--cell", str(UR5_CELL), "--part", str(part), "--out", str(out)]
            subprocess.run([str(CELLSEQ), *args], check=True, capture_output=True)
            text = out.read_text()
            print(
                f"cellseq plan {name} (observed): {len(text.encode()) / 1e6:.2f} MB; "
                f"{validated(client, part, text)}",
                flush=True,
            )


if __name__ == "__main__":
    main()
