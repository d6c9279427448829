"""Which benchmark sections were measured before the code they measure last changed.

Every section of docs/benchmarks/*.md, between ``<!-- BEGIN name -->`` and
``<!-- END name -->``, carries one provenance comment (written by report.stamp): the commit it
was measured at, the date, the machine, the command and the library modules it measures. A
section is stale when the last commit that changed one of its modules is not an ancestor of
(or equal to) the section's commit. Pure moves (git's R100) do not count as changes: the
history of a moved file is followed to its old path, so the restructure of c6798e0 leaves
sections fresh where the files only moved. A section measured on a dirty tree also records a
digest of its modules' contents; if HEAD's modules still match it, the section is fresh
(the measured edits were committed later, with nothing else).

This module also writes the index (docs/benchmarks/README.md), so the index always says what
this check says. Run: .venv/bin/python tests/bench/stale.py [--docs DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shlex
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "benchmarks"
INDEX = "README.md"
BENCH = Path(__file__).resolve().parent
BLOCK = re.compile(r"<!-- BEGIN (?P<name>[\w-]+) -->\n(?P<body>.*?)\n<!-- END (?P=name) -->", re.S)
COMMENT = re.compile(r"<!-- provenance: (?P<json>\{.*?\}) -->")
DIRTY = "+dirty"


class SectionError(ValueError):
    """A section that cannot be checked: no provenance, a bad one, or a name used twice."""


@dataclass(frozen=True)
class Provenance:
    """Where a section's figures came from, as its provenance comment records it."""

    section: str
    commit: str  # git rev-parse --short HEAD when measured, "+dirty" if tracked files differed
    date: str
    machine: str
    command: str
    modules: tuple[str, ...]
    digest: str = ""  # the modules' blob ids as measured (modules_digest), where known
    migrated: str = ""  # for figures not written by today's script: how they came here

    @property
    def revision(self) -> str:
        """The commit without the dirty mark."""
        return self.commit.removesuffix(DIRTY)

    def to_comment(self) -> str:
        """One HTML comment line: invisible in the rendered page, one JSON object inside."""
        record = {k: v for k, v in asdict(self).items() if v or k in REQUIRED}
        record["modules"] = list(self.modules)
        text = json.dumps(record, ensure_ascii=False).replace("-->", "--\\u003e")
        return f"<!-- provenance: {text} -->"

    @classmethod
    def from_comment(cls, text: str) -> Provenance:
        """The provenance in a section's text; SectionError if there is none or it is bad."""
        found = COMMENT.findall(text)
        if len(found) != 1:
            raise SectionError(f"{len(found)} provenance comments (want 1)")
        try:
            record = json.loads(found[0])
        except json.JSONDecodeError as e:
            raise SectionError(f"provenance is not JSON: {e}") from None
        missing = [k for k in REQUIRED if not record.get(k)]
        unknown = set(record) - {f.name for f in fields(cls)}
        if missing or unknown:
            raise SectionError(f"provenance lacks {missing}, has unknown {sorted(unknown)}")
        if not isinstance(record["modules"], list) or not all(
            isinstance(m, str) and m for m in record["modules"]
        ):
            raise SectionError("provenance modules must be a list of paths")
        return cls(**{**record, "modules": tuple(record["modules"])})


REQUIRED = ("section", "commit", "date", "machine", "command", "modules")


@dataclass(frozen=True)
class Section:
    """One generated block of an area file."""

    name: str
    path: Path  # the area file holding it
    title: str  # its first Markdown heading
    provenance: Provenance


def read_sections(docs: Path = DOCS) -> list[Section]:
    """Every section of the area files, in file order; SectionError for any unusable one."""
    out: list[Section] = []
    for path in sorted(docs.glob("*.md")):
        if path.name == INDEX:
            continue
        for match in BLOCK.finditer(path.read_text()):
            name, body = match["name"], match["body"]
            where = f"{path.name}, section {name}"
            try:
                provenance = Provenance.from_comment(body)
            except SectionError as e:
                raise SectionError(f"{where}: {e}") from None
            if provenance.section != name:
                raise SectionError(f"{where}: provenance names section {provenance.section}")
            heading = re.search(r"^#+ (.+)$", body, re.M)
            out.append(Section(name, path, heading[1] if heading else name, provenance))
    names = [s.name for s in out]
    if twice := sorted({n for n in names if names.count(n) > 1}):
        raise SectionError(f"sections defined more than once: {twice}")
    return out


# --- git ------------------------------------------------------------------------------------


def git(repo: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=check
    )


def _under(path: str, modules: Iterable[str]) -> bool:
    return any(path == m or path.startswith(m.rstrip("/") + "/") for m in modules)


def _pure_moves(repo: Path, commit: str, paths: Sequence[str]) -> dict[str, str] | None:
    """New path → old path of the commit's changes under ``paths``, if every one of them is a
    pure rename (R100); None if the commit changed any of them otherwise (a root commit
    adds them)."""
    if len(git(repo, "rev-list", "--parents", "-n", "1", commit).stdout.split()) < 2:
        return None
    diff = git(repo, "diff", "--name-status", "-M", f"{commit}^", commit).stdout
    moves: dict[str, str] = {}
    for line in diff.splitlines():
        status, *names = line.split("\t")
        if not any(_under(n, paths) for n in names):
            continue
        if status != "R100":
            return None
        moves[names[1]] = names[0]
    return moves


def last_change(repo: Path, modules: Sequence[str], rev: str = "HEAD") -> str | None:
    """The last commit at or before ``rev`` that changed any of ``modules`` other than by
    moving it, following moved files to their old paths; None if none did."""
    paths = list(modules)
    while True:
        commit = git(repo, "log", "-1", "--format=%H", rev, "--", *paths).stdout.strip()
        if not commit:
            return None
        moves = _pure_moves(repo, commit, paths)
        if moves is None:
            return commit
        paths = sorted({*paths, *moves.values()})
        rev = f"{commit}^"


def is_ancestor(repo: Path, older: str, newer: str) -> bool | None:
    """Whether ``older`` is ``newer`` or one of its ancestors; None if git knows neither."""
    done = git(repo, "merge-base", "--is-ancestor", older, newer, check=False)
    return {0: True, 1: False}.get(done.returncode)


def modules_digest(repo: Path, modules: Sequence[str], rev: str | None = "HEAD") -> str:
    """A digest of the blobs of the tracked files under ``modules``: at ``rev``, or in the
    working tree (None). Blob ids only, not paths, so a pure move keeps the digest."""
    if rev is None:
        files = git(repo, "ls-files", "-z", "--", *modules).stdout.split("\0")
        files = [f for f in files if f and (repo / f).is_file()]
        blobs = git(repo, "hash-object", "--", *files).stdout.split() if files else []
    else:
        listing = git(repo, "ls-tree", "-r", rev, "--", *modules).stdout.splitlines()
        blobs = [line.split()[2] for line in listing]
    return hashlib.sha1("\n".join(sorted(blobs)).encode()).hexdigest()[:16]


def staleness(repo: Path, provenance: Provenance) -> str | None:
    """Why the section is stale (the commit that changed its modules since), or None."""
    changed = last_change(repo, provenance.modules)
    if changed is None:
        return None
    fresh = is_ancestor(repo, changed, provenance.revision)
    if fresh is None:
        return f"commit {provenance.revision} unknown to git"
    if fresh:
        return None
    if provenance.digest and provenance.digest == modules_digest(repo, provenance.modules):
        return None
    short = git(repo, "rev-parse", "--short", changed).stdout.strip()
    return f"modules changed in {short}"


def missing_modules(repo: Path, sections: Iterable[Section]) -> list[str]:
    """'section: path' for every module a section names that is not in the repository."""
    return [
        f"{s.name}: {m}" for s in sections for m in s.provenance.modules if not (repo / m).exists()
    ]


# --- the index ------------------------------------------------------------------------------

INDEX_HEAD = """# Benchmarks

Written by `tests/bench/stale.py` (and again whenever a benchmark writes its section): do not
edit. Each section below lives in its area file between `<!-- BEGIN name -->` and
`<!-- END name -->`, written by the script its command names (the sections migrated from the
old notebook, docs/benchmarks.md, say how they came there); the provenance comment inside it
records the commit, date, machine, command and the modules measured. `make bench`
(`tests/bench/run.py`) runs every command again. A section is **stale** when a module it
measures changed in a commit after the one it was measured at (pure moves aside): its figures
describe older code. Text outside the sections is commentary written by hand.
"""


def script_of(command: str) -> str | None:
    """The benchmark script a command runs (``tests/bench/NAME.py``), or None."""
    for token in shlex.split(command):
        if token.startswith("tests/bench/") and token.endswith(".py"):
            return token
    return None


def unmeasured_scripts(sections: Iterable[Section], bench: Path = BENCH) -> list[str]:
    """Benchmark scripts that no section's command runs (no figures of theirs yet)."""
    run = {script_of(s.provenance.command) for s in sections}
    return [p.name for p in sorted(bench.glob("bench_*.py")) if f"tests/bench/{p.name}" not in run]


def render_index(
    sections: Sequence[Section], status: Mapping[str, str], unmeasured: Sequence[str]
) -> str:
    """The index: one row per section, in file order, with ``status`` per section name."""
    lines = [
        INDEX_HEAD,
        "| area | section | measured | commit | command | status |",
        "|---|---|---|---|---|---|",
    ]
    for s in sections:
        p = s.provenance
        lines.append(
            f"| [{s.path.stem}]({s.path.name}) | {s.name}: {s.title} | {p.date} | {p.commit} "
            f"| `{p.command}` | {status.get(s.name, 'current')} |"
        )
    if unmeasured:
        lines += [
            "",
            "Scripts with no section yet (`make bench` runs them with their defaults): "
            + ", ".join(f"`{name}`" for name in unmeasured)
            + ".",
        ]
    return "\n".join(lines) + "\n"


def recorded_status(index_text: str) -> dict[str, str]:
    """The status column of an existing index, per section name."""
    out = {}
    for line in index_text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and ": " in cells[1]:
            out[cells[1].split(": ", 1)[0]] = cells[5]
    return out


def index_is_current(docs: Path = DOCS, bench: Path = BENCH) -> bool:
    """Whether the index lists exactly the sections as they are (its status column aside:
    a commit can make a section stale without touching the docs)."""
    path = docs / INDEX
    if not path.exists():
        return False
    text = path.read_text()
    sections = read_sections(docs)
    return text == render_index(
        sections, recorded_status(text), unmeasured_scripts(sections, bench)
    )


def stale_sections(repo: Path, sections: Iterable[Section]) -> dict[str, str]:
    """Section name → why it is stale, for the stale ones."""
    out = {}
    for s in sections:
        if why := staleness(repo, s.provenance):
            out[s.name] = why
    return out


def write_index(docs: Path = DOCS, repo: Path = ROOT, bench: Path = BENCH) -> dict[str, str]:
    """Check every section and rewrite the index; the stale sections and why."""
    sections = read_sections(docs)
    stale = stale_sections(repo, sections)
    status = {name: f"**stale**: {why}" for name, why in stale.items()}
    (docs / INDEX).write_text(render_index(sections, status, unmeasured_scripts(sections, bench)))
    return stale


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--docs", type=Path, default=DOCS, help="the area files' folder")
    args = parser.parse_args(argv)
    stale = write_index(args.docs)
    for name, why in stale.items():
        print(f"stale: {name}: {why}")
    print(f"{len(stale)} stale; index: {args.docs / INDEX}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
