"""The command line imports only what a command uses (issue 17).

Each case runs `cellseq` and reads which heavy packages it loaded: `--help` must not pay
for the learner, the planner or the plotting, and checking, ingesting or validating must not
either. A case's process is forked from one that imported the CLI's app alone
(tests/cliforks.py), which a fresh interpreter checks below loads nothing heavy.
tests/bench/bench_cli_startup.py measures the seconds.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from cliforks import ForkedCli

from robots import EXAMPLE_CELLS as CELLS

UR5_CELL = CELLS / "ur5-drill-plate.yaml"
DEMOS, PLATES = CELLS / "demos", CELLS / "parts" / "plates"
LEARNER_PLANNER_PLOTS = ("torch", "ompl", "matplotlib")


def loaded(
    cli: ForkedCli, args: list[str], heavy: tuple[str, ...] = LEARNER_PLANNER_PLOTS
) -> tuple[int, set]:
    """Exit code of `cellseq ARGS` and which of `heavy` it imported."""
    proc, imported = cli.run(args, heavy)
    return proc.returncode, imported


def test_importing_the_cli_loads_no_learner_planner_or_plots() -> None:
    code = "import sys, service.cli.app; print(sorted(m for m in %r if m in sys.modules))"
    heavy = (*LEARNER_PLANNER_PLOTS, "trimesh", "pinocchio", "sqlalchemy", "toppra")
    out = subprocess.run(
        [sys.executable, "-c", code % (heavy,)], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def command_paths() -> list[list[str]]:
    """Every command of the CLI, groups' subcommands included, as the words that name it."""
    import typer

    from service.cli.app import app

    def walk(cmd: object, path: list[str]) -> list[list[str]]:
        subcommands = getattr(cmd, "commands", None)  # a group (typer vendors its click)
        if subcommands:
            return [p for name, sub in subcommands.items() for p in walk(sub, [*path, name])]
        return [path]

    return walk(typer.main.get_command(app), [])


@pytest.mark.parametrize("path", command_paths(), ids=" ".join)
def test_every_commands_help_loads_no_learner_planner_or_plots(
    path: list[str], forked_cli: ForkedCli
) -> None:
    code, heavy = loaded(forked_cli, [*path, "--help"])
    assert code == 0 and heavy == set()


@pytest.mark.parametrize(
    "args",
    [
        ["--help"],
        ["check", str(UR5_CELL)],
        ["check", str(CELLS / "parts" / "molds" / "mold-a.yaml")],
        ["ingest", "--dry-run", str(DEMOS / "plates.jsonl"), "--part", str(PLATES)],
    ],
    ids=["help", "check-cell", "check-part", "ingest"],
)
def test_commands_load_only_what_they_use(args: list[str], forked_cli: ForkedCli) -> None:
    code, heavy = loaded(forked_cli, args)
    assert code == 0 and heavy == set()


@pytest.fixture(scope="module")
def planned(tmp_path_factory, forked_cli: ForkedCli) -> tuple[Path, set]:
    """A plan of the UR5 cell on its CAD model in the nearest order, and whether making it
    imported the learner."""
    plan = tmp_path_factory.mktemp("plan") / "plan.json"
    args = ["plan", "--cell", str(UR5_CELL), "--world", "cad", "--out", str(plan), "--quiet"]
    code, heavy = loaded(forked_cli, args, heavy=("torch",))
    assert code == 0 and plan.is_file()
    return plan, heavy


@pytest.fixture(scope="module")
def cad_plan(planned) -> Path:
    return planned[0]


def test_planning_the_nearest_order_never_imports_the_learner(planned) -> None:
    """Issue 29, item 2: `--order nearest` (the default) needs no torch."""
    assert planned[1] == set()


def test_validate_loads_no_learner_planner_or_plots(cad_plan: Path, forked_cli: ForkedCli) -> None:
    code, heavy = loaded(forked_cli, ["validate", str(cad_plan), "--cell", str(UR5_CELL)])
    assert code in (0, 1) and heavy == set()


def test_validate_loads_matplotlib_when_it_draws(
    cad_plan: Path, tmp_path: Path, forked_cli: ForkedCli
) -> None:
    """The guard is not vacuous: the same command asked for plots does load it."""
    args = ["validate", str(cad_plan), "--cell", str(UR5_CELL)]
    _, heavy = loaded(forked_cli, [*args, "--plots", str(tmp_path / "plots")])
    assert heavy == {"matplotlib"}
