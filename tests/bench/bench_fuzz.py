"""The long fuzz run (``make fuzz``) as a table: every fuzz test of tests/fuzz in a process of
its own with $CELLSEQ_FUZZ_CASES fresh random cases, and its cases, crashes and wall seconds
(what is fuzzed and what counts as a crash: PROTOCOL).

Run: .venv/bin/python tests/bench/bench_fuzz.py [--cases 10000] [-k EXPR] [--no-write]
(docs/benchmarks/fuzz.md; -k narrows the tests run, as pytest's)
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from report import stamp, write_section

SECTION = "fuzz"
MODULES = (
    "robots/cell.py",
    "robots/safeyaml.py",
    "robots/safejson.py",
    "robots/validation.py",
    "sequencing/model.py",
    "service/store/demofile.py",
    "service/store/preffile.py",
    "service/store/ingest.py",
    "service/store/preferences.py",
    "service/store/operations.py",
    "service/planning/planfile.py",
    "service/grpc",
    "service/web/view3d/validation.py",
)
PROTOCOL = (
    "Every parser gets broken versions of a valid document (edits of the parsed tree, then of "
    "the text); every RPC gets requests drawn from its message descriptor, run through the job "
    "a worker runs (5 % of a parser's cases, as tests/fuzz/mutations.py takes them). A crash is "
    "what the tests refuse: an exception other than the documented one, a status other than "
    "the documented ones, or more than the stated time (the tests' docstrings). Cases are "
    "Hypothesis's own count (its statistics), crashes the distinct errors it found."
)
ROOT = Path(__file__).resolve().parents[2]
FUZZ = "tests/fuzz"
PYTEST = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider"]
COUNTS = re.compile(r"- during (\w+) phase.*?- (\d+) passing, (\d+) failing", re.S)
ERRORS = re.compile(r"Found (\d+) distinct error")


@dataclass(frozen=True)
class Outcome:
    """One fuzz test's run: Hypothesis's cases and distinct errors, and the wall time."""

    test: str
    cases: int
    crashes: int
    seconds: float
    failure: str  # pytest's summary line for a failed test, else ""


def collect(expr: str | None) -> list[str]:
    """The node ids of the fuzz tests (the test_fuzz_*.py files), narrowed by ``expr``."""
    args = [*PYTEST, "--collect-only", "-q", f"{FUZZ}/"]
    listing = subprocess.run(
        [*args, *(["-k", expr] if expr else [])], cwd=ROOT, capture_output=True, text=True
    )
    return [
        line.strip()
        for line in listing.stdout.splitlines()
        if "::" in line and line.startswith(f"{FUZZ}/test_fuzz_")
    ]


def parse(test: str, output: str, seconds: float, failed: bool) -> Outcome | None:
    """The outcome from pytest's output; None for a test Hypothesis does not drive."""
    phases = COUNTS.findall(output)
    if not phases:
        return None
    cases = sum(int(p) + int(f) for phase, p, f in phases if phase != "shrink")
    crashes = sum(int(n) for n in ERRORS.findall(output))
    summary = next((line for line in output.splitlines() if line.startswith("FAILED")), "")
    return Outcome(test, cases, max(crashes, 1) if failed else crashes, seconds, summary)


def run(test: str, cases: int) -> Outcome | None:
    env = {**os.environ, "CELLSEQ_FUZZ_CASES": str(cases)}
    began = time.perf_counter()
    done = subprocess.run(
        [*PYTEST, "-q", "--hypothesis-show-statistics", test],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    return parse(test, done.stdout, time.perf_counter() - began, done.returncode != 0)


def render(outcomes: list[Outcome], cases: int) -> str:
    crashed = [o for o in outcomes if o.crashes]
    lines = [
        "## Fuzzing",
        "",
        stamp(SECTION, MODULES),
        f"`CELLSEQ_FUZZ_CASES={cases}`, each test alone in its process. {PROTOCOL}",
        "",
        "| test | cases | crashes | wall s |",
        "|---|---|---|---|",
        *(f"| `{o.test}` | {o.cases:,} | {o.crashes} | {o.seconds:.0f} |" for o in outcomes),
        "",
        f"Crashes: {sum(o.crashes for o in outcomes)} in {len(crashed)} of {len(outcomes)} tests"
        + (":" if crashed else "."),
        *(f"- {o.failure or o.test}" for o in crashed),
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000, help="$CELLSEQ_FUZZ_CASES")
    parser.add_argument("-k", dest="expr", help="only the fuzz tests pytest's -k selects")
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    outcomes = []
    for test in collect(args.expr):
        outcome = run(test, args.cases)
        print(outcome or f"{test}: not a Hypothesis test", flush=True)
        if outcome:
            outcomes.append(outcome)
    text = render(outcomes, args.cases)
    print(text)
    if not args.no_write:
        write_section(SECTION, text)


if __name__ == "__main__":
    main()
