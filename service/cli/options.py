"""The options that several command groups share, spelled once."""

from __future__ import annotations

from typing import Annotated

import typer

JsonFlag = Annotated[
    bool, typer.Option("--json", help="Print one JSON document instead of tables.")
]
DbOption = Annotated[
    str | None,
    typer.Option(
        "--db",
        help="Store URL (sqlite:///FILE, postgresql://...) or SQLite file path. "
        "Default: $CELLSEQ_DB, else ~/.local/share/cellseq/cellseq.db.",
        show_default=False,
    ),
]
PartOption = Annotated[
    str, typer.Option(help="Part file, or the id of a stored part.", show_default=False)
]
ModelOption = Annotated[
    str,
    typer.Option(
        help="Model JSON file, or a stored model: NAME or NAME@VERSION.", show_default=False
    ),
]
QuietFlag = Annotated[
    bool,
    typer.Option(
        "--quiet",
        "-q",
        help="No progress on stderr (a live display on a terminal, else a line per stage).",
    ),
]
