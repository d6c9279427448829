"""Generate the Python stubs from the .proto files with grpcio-tools.

The stubs are committed (so the runtime image needs no protoc); tests/grpc checks that they
match a fresh generation. Run ``python -m service.grpc.codegen`` after editing a .proto.
"""

from __future__ import annotations

import re
import tempfile
from importlib import resources
from pathlib import Path

from google.api import annotations_pb2

PROTO_ROOT = Path(__file__).resolve().parents[1] / "proto"
GEN_DIR = Path(__file__).resolve().parent / "gen"
PACKAGE = "service.grpc.gen"


def generate(out_dir: Path, descriptor_set: Path | None = None) -> list[Path]:
    """Write ``*_pb2.py``, ``*_pb2.pyi`` and ``*_pb2_grpc.py`` for every .proto into out_dir;
    with ``descriptor_set``, also the FileDescriptorSet with every import (for buf lint)."""
    from grpc_tools import protoc  # build-time only: grpcio-tools is a dev dependency

    protos = sorted(str(p.relative_to(PROTO_ROOT)) for p in PROTO_ROOT.rglob("*.proto"))
    well_known = str(resources.files("grpc_tools") / "_proto")
    with tempfile.TemporaryDirectory() as raw, tempfile.TemporaryDirectory() as extra:
        described = [] if descriptor_set is None else [f"--descriptor_set_out={descriptor_set}"]
        args = [
            "protoc",
            f"-I{PROTO_ROOT}",
            f"-I{well_known}",
            f"-I{_googleapis(Path(extra))}",
            f"-I{Path(annotations_pb2.__file__).parents[2]}",  # google/api, google/rpc
            *described,
            *(["--include_imports", "--include_source_info"] if described else []),
            f"--python_out={raw}",
            f"--pyi_out={raw}",
            f"--grpc_python_out={raw}",
            *protos,
        ]
        if protoc.main(args) != 0:
            raise RuntimeError(f"protoc failed: {' '.join(args)}")
        written = []
        for src in sorted(Path(raw).rglob("*_pb2*.py*")):
            dst = out_dir / src.name
            dst.write_text(_flatten_imports(src.read_text()))
            written.append(dst)
    return written


def _googleapis(folder: Path) -> Path:
    """google/longrunning/operations.proto at its import path: googleapis-common-protos ships
    it (and its Python module, registered under that path) as operations_proto.proto."""
    shipped = resources.files("google.longrunning") / "operations_proto.proto"
    target = folder / "google" / "longrunning" / "operations.proto"
    target.parent.mkdir(parents=True)
    target.write_text(shipped.read_text())
    return folder


def _flatten_imports(text: str) -> str:
    """protoc imports ``cellseq.v1.x_pb2``; the stubs live flat in ``service.grpc.gen``."""
    return re.sub(r"^from cellseq\.v1 import ", f"from {PACKAGE} import ", text, flags=re.M)


if __name__ == "__main__":
    import sys

    # --descriptor-set PATH: also the descriptors buf lints (docs/api.md)
    given = sys.argv[2] if len(sys.argv) > 2 and sys.argv[1] == "--descriptor-set" else None
    for path in generate(GEN_DIR, Path(given) if given else None):
        print(path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path)
