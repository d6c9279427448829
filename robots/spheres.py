"""Collision spheres of robot links: per collision mesh, spheres whose union holds the solid.

The compiled checker (robots/native/statecheck.cpp) tries them before coal: a body whose
spheres are all clear of an obstacle (another body, the voxels) is clear of it. They are
data (robots/spheres/*.json), written by ``python -m robots.examples.spheres``, which
builds them to contain each mesh; a mesh is found by its fingerprint, so a mesh that is not
the one they were made for has none and is checked by coal alone.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import numpy as np
import trimesh

SPHERES_DIR = Path(__file__).parent / "spheres"


def fingerprint(mesh: trimesh.Trimesh) -> str:
    """A mesh's identity: a digest of its vertices (to 0.1 µm) and faces."""
    h = hashlib.sha256(np.round(np.asarray(mesh.vertices, dtype=float), 7).tobytes())
    h.update(np.asarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


@functools.cache
def _shipped() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every shipped body's spheres (S, 4) and whether each centre is inside its mesh (S,),
    by mesh fingerprint."""
    out = {}
    for path in sorted(SPHERES_DIR.glob("*.json")):
        for body in json.loads(path.read_text())["bodies"]:
            spheres = np.array(body["spheres"], dtype=float).reshape(-1, 4)
            out[body["fingerprint"]] = (spheres, np.array(body["centre_inside"], dtype=bool))
    return out


def mesh_spheres(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray] | None:
    """The spheres holding ``mesh`` (its frame) and which centres lie inside it; None when
    none were made for this mesh."""
    return _shipped().get(fingerprint(mesh))
