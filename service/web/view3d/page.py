"""The view as one HTML file that opens from disk: no server, no network.

Everything is inside the file: three.js (vendored, see vendor/three/README.md) as ``data:``
URLs of an import map, the viewer's own module, and the scene (JSON header and binary
arrays, gzip-compressed, base64) that the viewer unpacks with the browser's
DecompressionStream. Writing is atomic: a view on disk is never half a page.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import os
import re
import struct
import tempfile
from functools import cache
from importlib import resources
from pathlib import Path

from service.web.view3d.scene import Scene

CORE_IMPORT = '"./three.core.min.js"'  # three.module.min.js's import of the core build
CORE_SPECIFIER = '"three/core"'


@cache
def _static(name: str) -> str:
    return resources.files("service.web.view3d").joinpath(name).read_text(encoding="utf-8")


def _module_url(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode()).decode()


@cache
def import_map() -> str:
    """three.js and its two add-ons, as the import map the viewer's module imports from."""
    module = _static("vendor/three/three.module.min.js")
    if module.count(CORE_IMPORT) != 2:  # one import and one re-export, in 0.185.1
        raise RuntimeError("vendored three.module.min.js: unexpected imports of its core build")
    imports = {
        "three/core": _module_url(_static("vendor/three/three.core.min.js")),
        "three": _module_url(module.replace(CORE_IMPORT, CORE_SPECIFIER)),
        "three/addons/OrbitControls.js": _module_url(_static("vendor/three/OrbitControls.js")),
        "three/addons/CSS2DRenderer.js": _module_url(_static("vendor/three/CSS2DRenderer.js")),
    }
    return json.dumps({"imports": imports})


def payload(scene: Scene) -> str:
    """The scene packed: a 4-byte header length, the JSON header, the buffer; gzip; base64."""
    header = json.dumps(scene.doc, separators=(",", ":"), allow_nan=False).encode()
    header += b" " * (-len(header) % 4)  # the buffer's typed arrays need aligned offsets
    packed = struct.pack("<I", len(header)) + header + scene.data
    return base64.b64encode(gzip.compress(packed, compresslevel=9, mtime=0)).decode()


def scene_of(page: str) -> Scene:
    """The scene inside a page, read back as viewer.js reads it (for tests and tools)."""
    found = re.search(r'id="cellseq-scene">([^<]*)<', page)
    if found is None:
        raise ValueError("not a cellseq view page: no scene in it")
    packed = gzip.decompress(base64.b64decode(found.group(1)))
    (length,) = struct.unpack("<I", packed[:4])
    return Scene(json.loads(packed[4 : 4 + length]), packed[4 + length :])


def render_html(scene: Scene, title: str) -> str:
    viewer = _static("static/viewer.js")
    if "</script" in viewer.lower():
        raise RuntimeError("static/viewer.js must not contain '</script'")
    parts = {
        "title": html.escape(title),
        "css": _static("static/viewer.css"),
        "importmap": import_map(),
        "scene": payload(scene),
        "viewer": viewer,
    }
    # One pass over the template: text put in is never scanned for placeholders again.
    return re.sub(r"\{\{(\w+)\}\}", lambda m: parts[m.group(1)], _static("static/page.html"))


def write_html(text: str, path: str | Path) -> None:
    """Write atomically: a temporary file in the same folder, renamed over the target."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
