"""The 3-D view's pages (issue 15): size and build time for the example cells' plans.

Per example plan (plate-a and mold-a, the example cells' parts, and plate-f, the largest
part, in the UR5 cell; nearest-neighbour order, planned on the observed model as `cellseq
plan` and `make demo` do): the page from the plan just made (`plan --view`, PlanCell,
`make demo`: the visual meshes read once per process, so the first build pays for them and
the next do not), and from the files (`cellseq view`: cell, plan and validation read,
checked against each other, and the cell observed again for its voxels). Target: at most
20 MB a page.

Run: nice -n 10 .venv/bin/python tests/bench/bench_view3d.py  (docs/benchmarks/view3d.md)
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from report import stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_cell
from robots.robot import load_robot
from service.learning.ordering import resolve_order
from service.planning.cellpart import with_part
from service.planning.planfile import write_plan
from service.planning.validated import plan_and_validate
from service.web.view3d.build import view_from_files, view_of_observed
from service.web.view3d.page import import_map

PLANS = (
    ("ur5-drill-plate, plate-a", CELLS / "ur5-drill-plate.yaml", None),
    (
        "ur5-drill-plate, plate-f",
        CELLS / "ur5-drill-plate.yaml",
        CELLS / "parts/plates/plate-f.yaml",
    ),
    ("panda-layup-mold, mold-a", CELLS / "panda-layup-mold.yaml", None),
)
SECTION = "view3d"
MODULES = ("service/web/view3d", "robots/visual.py", "service/planning/validated.py")
LIMIT_MB = 20.0


def main() -> None:
    rows = []
    load = os.getloadavg()[0]
    three = len(import_map().encode()) / 1e6
    for name, cell_file, part_file in PLANS:
        cell = with_part(load_cell(cell_file), part_file)
        robot = load_robot(cell)
        run = plan_and_validate(robot, cell, resolve_order("nearest", cell.part, None))
        observed = run.observed
        builds = []
        for _ in range(3):
            began = time.perf_counter()
            page = view_of_observed(robot, cell, observed, run.validation)
            builds.append(time.perf_counter() - began)
        with tempfile.TemporaryDirectory() as tmp:
            plan_file, validation_file = Path(tmp) / "plan.json", Path(tmp) / "validation.json"
            write_plan(observed.plan, plan_file, observed.summary())
            validation_file.write_text(json.dumps(run.validation.to_json()))
            began = time.perf_counter()
            from_files = view_from_files(cell_file, plan_file, validation_file, part_file)
            files_s = time.perf_counter() - began
        plan = observed.plan
        rows.append(
            f"| {name} | {len(plan.order)} | {len(plan.segments)} | {plan.cycle_time:.1f} | "
            f"{len(page.encode()) / 1e6:.2f} | {len(from_files.encode()) / 1e6:.2f} | "
            f"{builds[0]:.2f} | {statistics.median(builds[1:]):.2f} | {files_s:.2f} |"
        )
        print(rows[-1], flush=True)
    largest = max(float(r.split("|")[k]) for r in rows for k in (5, 6))
    write_section(
        SECTION,
        f"""## The 3-D view's pages

{stamp(SECTION, MODULES)}

Pages of the example plans (nearest-neighbour order, planned on the observed model and
validated on the truth). *page*: from the plan just made (`plan --view`, PlanCell, `make
demo`); *files*: `cellseq view` from the plan and validation files. Build seconds: the
first page (it reads and decimates the robot's COLLADA meshes, once per process: plate-f
comes after plate-a, whose UR5 meshes are then read), the median of the next two, and from
the files (which also observes the cell for its voxels). Of each
page {three:.2f} MB is three.js. Load average {load:.1f} at the start, {os.getloadavg()[0]:.1f}
at the end: times vary with the load, sizes do not.

| plan | tasks | segments | cycle s | page MB | files MB | first build s | next builds s | from files s |
| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |
{chr(10).join(rows)}

Target at most {LIMIT_MB:g} MB a page: {verdict(largest <= LIMIT_MB)} (largest {largest:.2f} MB).""",
    )


if __name__ == "__main__":
    main()
