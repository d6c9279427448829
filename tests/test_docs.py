"""The examples in docs/formats.md are real: they load as written."""

from __future__ import annotations

import re
from pathlib import Path

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_cell, load_part

FORMATS = Path(__file__).resolve().parent.parent / "docs" / "formats.md"


def yaml_block(first_line: str) -> str:
    """The YAML example in docs/formats.md that starts with ``first_line``."""
    blocks = re.findall(r"```yaml\n(.*?)```", FORMATS.read_text(), re.S)
    return next(b for b in blocks if b.startswith(first_line))


def test_cell_example_loads(tmp_path: Path) -> None:
    (tmp_path / "parts").symlink_to(CELLS / "parts")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml_block("name: "))
    cell = load_cell(path)
    assert cell.name == "ur5-drill-plate" and cell.hidden[0].name == "cable"


def test_annotation_example_loads(tmp_path: Path) -> None:
    (tmp_path / "parts").symlink_to(CELLS / "parts")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml_block("name: ") + yaml_block("annotations:"))
    kinds = [a.kind for a in load_cell(path).annotations]
    assert kinds == ["keep_out", "obstacle", "free"]


def test_part_example_loads(tmp_path: Path) -> None:
    path = tmp_path / "part.yaml"
    path.write_text(yaml_block("id: "))
    part = load_part(path)
    assert [t.id for t in part.tasks] == ["t0", "t1"] and part.tasks[1].after == ["t0"]


def test_cli_reference_is_generated_from_the_cli(tmp_path: Path) -> None:
    """docs/cli.md is typer's own rendering of the commands: regenerate with
    `.venv/bin/typer service.cli.app utils docs --name cellseq --output docs/cli.md`."""
    import subprocess
    import sys

    typer = Path(sys.executable).with_name("typer")
    out = tmp_path / "cli.md"
    cmd = [
        str(typer),
        "service.cli.app",
        "utils",
        "docs",
        "--name",
        "cellseq",
        "--output",
        str(out),
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    assert out.read_text() == (FORMATS.parent / "cli.md").read_text(), "docs/cli.md is stale"
