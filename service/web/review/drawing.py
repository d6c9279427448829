"""An order of a part's tasks drawn from above as SVG, as task_order.png draws a plan.

The part's outline (the convex hull of its geometry seen from above, or a margin around the
tasks where the geometry is not at hand), the tool path as straight moves from task to
task with an arrow each (dashed where the tool changes), every task a dot in its tool's
colour numbered by when it is done, the first ringed. Coordinates are the part's frame, x
to the right and y up. Drawn on the server: no script and no library in the page.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from html import escape

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from robots.cell import Part

WIDTH = 360  # px of the drawing; the height follows the part's aspect
PAD = 22  # px around the part, room for the numbers
MARGIN = 0.1  # share of the tasks' extent around them when the geometry is unknown
TOOL_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b")


@dataclass(frozen=True)
class PartPlan:
    """What every drawing of one part shares: task positions, tools, outline, scale."""

    part_id: str
    xy: dict[str, tuple[float, float]]  # task id -> px
    tools: dict[str, str]  # task id -> tool
    colours: dict[str, str]  # tool -> colour
    outline: list[tuple[float, float]]  # px, closed
    height: int

    @classmethod
    def of(cls, part: Part) -> PartPlan:
        """The part's drawing frame; its geometry gives the outline where it is loaded."""
        tasks = np.array([t.position[:2] for t in part.tasks], dtype=float)
        hull = _outline(part, tasks)
        extent = np.vstack([hull, tasks])
        lo, hi = extent.min(axis=0), extent.max(axis=0)
        scale = (WIDTH - 2 * PAD) / max(hi[0] - lo[0], 1e-9)
        height = int(np.ceil((hi[1] - lo[1]) * scale)) + 2 * PAD

        def px(p: np.ndarray) -> tuple[float, float]:
            return (
                round(float(PAD + (p[0] - lo[0]) * scale), 1),
                round(float(height - PAD - (p[1] - lo[1]) * scale), 1),
            )

        tools = sorted({t.tool for t in part.tasks})
        return cls(
            part_id=part.id,
            xy={t.id: px(p) for t, p in zip(part.tasks, tasks, strict=True)},
            tools={t.id: t.tool for t in part.tasks},
            colours={tool: TOOL_COLOURS[k % len(TOOL_COLOURS)] for k, tool in enumerate(tools)},
            outline=[px(p) for p in hull],
            height=height,
        )

    def svg(self, order: list[str], title: str) -> str:
        """The order drawn (module doc); `title` names it for screen readers and tooltips."""
        out = [
            f'<svg xmlns="http://www.w3.org/2000/svg" class="order" viewBox="0 0 {WIDTH} '
            f'{self.height}" width="{WIDTH}" height="{self.height}" role="img">',
            f"<title>{escape(title)}</title>",
            '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="6" '
            'markerHeight="6" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" '
            'fill="#444"/></marker></defs>',
            '<polygon class="outline" points="'
            + " ".join(f"{x},{y}" for x, y in self.outline)
            + '" fill="#f5deb3" stroke="#8b5a2b" stroke-width="1.5"/>',
        ]
        for a, b in itertools.pairwise(order):
            (x0, y0), (x1, y1) = _shortened(self.xy[a], self.xy[b], 6.0)
            change = self.tools[a] != self.tools[b]
            dash = ' stroke-dasharray="5,3"' if change else ""
            kind = "move tool-change" if change else "move"
            out.append(
                f'<line class="{kind}" x1="{x0}" y1="{y0}" x2="{x1}" y2="{y1}" stroke="#444" '
                f'stroke-width="1.2"{dash} marker-end="url(#arrow)"/>'
            )
        for k, task in enumerate(order, start=1):
            x, y = self.xy[task]
            colour = self.colours[self.tools[task]]
            if k == 1:
                out.append(
                    f'<circle class="first" cx="{x}" cy="{y}" r="8" fill="none" '
                    f'stroke="#2ca02c" stroke-width="2"/>'
                )
            out.append(
                f'<circle class="task" data-task="{escape(task)}" cx="{x}" cy="{y}" r="4" '
                f'fill="{colour}"><title>{k}. {escape(task)} ({escape(self.tools[task])})'
                "</title></circle>"
            )
            out.append(
                f'<text class="number" x="{x + 6}" y="{y - 6}" font-size="11" '
                f'font-family="sans-serif">{k}</text>'
            )
        out.append("</svg>")
        return "".join(out)


def _outline(part: Part, tasks: np.ndarray) -> np.ndarray:
    """(k, 2) outline of the part from above, counter-clockwise."""
    points = tasks
    if part.geometry is not None:
        try:
            points = np.asarray(part.geometry.mesh().vertices)[:, :2]
        except (OSError, ValueError):  # a mesh file not on this machine: the tasks' extent
            points = tasks
    if points is tasks:
        lo, hi = tasks.min(axis=0), tasks.max(axis=0)
        pad = np.maximum((hi - lo) * MARGIN, 0.01)
        (x0, y0), (x1, y1) = lo - pad, hi + pad
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:  # a flat or degenerate shape: its bounding rectangle
        (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _shortened(a: tuple[float, float], b: tuple[float, float], by: float):
    """The segment a→b with `by` px taken off each end (the arrow stops at the dot)."""
    pa, pb = np.array(a), np.array(b)
    length = float(np.linalg.norm(pb - pa))
    if length <= 2 * by:
        return a, b
    step = (pb - pa) / length * by
    return tuple(np.round(pa + step, 1)), tuple(np.round(pb - step, 1))
