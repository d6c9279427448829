"""`cellseq` runs for the tests that read which heavy packages a command imports, each in a
process forked from one interpreter that has imported the CLI's app and nothing else: what a
fresh `cellseq` process has before it parses its arguments (test_cli_startup.py checks that
this imports nothing heavy; were it to, every run here would report it). A run then costs
its command alone, not Python, typer and rich again (0.5-1 s each, over sixty runs).

A run gets the test's environment and folder at the time of the call, stdin empty, and
stdout and stderr of its own (files, not a terminal, as ``capture_output`` gives them).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import tempfile
from pathlib import Path

# The forking interpreter: the app imported, then one fork a job (a JSON line on stdin); it
# answers each with the child's exit code. The child leaves next_job() and runs `cellseq` at
# the top level, so that it exits as the command would (os._exit in main, or SystemExit).
ZYGOTE = """
import json, os, sys
from service.cli.app import main

def next_job():
    for line in sys.stdin:
        job = json.loads(line)
        pid = os.fork()
        if pid == 0:
            return job
        _, status = os.waitpid(pid, 0)
        print(os.waitstatus_to_exitcode(status), flush=True)
    os._exit(0)

job = next_job()
os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
for fd, path in ((1, job["stdout"]), (2, job["stderr"])):
    os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
os.chdir(job["cwd"])
os.environ.clear()
os.environ.update(job["env"])
heavy = job["heavy"]
import atexit
atexit.register(lambda: print("LOADED=" + ",".join(m for m in heavy if m in sys.modules)))
sys.argv = ["cellseq", *job["args"]]
main()
"""
TIMEOUT = 300.0  # s for one run, as the fresh processes had


class ForkedCli:
    """``run(args, heavy, env)``: the finished run and which of ``heavy`` it imported."""

    def __init__(self) -> None:
        self._folder = tempfile.TemporaryDirectory(prefix="cliforks-")
        self._proc = subprocess.Popen(
            [sys.executable, "-c", ZYGOTE],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self._runs = 0

    def run(
        self, args: list[str], heavy: tuple[str, ...], env: dict[str, str] | None = None
    ) -> tuple[subprocess.CompletedProcess, set[str]]:
        self._runs += 1
        out, err = (Path(self._folder.name) / f"{self._runs}.{k}" for k in ("out", "err"))
        job = {
            "args": args,
            "heavy": list(heavy),
            "env": {**os.environ, **(env or {})},
            "cwd": os.getcwd(),
            "stdout": str(out),
            "stderr": str(err),
        }
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(json.dumps(job) + "\n")
        self._proc.stdin.flush()
        if not select.select([self._proc.stdout], [], [], TIMEOUT)[0]:
            self.close()
            raise AssertionError(f"cellseq {' '.join(args)}: no exit within {TIMEOUT:g} s")
        answer = self._proc.stdout.readline()
        assert answer, f"the forking interpreter died (exit {self._proc.wait()})"
        proc = subprocess.CompletedProcess(
            ["cellseq", *args], int(answer), out.read_text(), err.read_text()
        )
        line = [x for x in proc.stdout.splitlines() if x.startswith("LOADED=")]
        assert line, proc.stdout + proc.stderr
        return proc, {m for m in line[-1].removeprefix("LOADED=").split(",") if m}

    def close(self) -> None:
        if self._proc.poll() is None:
            assert self._proc.stdin is not None
            self._proc.stdin.close()  # its loop ends
            try:
                self._proc.wait(30)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._folder.cleanup()
