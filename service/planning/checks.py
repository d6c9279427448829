"""``cellseq check``: is a cell file usable, and which of its tasks can the robot reach? Is a
part file usable on its own, and what will sequencing see of it?"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from robots.cell import load_cell, load_part
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from sequencing.candidates import candidate_features
from service.tasksets import part_taskset


@dataclass(frozen=True)
class TaskCheck:
    id: str
    tool: str
    reachable: bool
    solutions: int  # collision-free IK solutions found
    q: list[float] | None  # the one closest to home
    clearance: float | None  # metres, at q, to everything but the part under the tool
    closest: str | None  # the pair at that clearance
    rejected: list[list[str]]  # contacts of IK solutions that collide


@dataclass(frozen=True)
class CellCheck:
    cell: str
    file: str
    robot: str
    dof: int
    part: str
    tasks: list[TaskCheck]
    static_contacts: list[str]  # base-fixed robot bodies touching the cell, not re-checked

    @property
    def reachable(self) -> int:
        return sum(t.reachable for t in self.tasks)

    def to_json(self) -> dict:
        return {
            **asdict(self),
            "valid": True,
            "reachable": self.reachable,
            "task_count": len(self.tasks),
        }


@dataclass(frozen=True)
class PartCheck:
    """A part file on its own: what sequencing will see of it."""

    part: str
    file: str
    tasks: int
    tools: list[str]
    kinds: list[str]
    attributes: dict[str, int]  # numeric attribute -> tasks that carry it
    categories: dict[str, int]  # string attribute -> tasks that carry it
    edge_neighbors: int  # pairs
    corner_neighbors: int
    weighted_edges: bool
    precedence: int  # `after` edges
    geometry: bool  # needed only where a plan collides with the part
    meta: dict
    candidate_features: int

    def to_json(self) -> dict:
        return {**asdict(self), "valid": True}


def check_part(path: str | Path) -> PartCheck:
    """Validate a part file (raises CellError naming every problem) and summarise it."""
    part = load_part(path)
    ts = part_taskset(part)
    return PartCheck(
        part=part.id,
        file=str(path),
        tasks=ts.n,
        tools=sorted(set(ts.tools)),
        kinds=sorted(set(ts.kinds)),
        attributes={k: int((~np.isnan(v)).sum()) for k, v in ts.attributes.items()},
        categories={k: sum(x != "" for x in v) for k, v in ts.categories.items()},
        edge_neighbors=int(ts.adjacency.sum()) // 2,
        corner_neighbors=int(ts.corner_neighbours.sum()) // 2,
        weighted_edges=ts.edge_weight is not None,
        precedence=int(ts.precedence.sum()),
        geometry=part.geometry is not None,
        meta=part.meta,
        candidate_features=len(candidate_features([ts])),
    )


def check_cell(path: str | Path) -> CellCheck:
    """Validate the file (raises CellError) and solve IK with collision checks for each task."""
    cell = load_cell(path)
    robot = load_robot(cell)
    worlds = worlds_for(robot, cell)
    checks = []
    for reach in reach_tasks(robot, cell, worlds):
        best = reach.solutions[0] if reach.solutions else None
        world = worlds[reach.tool]
        contact = None if best is None else world.clearance(best, skip=world.tool_part_pairs())
        checks.append(
            TaskCheck(
                id=reach.task,
                tool=reach.tool,
                reachable=reach.reachable,
                solutions=len(reach.solutions),
                q=None if best is None else [round(float(v), 6) for v in best],
                clearance=None if contact is None else round(contact.distance, 6),
                closest=None if contact is None else str(contact),
                rejected=[[str(c) for c in contacts] for contacts in reach.rejected],
            )
        )
    static = sorted({str(c) for w in worlds.values() for c in w.static_contacts})
    return CellCheck(
        cell=cell.name,
        file=str(path),
        robot=robot.name,
        dof=robot.nq,
        part=cell.part.id,
        tasks=checks,
        static_contacts=static,
    )
