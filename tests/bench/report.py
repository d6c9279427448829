"""Shared helpers for the benchmark scripts: machine facts, provenance, and their sections.

Each benchmark owns blocks of docs/benchmarks/<area>.md, delimited by ``<!-- BEGIN name -->``
/ ``<!-- END name -->``, so re-running one benchmark rewrites only its own tables. ``stamp``
records where the figures come from (commit, date, machine, the exact command, the modules
measured) twice: as a provenance comment that tests/bench/stale.py reads and as the line a
reader reads. ``write_section`` puts the block in place and rewrites the index, so the index
never lags the sections. $CELLSEQ_BENCH_DOCS writes elsewhere (a trial run, the tests).
"""

from __future__ import annotations

import datetime as dt
import os
import platform
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from stale import BLOCK, DOCS, ROOT, Provenance, git, modules_digest, write_index

# What every benchmark of collision checking or planning measures: the world and its checker.
COLLISION_CHECKER = (
    "robots/collision.py",
    "robots/bodies.py",
    "robots/broadphase.py",
    "robots/narrowphase.py",
    "robots/voxelcheck.py",
    "robots/statecheck.py",
    "robots/native/statecheck.cpp",
    "robots/certify.py",
)

AREA_NOTE = (
    "Sections between `<!-- BEGIN name -->` and `<!-- END name -->` are written by the "
    "benchmark scripts in `tests/bench/`; which commit each was measured at, and whether it "
    "is stale: [the index](README.md)."
)


def docs_dir() -> Path:
    """Where sections are written: docs/benchmarks/, or $CELLSEQ_BENCH_DOCS for a trial."""
    return Path(os.environ.get("CELLSEQ_BENCH_DOCS", DOCS))


def machine() -> str:
    """One line naming the machine a figure was measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def commit() -> str:
    """HEAD's short hash, marked "+dirty" when tracked files differ from it."""
    head = git(ROOT, "rev-parse", "--short", "HEAD").stdout.strip()
    dirty = git(ROOT, "status", "--porcelain", "--untracked-files=no").stdout.strip()
    return head + ("+dirty" if dirty else "")


def command() -> str:
    """This process's command line as one would type it in the repository: the niceness it
    runs at, the interpreter, the script and every option, quoted for a shell."""
    python = Path(sys.executable)
    interpreter = str(python.relative_to(ROOT)) if python.is_relative_to(ROOT) else "python"
    script = Path(sys.argv[0]).resolve()
    words = [interpreter, str(script.relative_to(ROOT) if script.is_relative_to(ROOT) else script)]
    niceness = os.nice(0)
    prefix = ["nice", "-n", str(niceness)] if niceness > 0 else []
    return shlex.join([*prefix, *words, *sys.argv[1:]])


def provenance(section: str, modules: Sequence[str]) -> Provenance:
    """The provenance of a measurement made now by this process."""
    if missing := [m for m in modules if not (ROOT / m).exists()]:
        raise ValueError(f"section {section}: no such module {missing}")
    return Provenance(
        section=section,
        commit=commit(),
        date=dt.date.today().isoformat(),
        machine=machine(),
        command=command(),
        modules=tuple(modules),
        digest=modules_digest(ROOT, modules, rev=None),
    )


def stamp(section: str, modules: Sequence[str]) -> str:
    """The provenance lines every section starts with (after its heading): the comment the
    staleness check reads, and the sentence a reader reads."""
    p = provenance(section, modules)
    return (
        f"{p.to_comment()}\n"
        f"Measured {p.date} at commit {p.commit} on {p.machine} with `{p.command}`."
    )


def verdict(ok: bool) -> str:
    """A target's verdict, from the comparison the caller made with the figures."""
    return "met" if ok else "NOT met"


def write_section(name: str, markdown: str, area: str | None = None) -> Path:
    """Replace the block of section ``name`` wherever it lives, or append it to
    ``area``.md (default: the name); then rewrite the index. The block must carry its
    stamp, so no section is written without provenance."""
    if Provenance.from_comment(markdown).section != name:
        raise ValueError(f"section {name}: its stamp names another section")
    docs = docs_dir()
    docs.mkdir(parents=True, exist_ok=True)
    block = f"<!-- BEGIN {name} -->\n{markdown.strip()}\n<!-- END {name} -->"
    for path in sorted(docs.glob("*.md")):
        if (placed := _place(path.read_text(), name, block)) is not None:
            break
    else:
        path = docs / f"{area or name}.md"
        head = (
            path.read_text() if path.exists() else f"# Benchmarks: {area or name}\n\n{AREA_NOTE}\n"
        )
        placed = head.rstrip() + "\n\n" + block + "\n"
    path.write_text(placed)
    stale = write_index(docs)
    print(f"wrote section {name} in {path}; {len(stale)} stale sections in the index")
    return path


def _place(text: str, name: str, block: str) -> str | None:
    """``text`` with section ``name``'s block replaced by ``block``; None if it has none."""
    for m in BLOCK.finditer(text):
        if m["name"] == name:
            return text[: m.start()] + block + text[m.end() :]
    return None
