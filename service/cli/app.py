"""The ``cellseq`` command line: the root that registers every command group.

Exit codes everywhere: 0 ok, 1 failure, 2 bad usage or bad input. A failure with ``--json``
prints one document ``{"ok": false, "errors": [...]}`` (service/cli/errors.py).
"""

from __future__ import annotations

import typer

from service.cli import cell, feedback, learn, operations, serve, store, view
from service.cli.errors import ReportStoreFailures

app = typer.Typer(
    cls=ReportStoreFailures,
    help="Learn task orders from demonstrations and plan robot cell motions for them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # click's help: paragraphs re-flowed to the terminal, not boxed
)
for group in (cell, learn, store, feedback, serve, view, operations):
    group.register(app)
