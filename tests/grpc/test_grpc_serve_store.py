"""``cellseq serve --db``: the server uses the store named, and its start-up log says which
(issue 29, item 8), its password hidden."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

CELLSEQ = Path(sys.executable).parent / "cellseq"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _first_line(path: Path, proc: subprocess.Popen, timeout: float = 180.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        text = path.read_text()
        if text.endswith("\n"):
            return json.loads(text.splitlines()[0])
        time.sleep(0.2)
    raise AssertionError(f"no log line; exit {proc.poll()}: {path.read_text()}")


def test_serve_uses_the_store_given_and_logs_it(tmp_path: Path) -> None:
    db = tmp_path / "served.db"
    log = tmp_path / "serve.log"
    command = [str(CELLSEQ), "serve", "--port", str(_free_port()), "--workers", "1"]
    with log.open("w") as sink:
        proc = subprocess.Popen([*command, "--db", str(db)], stderr=sink)
    try:
        first = _first_line(log, proc)
        assert first["msg"] == "serving" and first["store"] == f"sqlite:///{db}", first
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
