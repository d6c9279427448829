"""Parts in the store: a part id is bound to one definition, identified by its content hash.

The hash covers the part id and its tasks (ids, kinds, tools, positions, normals, neighbours,
precedence, attributes): what a demo is checked against and what sequencing sees. Geometry is
stored but left out of the hash, since a mesh path differs between checkouts of the same part.
A mesh file is stored with its part (service.store.meshes), so that any server plans it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from pydantic import ValidationError
from sqlalchemy import Connection, select

from robots.cell import CellError, Part, Task, load_part
from robots.geometry import Mesh
from robots.issues import FileError, Issue, validation_issues
from service.store import meshes
from service.store.db import Store, StoreError
from service.store.demofile import PartRules
from service.store.sql import insert_ignore
from service.store.tables import PartRow


@dataclass(frozen=True)
class PartFile:
    """A part given on the command line, validated, with its hash."""

    part: Part
    source: str
    content_hash: str


def part_hash(part_id: str, tasks: list[dict[str, Any]]) -> str:
    key = json.dumps({"id": part_id, "tasks": tasks}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(key.encode()).hexdigest()


def read_part_files(paths: list[Path]) -> list[PartFile]:
    """Every given part file (a folder: its *.yaml files), validated; all problems of all
    files raised together."""
    issues: list[Issue] = []
    parts: dict[str, PartFile] = {}
    files = [
        f for p in paths for f in (sorted(Path(p).glob("*.yaml")) if Path(p).is_dir() else [p])
    ]
    for path in files:
        try:
            part = load_part(path)
        except CellError as e:
            issues += e.issues
            continue
        tasks = [t.model_dump(mode="json") for t in part.tasks]
        pf = PartFile(part, str(path), part_hash(part.id, tasks))
        other = parts.get(part.id)
        if other and other.content_hash != pf.content_hash:
            msg = f"part {part.id!r} is also defined, differently, in {other.source}"
            issues.append(Issue(str(path), None, "id", msg))
        parts[part.id] = pf
    if issues:
        raise FileError(issues)
    return list(parts.values())


@dataclass(frozen=True)
class StoredPart:
    pk: int
    part_id: str
    content_hash: str
    tasks: list[dict[str, Any]]
    meta: dict[str, Any]

    def rules(self) -> PartRules:
        return PartRules.from_tasks(self.part_id, ((t["id"], t["after"]) for t in self.tasks))

    def part(self) -> Part:
        """The part for sequencing: tasks validated, geometry left as stored.

        The geometry may name a mesh file on another machine, and sequencing never reads it.
        """
        tasks = [Task.model_validate(t) for t in self.tasks]
        return Part.model_construct(id=self.part_id, tasks=tasks, meta=self.meta)


def stored_parts(conn: Connection, part_ids: list[str] | None = None) -> dict[str, StoredPart]:
    """Stored parts by id (all, or those of `part_ids` that exist)."""
    query = select(PartRow.id, PartRow.part_id, PartRow.content_hash, PartRow.definition)
    if part_ids is not None:
        query = query.where(PartRow.part_id.in_(part_ids))
    return {
        r.part_id: StoredPart(
            r.id, r.part_id, r.content_hash, r.definition["tasks"], r.definition.get("meta", {})
        )
        for r in conn.execute(query)
    }


def conflicts(given: list[PartFile], stored: dict[str, StoredPart]) -> list[Issue]:
    """A given part whose id is stored with other tasks: demos were checked against those."""
    issues = []
    for pf in given:
        old = stored.get(pf.part.id)
        if old and old.content_hash != pf.content_hash:
            issues.append(
                Issue(
                    pf.source,
                    None,
                    "tasks",
                    f"part {pf.part.id!r} is stored with other tasks (hash {old.content_hash[:12]},"
                    f" this file {pf.content_hash[:12]}); a stored part's tasks never change: "
                    "give the changed part a new id",
                )
            )
    return issues


def rules_of_given(conn: Connection, given: list[PartFile]) -> dict[str, PartRules | None]:
    """What records of the given part files must satisfy, once they agree with the store
    (a given part whose tasks differ from the stored one raises FileError)."""
    bad = conflicts(given, stored_parts(conn, [pf.part.id for pf in given]))
    if bad:
        raise FileError(bad)
    return {
        pf.part.id: PartRules.from_tasks(pf.part.id, ((t.id, t.after) for t in pf.part.tasks))
        for pf in given
    }


def put_parts(conn: Connection, given: list[PartFile]) -> tuple[dict[str, int], list[str]]:
    """Store the parts not yet stored (with their mesh files); their primary keys by id, and
    the ids added."""
    now = datetime.now(UTC)
    rows = [
        {
            "part_id": pf.part.id,
            "content_hash": pf.content_hash,
            "definition": _definition(conn, pf.part),
            "tasks": len(pf.part.tasks),
            "source_file": pf.source,
            "stored_at": now,
        }
        for pf in given
    ]
    added = []
    if rows:
        stmt = insert_ignore(conn, PartRow.__table__, ["part_id"]).returning(PartRow.part_id)
        added = [r.part_id for r in conn.execute(stmt, rows)]
    stored = stored_parts(conn, [pf.part.id for pf in given])
    bad = conflicts(given, stored)  # another process may have stored the id meanwhile
    if bad:
        raise FileError(bad)
    return {pid: sp.pk for pid, sp in stored.items()}, added


def get_part(store: Store, part_id: str) -> Part:
    """A stored part (its tasks, for sequencing); StoreError if unknown."""
    with store.read() as conn:
        found = stored_parts(conn, [part_id]).get(part_id)
    if found is None:
        raise StoreError(f"part {part_id!r} is not in the store")
    return found.part()


def get_part_with_geometry(store: Store, part_id: str) -> Part:
    """A stored part as a whole (pose, geometry, tasks), for planning; StoreError if unknown,
    CellError if its geometry cannot be used on this machine (a mesh file not found here)."""
    with store.read() as conn:
        row = conn.execute(select(PartRow.definition).where(PartRow.part_id == part_id)).first()
    if row is None:
        raise StoreError(f"part {part_id!r} is not in the store")
    definition = dict(row.definition)
    geometry = definition.get("geometry") or {}
    if str(geometry.get("file", "")).startswith(meshes.PREFIX):
        try:
            local = meshes.local_copy(store, geometry["file"])
        except StoreError as e:
            issue = Issue(f"stored part {part_id}", None, "geometry.file", str(e))
            raise CellError([issue]) from e
        definition["geometry"] = {**geometry, "file": str(local)}
    try:
        return Part.model_validate(definition)
    except ValidationError as e:
        raise CellError(validation_issues(e, definition, f"stored part {part_id}")) from e


def _definition(conn: Connection, part: Part) -> dict[str, Any]:
    """The part as stored: a mesh file's path replaced by the stored copy's reference."""
    definition = part.model_dump(mode="json")
    if isinstance(part.geometry, Mesh):
        definition["geometry"]["file"] = meshes.put_mesh(conn, Path(part.geometry.file))
    return definition
