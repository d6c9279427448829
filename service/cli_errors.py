"""How every `cellseq` command reports bad input: each problem on stderr, exit 2."""

from __future__ import annotations

import json
import sys
from typing import NoReturn

import typer

from robots.issues import FileError


def fail_input(e: Exception, as_json: bool) -> NoReturn:
    """Every problem of `e` (a FileError's issues, else its message) on stderr, and with
    --json one document {"valid": false, "errors": [...]} on stdout; exit 2."""
    lines = [str(i) for i in e.issues] if isinstance(e, FileError) else [str(e)]
    if as_json:
        print(json.dumps({"valid": False, "errors": lines}, indent=2))
    for line in lines:
        print(line, file=sys.stderr)
    raise typer.Exit(2)
