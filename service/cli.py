"""The ``cellseq`` command line. Exit codes: 0 ok, 1 failure, 2 bad usage or bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from robots.cell import CellError
from robots.examplegen import CELLS
from service.checking import CellCheck, check_cell

app = typer.Typer(
    help="Learn task orders from demonstrations and plan robot cell motions for them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)

JsonFlag = Annotated[
    bool, typer.Option("--json", help="Print one JSON document instead of tables.")
]


@app.command()
def check(
    cell: Annotated[Path, typer.Argument(help="Cell YAML file.", show_default=False)],
    as_json: JsonFlag = False,
) -> None:
    """Validate a cell file and report, per task, whether the robot reaches it without collision.

    Exits 0 when the file is valid (whatever the reachability), 2 when it is not.

    Example: cellseq check robots/cells/ur5-drill-plate.yaml --json
    """
    try:
        report = check_cell(cell)
    except CellError as e:
        _fail_input(e, as_json)
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        _print_check(report, detail=True)


@app.command()
def demo() -> None:
    """Run the main job on the shipped example cells.

    For now: load each example cell and print its robot, task count, reachable tasks and the
    collision status at every task pose.

    Example: cellseq demo
    """
    cells = sorted(CELLS.glob("*.yaml"))
    for path in cells:
        out.rule(f"[bold]{path.name}")
        with out.status(f"checking {path.name}: IK and collisions for every task"):
            report = check_cell(path)
        _print_check(report, detail=True)
    out.print(f"[green]{len(cells)} example cells checked.")


def _fail_input(e: CellError, as_json: bool) -> None:
    if as_json:
        print(json.dumps({"valid": False, "errors": [str(i) for i in e.issues]}, indent=2))
    for issue in e.issues:
        print(issue, file=sys.stderr)
    raise typer.Exit(2)


def _print_check(report: CellCheck, detail: bool) -> None:
    out.print(
        f"cell [bold]{report.cell}[/]: robot {report.robot} ({report.dof} joints), "
        f"part {report.part}, {len(report.tasks)} tasks, "
        f"[bold]{report.reachable}[/] reachable without collision"
    )
    if report.static_contacts:
        out.print(
            f"fixed base contacts (expected, not re-checked): {', '.join(report.static_contacts)}"
        )
    if not detail:
        return
    table = Table(
        "task", "tool", "status", "IK solutions", "clearance mm", "closest / colliding pair"
    )
    for t in report.tasks:
        if t.reachable:
            status, pair = "[green]free", t.closest or ""
            clearance = f"{t.clearance * 1000:.1f}"
        elif t.rejected:
            status, pair, clearance = "[red]collides", "; ".join(t.rejected[0]), "-"
        else:
            status, pair, clearance = "[yellow]no IK", "", "-"
        table.add_row(t.id, t.tool, status, str(t.solutions), clearance, pair)
    out.print(table)
