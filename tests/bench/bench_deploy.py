"""The scaled deployment as processes, as figures: tests/deploy/test_scaled_deployment.py's
kill-and-drain test run ``--runs`` times, each in a pytest of its own.

The test (its docstring has the whole protocol) starts PostgreSQL, three ``cellseq serve``
replicas and nginx with deploy/nginx.conf, puts retrying clients on it, kills one replica
for a while, restarts it, then drains another; it asserts that no call is lost, that nginx
takes the dead replica out and back in, and that the dead replica's operation is ABORTED.
Each run's line of figures is the one the test prints; its outcome is pytest's.

Run: .venv/bin/python tests/bench/bench_deploy.py [--runs 3] [--no-write]
(docs/benchmarks/operations.md, section deploy; needs the Debian postgresql and nginx)
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from report import stamp, verdict, write_section

SECTION = "deploy"
AREA = "operations"
MODULES = ("service/grpc", "service/store", "service/cli/serve.py", "deploy/nginx.conf")
ROOT = Path(__file__).resolve().parents[2]
TEST = "tests/deploy/test_scaled_deployment.py"
PYTEST = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "-s", "-m", "deploy"]
PRINTED = re.compile(
    r"served (\d+) calls, (\d+) failed; while the replica was down nginx tried it (\d+) times"
)


@dataclass(frozen=True)
class Run:
    served: int | None  # None: the test ended before printing its figures
    failed: int | None
    tried: int | None
    outcome: str  # passed, failed or skipped, with pytest's reason
    seconds: float


def parse(output: str, code: int, seconds: float) -> Run:
    """One run from pytest's output and exit code."""
    found = PRINTED.search(output)
    served, failed, tried = (int(g) for g in found.groups()) if found else (None, None, None)
    if code == 0:
        outcome = "skipped" if re.search(r"\b1 skipped\b", output) else "passed"
    else:
        reason = next((line for line in output.splitlines() if line.startswith("FAILED")), "")
        outcome = f"failed: {reason.split(' - ', 1)[-1]}" if reason else f"failed (exit {code})"
    return Run(served, failed, tried, outcome, seconds)


def run_once() -> Run:
    began = time.perf_counter()
    done = subprocess.run([*PYTEST, TEST], cwd=ROOT, capture_output=True, text=True)
    return parse(done.stdout, done.returncode, time.perf_counter() - began)


def render(runs: list[Run]) -> str:
    def cell(value: int | None) -> str:
        return "(not printed)" if value is None else str(value)

    lost = sum(r.failed or 0 for r in runs)
    passed = sum(r.outcome == "passed" for r in runs)
    lines = [
        "## The scaled deployment as processes",
        "",
        stamp(SECTION, MODULES),
        f"`{TEST}`, the deploy-marked test: PostgreSQL, three replicas, nginx; a replica killed "
        "under load from retrying clients, restarted, then another drained (the test's "
        "docstring). 'failed after retries': calls the clients lost.",
        "",
        "| run | calls served | failed after retries | dead replica tried by nginx | test | s |",
        "|---|---|---|---|---|---|",
        *(
            f"| {k} | {cell(r.served)} | {cell(r.failed)} | {cell(r.tried)} | {r.outcome} "
            f"| {r.seconds:.0f} |"
            for k, r in enumerate(runs, 1)
        ),
        "",
        f"No call lost and the test passed in every run: {verdict(lost == 0 and passed == len(runs))} "
        f"({passed} of {len(runs)} passed, {lost} calls lost).",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    runs = []
    for _ in range(args.runs):
        runs.append(run_once())
        print(runs[-1], flush=True)
    text = render(runs)
    print(text)
    if not args.no_write:
        write_section(SECTION, text, AREA)


if __name__ == "__main__":
    main()
