"""sequencing sees the physical world only through arrays: it imports neither robots nor service."""

from __future__ import annotations

import ast
from pathlib import Path

import sequencing

FORBIDDEN = {"robots", "service"}


def test_sequencing_imports_neither_robots_nor_service():
    package = Path(sequencing.__file__).parent
    offenders = []
    for path in sorted(package.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not offenders
    assert len(list(package.glob("*.py"))) > 10
