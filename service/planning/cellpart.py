"""A cell with another part of its family in the part's place: `--part` of plan, validate,
view, and the part of a gRPC request (service/grpc/inputs.py).

Apart from service.learning so that validating or viewing a plan does not import the
learner.
"""

from __future__ import annotations

from pathlib import Path

from robots.cell import Cell, Part, load_part
from robots.issues import FileError, Issue


def with_part(cell: Cell, part: Part | str | Path | None) -> Cell:
    """The cell with another part (a part file, or a part already read) in the same place;
    FileError when the part's tasks use tools the cell does not have."""
    if part is None:
        return cell
    if isinstance(part, Part):
        source = f"part {part.id}"
    else:
        source, part = Path(part).name, load_part(part)
    missing = sorted({t.tool for t in part.tasks} - {t.name for t in cell.tools})
    if missing:
        message = f"tools {missing} are not in cell {cell.name}"
        raise FileError([Issue(source, None, "tasks", message)])
    return cell.model_copy(update={"part": part.model_copy(update={"pose": cell.part.pose})})
