"""The store: parts, demos, trained models and plans in SQLite (default) or PostgreSQL.

See docs/store.md. Opening a store upgrades its schema to the latest Alembic migration.
"""

from service.store.coverage import coverage
from service.store.db import Store, StoreError, default_path, open_store, resolve_url
from service.store.ingest import IngestReport, ingest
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

__all__ = [
    "IngestReport",
    "ModelInfo",
    "Store",
    "StoreError",
    "TrainingData",
    "coverage",
    "default_path",
    "export_model",
    "get_part",
    "ingest",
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
