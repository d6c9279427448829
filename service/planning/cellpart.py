"""A cell with another part of its family in the part's place: `--part` of plan, validate, view.

Apart from service.learning so that validating or viewing a plan does not import the
learner.
"""

from __future__ import annotations

from pathlib import Path

from robots.cell import Cell, load_part
from robots.issues import FileError, Issue


def with_part(cell: Cell, part_file: str | Path | None) -> Cell:
    """The cell with another part of its family in the same place (``--part``)."""
    if part_file is None:
        return cell
    part = load_part(part_file).model_copy(update={"pose": cell.part.pose})
    tools = {t.name for t in cell.tools}
    missing = sorted({t.tool for t in part.tasks} - tools)
    if missing:
        raise FileError(
            [
                Issue(
                    Path(part_file).name,
                    None,
                    "tasks",
                    f"tools {missing} are not in cell {cell.name}",
                )
            ]
        )
    return cell.model_copy(update={"part": part})
