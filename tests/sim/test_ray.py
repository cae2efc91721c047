"""Evaluation and recording on a Ray cluster started inside the test: the same results as the local
run, a killed worker's episode run again, an unreachable cluster refused at once with nothing written."""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gravmad_core.data.episodes import episode_paths

pytest.importorskip("ray")

CLI = [sys.executable, "-m", "sim_bridge.cli"]
RAY = Path(sys.executable).with_name("ray")
MODEL = "models/gravmad_base12"
EVAL = ["eval", "--checkpoint", MODEL, "--tasks", "open_drawer", "push_buttons", "--episodes", "2", "--seeds", "1"]
ENV = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_env(tmp_path_factory) -> dict[str, str]:
    """The environment of the cluster and its clients: token authentication, with a token of this
    test's own that they share, as the README has a cluster's machines share one. The pinned Ray
    reads an unset RAY_AUTH_MODE as token and its head refuses to start without a token (seen:
    "Token authentication is enabled but no authentication token was found"); set here, the test
    does not depend on that default."""
    token = tmp_path_factory.mktemp("ray_token") / "auth_token"
    token.write_text(secrets.token_hex(32))
    return {**ENV, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, ray_env):
    """A Ray head of 2 CPUs on this machine; its processes go with the test module (`ray start --block`
    stops its own on SIGINT, and a session of its own is killed as a group if not: `ray stop` would stop
    every Ray cluster of the machine)."""
    port = free_port()
    log = tmp_path_factory.mktemp("ray_head") / "head.log"
    with open(log, "w") as out:
        head = subprocess.Popen(
            [str(RAY), "start", "--head", "--block", "--num-cpus", "2", "--port", str(port),
             "--include-dashboard=false", "--disable-usage-stats", "--temp-dir", str(tmp_path_factory.mktemp("ray"))],
            env=ray_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and head.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.5)
    else:
        if head.poll() is None:
            os.killpg(head.pid, signal.SIGKILL)
        pytest.fail(f"the Ray head did not open its port ({'it exited' if head.poll() is not None else 'in 60 s'}):\n"
                    f"{log.read_text()[-2000:]}")
    yield f"127.0.0.1:{port}"
    head.send_signal(signal.SIGINT)
    try:
        head.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(head.pid, signal.SIGKILL)


def run(*args: str, timeout: float = 600, env: dict[str, str] = ENV) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=env)


def outcomes(out: Path) -> list[tuple]:
    report = json.loads((out / "report.json").read_text())
    return [(e["task"], e["variation"], e["seed"], e["success"], e["steps"], e["reason"])
            for m in report["models"].values() for e in m["episodes"]]


@pytest.fixture(scope="module")
def local_eval(tmp_path_factory) -> list[tuple]:
    out = tmp_path_factory.mktemp("local_eval")
    proc = run(*EVAL, "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    return outcomes(out)


def test_evaluation_and_recording_on_ray_match_the_local_run(cluster, ray_env, local_eval, tmp_path):
    proc = run(*EVAL, "--ray-address", cluster, "--out", str(tmp_path / "eval"), env=ray_env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert outcomes(tmp_path / "eval") == local_eval and len(local_eval) == 4
    record = ["collect", "--task", "slide_block_to_color_target", "--episodes", "2", "--image-size", "64"]
    for where, extra in (("local", []), ("ray", ["--ray-address", cluster])):
        proc = run(*record, "--out", str(tmp_path / where), *extra, env=ray_env)
        assert proc.returncode == 0, proc.stderr[-2000:]
    local, ray = (episode_paths(tmp_path / w) for w in ("local", "ray"))
    assert len(local) == 2 and [p.read_bytes() for p in ray] == [p.read_bytes() for p in local]
    assert (tmp_path / "ray" / "dataset.json").read_text() == (tmp_path / "local" / "dataset.json").read_text()


def running_ray_jobs() -> list[int]:
    """Ray worker processes running one of our jobs (Ray names a busy worker after its function)."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes().startswith(b"ray::_run_prepared"):
                pids.append(int(entry.name))
        except OSError:
            pass
    return pids


def test_a_worker_killed_mid_evaluation_has_its_episode_run_again(cluster, ray_env, local_eval, tmp_path):
    out = tmp_path / "eval"
    proc = subprocess.Popen([*CLI, *EVAL, "--ray-address", cluster, "--out", str(out)], env=ray_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline, killed = time.monotonic() + 300, None
    while killed is None and time.monotonic() < deadline and proc.poll() is None:
        busy = running_ray_jobs()
        if busy:
            killed = busy[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=600)
    assert killed is not None, "no worker was seen running an episode"
    assert proc.returncode == 0, stderr[-2000:]
    assert outcomes(out) == local_eval  # complete, and what the local run gave


@pytest.mark.parametrize("command", [EVAL, ["collect", "--task", "open_drawer", "--episodes", "1"]])
def test_an_unreachable_cluster_is_refused_at_once_and_nothing_is_written(tmp_path, command):
    out = tmp_path / "out"
    start = time.monotonic()
    proc = run(*command, "--ray-address", f"127.0.0.1:{free_port()}", "--out", str(out), timeout=60)
    assert time.monotonic() - start < 30
    assert proc.returncode != 0 and "no Ray cluster answers at 127.0.0.1:" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and not out.exists()


def test_a_client_without_the_cluster_token_is_refused_with_the_reason(cluster, ray_env, tmp_path):
    wrong = tmp_path / "auth_token"
    wrong.write_text(secrets.token_hex(32))
    out = tmp_path / "out"
    start = time.monotonic()
    proc = run(*EVAL, "--ray-address", cluster, "--out", str(out), timeout=120,
               env={**ray_env, "RAY_AUTH_TOKEN_PATH": str(wrong)})
    assert time.monotonic() - start < 60
    assert proc.returncode != 0 and f"cannot connect to the Ray cluster at {cluster}" in proc.stderr, \
        proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and not out.exists()
