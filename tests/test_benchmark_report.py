"""The benchmark report (docs/benchmarks/): every section has provenance, names modules that
exist and is listed by a current index; stale sections are reported, not failed. The stale
logic itself runs on throwaway git repositories."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent / "bench"
sys.path.insert(0, str(BENCH))

import bench_cli_startup  # noqa: E402
import bench_deploy  # noqa: E402
import bench_fuzz  # noqa: E402
import report  # noqa: E402
import run  # noqa: E402
import stale  # noqa: E402

# --- the real docs ----------------------------------------------------------------------------


def full_history() -> bool:
    """Whether this checkout has the history the sections' commits are in (not a shallow
    clone, not an export without .git)."""
    done = stale.git(stale.ROOT, "rev-parse", "--is-shallow-repository", check=False)
    return done.returncode == 0 and done.stdout.strip() == "false"


def test_every_section_has_provenance() -> None:
    sections = stale.read_sections()  # raises SectionError for a section without it
    assert sections, "docs/benchmarks/ has no sections"
    for s in sections:
        p = s.provenance
        assert p.date[:4].isdigit() and p.machine and p.command and p.modules, s.name


def test_every_section_names_a_commit_of_the_history() -> None:
    if not full_history():
        pytest.skip("a shallow clone or no git history: the sections' commits are not here")
    for s in stale.read_sections():
        known = stale.git(stale.ROOT, "cat-file", "-e", f"{s.provenance.revision}^{{commit}}")
        assert known.returncode == 0, f"{s.name}: commit {s.provenance.revision} unknown"


def test_every_module_a_section_names_exists() -> None:
    assert stale.missing_modules(stale.ROOT, stale.read_sections()) == []


def test_the_index_lists_the_sections_as_they_are() -> None:
    assert stale.index_is_current(), (
        "docs/benchmarks/README.md is out of date: run tests/bench/stale.py"
    )


def test_stale_sections_are_reported_not_failed() -> None:
    if not full_history():
        pytest.skip("a shallow clone or no git history: staleness needs the history")
    found = stale.stale_sections(stale.ROOT, stale.read_sections())
    for name, why in found.items():
        print(f"stale: {name}: {why}")
    assert all(why for why in found.values())


def test_make_bench_runs_or_reports_every_section() -> None:
    sections = stale.read_sections()
    runs, reported = run.plan(sections)
    named = {name for label, _ in runs for name in label.split(", ")}
    named |= {line.split(":", 1)[0] for line in reported}
    assert {s.name for s in sections} <= named
    for _, argv in runs:
        script = next(word for word in argv if word.startswith("tests/bench/"))
        assert (stale.ROOT / script).is_file(), script


def test_the_old_notebook_is_gone() -> None:
    assert not (stale.ROOT / "docs" / "benchmarks.md").exists()


# --- the stale logic on a throwaway repository ----------------------------------------------


def sh(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def commit_all(repo: Path, message: str) -> str:
    sh(repo, "add", "-A")
    sh(repo, "commit", "-q", "-m", message)
    return sh(repo, "rev-parse", "--short", "HEAD")


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """A repository with two library files, committed."""
    sh(tmp_path, "init", "-q")
    sh(tmp_path, "config", "user.email", "bench@example.com")
    sh(tmp_path, "config", "user.name", "bench")
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "a.py").write_text("A = 1\n" * 20)
    (tmp_path / "lib" / "b.py").write_text("B = 2\n" * 20)
    commit_all(tmp_path, "library")
    return tmp_path


def measured(repo: Path, modules: tuple[str, ...], digest: str = "") -> stale.Provenance:
    """A section measured now, at the repository's HEAD."""
    return stale.Provenance(
        section="s",
        commit=sh(repo, "rev-parse", "--short", "HEAD"),
        date="2026-12-24",
        machine="test",
        command="python tests/bench/bench_x.py",
        modules=modules,
        digest=digest,
    )


def test_a_section_is_fresh_until_its_module_changes(repo: Path) -> None:
    p = measured(repo, ("lib/a.py",))
    (repo / "lib" / "b.py").write_text("B = 3\n")
    commit_all(repo, "another module")
    assert stale.staleness(repo, p) is None
    (repo / "lib" / "a.py").write_text("A = 2\n")
    changed = commit_all(repo, "its module")
    assert stale.staleness(repo, p) == f"modules changed in {changed}"


def test_a_module_that_only_moved_keeps_its_section_fresh(repo: Path) -> None:
    p = measured(repo, ("pkg/a.py",))  # the path it has now; it was lib/a.py when measured
    (repo / "pkg").mkdir()
    sh(repo, "mv", "lib/a.py", "pkg/a.py")
    commit_all(repo, "move")
    assert stale.staleness(repo, p) is None


def test_a_moved_package_keeps_its_section_fresh(repo: Path) -> None:
    p = measured(repo, ("pkg/lib",))
    (repo / "pkg").mkdir()
    sh(repo, "mv", "lib", "pkg/lib")
    commit_all(repo, "move the package")
    assert stale.staleness(repo, p) is None


def test_a_change_before_the_move_is_followed_to_the_old_path(repo: Path) -> None:
    p = measured(repo, ("pkg/a.py",))
    (repo / "lib" / "a.py").write_text("A = 2\n" * 20)
    changed = commit_all(repo, "change, then move")
    (repo / "pkg").mkdir()
    sh(repo, "mv", "lib/a.py", "pkg/a.py")
    commit_all(repo, "move")
    assert stale.staleness(repo, p) == f"modules changed in {changed}"


def test_a_move_with_an_edit_is_a_change(repo: Path) -> None:
    p = measured(repo, ("pkg/a.py",))
    (repo / "pkg").mkdir()
    sh(repo, "mv", "lib/a.py", "pkg/a.py")
    (repo / "pkg" / "a.py").write_text("A = 1\n" * 19 + "A = 9\n")
    moved = commit_all(repo, "move and edit")
    assert stale.staleness(repo, p) == f"modules changed in {moved}"


def test_a_dirty_measurement_committed_unchanged_is_fresh(repo: Path) -> None:
    (repo / "lib" / "a.py").write_text("A = 5\n")  # measured before committing this edit
    p = measured(repo, ("lib/a.py",), stale.modules_digest(repo, ("lib/a.py",), rev=None))
    p = replace(p, commit=p.commit + stale.DIRTY)
    commit_all(repo, "the edit measured")
    assert stale.staleness(repo, p) is None
    (repo / "lib" / "a.py").write_text("A = 6\n")
    later = commit_all(repo, "a later edit")
    assert stale.staleness(repo, p) == f"modules changed in {later}"


def test_a_commit_git_does_not_know_is_stale(repo: Path) -> None:
    p = replace(measured(repo, ("lib/a.py",)), commit="0000000")
    assert "unknown" in stale.staleness(repo, p)


# --- sections, the index, writing ------------------------------------------------------------


def block(provenance: stale.Provenance, text: str = "## A table\n\n| x |") -> str:
    name = provenance.section
    return f"<!-- BEGIN {name} -->\n{provenance.to_comment()}\n{text}\n<!-- END {name} -->\n"


def test_provenance_round_trips_through_its_comment(repo: Path) -> None:
    p = measured(repo, ("lib/a.py", "lib"), digest="abc")
    assert stale.Provenance.from_comment("x\n" + p.to_comment() + "\ny") == p


def test_a_section_without_provenance_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "area.md").write_text("<!-- BEGIN s -->\n## A table\n<!-- END s -->\n")
    with pytest.raises(stale.SectionError, match=r"area\.md, section s"):
        stale.read_sections(tmp_path)


def test_a_section_whose_provenance_names_another_is_an_error(repo: Path, tmp_path: Path) -> None:
    p = measured(repo, ("lib/a.py",))
    (tmp_path / "area.md").write_text(
        block(p).replace("BEGIN s", "BEGIN t").replace("END s", "END t")
    )
    with pytest.raises(stale.SectionError, match="names section s"):
        stale.read_sections(tmp_path)


def test_the_index_check_ignores_only_the_status(repo: Path, tmp_path: Path) -> None:
    p = measured(repo, ("lib/a.py",))
    (tmp_path / "area.md").write_text(block(p))
    stale.write_index(tmp_path, repo, bench=tmp_path)
    assert stale.index_is_current(tmp_path, bench=tmp_path)
    (repo / "lib" / "a.py").write_text("A = 2\n")
    commit_all(repo, "its module")  # stale now, the index says current: still current
    assert stale.index_is_current(tmp_path, bench=tmp_path)
    stale.write_index(tmp_path, repo, bench=tmp_path)
    assert "**stale**: modules changed in" in (tmp_path / "README.md").read_text()
    (tmp_path / "area.md").write_text(block(replace(p, date="2027-01-01")))
    assert not stale.index_is_current(tmp_path, bench=tmp_path)


def test_write_section_stamps_places_and_indexes(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("CELLSEQ_BENCH_DOCS", str(tmp_path))
    text = f"## First\n\n{report.stamp('trial', ['robots/collision.py'])}\n\n| 1 |"
    path = report.write_section("trial", text, "area")
    report.write_section("trial", text.replace("| 1 |", "| 2 |"))
    [section] = stale.read_sections(tmp_path)
    assert path == tmp_path / "area.md" and section.path == path
    assert "| 2 |" in path.read_text() and "| 1 |" not in path.read_text()
    assert section.provenance.modules == ("robots/collision.py",)
    assert section.provenance.commit.removesuffix(stale.DIRTY) == report.commit().removesuffix(
        stale.DIRTY
    )
    assert stale.index_is_current(tmp_path)
    with pytest.raises(stale.SectionError):
        report.write_section("trial", "## No stamp")
    with pytest.raises(ValueError, match="no such module"):
        report.stamp("trial", ["robots/nothing.py"])


# --- make bench and the scripts' verdicts -----------------------------------------------------


@pytest.mark.parametrize(
    ("command", "expected"),
    [
        (
            ".venv/bin/python tests/bench/bench_rules.py --rules 'a b,c'",
            ["tests/bench/bench_rules.py", "--rules", "a b,c"],
        ),
        (
            "nice -n 10 python tests/bench/bench_views.py --scenes 20",
            ["nice", "-n", "10", "tests/bench/bench_views.py", "--scenes", "20"],
        ),
        (
            "tests/bench/bench_clutter.py --problems 512",
            ["tests/bench/bench_clutter.py", "--problems", "512"],
        ),
        ("A=1 python3.11 tests/bench/bench_grpc.py", ["env", "A=1", "tests/bench/bench_grpc.py"]),
    ],
)
def test_a_recorded_command_runs_again_as_recorded(command: str, expected: list[str]) -> None:
    argv = run.argv_of(command)
    assert argv is not None and sys.executable in argv
    assert [w for w in argv if w != sys.executable] == expected


@pytest.mark.parametrize(
    "command",
    ["make fuzz", "CELLSEQ_FUZZ_CASES=10000 pytest tests/fuzz", "python tests/bench/nothing.py"],
)
def test_a_command_that_is_no_benchmark_script_is_reported(command: str) -> None:
    assert run.argv_of(command) is None


def test_the_cli_startup_verdict_follows_the_figures() -> None:
    def rows(seconds: float) -> list:
        return [
            ("cellseq --help", {("now", "warm"): 0.2}),
            ("cellseq check --help", {("now", "warm"): seconds}),
        ]

    assert ": met (slowest `cellseq check --help`, warm: 0.40 s)" in bench_cli_startup.help_target(
        rows(0.4), ("warm",)
    )
    assert ": NOT met" in bench_cli_startup.help_target(rows(0.6), ("warm",))


def test_fuzz_figures_are_read_from_hypothesis_statistics() -> None:
    output = """tests/fuzz/test_fuzz_files.py::test_model_files:

  - during generate phase (75.10 seconds):
    - Typical runtimes: ~ 7ms, of which < 1ms in data generation
    - 9998 passing, 2 failing, and 0 invalid test cases
    - Found 1 distinct error in this phase

  - during shrink phase (3.00 seconds):
    - 0 passing, 40 failing, and 0 invalid test cases
FAILED tests/fuzz/test_fuzz_files.py::test_model_files - KeyError: 'x'
"""
    outcome = bench_fuzz.parse("t", output, 80.0, failed=True)
    assert (outcome.cases, outcome.crashes) == (10_000, 1)
    assert outcome.failure.endswith("KeyError: 'x'")
    assert bench_fuzz.parse("t", "1 passed", 1.0, failed=False) is None


def test_deploy_figures_are_read_from_the_test_output() -> None:
    printed = (
        "served 540 calls, 0 failed; while the replica was down nginx tried it 4 times in 12 s\n"
    )
    done = bench_deploy.parse(printed + "1 passed, 2 deselected in 84.00s", 0, 84.0)
    assert (done.served, done.failed, done.tried, done.outcome) == (540, 0, 4, "passed")
    lost = bench_deploy.parse("FAILED tests/deploy/x.py::test - AssertionError: lost", 1, 90.0)
    assert lost.served is None and lost.outcome == "failed: AssertionError: lost"
