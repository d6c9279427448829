"""``make bench``: measure every section of docs/benchmarks/ again with the command it records.

Each section's provenance names the exact command it was measured with (options included);
it is run again as recorded, with this interpreter in place of the recorded one, so each
section is rewritten with the options it was measured with. A command that runs no script of
tests/bench (``make fuzz``, a pytest run) is reported, not run. Scripts no section names yet
run with their defaults. Sections sharing a command run it once. The index is rewritten at
the end (tests/bench/stale.py).

Run: .venv/bin/python tests/bench/run.py [--dry-run] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from report import docs_dir
from stale import BENCH, ROOT, Section, read_sections, script_of, unmeasured_scripts, write_index

Run = tuple[str, list[str]]  # what a run is for (section names), and its argv


def argv_of(command: str) -> list[str] | None:
    """The command as this interpreter runs it (a wrapper such as ``nice -n 10`` kept, leading
    ``NAME=value`` words passed through ``env``), or None if it runs no benchmark script."""
    script = script_of(command)
    if (
        script is None
        or not (ROOT / script).is_file()
        or Path(script).parent != Path("tests/bench")
    ):
        return None
    words = shlex.split(command)
    at = words.index(script)
    before = words[:at]
    if before and Path(before[-1]).name.startswith("python"):
        before = before[:-1]
    if before and "=" in before[0]:
        before = ["env", *before]
    return [*before, sys.executable, *words[at:]]


def plan(sections: Sequence[Section], only: Sequence[str] = ()) -> tuple[list[Run], list[str]]:
    """What runs, in order, and what is reported instead (a line each)."""
    runs: list[Run] = []
    reported: list[str] = []
    seen: dict[tuple[str, ...], int] = {}
    for s in sections:
        if only and s.name not in only:
            continue
        argv = argv_of(s.provenance.command)
        if argv is None:
            reported.append(
                f"{s.name}: not run, its command is no tests/bench script: `{s.provenance.command}`"
            )
        elif tuple(argv) in seen:
            label, _ = runs[seen[tuple(argv)]]
            runs[seen[tuple(argv)]] = (f"{label}, {s.name}", argv)
        else:
            seen[tuple(argv)] = len(runs)
            runs.append((s.name, argv))
    if not only:
        for name in unmeasured_scripts(sections, BENCH):
            runs.append(
                (f"{name} (no section yet: its defaults)", [sys.executable, f"tests/bench/{name}"])
            )
    return runs, reported


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dry-run", action="store_true", help="print what would run, run nothing")
    parser.add_argument("--only", nargs="+", default=(), metavar="NAME", help="only these sections")
    args = parser.parse_args(argv)
    docs = docs_dir()
    runs, reported = plan(read_sections(docs), args.only)
    for line in reported:
        print(line)
    failed = []
    for label, command in runs:
        print(f"== {label}: {shlex.join(command)}", flush=True)
        if not args.dry_run and subprocess.run(command, cwd=ROOT).returncode != 0:
            failed.append(label)
    if not args.dry_run:
        stale = write_index(docs)
        print(f"index rewritten; {len(stale)} stale sections")
    for label in failed:
        print(f"failed: {label}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
