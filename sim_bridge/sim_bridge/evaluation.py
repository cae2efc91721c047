"""Policy roll-outs in the simulated tasks, as the paper evaluates: detect, plan, then up to
the task's step limit: the GravMap of the current sub-goal, the policy's next keypose, the
motion planner, the simulator; success from the task.

The detector, planner, progress tracker, predictor and motion planner are the core's, the
same code the ROS nodes call.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.foundation.progress import ProgressTracker
from gravmad_core.model.inference import KeyposePredictor

from . import foundation_glue as glue
from .expert import ExpertFailed, ExpertRunner
from .tasks import make_task
from .tasks.base import Waypoint
from .world.world import World


@dataclass
class EpisodeResult:
    task: str
    variation: int
    seed: int
    success: bool
    steps: int
    reason: str  # why it ended: "success", "step limit", a planning failure, a refused plan
    keypose_ms: list[float] = field(default_factory=list)  # policy inference per keypose
    episode_s: float = 0.0


def run_episode(predictor: KeyposePredictor, world: World, runner: ExpertRunner, task_name: str,
                variation: int, seed: int) -> EpisodeResult:
    """One episode of `task_name` (variation, seed) driven by the policy."""
    start = time.perf_counter()
    task = make_task(task_name, world, variation, seed)
    observation, _ = glue.observe(task)
    plan = OfflinePlanner().plan(task.instruction, ManualDetector().detect(task.instruction, observation))
    result = EpisodeResult(task_name, variation, seed, False, 0, "")
    if not plan.ok:
        result.reason = f"plan refused: {plan.error}"
        return result
    tracker = ProgressTracker(plan)
    # Anything but the table may be touched: the policy's keyposes grasp and push objects.
    allowed = tuple(name for name in world.names.values() if name != "table")
    history: deque[np.ndarray] = deque(maxlen=predictor.history)
    for step in range(task.max_steps):
        state = world.robot.state()
        row = predictor.proprio_row(state.ee_position, state.ee_orientation, state.gripper_open)
        while len(history) < predictor.history - 1:
            history.append(row)  # the dataset repeats the first pose at the start of a demo
        history.append(row)
        goal = tracker.current or plan.subgoals[-1]
        front = world.render(["front"])["front"]
        t0 = time.perf_counter()
        keypose = predictor.predict(front.rgb, front.depth, front.K, front.T_base_cam, np.stack(history),
                                    task.instruction, goal.position, goal.gripper_at, goal.gripper_before)
        result.keypose_ms.append(1000 * (time.perf_counter() - t0))
        result.steps = step + 1
        waypoint = Waypoint(tuple(keypose.position), tuple(keypose.quat_xyzw),
                            "open" if keypose.gripper_open > 0.5 else "close", "plan", allowed)
        try:
            runner.run_waypoints(task, [waypoint])
        except ExpertFailed as e:
            result.reason = f"keypose {step} unreachable: {e}"
            break
        state = world.robot.state()
        tracker.update(state.ee_position, state.gripper_open, glue.is_holding(world))
        if task.success():
            break
    result.success = task.success()
    result.reason = "success" if result.success else (result.reason or "step limit")
    result.episode_s = time.perf_counter() - start
    return result


_rig: tuple[KeyposePredictor, World, ExpertRunner] | None = None


def _init(checkpoint: str, sampling_steps: int | None) -> None:
    global _rig
    _rig = (KeyposePredictor.from_checkpoint(checkpoint, sampling_steps), World(("front",)), ExpertRunner())


def _episode(job: tuple[str, int, int]) -> EpisodeResult:
    predictor, world, runner = _rig
    return run_episode(predictor, world, runner, *job)


def evaluate(checkpoint: str, tasks: list[str], episodes: int, seeds: int, workers: int = 1,
             sampling_steps: int | None = None) -> dict:
    """Success per task (mean and std over `seeds` sets of `episodes` episodes) and timings.

    Seed set s uses episode seeds 10_000 * (s + 1) + i, apart from the recording seeds; the
    variations are taken in turn."""
    import multiprocessing as mp

    from tqdm import tqdm

    from .tasks import task_class

    jobs = [(t, i % task_class(t).variation_count, 10_000 * (s + 1) + i)
            for t in tasks for s in range(seeds) for i in range(episodes)]
    if workers > 1:
        with mp.get_context("forkserver").Pool(workers, _init, (checkpoint, sampling_steps)) as pool:
            results = list(tqdm(pool.imap(_episode, jobs), total=len(jobs), desc="eval", unit="episode"))
    else:
        _init(checkpoint, sampling_steps)
        results = [_episode(j) for j in tqdm(jobs, desc="eval", unit="episode")]
    per_task = {}
    for t in tasks:
        rates = [np.mean([r.success for r in results if r.task == t and r.seed // 10_000 == s + 1])
                 for s in range(seeds)]
        mine = [r for r in results if r.task == t]
        per_task[t] = {
            "success_mean": float(np.mean(rates)), "success_std": float(np.std(rates)),
            "keypose_ms_median": float(np.median([m for r in mine for m in r.keypose_ms] or [0.0])),
            "episode_s_median": float(np.median([r.episode_s for r in mine])),
            "reasons": {k: sum(r.reason.split(":")[0] == k for r in mine)
                        for k in sorted({r.reason.split(":")[0] for r in mine})},
        }
    return {"checkpoint": str(checkpoint), "episodes_per_seed": episodes, "seeds": seeds,
            "average_success": float(np.mean([v["success_mean"] for v in per_task.values()])), "tasks": per_task}
