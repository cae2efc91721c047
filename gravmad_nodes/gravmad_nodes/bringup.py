"""gravmad-bringup: start the node graph without `ros2 launch` (which the wheels lack).

One process per node, each started as `python -m <module> --ros-args --params-file <yaml>`
(with the sim bridge, every other node also gets use_sim_time:=true), its output prefixed with
the node's name; Ctrl-C (or SIGTERM) is forwarded as SIGINT to every
node, which then has `--shutdown-timeout` seconds before SIGTERM and SIGKILL; a node whose
bringup is gone without that (killed) stops by itself. Exits 0 when
every node exited cleanly. The launch files in launch/ start the same graph on a ROS install.

With --task (and/or --instruction) it runs one episode through the graph and stops it:
    gravmad-bringup --graph sim --checkpoint models/gravmad_base12 --task open_drawer --seed 0
resets the task on the sim bridge, publishes its instruction on /task_instruction, prints the
policy's success and per-stage timings, saves the front camera as a GIF, and exits 0 on success.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

# Our pid, for the nodes we start: each stops by itself once we are gone (node_main.stop_with_parent).
PARENT_PID_ENV = "GRAVMAD_PARENT_PID"


@dataclass(frozen=True)
class NodeSpec:
    package: str
    module: str
    config: str  # YAML in the package's config/ folder


NODES: dict[str, NodeSpec] = {
    "sim_bridge": NodeSpec("sim_bridge", "sim_bridge.bridge_node", "sim_bridge.yaml"),
    "camera_pose": NodeSpec("gravmad_nodes", "gravmad_nodes.camera_pose_node", "camera_pose.yaml"),
    "detector": NodeSpec("gravmad_nodes", "gravmad_nodes.detector_node", "detector.yaml"),
    "planner": NodeSpec("gravmad_nodes", "gravmad_nodes.planner_node", "planner.yaml"),
    "gravmap": NodeSpec("gravmad_nodes", "gravmad_nodes.gravmap_node", "gravmap.yaml"),
    "policy": NodeSpec("gravmad_nodes", "gravmad_nodes.policy_node", "policy.yaml"),
    "executor": NodeSpec("gravmad_nodes", "gravmad_nodes.executor_node", "executor.yaml"),
    "recorder": NodeSpec("gravmad_nodes", "gravmad_nodes.recorder_node", "recorder.yaml"),
}
_PIPELINE = ["detector", "planner", "gravmap", "policy", "executor"]
GRAPHS: dict[str, list[str]] = {
    "sim": ["sim_bridge", *_PIPELINE],
    "real": ["camera_pose", *_PIPELINE],
    "arm": ["sim_bridge", "executor"],  # the bridge and the executor only: no policy, no checkpoint
}


def config_path(package: str, module: str, name: str) -> Path:
    """A package's config file: the installed share/<pkg>/config (colcon), else the source tree
    beside the folder of the package's ``module`` (an editable install)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        share = Path(get_package_share_directory(package)) / "config" / name
        if share.is_file():
            return share
    except (ImportError, OSError, PackageNotFoundError, ValueError):  # OSError: AMENT_PREFIX_PATH unset
        pass
    # The module, not the package: run from the repository root, the top-level name resolves to
    # the project folder as a namespace package, which has no file.
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise FileNotFoundError(f"module {module!r} is not installed")
    source = Path(spec.origin).resolve().parents[1] / "config" / name
    if not source.is_file():
        raise FileNotFoundError(f"no config {name!r} for {package!r} (looked in share/ and {source.parent})")
    return source


def sim_time_params(name: str, nodes: list[str]) -> list[str]:
    """use_sim_time:=true for node ``name`` when the sim bridge is among ``nodes`` and is not
    ``name``: the world then runs on the bridge's /clock, and the waits on it count simulated
    time, so that a slow simulation (a loaded machine) is waited for, not failed."""
    return ["use_sim_time:=true"] if "sim_bridge" in nodes and name != "sim_bridge" else []


def node_command(name: str, params_file: Path | None, params: list[str]) -> list[str]:
    spec = NODES[name]
    cmd = [sys.executable, "-u", "-m", spec.module, "--ros-args",
           "--params-file", str(params_file or config_path(spec.package, spec.module, spec.config))]
    for p in params:
        cmd += ["-p", p]
    return cmd


class Bringup:
    """Owns the node processes: starts, prefixes their output, stops them in order."""

    def __init__(self, commands: dict[str, list[str]], shutdown_timeout: float, out=sys.stdout) -> None:
        self.commands = commands
        self.shutdown_timeout = shutdown_timeout
        self.out = out
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._print_lock = threading.Lock()
        self._out_gone = False
        # A plain flag, not a threading.Event: the signal handler runs in the main thread, which may
        # hold the Event's lock inside its own wait at that moment (seen: a Ctrl-C and a SIGTERM
        # that never stopped the graph, the main thread blocked in Event.set under Event.wait).
        self._stop_requested = False

    def say(self, line: str) -> None:
        """One line to our output; dropped once that output is gone (a closed terminal or pipe),
        so that a dead reader never keeps us from stopping the nodes."""
        with self._print_lock:
            if self._out_gone:
                return
            try:
                self.out.write(line + "\n")
                self.out.flush()
            except (BrokenPipeError, OSError, ValueError):  # ValueError: the stream was closed
                self._out_gone = True

    def _pump(self, name: str, stream) -> None:
        width = max(map(len, self.commands))
        for raw in iter(stream.readline, b""):
            self.say(f"[{name:<{width}}] {raw.decode(errors='replace').rstrip()}")

    def start(self) -> None:
        for name, cmd in self.commands.items():
            # A session of its own: a terminal's Ctrl-C reaches only us, and we stop nodes in order;
            # our pid, so that a node stops once we are gone without having stopped it.
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
                                    env={**os.environ, PARENT_PID_ENV: str(os.getpid())})
            self.procs[name] = proc
            threading.Thread(target=self._pump, args=(name, proc.stdout), daemon=True).start()
            self.say(f"[bringup] started {name} (pid {proc.pid})")

    def request_stop(self, *_: object) -> None:
        """The SIGINT and SIGTERM handler: takes no lock."""
        self._stop_requested = True

    @property
    def stopping(self) -> bool:
        return self._stop_requested

    def wait(self) -> None:
        """Until a stop request or every node has exited."""
        reported: set[str] = set()
        while not self._stop_requested:
            for name, proc in self.procs.items():
                if proc.poll() is not None and name not in reported:
                    reported.add(name)
                    self.say(f"[bringup] {name} exited with code {proc.returncode}")
            if len(reported) == len(self.procs):
                break
            time.sleep(0.2)

    def stop(self) -> int:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + self.shutdown_timeout
        for name, proc in self.procs.items():
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"[bringup] {name} ignored SIGINT for {self.shutdown_timeout} s: SIGTERM")
                proc.terminate()
                try:
                    proc.wait(2.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        codes = {name: proc.returncode for name, proc in self.procs.items()}
        self.say(f"[bringup] stopped: {codes}")
        # A node stopped by our SIGINT may report -2 (killed by the signal): that is clean too.
        return 0 if all(c in (0, -signal.SIGINT) for c in codes.values()) else 1


# Per-graph parameters beyond the YAML defaults: a real robot has no simulator ground truth
# and no success service.
GRAPH_PARAMS: dict[str, dict[str, list[str]]] = {
    "real": {"detector": ["backend:=som"], "policy": ["check_success_service:=''"]},
}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="gravmad-bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--graph", choices=sorted(GRAPHS), default="sim", help="which nodes to start (default sim)")
    parser.add_argument("--nodes", help=f"comma-separated subset instead of a graph, from {sorted(NODES)}")
    parser.add_argument("--params-file", action="append", default=[], metavar="NODE=YAML",
                        help="use this parameter file for a node instead of its config/ default")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                        help="override one parameter of one node, e.g. sim_bridge:task:=open_drawer")
    parser.add_argument("--shutdown-timeout", type=float, default=10.0, help="seconds between SIGINT and SIGTERM")
    parser.add_argument("--checkpoint", help="policy checkpoint folder for the policy and GravMap nodes "
                                             "(default: their YAML's, models/gravmad_base12)")
    episode = parser.add_argument_group("one episode, then stop the graph")
    episode.add_argument("--task", help="reset this simulated task first (gravmad-sim list names them)")
    episode.add_argument("--variation", type=int, default=0)
    episode.add_argument("--seed", type=int, default=0)
    episode.add_argument("--instruction", help="publish this on /task_instruction (default: the task's own)")
    episode.add_argument("--gif", default="runs/graph/front.gif", help="where to save the front camera's GIF")
    episode.add_argument("--episode-timeout", type=float, default=1800.0, help="seconds to wait for the result")
    parser.add_argument("--record", metavar="FILE.mcap", help="also start the recorder: every topic into this new bag, "
                                                             "closed when the graph stops (gravmad-bag info reads it)")
    args = parser.parse_args(argv)
    args.node_list = args.nodes.split(",") if args.nodes else GRAPHS[args.graph]
    if args.record:
        if Path(args.record).suffix != ".mcap" or Path(args.record).exists():
            parser.error(f"--record {args.record!r}: expected a new .mcap file (a bag is never overwritten)")
        args.node_list = ["recorder", *(n for n in args.node_list if n != "recorder")]  # first: it misses nothing
    unknown = [n for n in args.node_list if n not in NODES]
    if unknown:
        parser.error(f"unknown node(s) {unknown}; known: {sorted(NODES)}")
    args.files = {}
    for item in args.params_file:
        node, sep, path = item.partition("=")
        if not sep or node not in args.node_list or not Path(path).is_file():
            parser.error(f"--params-file {item!r}: expected NODE=YAML with a started node and an existing file")
        args.files[node] = Path(path)
    args.params = {n: list(GRAPH_PARAMS.get(args.graph, {}).get(n, [])) if not args.nodes else []
                   for n in args.node_list}
    for node in args.node_list:  # first, so that -p can override it
        args.params[node][:0] = sim_time_params(node, args.node_list)
    if args.record:
        args.params["recorder"].append(f"output:={Path(args.record).resolve()}")
    if args.checkpoint:
        for node in {"policy", "gravmap"} & set(args.node_list):
            args.params[node].append(f"checkpoint:={Path(args.checkpoint).resolve()}")
    args.episode = bool(args.task or args.instruction)
    if args.episode and "policy" not in args.node_list:
        parser.error("--task/--instruction run an episode: the graph needs the policy node")
    for item in args.param:
        node, sep, rest = item.partition(":")
        if not sep or node not in args.node_list or ":=" not in rest:
            parser.error(f"--param {item!r}: expected NODE:NAME:=VALUE with a started node")
        args.params[node].append(rest)
    # The bridge knows the tasks (bringup runs on a real robot without the simulator): it refuses
    # an unknown one at the reset and tells its step limit, which the episode gives the policy
    # unless -p policy:max_steps:=N set one.
    args.task_max_steps = bool(args.task) and not any(p.startswith("max_steps:=") for p in args.params["policy"])
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        commands = {n: node_command(n, args.files.get(n), args.params[n]) for n in args.node_list}
    except FileNotFoundError as e:
        print(f"gravmad-bringup: error: {e}", file=sys.stderr)
        return 2
    bringup = Bringup(commands, args.shutdown_timeout)
    signal.signal(signal.SIGINT, bringup.request_stop)
    signal.signal(signal.SIGTERM, bringup.request_stop)
    from .episode_client import run_one_episode

    def alive() -> bool:
        return not bringup.stopping and all(p.poll() is None for p in bringup.procs.values())

    code = 0
    try:  # whatever ends us (an error, a stop request), the nodes are stopped, never left running
        bringup.start()
        if args.episode:
            code = run_one_episode(args.instruction, args.task, args.variation, args.seed, args.task_max_steps,
                                   Path(args.gif), args.episode_timeout, alive, bringup.say)
        else:
            bringup.wait()
    finally:
        stopped = bringup.stop()
    return stopped or code


if __name__ == "__main__":
    sys.exit(main())
