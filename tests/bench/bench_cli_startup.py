"""CLI start-up: seconds from `cellseq ...` to its exit, today's code beside an earlier revision.

Both revisions run from the same virtual environment through the same harness (the source
tree first on sys.path), so the difference is what each imports. Warm: median of N runs after
one unmeasured run. Cold: the page cache dropped before each run (root only; else skipped),
so the packages' files are read from disk as on a first call after boot.

    .venv/bin/python tests/bench/bench_cli_startup.py [--before REV] [--runs 5] [--no-write]
        [--warm-only]
(docs/benchmarks/cli-startup.md)
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

from report import stamp, verdict, write_section

SECTION = "cli-startup"
MODULES = (
    "service/cli",
    "robots/__init__.py",
    "sequencing/__init__.py",
    "service/store/__init__.py",
    "service/planning/checks.py",
    "robots/validation.py",
)
ROOT = Path(__file__).resolve().parents[2]
CELL = "robots/cells/ur5-drill-plate.yaml"
# The revision before the lazy imports of issue 17.
BEFORE = "a703c76"
HELP_S = 0.5  # issue 17's target for every `--help`
NOTE = """`check`, `ingest` and `validate` load neither torch, OMPL nor matplotlib (held by
tests/test_cli_startup.py); what they still take is the cell, the robot and the collision
world they need (trimesh, pinocchio, python-fcl) and, for `validate`, the 1 ms replay itself."""
HARNESS = (
    "import sys; sys.path.insert(0, sys.argv[1]); sys.argv = ['cellseq', *sys.argv[2:]]; "
    "import service.cli.app as cli; getattr(cli, 'main', cli.app)()"  # as the console script runs (main, where the revision has one)
)


def commands(plan: Path) -> dict[str, list[str]]:
    return {
        "cellseq --help": ["--help"],
        "cellseq check --help": ["check", "--help"],
        "cellseq check CELL": ["check", CELL],
        "cellseq ingest --dry-run (plates)": [
            "ingest",
            "--dry-run",
            "robots/cells/demos/plates.jsonl",
            "--part",
            "robots/cells/parts/plates",
        ],
        "cellseq validate PLAN --cell CELL": ["validate", str(plan), "--cell", CELL],
    }


FAIL_S = 1.0  # issue 29, item 2: a bad path, id or option fails within this, idle machine


def failures(tmp: Path, store: Path) -> dict[str, list[str]]:
    """Commands given a bad path, option or id (exit 2 expected)."""
    out = str(tmp / "p.json")
    return {
        "plan --cell /nonexistent.yaml": ["plan", "--cell", "/nonexistent.yaml", "--out", out],
        "plan --planner RRTstarr": ["plan", "--cell", CELL, "--planner", "RRTstarr", "--out", out],
        "sequence --part plate-k.yaml (no file)": [
            "sequence",
            "--part",
            "plate-k.yaml",
            "--model",
            "plates.model.json",
        ],
        "sequence --part plate-zz (not stored)": [
            "sequence",
            "--part",
            "plate-zz",
            "--model",
            "plates",
            "--db",
            str(store),
        ],
        "train --demos nope.jsonl": [
            "train",
            "--demos",
            "nope.jsonl",
            "--parts",
            ".",
            "--out",
            out,
        ],
    }


def checkout(rev: str, into: Path) -> Path:
    """The tree of `rev` (git archive: no work tree, no git metadata touched)."""
    data = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True)
    with tarfile.open(fileobj=BytesIO(data.stdout)) as tar:
        tar.extractall(into, filter="data")
    return into


def run_once(
    tree: Path, args: list[str], env: dict[str, str], cold: bool, codes: tuple[int, ...] = (0, 1)
) -> float:
    if cold:
        os.sync()
        Path("/proc/sys/vm/drop_caches").write_text("3\n")
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", HARNESS, str(tree), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        timeout=600,
    )
    elapsed = time.perf_counter() - start
    if proc.returncode not in codes:  # validate exits 1 for an invalid plan: still timed
        raise RuntimeError(f"{args}: exit {proc.returncode}: {proc.stderr.decode()[-400:]}")
    return elapsed


def median_of(
    tree: Path,
    args: list[str],
    env: dict[str, str],
    runs: int,
    cold: bool,
    codes: tuple[int, ...] = (0, 1),
) -> float:
    if not cold:
        run_once(tree, args, env, cold=False, codes=codes)
    return statistics.median(run_once(tree, args, env, cold, codes) for _ in range(runs))


def can_drop_caches() -> bool:
    return os.geteuid() == 0 and os.access("/proc/sys/vm/drop_caches", os.W_OK)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default=BEFORE, help="Revision to compare with.")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-write", action="store_true", help="Print only.")
    ap.add_argument(
        "--warm-only",
        action="store_true",
        help="No cold runs (the cache is shared: not on a busy machine).",
    )
    args = ap.parse_args()
    cold = can_drop_caches() and not args.warm_only
    with tempfile.TemporaryDirectory() as raw:
        tmp = Path(raw)
        env = {**os.environ, "XDG_DATA_HOME": str(tmp / "data"), "PYTHONDONTWRITEBYTECODE": "1"}
        before = checkout(args.before, tmp / "before")
        plan = tmp / "plan.json"
        made = [sys.executable, "-c", HARNESS, str(ROOT), "plan", "--cell", CELL]
        subprocess.run([*made, "--world", "cad", "--out", str(plan)], cwd=ROOT, env=env, check=True)
        # Compile both trees once, so that neither pays bytecode compilation in a run.
        for tree in (ROOT, before):
            packages = [str(tree / p) for p in ("robots", "sequencing", "service")]
            subprocess.run([sys.executable, "-m", "compileall", "-q", *packages], check=False)
        env.pop("PYTHONDONTWRITEBYTECODE")
        rows = []
        for label, cli_args in commands(plan).items():
            figures = {}
            for name, tree in (("before", before), ("now", ROOT)):
                figures[name, "warm"] = median_of(tree, cli_args, env, args.runs, cold=False)
                if cold:
                    figures[name, "cold"] = median_of(tree, cli_args, env, args.runs, cold=True)
            rows.append((label, figures))
            print(label, {k: round(v, 3) for k, v in figures.items()}, flush=True)
        store = tmp / "store.db"
        demos, parts = "robots/cells/demos/plates.jsonl", "robots/cells/parts/plates"
        ingest = [sys.executable, "-c", HARNESS, str(ROOT), "ingest", demos, "--part", parts]
        subprocess.run([*ingest, "--db", str(store)], cwd=ROOT, env=env, check=True)
        failed = []
        for label, cli_args in failures(tmp, store).items():
            figures = {
                name: median_of(tree, cli_args, env, args.runs, cold=False, codes=(1, 2))
                for name, tree in (("before", before), ("now", ROOT))
            }
            failed.append((label, figures))
            print(label, {k: round(v, 3) for k, v in figures.items()}, flush=True)
    text = render(rows, args, cold) + "\n\n" + render_failures(failed, args)
    print(text)
    if not args.no_write:
        write_section(SECTION, text)


def render_failures(rows: list, args: argparse.Namespace) -> str:
    """Issue 29, item 2: seconds to fail on a bad argument, and the target."""
    lines = [
        "### Failing on a bad argument",
        "",
        f"Median of {args.runs} warm runs, seconds from start to the error (exit 2; `{args.before}`"
        " may exit 1 or 2). Load average (1 min) when the table was written: "
        f"{os.getloadavg()[0]:.2f} (the target is for an idle machine).",
        "",
        f"| command | {args.before} s | now s | ratio |",
        "|---|---|---|---|",
    ]
    for label, f in rows:
        lines.append(
            f"| `cellseq {label}` | {f['before']:.2f} | {f['now']:.2f} | "
            f"{f['before'] / f['now']:.1f}× |"
        )
    slowest, label = max((f["now"], label) for label, f in rows)
    lines += [
        "",
        f"Target (issue 29, item 2): each ≤ {FAIL_S:g} s: {verdict(slowest <= FAIL_S)} "
        f"(slowest `cellseq {label}`: {slowest:.2f} s).",
    ]
    return "\n".join(lines)


def render(rows: list, args: argparse.Namespace, cold: bool) -> str:
    kinds = ("warm", "cold") if cold else ("warm",)
    head = ["command"] + [f"{k} {args.before} s | {k} now s | {k} ratio" for k in kinds]
    lines = [
        "## CLI start-up",
        "",
        stamp(SECTION, MODULES),
        f"Median of {args.runs} runs, seconds from start to exit; `{args.before}` is the code "
        "before the lazy imports (issue 17), run from the same environment."
        + (" Cold: the page cache dropped before each run." if cold else " Cold runs need root."),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * (1 + 3 * len(kinds)),
    ]
    for label, f in rows:
        cells = []
        for k in kinds:
            b, n = f["before", k], f["now", k]
            cells += [f"{b:.2f}", f"{n:.2f}", f"{b / n:.1f}×"]
        lines.append(f"| `{label}` | " + " | ".join(cells) + " |")
    lines += ["", help_target(rows, kinds), *NOTE.splitlines()]
    return "\n".join(lines)


def help_target(rows: list, kinds: tuple[str, ...]) -> str:
    """Issue 17's target against the slowest `--help` measured today, warm or cold."""
    helps = [(label, f) for label, f in rows if label.endswith("--help")]
    seconds, label, kind = max((f["now", k], label, k) for label, f in helps for k in kinds)
    return (
        f"Target (issue 17): `--help` of the CLI and of each command ≤ {HELP_S:g} s, measured "
        f"on {' and '.join(f'`{name}`' for name, _ in helps)}: {verdict(seconds <= HELP_S)} "
        f"(slowest `{label}`, {kind}: {seconds:.2f} s)."
    )


if __name__ == "__main__":
    main()
