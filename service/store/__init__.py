"""The store: parts, demos, trained models and plans in SQLite (default) or PostgreSQL.

See docs/store.md. Opening a store upgrades its schema to the latest Alembic migration.
Every name loads on first use (PEP 562): models and training data need the learner (torch),
and ingesting demos should not wait for it; `service.store.failure`, which the CLI's error
reporting imports, and `StoreError`, should not wait for SQLAlchemy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Coverage and ingest are imported from their modules (service.store.coverage,
# service.store.ingest): each name would be both module and function here, and once the
# module is imported the package's attribute is the module.
_LAZY = {
    "Store": "db",
    "StoreError": "location",
    "default_path": "location",
    "open_store": "db",
    "resolve_url": "db",
    "get_part": "parts",
    "ModelInfo": "modelstore",
    "export_model": "modelstore",
    "list_models": "modelstore",
    "load_model": "modelstore",
    "parse_ref": "modelstore",
    "save_model": "modelstore",
    "show_model": "modelstore",
    "TrainingData": "training",
    "load_training_data": "training",
    "save_plan": "training",
}

__all__ = [
    "ModelInfo",
    "Store",
    "StoreError",
    "TrainingData",
    "default_path",
    "export_model",
    "get_part",
    "list_models",
    "load_model",
    "load_training_data",
    "open_store",
    "parse_ref",
    "resolve_url",
    "save_model",
    "save_plan",
    "show_model",
]

if TYPE_CHECKING:
    from service.store.db import Store, open_store, resolve_url
    from service.store.location import StoreError, default_path
    from service.store.modelstore import (
        ModelInfo,
        export_model,
        list_models,
        load_model,
        parse_ref,
        save_model,
        show_model,
    )
    from service.store.parts import get_part
    from service.store.training import TrainingData, load_training_data, save_plan


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'service.store' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"service.store.{_LAZY[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
