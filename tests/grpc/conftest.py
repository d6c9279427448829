"""The store tests' PostgreSQL server, for the gRPC tests that need one (started only when
a test asks for it)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "store"))
from storetest import postgres_server  # noqa: F401 (a fixture)
