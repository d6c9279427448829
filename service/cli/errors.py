"""How every `cellseq` command reports bad input (each problem on stderr, exit 2) and a
failure (a store that fails under it, a plan that cannot be made: exit 1). With --json both
print one document, ``{"ok": false, "errors": [...]}``."""

from __future__ import annotations

import json
import sys
from typing import NoReturn

import click
import typer
from typer.core import TyperGroup

from robots.issues import FileError
from service.store.failure import store_failure


def fail_input(e: Exception, as_json: bool) -> NoReturn:
    """Every problem of `e` (a FileError's issues, else its message) on stderr, and with
    --json the failure document on stdout; exit 2."""
    lines = [str(i) for i in e.issues] if isinstance(e, FileError) else [str(e)]
    _report(lines, as_json, 2)


def fail(e: Exception | str, as_json: bool, code: int = 1) -> NoReturn:
    """A failure: each problem (a FileError's issues, a store failure's line, else the
    message) on stderr, with --json also the failure document on stdout."""
    if isinstance(e, str):
        lines = [e]
    elif isinstance(e, FileError):
        lines = [str(i) for i in e.issues]
    else:
        lines = [store_failure(e) or str(e)]
    _report(lines, as_json, code)


def _report(lines: list[str], as_json: bool, code: int) -> NoReturn:
    """Each line on stderr, with --json also {"ok": false, "errors": lines} on stdout."""
    if as_json:
        print(json.dumps({"ok": False, "errors": lines}, indent=2))
    for line in lines:
        print(line, file=sys.stderr)
    raise typer.Exit(code)


class ReportStoreFailures(TyperGroup):
    """The commands' group: a store failure that a command did not report itself ends it
    as a store command's failure does (its line, the --json document, exit 1), not with a
    traceback."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta["cellseq.json"] = "--json" in args  # read before the command consumes it
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except Exception as e:
            if store_failure(e) is None:
                raise
            fail(e, ctx.meta.get("cellseq.json", False), 1)
