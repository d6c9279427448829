"""``cellseq view``: the 3-D view of a cell and its plan as one HTML file (docs/view.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from service.cli.errors import fail_input


def view(
    cell: Annotated[
        Path, typer.Argument(metavar="CELL", help="Cell YAML file.", show_default=False)
    ],
    out_file: Annotated[
        Path, typer.Option("--out", help="HTML file to write.", show_default=False)
    ],
    plan: Annotated[
        Path | None, typer.Option(help="Plan JSON to animate (as `cellseq plan` writes).")
    ] = None,
    validation: Annotated[
        Path | None,
        typer.Option(help="Its validation (`cellseq validate --json`): verdict and marks."),
    ] = None,
    part: Annotated[
        Path | None,
        typer.Option(help="The part file the plan was made for (`cellseq plan --part`)."),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON document instead of a line.")
    ] = False,
) -> None:
    """Write the cell, and the plan on a timeline, as one HTML file that opens from disk.

    The robot with its tool, the part with its tasks numbered in the plan's order, the
    obstacles, the hidden ones (ground truth), the voxel model, the plan played with
    play/pause/scrub and its segments coloured by kind, and the validation's closest
    approach and collisions marked. Nothing is written when an input does not fit the
    others (a plan of another cell or robot, a broken validation file): exit 2.

    Example: cellseq view robots/cells/ur5-drill-plate.yaml --plan plan.json --validation
    validation.json --out view.html
    """
    from service.cli import preflight

    try:  # before the cell's loader (pinocchio, trimesh) is imported
        preflight.existing_file(cell, "CELL")
        for given, flag in ((plan, "--plan"), (validation, "--validation"), (part, "--part")):
            if given is not None:
                preflight.existing_file(given, flag)
        preflight.writable_at(out_file, "--out")
    except preflight.ArgumentError as e:
        fail_input(e, as_json)
    from robots.issues import FileError
    from service.web.view3d.build import view_from_files
    from service.web.view3d.page import write_html

    try:
        page = view_from_files(cell, plan, validation, part)
    except FileError as e:
        fail_input(e, as_json)
    write_html(page, out_file)
    size = len(page.encode())
    if as_json:
        print(json.dumps({"ok": True, "view": str(out_file), "bytes": size}, indent=2))
    else:
        print(f"view -> {out_file} ({size / 1e6:.1f} MB): open it in a browser")


def write_plan_view(robot, cell, run, out_file: Path) -> int:
    """`cellseq plan --view`: the page of the plan just made and validated (a
    `service.planning.validated.ValidatedPlan`); its size in bytes."""
    from service.web.view3d.build import view_of_cell_plan
    from service.web.view3d.page import write_html

    page = view_of_cell_plan(robot, cell, run.plan, run.validation, run.observed)
    write_html(page, out_file)
    return len(page.encode())


def register(app: typer.Typer) -> None:
    """Add ``view`` to ``app``."""
    app.command("view")(view)
