"""The clutter benchmark's fixed problem set: generated once, stored, re-checked when read.

Problems come from robots.examples.clutter (six scene kinds, Panda and UR5); making them
costs seconds of IK each on a loaded machine, so a run reads them from
tests/bench/data/clutter-<robot>.json, made by ``bench_clutter.py --regenerate``. The file
names the digest of the generator it came from; a run refuses a file whose generator has
changed since. Each problem records whether its straight joint-space segment is blocked,
found by the independent dense re-check (``Recheck``), so a run keeps the blocked ones and
says how many it dropped.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from robots.examples.clutter import KINDS, TOOL, problems, scene
from robots.motion import densify
from robots.robot import Robot, load_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from coaloracle import build_coal_oracle

ROOT = Path(__file__).resolve().parents[2]
GENERATOR = ROOT / "robots/examples/clutter.py"
DATA = Path(__file__).resolve().parent / "data"
DENSE_STEP = 0.001  # rad: the largest joint step between two re-checked states
WANT = 24  # problems with a blocked straight segment, per robot and scene kind
MAX_LAYOUTS = 100


@dataclass(frozen=True)
class Stored:
    """One stored problem: its scene by kind and layout seed, its ends, and whether the
    straight segment between them is blocked (on the dense re-check)."""

    kind: str
    layout: int
    start: np.ndarray
    goal: np.ndarray
    blocked: bool


class Recheck:
    """pinocchio + coal on the URDF's collision meshes, the tool and the cell's obstacles
    (tests/coaloracle.py: its pairs from pinocchio's own SRDF reader), states
    ``DENSE_STEP`` apart: no code of the planner's collision world. The loop over states is
    pinocchio's own (a broad-phase pool: 1 thread), 20x faster than one call per state and
    the same answers (tests/test_clutterset.py)."""

    def __init__(self, arm: Robot, cell) -> None:
        self.arm = arm
        self.model = build_coal_oracle(arm, cell, TOOL, False)
        self.pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
            arm.model, self.model, 1
        )

    def colliding(self, qs: np.ndarray, first: bool = False) -> np.ndarray:
        """True where a configuration collides; with ``first``, stops at the first that does
        (then only whether any is True means anything)."""
        q = np.asfortranarray(np.atleast_2d(qs).T)
        return np.asarray(pin.computeCollisionsInParallel(1, self.pool, q, True, first), bool)

    def path_collides(self, path: np.ndarray) -> bool:
        """Whether any state of the polyline, ``DENSE_STEP`` apart, collides."""
        dense = densify(path, DENSE_STEP)
        assert np.abs(np.diff(dense, axis=0)).max(initial=0.0) <= DENSE_STEP * (1 + 1e-9)
        coarse = self.colliding(dense[::50], first=True).any()  # most hits cost a few states
        return bool(coarse or self.colliding(dense, first=True).any())


def generator_digest() -> str:
    return hashlib.sha256(GENERATOR.read_bytes()).hexdigest()[:16]


def path_of(robot: str) -> Path:
    return DATA / f"clutter-{robot}.json"


def generate(robot: str, want: int = WANT, kinds=KINDS) -> list[dict]:
    """Problems of each kind, layout after layout, until ``want`` have a blocked straight
    segment (or ``MAX_LAYOUTS`` layouts are used): every problem of those layouts, classified."""
    out = []
    for kind in kinds:
        blocked = 0
        for layout in range(MAX_LAYOUTS):
            if blocked >= want:
                break
            found = list(problems(robot, kind, layout))
            if not found:
                continue
            check = Recheck(load_robot(found[0].cell), found[0].cell)
            for p in found:
                straight = check.path_collides(np.array([p.start, p.goal]))
                blocked += straight
                out.append(
                    {
                        "kind": kind,
                        "layout": layout,
                        "start": p.start.tolist(),
                        "goal": p.goal.tolist(),
                        "blocked": straight,
                    }
                )
            print(f"{robot} {kind} layout {layout}: {blocked} blocked so far", flush=True)
    return out


def write(robot: str, stored: list[dict], want: int = WANT) -> Path:
    """The problem file of ``robot``, naming the generator it came from."""
    path = path_of(robot)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"generator": generator_digest(), "robot": robot, "want": want, "problems": stored}
    path.write_text(json.dumps(doc, indent=0) + "\n")
    return path


def load(robot: str) -> list[Stored]:
    """The stored problems of ``robot``; a clear error if the file is missing or stale."""
    path = path_of(robot)
    if not path.is_file():
        raise SystemExit(f"{path}: no such file; make it with bench_clutter.py --regenerate")
    doc = json.loads(path.read_text())
    if doc.get("generator") != generator_digest():
        raise SystemExit(
            f"{path}: made by another version of {GENERATOR.relative_to(ROOT)} "
            f"(digest {doc.get('generator')}, now {generator_digest()}); "
            "make it again with bench_clutter.py --regenerate"
        )
    return [
        Stored(p["kind"], p["layout"], np.array(p["start"]), np.array(p["goal"]), p["blocked"])
        for p in doc["problems"]
    ]


def cell_of(robot: str, p: Stored):
    """The problem's scene, made again from its seed (cheap, unlike its ends)."""
    return scene(robot, p.kind, p.layout)
