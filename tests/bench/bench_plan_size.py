"""Plan sizes against the API's limits: the example plates planned by PlanCell (CAD and
observed) and by ``cellseq plan``, each plan then sent to Validate as it is.

One row per plan: tasks, plan_json and CellPlan sizes, Validate's verdict and cycle time
(docs/api.md, "Responses" and "Limits"); CAD plans meet the hidden obstacles, so Validate
finds them invalid as PlanCell's own validation did. The limits' verdicts are computed from
the largest sizes.

Run: .venv/bin/python tests/bench/bench_plan_size.py [--no-write]
(docs/benchmarks/operations.md, section plan-size)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml
from report import stamp, verdict, write_section

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "grpc"))
from grpctest import CELLS, UR5_CELL, running

from service.grpc.gen import planner_pb2 as pb
from service.grpc.inputs import MAX_PLAN_BYTES
from service.grpc.server import MAX_SEND_BYTES

SECTION = "plan-size"
AREA = "operations"
MODULES = (
    "service/grpc/convert.py",
    "service/grpc/inputs.py",
    "service/grpc/server.py",
    "service/planning/planfile.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
    "robots/trajectory.py",
)
PLATES = ("plate-a", "plate-f")  # 24 and 60 tasks: the first and the largest plate
CELLSEQ = Path(sys.executable).parent / "cellseq"
MB = 1e6


def inline(part: Path) -> pb.CellSource:
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**yaml.safe_load(part.read_text()), "pose": doc["part"]["pose"]}
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def validated(client, part: Path, plan_json: str) -> str:
    """Validate's verdict on the plan and its cycle time."""
    reply = client.validate(pb.ValidateRequest(cell=inline(part), plan_json=plan_json), 600)
    return f"{'valid' if reply.valid else 'invalid'} | {reply.cycle_time:.2f}"


def measure(client, folder: Path) -> list[tuple[str, int, int, int | None, str]]:
    """(plan, tasks, plan_json bytes, CellPlan bytes or None, Validate's cells) per plan."""
    rows = []
    for name in PLATES:
        part = CELLS / "parts" / "plates" / f"{name}.yaml"
        for world in (pb.WORLD_MODEL_CAD, pb.WORLD_MODEL_OBSERVED):
            request = pb.PlanCellRequest(
                cell=pb.CellSource(path=UR5_CELL.name),
                part=pb.PartSource(path=str(part.relative_to(CELLS / "parts"))),
                world=world,
            )
            plan = client.final_plan(request, timeout=900)
            label = f"PlanCell {name}, {'CAD' if world == pb.WORLD_MODEL_CAD else 'observed'}"
            checked = validated(client, part, plan.plan_json)
            rows.append(
                (label, len(plan.order), len(plan.plan_json.encode()), plan.ByteSize(), checked)
            )
            print(rows[-1], flush=True)
        out = folder / f"{name}.plan.json"
        args = ["plan", "--cell", str(UR5_CELL), "--part", str(part), "--out", str(out)]
        subprocess.run([str(CELLSEQ), *args], check=True, capture_output=True)
        text = out.read_text()
        tasks = len(json.loads(text)["order"])
        label = f"`cellseq plan` {name} (observed)"
        rows.append((label, tasks, len(text.encode()), None, validated(client, part, text)))
        print(rows[-1], flush=True)
    return rows


def render(rows: list[tuple[str, int, int, int | None, str]]) -> str:
    largest_json = max(r[2] for r in rows)
    largest_plan = max(r[3] or 0 for r in rows)
    lines = [
        "## Plan sizes against the API's limits",
        "",
        stamp(SECTION, MODULES),
        "Every plan sent to Validate as it is; CAD plans meet the hidden obstacles, so their "
        "verdict is invalid, as PlanCell's own.",
        "",
        "| plan | tasks | plan_json MB | CellPlan MB | Validate | cycle s |",
        "|---|---|---|---|---|---|",
    ]
    for label, tasks, size, message, checked in rows:
        cell_plan = f"{message / MB:.2f}" if message is not None else ""
        lines.append(f"| {label} | {tasks} | {size / MB:.2f} | {cell_plan} | {checked} |")
    lines += [
        "",
        f"Validate's `plan_json` limit ({MAX_PLAN_BYTES / MB:.2f} MB): "
        f"{verdict(largest_json <= MAX_PLAN_BYTES)} for every plan (largest {largest_json / MB:.2f} MB); "
        f"the server's send limit ({MAX_SEND_BYTES / MB:.0f} MB, also a StartPlanCell "
        f"operation's response): {verdict(largest_plan <= MAX_SEND_BYTES)} (largest CellPlan "
        f"{largest_plan / MB:.2f} MB).",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    with running(workers=1, queue_size=2) as (_, client), tempfile.TemporaryDirectory() as tmp:
        rows = measure(client, Path(tmp))
    text = render(rows)
    print(text)
    if not args.no_write:
        write_section(SECTION, text, AREA)


if __name__ == "__main__":
    main()
