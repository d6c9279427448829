"""Modules a library imports at its own import but uses only in functions nothing here calls:
loaded at their first use instead.

toppra 0.6.10 imports matplotlib.pyplot unconditionally (toppra.algorithm.algorithm, for its
plotting helpers; toppra.parametrizer too): some 0.4 s of a 3.5 s `cellseq plan` on an idle
2-core machine, for plots the planner never draws. Within ``deferred(...)`` an import of a
named module binds a stand-in; the stand-ins leave ``sys.modules`` when the block ends, and a
stand-in's first attribute access imports the real module and answers from it. A process that
never plots never loads matplotlib, one that plots through toppra gets the real pyplot, and any
other importer gets the real module: the stand-ins are never in ``sys.modules`` after the block.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager


class _Deferred(types.ModuleType):
    """A module not yet imported: the real one is imported at the first attribute asked of it."""

    def __getattr__(self, name: str) -> object:
        if name.startswith("__"):  # the import system's probes (__path__, __file__) load nothing
            raise AttributeError(name)
        return getattr(importlib.import_module(self.__name__), name)


@contextmanager
def deferred(*names: str) -> Iterator[None]:
    """Imports of ``names`` (dotted, parents before children) inside the block bind stand-ins;
    a module already imported is not deferred."""
    standins = {n: _Deferred(n) for n in names if n not in sys.modules}
    for name, module in standins.items():
        parent, _, child = name.rpartition(".")
        if parent in standins:  # `import a.b as c` reads b from the module a
            setattr(standins[parent], child, module)
    sys.modules.update(standins)
    try:
        yield
    finally:
        for name, module in standins.items():
            if sys.modules.get(name) is module:
                del sys.modules[name]
