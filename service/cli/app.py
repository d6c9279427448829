"""The ``cellseq`` command line: the root that registers every command group.

Exit codes everywhere: 0 ok, 1 failure, 2 bad usage or bad input. A failure with ``--json``
prints one document ``{"ok": false, "errors": [...]}`` (service/cli/errors.py).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import threading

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


def main() -> None:
    """The `cellseq` script: the app, then an exit without the interpreter's teardown.

    Tearing down the planning stack's modules (collector passes over some 140,000 objects)
    took 0.3-0.4 s of a 3.5 s `cellseq plan`. The exit handlers (logging, multiprocessing,
    weakref finalizers) still run and the streams are flushed; where another thread is still
    running, the exit is the ordinary one, which waits for it."""
    try:
        app()
        code = 0
    except SystemExit as e:
        if e.code is None or isinstance(e.code, int):
            code = e.code or 0
        else:
            print(e.code, file=sys.stderr)
            code = 1
    if threading.active_count() > 1:
        sys.exit(code)
    atexit._run_exitfuncs()  # what an ordinary exit runs first (no public spelling)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(BrokenPipeError, ValueError):  # reader gone, stream closed
            stream.flush()
    os._exit(code)
