"""gravmad-bringup's process handling without ROS: whatever ends it (a reader that is gone, an
error in the episode client), it stops every node it started; a graph is never left running."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from gravmad_nodes import bringup as B
from gravmad_nodes import episode_client
from ros_helpers import process_alive

# A stand-in node: prints, records its pid, and ends on SIGINT as the nodes do (also where it was
# started with SIGINT ignored, as a shell's background job is).
NODE = ("import os, signal, sys, time\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "open(sys.argv[1], 'a').write(f'{os.getpid()}\\n')\n"
        "while True:\n"
        "    print('spinning', flush=True)\n"
        "    time.sleep(0.05)\n")


def _pids(path: Path, count: int) -> list[int]:
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        lines = path.read_text().split() if path.exists() else []
        if len(lines) >= count:
            return [int(p) for p in lines]
        time.sleep(0.05)
    raise AssertionError(f"{count} stand-in nodes did not start")


def test_a_reader_that_is_gone_does_not_keep_bringup_from_stopping_its_nodes(tmp_path) -> None:
    read, write = os.pipe()
    os.close(read)  # the terminal or the benchmark reading bringup's output is gone
    out = os.fdopen(write, "w")
    pid_file = tmp_path / "pids"
    graph = B.Bringup({n: [sys.executable, "-c", NODE, str(pid_file)] for n in ("a", "b")}, shutdown_timeout=10.0,
                      out=out)
    old = signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # as in any Python process: a broken pipe is an error
    try:
        graph.start()
        pids = _pids(pid_file, 2)
        time.sleep(0.3)  # their output meets the broken pipe
        graph.say("[bringup] a line nobody reads")
        assert graph.stop() == 0
    finally:
        signal.signal(signal.SIGPIPE, old)
        with contextlib.suppress(BrokenPipeError):
            out.close()
    assert not any(process_alive(p) for p in pids)


def test_an_error_in_the_episode_client_still_stops_every_node(tmp_path, monkeypatch) -> None:
    pid_file = tmp_path / "pids"
    monkeypatch.setattr(B, "node_command", lambda name, params_file, params: [sys.executable, "-c", NODE, str(pid_file)])

    nodes = len(B.GRAPHS["sim"])

    def broken_client(*args, **kwargs):
        _pids(pid_file, nodes)
        raise RuntimeError("the episode client failed")

    monkeypatch.setattr(episode_client, "run_one_episode", broken_client)
    with pytest.raises(RuntimeError, match="episode client failed"):
        B.main(["--graph", "sim", "--task", "open_drawer", "--shutdown-timeout", "10"])
    pids = _pids(pid_file, nodes)
    assert not any(process_alive(p) for p in pids)
