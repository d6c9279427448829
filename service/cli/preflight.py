"""A command's arguments checked before anything heavy is imported.

Loading a cell imports pinocchio and trimesh, ordering imports torch, planning OMPL: seconds
each. A mistyped path, an unknown option value or an id the store does not have should fail
at once (tests/test_cli_fast_failures.py holds every command to a second), so each command
first runs the checks here, which need only the standard library, and the store's tables
where an id must be looked up (service.learning.storeids, with sqlite3 for a SQLite store).
"""

from __future__ import annotations

import math
from pathlib import Path

# What a value that names a file looks like: a stored id or NAME@VERSION has neither a
# folder nor one of these endings.
FILE_SUFFIXES = (".yaml", ".yml", ".json", ".jsonl", ".csv")

# robots.motion.PLANNERS, spelled out: that module imports OMPL (tests/test_cli_fast_failures.py
# holds the two equal).
PLANNERS = ("RRTConnect", "RRT", "PRM", "PRMstar", "BITstar", "InformedRRTstar")
ORDERS = ("nearest", "learned", "given:ID,ID,...")
PART_ID, MODEL_REF = "the id of a stored part", "a stored model, NAME or NAME@VERSION"


class ArgumentError(ValueError):
    """A command-line argument that cannot be used; the message names the option."""


def existing_file(path: Path, flag: str) -> Path:
    """``path`` if it is a file; else ArgumentError "FLAG: no such file: PATH"."""
    if _is(path, "file"):
        return path
    if _is(path, "dir"):
        raise ArgumentError(f"{flag}: {path} is a folder, not a file")
    raise ArgumentError(f"{flag}: no such file: {path}")


def existing_folder(path: Path, flag: str) -> Path:
    if _is(path, "dir"):
        return path
    if _is(path, "file"):
        raise ArgumentError(f"{flag}: {path} is a file, not a folder")
    raise ArgumentError(f"{flag}: no such folder: {path}")


def writable_at(path: Path, flag: str) -> Path:
    """``path`` if a file can be written there: its folder exists, and it is no folder."""
    if _is(path, "dir"):
        raise ArgumentError(f"{flag}: {path} is a folder; give a file name")
    folder = path.parent
    if not _is(folder, "dir"):
        raise ArgumentError(f"{flag}: no such folder: {folder}")
    return path


def file_or_id(spec: str, flag: str, what: str) -> Path | None:
    """The file ``spec`` names, or None where ``spec`` is an id for the store. A value that
    looks like a path (a folder in it, or a file's ending) and names no file is "no such
    file", not an id the store lacks: ``what`` says what an id would have been."""
    path = Path(spec).expanduser()
    if _is(path, "file"):
        return path
    if looks_like_path(spec):
        raise ArgumentError(f"{flag}: no such file: {spec} (else give {what})")
    return None


def existing_paths(paths: list[Path] | None, flag: str) -> None:
    """ArgumentError "FLAG: no such file or folder: PATH" for the first of ``paths`` missing."""
    for path in paths or []:
        if not (_is(path, "file") or _is(path, "dir")):
            raise ArgumentError(f"{flag}: no such file or folder: {path}")


def stored_or_files(part: str | None, model: str | None, db: str | None) -> None:
    """``--part`` and ``--model`` each a file, or else an id in the store ``db``: a value that
    looks like a path and names no file is "no such file", an id the store lacks names the
    nearest stored ids. Read from the store's tables alone, before the learner loads."""
    from service.learning.storeids import StoreError, check_ids

    part_id = part if part is None or file_or_id(part, "--part", PART_ID) is None else None
    model_ref = model if model is None or file_or_id(model, "--model", MODEL_REF) is None else None
    try:
        check_ids(db, part_id, model_ref)
    except StoreError as e:
        raise ArgumentError(str(e)) from None


def existing_store(db: str | None) -> None:
    """ArgumentError where the store ``db`` names is a SQLite file that does not exist (a
    database URL is tried when it is opened)."""
    from service.store.location import missing_store, sqlite_file, store_value

    path = sqlite_file(store_value(db))
    if path is not None and not _is(path, "file"):
        raise ArgumentError(str(missing_store(path)))


def looks_like_path(spec: str) -> bool:
    return (
        "/" in spec
        or "\\" in spec
        or spec.startswith(("~", "."))
        or Path(spec).suffix.lower() in FILE_SUFFIXES
    )


def order_kind(spec: str, has_model: bool) -> str:
    """ "nearest", "learned" or "given" for an ``--order`` value; ArgumentError otherwise."""
    if spec in ("nearest", "learned"):
        if spec == "learned" and not has_model:
            raise ArgumentError("--order learned needs --model MODEL")
        return spec
    if spec.startswith("given:"):
        if not [t for t in spec.removeprefix("given:").split(",") if t.strip()]:
            raise ArgumentError("--order given: needs task ids, e.g. given:h1,h2")
        return "given"
    raise ArgumentError(f"--order: expected {', '.join(ORDERS)}; got {spec!r}")


def planner(name: str | None) -> None:
    if name is not None and name not in PLANNERS:
        raise ArgumentError(f"--planner: unknown {name!r}; known: {', '.join(PLANNERS)}")


def positive(value: float | None, flag: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ArgumentError(f"{flag}: must be a positive number, got {value}")


def at_least(value: int | None, low: int, flag: str) -> None:
    if value is not None and value < low:
        raise ArgumentError(f"{flag}: must be at least {low}, got {value}")


def joints(text: str, flag: str) -> list[float]:
    """Comma-separated joint values; ArgumentError naming ``flag`` for anything else."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ArgumentError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    if bad:
        raise ArgumentError(f"{flag}[{bad[0]}]: must be a finite number")
    return values


def _is(path: Path, kind: str) -> bool:
    """Whether ``path`` is a file (or folder); False also for a name no file system takes
    (too long, a NUL byte), which Path.is_file raises on."""
    try:
        return path.is_file() if kind == "file" else path.is_dir()
    except (OSError, ValueError):
        return False
