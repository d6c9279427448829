"""Parts' mesh files in the store, so that a stored part plans on any machine.

Ingesting a part whose geometry is a mesh stores the file's bytes (once per content) and
the part's geometry then names the stored copy (``stored-mesh:SHA256.stl``) instead of a
path on the ingesting machine. Planning a stored part writes the mesh into a local cache
(``$XDG_CACHE_HOME/cellseq/meshes``, content-addressed, so processes can share it).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import Connection, select

from service.store.db import Store, StoreError
from service.store.sql import insert_ignore
from service.store.tables import MeshRow

PREFIX = "stored-mesh:"
REF = re.compile(r"^stored-mesh:([0-9a-f]{64})(\.[a-z]{3})$")


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cellseq" / "meshes"


def put_mesh(conn: Connection, path: Path) -> str:
    """Store the mesh file (unless its content is stored already); its reference."""
    data = path.read_bytes()
    digest = _sha256(data)
    suffix = path.suffix.lower()
    row = {
        "content_hash": digest,
        "suffix": suffix,
        "size": len(data),
        "data": data,
        "stored_at": datetime.now(UTC),
    }
    conn.execute(insert_ignore(conn, MeshRow.__table__, ["content_hash"]), [row])
    return f"{PREFIX}{digest}{suffix}"


def local_copy(store: Store, ref: str) -> Path:
    """The stored mesh as a local file (fetched once into the cache); StoreError when the
    reference is malformed or its mesh is not in the store."""
    found = REF.match(ref)
    if found is None:
        raise StoreError(f"not a stored mesh reference: {ref!r}")
    digest, suffix = found.groups()
    path = cache_dir() / f"{digest}{suffix}"
    if path.is_file() and _sha256(path.read_bytes()) == digest:
        return path
    with store.read() as conn:
        data = conn.scalar(select(MeshRow.data).where(MeshRow.content_hash == digest))
    if data is None or _sha256(data) != digest:
        raise StoreError(f"stored mesh {digest[:12]} is missing from the store")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=suffix, delete=False) as tmp:
        tmp.write(data)
    os.replace(tmp.name, path)  # atomic: a concurrent reader sees the whole file or none
    return path


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()
