"""The main job, several times in a row, while another process keeps the cores busy: success,
wall time and stop reason of each run.

    .venv/bin/python benchmarks/main_job_under_load.py --runs 10 --repo /tmp/fresh_clone \
        --load "OMP_NUM_THREADS=2 .venv/bin/gravmad train --config configs/train_gravmad_base12.yaml"

Runs the command of scripts/main.sh (gravmad-bringup on the shipped model, without the set-up
step) in ``--repo`` with this interpreter; the repo's three packages go first on PYTHONPATH, so a
fresh clone runs its own code with this venv. The load is not started here: --load names the
command that makes it (already running), which goes into the results with the load average
before and after each run. Writes benchmarks/results/main_job_under_load.{json,md}.
Stopped by any means (Ctrl-C, SIGTERM, SIGKILL, a run's --timeout), it leaves no graph behind: the job
gets SIGTERM and bringup stops its nodes, then its process group is killed.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
# The episode's line of gravmad_nodes.episode_client.report: "success: True  (success; 5 steps, 40.2 s)"
REPORT = re.compile(r"\[episode\] success: (True|False)  \((.*); (\d+) steps, ([\d.]+) s\)")
PR_SET_PDEATHSIG = 1  # linux/prctl.h
STOP_GRACE_S = 30.0  # after SIGTERM, bringup's shutdown timeout (10 s) and its nodes' clean-up, then SIGKILL


def main_job_command(repo: Path) -> list[str]:
    """scripts/main.sh's exec line, run as ``python -m gravmad_nodes.bringup`` with this interpreter."""
    text = (repo / "scripts" / "main.sh").read_text().replace("\\\n", " ")
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("exec .venv/bin/gravmad-bringup"))
    args = shlex.split(line)[2:]
    return [sys.executable, "-m", "gravmad_nodes.bringup", *(a for a in args if a != "$@")]


def running(program: str, verb: str) -> dict[int, str]:
    """pid -> command line of the ``program verb ...`` processes (e.g. gravmad train); only looked at.
    Paths inside this checkout are written relative to it: the results name no machine's folders."""
    found = {}
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            argv = cmdline.read_bytes().decode(errors="replace").rstrip("\0").split("\0")
        except OSError:
            continue
        if any(Path(a).name == program and b == verb for a, b in zip(argv, argv[1:])):
            found[int(cmdline.parent.name)] = " ".join(a.removeprefix(f"{ROOT}/") for a in argv)
    return dict(sorted(found.items()))


def _stop_with_parent() -> None:
    """In the job's process: SIGTERM when the benchmark dies, however it dies (SIGKILL included), so
    that bringup stops its nodes instead of leaving a graph behind to disturb later runs."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM to bringup (it stops every node), then SIGKILL to the job's whole process group."""
    proc.terminate()
    try:
        proc.wait(STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def one_run(cmd: list[str], repo: Path, timeout: float, log: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(repo / p) for p in ("gravmad_core", "gravmad_nodes",
                                                                                "sim_bridge"))}
    load_before = os.getloadavg()
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=_stop_with_parent)
    try:
        stdout, _ = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        _stop(proc)
        stdout, code = proc.communicate()[0], None
    except BaseException:  # Ctrl-C, or SIGTERM (main turns it into SystemExit): no graph is left running
        _stop(proc)
        raise
    out = stdout.decode(errors="replace")
    wall = time.monotonic() - t0
    with open(log, "a") as f:
        f.write(out)
    m = REPORT.search(out)
    return {"exit_code": code, "success": code == 0 and bool(m) and m.group(1) == "True",
            "stop_reason": m.group(2) if m else ("timeout" if code is None else "no episode result"),
            "steps": int(m.group(3)) if m else None, "episode_s": float(m.group(4)) if m else None,
            "wall_s": round(wall, 1), "load_1min_before": load_before[0], "load_1min_after": os.getloadavg()[0]}


def markdown(report: dict) -> str:
    m = report["machine"]
    lines = [f"# The main job under load ({report['successes']} of {len(report['runs'])} succeeded)", "",
             f"`{report['command']}`", "",
             f"Run {len(report['runs'])} times in a row in a fresh clone ({report['repo_commit']}), "
             f"with `{' '.join(report['job'])}` (scripts/main.sh's command without the set-up).", "",
             f"Load: `{report['load']}`, already running. The processes of that kind seen during the runs "
             "(pid: command line), each checked before every run:", "",
             *(f"- {pid}: `{cmd}`" for pid, cmd in report["load_processes"].items()), "",
             f"Machine: {m['nproc']} CPUs ({m['cpu']}), Python {m['python']}.", "",
             "episode s: the episode as the policy timed it (wall clock); wall s: the whole job, the graph's "
             "start-up and shutdown included; load: the 1-minute load average.", "",
             "| run | success | stop reason | steps | episode s | wall s (whole job) | load 1 min before / after |",
             "|---|---|---|---|---|---|---|"]
    for i, r in enumerate(report["runs"], 1):
        lines.append(f"| {i} | {'yes' if r['success'] else 'no'} | {r['stop_reason']} | {r['steps']} | "
                     f"{r['episode_s']} | {r['wall_s']} | {r['load_1min_before']:.2f} / {r['load_1min_after']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--repo", type=Path, default=ROOT, help="checkout to run in (a fresh clone)")
    parser.add_argument("--load", required=True, help="the command that keeps the cores busy (already running)")
    parser.add_argument("--load-program", nargs=2, action="append", metavar=("PROGRAM", "VERB"),
                        help="how to find it among the processes (default: gravmad train); given several "
                             "times, any of them (a chain of training and evaluation runs)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run")
    parser.add_argument("--log", type=Path, default=Path("/tmp/main_job_under_load.log"))
    parser.add_argument("--name", default="main_job_under_load", help="results file name (without .md/.json)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    repo = args.repo.resolve()
    cmd = main_job_command(repo)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True).stdout
    runs, seen = [], {}
    programs = args.load_program or [["gravmad", "train"]]
    for i in range(args.runs):
        load = {pid: cmd for program in programs for pid, cmd in running(*program).items()}
        if not load:
            print(f"error: no {' or '.join(' '.join(p) for p in programs)} process: the machine is not loaded",
                  file=sys.stderr)
            return 2
        seen |= load
        runs.append(one_run(cmd, repo, args.timeout, args.log) | {"load_pids": sorted(load)})
        print(f"run {i + 1}: {runs[-1]}", flush=True)
    report = {"command": shlex.join(["python", "benchmarks/main_job_under_load.py", *(argv or sys.argv[1:])]),
              "job": ["python", "-m", "gravmad_nodes.bringup", *cmd[3:]], "repo_commit": commit.strip(),
              "load": args.load, "load_processes": seen,
              "machine": {"nproc": os.cpu_count(), "cpu": cpu_model(), "python": platform.python_version()},
              "successes": sum(r["success"] for r in runs), "runs": runs}
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(RESULTS / f"{args.name}.json", (json.dumps(report, indent=2) + "\n").encode())
    atomic_write_bytes(RESULTS / f"{args.name}.md", markdown(report).encode())
    print(markdown(report))
    return 0 if report["successes"] == len(runs) else 1


if __name__ == "__main__":
    sys.exit(main())
