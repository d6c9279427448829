"""The scaled deployment of compose.yaml (profile "scaled") run as processes, since there is
no Docker engine here: a PostgreSQL server, three ``cellseq serve`` replicas on it, and
nginx in front with deploy/nginx.conf as compose mounts it (only its published port and
planners.conf, the replicas' addresses, are this machine's).

Under load from retrying clients one replica is killed (SIGKILL, it and its workers): no
call is lost, nginx takes the replica out (passive checks: its failed calls) and back in
once it is restarted (as Docker's restart policy would), and an operation the killed
replica was running is reported ABORTED by the others (after their silent limit, set short
here so that it has passed while the replica is down). Then another replica drains
(SIGTERM, a rolling update): no call is lost either.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import grpc
import pytest
import yaml
from google.rpc import code_pb2

from service.grpc.client import PlannerClient, metadata, response
from service.grpc.gen import planner_pb2 as pb
from service.grpc.operations import MIN_SILENT_LIMIT

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "store"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from smallplates import write_small_plates
from storetest import new_database

ROOT = Path(__file__).resolve().parents[2]
CELLS = ROOT / "robots" / "cells"
CELLSEQ = Path(sys.executable).parent / "cellseq"
NGINX = shutil.which("nginx") or "/usr/sbin/nginx"
PUBLISHED = "listen 8080 http2;"  # the line of deploy/nginx.conf that compose publishes
REPLICAS = 3
CLIENTS = 6
DOWN_SECONDS = 10.0  # the killed replica down under load at least two of nginx's fail_timeouts
LOGGED_SECONDS = 0.5  # s for nginx to log the calls the killed replica had answered
# The replicas' $CELLSEQ_SILENT_LIMIT (s; compose's is 30), at most DOWN_SECONDS: the killed
# replica's operation is ended by the others while it is down, not 30 s after the kill.
SILENT_SECONDS = 10.0
PHASE_TIMEOUT = 60.0  # s for what a phase waits for (balance, the replica back) to be seen
HOME = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
GOAL = [0.5, -1.5, 1.5, -1.571, -1.571, 0.0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Replica:
    """One ``cellseq serve`` process (with its workers, in its own process group)."""

    def __init__(self, port: int, env: dict[str, str], log: Path):
        self.port, self.env, self.log = port, env, log
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        command = [str(CELLSEQ), "serve", "--port", str(self.port), "--workers", "1"]
        command += ["--cells-dir", str(CELLS), "--parts-dir", str(CELLS / "parts")]
        with self.log.open("a") as log:
            self.proc = subprocess.Popen(
                [*command, "--grace", "5"], env=self.env, stderr=log, start_new_session=True
            )

    def wait_serving(self, timeout: float = 180.0) -> None:
        """Until its health check says SERVING, asked every 0.1 s on a new channel: one
        channel that kept failing to connect would retry only after its reconnect backoff,
        seconds after the replica listens."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            assert self.proc is not None and self.proc.poll() is None, self.log.read_text()
            with PlannerClient(f"127.0.0.1:{self.port}", retries=False) as client:
                try:
                    if client.healthy("cellseq.v1.PlannerService", timeout=1.0):
                        return
                except grpc.RpcError:
                    pass
            time.sleep(0.1)
        raise AssertionError(f"replica :{self.port} never served")

    def kill(self) -> None:
        """SIGKILL to the replica and its workers: a crash, nothing drains."""
        assert self.proc is not None
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def drain(self) -> int:
        """SIGTERM to the server alone, as `docker stop` sends it to the container's first
        process: it drains and exits; its exit code."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(60)

    def terminate(self) -> None:
        """SIGTERM to the replica and its workers, if it runs (``reap`` waits for them)."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)

    def reap(self) -> None:
        if self.proc is not None:
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)


def _stop(replicas: list[Replica]) -> None:
    """Stop the replicas side by side: each drains and exits in its own time."""
    for r in replicas:
        r.terminate()
    for r in replicas:
        r.reap()


@contextmanager
def nginx(folder: Path, port: int, replicas: list[Replica]) -> Iterator[Path]:
    """nginx with deploy/nginx.conf, listening on ``port``; yields its access log."""
    if not Path(NGINX).exists():
        pytest.skip("nginx is not installed (make test installs it: DEBIAN_PACKAGES)")
    folder.mkdir()
    config = (ROOT / "deploy" / "nginx.conf").read_text()
    assert config.count(PUBLISHED) == 1, "deploy/nginx.conf's listen line changed"
    (folder / "nginx.conf").write_text(config.replace(PUBLISHED, f"listen {port} http2;"))
    compose_servers = (ROOT / "deploy" / "planners.conf").read_text()
    options = re.search(r"server planner-pg:50051 (.*);", compose_servers).group(1)
    (folder / "planners.conf").write_text(
        "".join(f"server 127.0.0.1:{r.port} {options};\n" for r in replicas)
    )
    access = folder / "access.log"
    command = [NGINX, "-p", str(folder), "-c", str(folder / "nginx.conf"), "-e", "stderr"]
    command += ["-g", f"pid {folder / 'nginx.pid'}; daemon off;"]
    with access.open("w") as out, (folder / "error.log").open("w") as err:
        proc = subprocess.Popen(
            command,
            stdout=out,
            stderr=err,
        )
    try:
        end = time.monotonic() + 10
        while time.monotonic() < end:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert proc.poll() is None, (folder / "error.log").read_text()
            time.sleep(0.1)
        yield access
    finally:
        proc.send_signal(signal.SIGQUIT)
        proc.wait(10)


class Load:
    """Clients calling through the balancer until stopped, each call retried by the client's
    retry policy; every call that still fails is kept."""

    def __init__(self, address: str, requests: list):
        self.address, self.requests = address, requests
        self.served, self.failed = 0, []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._client, args=(k,)) for k in range(CLIENTS)]

    def __enter__(self) -> Load:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *_) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(120)

    def _client(self, k: int) -> None:
        with PlannerClient(self.address) as client:
            n = k
            while not self._stop.is_set():
                call, request = self.requests[n % len(self.requests)]
                n += 1
                try:
                    getattr(client.stub, call)(request, timeout=60)
                    with self._lock:
                        self.served += 1
                except grpc.RpcError as e:
                    with self._lock:
                        self.failed.append(f"{call}: {e.code().name} {e.details()}")


def _until(condition: Callable[[], bool], timeout: float = PHASE_TIMEOUT) -> bool:
    """Whether ``condition`` held within ``timeout`` (asked every 0.2 s): a phase lasts until
    what it waits for is seen, not a fixed time."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.2)
    return True


def _log_lines(access: Path, start: int) -> list[str]:
    with access.open() as f:
        f.seek(start)
        return f.read().splitlines()


def _served_by(lines: list[str], port: int) -> int:
    """Calls a replica answered itself (its address alone in the upstream field, HTTP 200)."""
    pattern = re.compile(rf'" 200 grpc_status=0 upstream=127\.0\.0\.1:{port} ')
    return sum(bool(pattern.search(line)) for line in lines)


def _tried(lines: list[str], port: int) -> int:
    return sum(f"127.0.0.1:{port}" in line.split("upstream=", 1)[-1] for line in lines)


def _small_plate_b(folder: Path) -> tuple[str, str]:
    """plate-b cut to its first 10 tasks and two of its shipped demos cut alike (the
    operation is what is tested, not the learner: 0.7 s of training, 3.2 s with all 20
    demos): the part's YAML and the demos' JSON lines."""
    folder.mkdir()
    parts = write_small_plates(folder, tasks=10, demos_each=2)
    lines = (folder / "demos.jsonl").read_text().splitlines(keepends=True)
    demos = "".join(x for x in lines if json.loads(x)["part"] == "plate-b")
    return next(p for p in parts if p.stem == "plate-b").read_text(), demos


@pytest.fixture
def deployment(tmp_path, postgres_server):
    """The replicas on a database of their own on the session's PostgreSQL server."""
    url = new_database(postgres_server)
    with ExitStack() as stack:
        env = {**os.environ, "CELLSEQ_DB": url, "XDG_CACHE_HOME": str(tmp_path / "cache")}
        env["CELLSEQ_SILENT_LIMIT"] = f"{SILENT_SECONDS:g}"
        replicas = [
            Replica(_free_port(), env, tmp_path / f"replica-{k}.log") for k in range(REPLICAS)
        ]
        stack.callback(_stop, replicas)
        for r in replicas:
            r.start()
        for r in replicas:
            r.wait_serving()
        port = _free_port()
        access = stack.enter_context(nginx(tmp_path / "nginx", port, replicas))
        yield f"127.0.0.1:{port}", replicas, access


def test_the_topology_is_the_one_compose_deploys():
    compose = yaml.safe_load((ROOT / "compose.yaml").read_text())
    services = compose["services"]
    assert services["planner-pg"]["deploy"]["replicas"] == REPLICAS
    environment = services["planner-pg"]["environment"]
    assert environment["CELLSEQ_DB"].startswith("postgresql://")
    # one silent limit for every replica, one the server accepts
    assert float(environment["CELLSEQ_SILENT_LIMIT"]) >= MIN_SILENT_LIMIT.total_seconds()
    mounts = {m.split(":")[0]: m.split(":")[1] for m in services["nginx"]["volumes"]}
    assert mounts == {
        "./deploy/nginx.conf": "/etc/nginx/nginx.conf",
        "./deploy/planners.conf": "/etc/nginx/planners.conf",  # included beside it
    }
    assert services["nginx"]["ports"] == ["127.0.0.1:8080:8080"]  # PUBLISHED


def test_the_planners_run_unprivileged_on_a_read_only_data_folder():
    """The image's user is not root and its command serves /srv/cellseq alone
    (--data-dir), which compose mounts read-only into every planner."""
    dockerfile = (ROOT / "Dockerfile").read_text()
    users = re.findall(r"^USER (\S+)$", dockerfile, re.M)
    assert users and users[-1] not in ("root", "0")
    command = json.loads(re.search(r"^CMD (\[.*\])$", dockerfile, re.M).group(1))
    assert command[:2] == ["cellseq", "serve"]
    assert command[command.index("--data-dir") + 1] == "/srv/cellseq"
    services = yaml.safe_load((ROOT / "compose.yaml").read_text())["services"]
    for name in ("planner", "planner-pg"):
        mounts = [m.rsplit(":", 2) for m in services[name]["volumes"]]
        assert ["/srv/cellseq", "ro"] in [m[1:] for m in mounts if len(m) == 3]
        assert services[name]["user"] not in ("root", "0")
        assert services[name]["cap_drop"] == ["ALL"]


def test_docker_compose_accepts_both_profiles():
    """`docker compose config`, which needs the client alone (no engine)."""
    if shutil.which("docker") is None:
        pytest.skip("no docker client")
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode != 0:
        pytest.skip("the docker client has no compose plugin")
    for profile in ([], ["--profile", "scaled"]):
        checked = subprocess.run(
            ["docker", "compose", *profile, "config", "--quiet"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        assert checked.returncode == 0, checked.stderr


@pytest.mark.deploy
def test_a_replica_killed_under_load_loses_no_call_and_comes_back(deployment, tmp_path):
    address, replicas, access = deployment
    victim = replicas[1]
    with PlannerClient(address) as client:
        # the store behind the balancer: parts and demos in, a model trained as an operation
        # (plate-b cut to 10 tasks, two of its shipped demos cut alike)
        part, demos = _small_plate_b(tmp_path / "plates")
        client.stub.IngestDemos(
            pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=[part]), timeout=120
        )
        trained = client.wait(client.train(pb.TrainRequest(name="plates")).name, timeout=300)
        assert response(trained, pb.TrainResponse).model.ref == "plates@1", trained.error
        for _ in range(2 * REPLICAS):  # any replica answers for it: the record is in the store
            assert client.operation(trained.name).done
    answered = {
        line.split("upstream=", 1)[1].split()[0]
        for line in _log_lines(access, 0)
        if "/GetOperation " in line and " 200 grpc_status=0 " in line
    }
    assert len(answered) >= 2, answered
    cell = pb.CellSource(path="ur5-drill-plate.yaml")  # in the replicas' cells folder
    requests = [
        (
            "PlanSequence",
            pb.PlanSequenceRequest(
                part=pb.PartSource(stored_id="plate-b"),
                model=pb.ModelSource(ref="plates"),
                options=pb.SequencingOptions(top_k=1),
            ),
        ),
        ("PlanMotion", pb.PlanMotionRequest(cell=cell, start=HOME, goal=GOAL)),
        ("ListModels", pb.ListModelsRequest()),
    ]
    with PlannerClient(address) as client:
        with Load(address, requests) as load:
            balanced = _until(
                lambda: all(_served_by(_log_lines(access, 0), r.port) for r in replicas)
            )
            assert balanced, "not balanced"
            # an operation the victim runs (started on it directly), still running at the kill
            with PlannerClient(f"127.0.0.1:{victim.port}") as direct:
                request = pb.PlanCellRequest(cell=cell, world=pb.WORLD_MODEL_CAD)
                orphan = direct.start_plan_cell(request).name
            running = pb.OPERATION_STATE_RUNNING
            assert _until(lambda: metadata(client.operation(orphan)).state == running)
            victim.kill()
            killed = time.monotonic()
            # nginx logs a call once it has passed the answer on: one the victim answered just
            # before the kill can be logged just after it (the idle full run saw one)
            time.sleep(LOGGED_SECONDS)
            killed_at = access.stat().st_size
            # down for two fail_timeouts at least, and until the others served 20 calls
            others_served = _until(
                lambda: (
                    time.monotonic() - killed >= DOWN_SECONDS
                    and len(_log_lines(access, killed_at)) > 20
                )
            )
            down, down_seconds = _log_lines(access, killed_at), time.monotonic() - killed
            victim.start()
            victim.wait_serving()
            back_at = access.stat().st_size
            # back in once restarted
            assert _until(lambda: _served_by(_log_lines(access, back_at), victim.port) > 0)
            # a rolling update: another replica drains (SIGTERM) under the same load
            drained = replicas[2].drain()
            after_drain = load.served
            assert _until(lambda: load.served >= after_drain + 4 * CLIENTS)
        # the operation the victim was running: ended by the others once it stopped renewing
        aborted = client.wait(orphan, timeout=SILENT_SECONDS + 30)
    print(
        f"served {load.served} calls, {len(load.failed)} failed; while the replica was down"
        f" nginx tried it {_tried(down, victim.port)} times in {down_seconds:.0f} s"
    )
    assert load.failed == [], load.failed[:5]
    assert drained == 0
    assert load.served > 100
    # out while dead: at most an in-flight call and one probe per fail_timeout (5 s) reach it
    assert _served_by(down, victim.port) == 0
    assert _tried(down, victim.port) <= 2 + down_seconds / 5 + 1
    assert others_served, f"{len(down)} calls in {down_seconds:.0f} s while one replica was down"
    assert aborted.done and aborted.error.code == code_pb2.ABORTED
    assert f"no sign of life for {SILENT_SECONDS:g} s" in aborted.error.message  # the setting
