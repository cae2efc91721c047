"""Policy roll-outs in the simulated tasks, as the paper evaluates: the core's episode loop
(gravmad_core.episode: detect, plan, then up to the task's step limit: the current sub-goal, the
policy's next keypose, the motion planner, the simulator; success from the task) over in-process
ports (`SimPorts`).

The detector, planner, progress tracker, predictor and motion planner are the core's, the
same code the ROS nodes call. `evaluate` compares several checkpoints on the same episodes
and `write_report` writes the paper-style table, the JSON and a bar chart.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy.stats import rankdata

from gravmad_core import episode
from gravmad_core.episode import EpisodePorts, MotionResult, Policy, RobotState
from gravmad_core.fileio import atomic_write_bytes, write_gif
from gravmad_core.foundation.context import CameraView, SceneContext
from gravmad_core.foundation.detector import Detector, ManualDetector
from gravmad_core.foundation.pipeline import FoundationSettings, build_foundation
from gravmad_core.foundation.planner import OfflinePlanner, Planner
from gravmad_core.methods import OracleGuided, describe_system, load_system, system_name
from gravmad_core.model.inference import PredictedKeypose
from gravmad_core.motion import LimitViolation, PlannerConfig, PlanningError
from gravmad_core.motion.keypose import ARRIVAL_TIMEOUT_S, GOAL_TOLERANCE_RAD, TargetRefused, check_target
from gravmad_core.motion.scene import GroundTruthScene, SceneConfig, ground_truth_scene, target_region

from . import foundation_glue as glue
from .eval_journal import EvalJournal
from .expert import ExpertFailed, ExpertRunner
from .oracle import oracle_keyposes
from .tasks import TASK_GROUPS, Task, UnknownTaskError, make_task, task_class
from .workers import connect_ray, worker_results
from .world.world import CONTROL_DT, World

if TYPE_CHECKING:
    from gravmad_core.viz.rerun_live import EpisodeRecorder

GIF_EVERY = 8  # control ticks between GIF frames (about 12 frames per simulated second)
HAND_EVERY = 4  # control ticks between samples of the hand's path in a Rerun recording
FIRST_SEED = 10_000  # the first episode of each task (seed set 0, episode 0)
# After a keypose that moves the gripper, the fingers may go on closing for a few control
# periods (a close reaches 11 mm per finger in the first): they are given up to this many,
# until they move less than FINGER_STILL_M in one, before a grasp is judged held or missed,
# as the graph's executor waits for the gripper to settle.
FINGER_SETTLE_TICKS = 20
FINGER_STILL_M = 1e-4


@dataclass
class EpisodeResult:
    task: str
    variation: int
    seed: int
    success: bool
    steps: int
    reason: str  # why it ended: a stop reason of gravmad_core.episode ("success", "step limit", ...)
    keypose_ms: list[float] = field(default_factory=list)  # policy inference per keypose
    context_ms: float = 0.0  # the task's set-up + detect + plan
    episode_s: float = 0.0
    limit_refusals: int = 0  # arm trajectories the world refused for the Panda's limits (0 expected)


class SimPorts:
    """The episode loop's in-process ports on one task: the world's front camera and arm
    (perception), the detector on every camera (context), the expert's motion planner (motion)
    and the task's success condition; holding from the simulator's contacts."""

    def __init__(self, task: Task, runner: ExpertRunner, detector: Detector,
                 on_tick: Callable[[], None] = lambda: None) -> None:
        self.task, self.world, self.runner, self.detector, self.on_tick = task, task.world, runner, detector, on_tick
        self._moves = 0

    def observe(self) -> tuple[CameraView, RobotState]:
        state = self.world.robot.state()
        front = self.world.render(["front"])["front"]
        return (CameraView("front", front.rgb, front.depth, front.K, front.T_base_cam),
                RobotState(state.ee_position, state.ee_orientation, state.gripper_open, state.joint_positions))

    def detect(self, instruction: str) -> SceneContext:
        observation, _ = glue.observe(self.task)
        return self.detector.detect(instruction, observation)

    def execute(self, keypose: PredictedKeypose) -> MotionResult:
        """The executor node's motion (scene_source ground_truth): the keypose checked, a plan
        around the world's obstacles but those the arm touches now and those at the target
        (`ground_truth_scene`; the held object, known here from the fingers' contacts, moves with
        the hand), the trajectory followed, arrival awaited for ARRIVAL_TIMEOUT_S of simulated
        time, then the gripper; a failure at any stage leaves the keypose unreached. A keypose
        with its own joint path (ChainedDiffuser's) follows that path, checked against the same
        scene, instead of a plan."""
        state = self.world.robot.state()
        try:
            target = check_target(keypose.position, keypose.quat_xyzw, float(keypose.gripper_open), keypose.motion,
                                  keypose.ignore_collisions)
        except TargetRefused as e:
            return MotionResult(False, f"refused: {e}")
        width = float(np.mean(state.finger_positions))
        # What the fingers hold moves with the hand: checked with it, not as an obstacle.
        held_body = self.runner.grasped(self.task)
        everything = self.world.obstacles()
        held = [o for o in everything if self.world.owner(o.name) == held_body]
        planner = self.runner.keypose_planner
        if target.ignore_collisions:
            scene = GroundTruthScene([SceneConfig().table()], [])
        else:
            scene = ground_truth_scene([o for o in everything if self.world.owner(o.name) != held_body], planner.checker,
                                       state.joint_positions, width, target_region(target.position, target.orientation), held)
        obstacles = scene.obstacles
        self._moves += 1
        try:
            if keypose.joint_path is not None:
                trajectory = planner.follow_path(state.joint_positions, width, keypose.joint_path, obstacles, held=held)
            else:
                trajectory = planner.plan(state.joint_positions, width, target, obstacles,
                                          seed=self.task.seed * 100 + self._moves, held=held, touched=scene.touched)
            self.world.follow(trajectory, self.on_tick)
        except (PlanningError, TargetRefused) as e:
            return MotionResult(False, f"no motion ({len(obstacles)} obstacles): {e}")
        except LimitViolation as e:
            return MotionResult(False, f"refused: the planned trajectory leaves the Panda's limits: {e}")
        q_end = trajectory.positions[-1]
        for _ in range(int(ARRIVAL_TIMEOUT_S / CONTROL_DT) + 1):
            error = float(np.max(np.abs(self.world.robot.state().joint_positions - q_end)))
            if error <= GOAL_TOLERANCE_RAD:
                break
            self.world.tick()
            self.on_tick()
        else:
            return MotionResult(False, f"the arm did not arrive within {trajectory.duration + ARRIVAL_TIMEOUT_S:.1f} s "
                                       f"(joint error {error:.3f} rad > {GOAL_TOLERANCE_RAD} rad)")
        want_open = target.gripper_open >= 0.5
        if want_open != bool(self.world.robot.state().gripper_open):
            self.world.robot.command_gripper(want_open)
            self._settle_fingers()
        state = self.world.robot.state()
        return MotionResult(True, ee_position=state.ee_position, gripper_open=state.gripper_open,
                            holding=glue.is_holding(self.world))

    def succeeded(self) -> bool:
        return self.task.success()

    def _settle_fingers(self) -> None:
        last = self.world.robot.state().finger_positions
        for _ in range(FINGER_SETTLE_TICKS):
            self.world.tick()
            self.on_tick()
            now = self.world.robot.state().finger_positions
            if float(np.max(np.abs(now - last))) < FINGER_STILL_M:
                return
            last = now


def run_episode(predictor: Policy, world: World, runner: ExpertRunner, task_name: str,
                variation: int, seed: int, detector: Detector | None = None, planner: Planner | None = None,
                on_tick: Callable[[], None] = lambda: None, recorder: EpisodeRecorder | None = None) -> EpisodeResult:
    """One episode of `task_name` (variation, seed) driven by the policy (manual context and
    the offline planner unless given), the policy seeded with the episode's seed as the policy
    node seeds it; `on_tick` runs after each control period. A policy that takes oracle keyposes
    (ChainedDiffuser (Oracle)) is given the expert's, recorded on this world for the same task,
    variation and seed before the episode starts (not in its times: the oracle is not the system's).
    A ``recorder`` logs the episode through its ports (a Rerun recording, closed here; none is
    kept of an episode that does not run)."""
    outcome = None
    try:
        if isinstance(predictor, OracleGuided):
            try:
                predictor.set_oracle(oracle_keyposes(world, runner, task_name, variation, seed))
            except ExpertFailed as e:
                return EpisodeResult(task_name, variation, seed, False, 0, f"no oracle: {e}")
        start = time.perf_counter()
        refusals_before = world.limit_refusals
        task = make_task(task_name, world, variation, seed)
        reset_s = time.perf_counter() - start
        sim = SimPorts(task, runner, detector or ManualDetector(), on_tick)
        ports = EpisodePorts(perception=sim, context=sim, planner=planner or OfflinePlanner(), policy=predictor,
                             motion=sim, success=sim)
        if recorder is None:
            outcome = episode.run_episode(task.instruction, task.max_steps, seed, ports)
        else:
            outcome = episode.run_episode(task.instruction, task.max_steps, seed, recorder.wrap(ports), recorder.on_stage)
    finally:
        if recorder is not None:
            recorder.close(outcome)
    return EpisodeResult(
        task_name, variation, seed, outcome.success, outcome.steps, outcome.reason,
        keypose_ms=[1000 * s for s in outcome.timings.get("policy", [])],
        context_ms=1000 * (reset_s + sum(outcome.timings.get("detect", [])) + sum(outcome.timings.get("plan", []))),
        episode_s=time.perf_counter() - start, limit_refusals=world.limit_refusals - refusals_before)


@dataclass(frozen=True)
class EvalSettings:
    """The protocol: `episodes` per seed set and task, `seeds` sets; seed set s uses episode
    seeds 10_000 * (s + 1) + i (apart from the recording seeds), the variations in turn."""

    tasks: tuple[str, ...]
    episodes: int = 25
    seeds: int = 3
    workers: int = 1  # local processes
    sampling_steps: int | None = None  # None: the policy's fast sampler; >= diffusion steps: DDPM
    foundation: FoundationSettings = FoundationSettings()
    gif_dir: str | None = None  # a GIF of the first episode of each task, when set
    rerun_dir: str | None = None  # a Rerun recording (.rrd) of the first episode of each task, when set
    floor_lift_m: float = PlannerConfig.floor_lift_m  # how far a keypose too low may be lifted off the table
    ray_address: str | None = None  # run the episodes on this Ray cluster instead ('auto', 'host:port', 'ray://...')

    def __post_init__(self) -> None:
        if self.ray_address is not None and (self.workers != 1 or self.gif_dir or self.rerun_dir):
            raise ValueError("on a Ray cluster its CPUs decide the workers (no --workers), and GIFs and recordings "
                             "would be written on the workers' machines (no --gifs, no --rerun)")
        if not self.tasks:
            raise ValueError("name at least one task")
        for t in self.tasks:
            try:
                task_class(t)
            except UnknownTaskError as e:
                raise ValueError(str(e)) from None
        if self.episodes < 1 or self.seeds < 1 or self.workers < 1:
            raise ValueError("episodes, seeds and workers must be positive")
        PlannerConfig(floor_lift_m=self.floor_lift_m)  # refuses a negative or non-finite lift here, not in a worker

    def jobs(self) -> list[tuple[str, int, int]]:
        return [(t, i % task_class(t).variation_count, 10_000 * (s + 1) + i)
                for t in self.tasks for s in range(self.seeds) for i in range(self.episodes)]


class _Rig:
    """What one evaluation process holds: the predictor, a world, the motion planner and the
    foundation backends."""

    def __init__(self, checkpoint: str, settings: EvalSettings, label: str) -> None:
        self.predictor = load_system(checkpoint, settings.sampling_steps)
        cameras = glue.ALL_CAMERAS if settings.foundation.detector == "som" else ("front",)
        self.world, self.runner = World(cameras), ExpertRunner(PlannerConfig(floor_lift_m=settings.floor_lift_m))
        self.detector, self.planner = build_foundation(settings.foundation)
        self.label = label
        self.gif_dir = Path(settings.gif_dir) if settings.gif_dir else None
        self.rerun_dir = Path(settings.rerun_dir) if settings.rerun_dir else None

    def episode(self, job: tuple[str, int, int]) -> EpisodeResult:
        task, variation, seed = job
        frames: list[np.ndarray] = []
        ticks = [0]
        record = self.gif_dir is not None and seed == FIRST_SEED
        name = f"{self.label}_{task}_v{variation}_s{seed}"
        recorder = None
        if self.rerun_dir is not None and seed == FIRST_SEED:
            from gravmad_core.viz.rerun_live import EpisodeRecorder  # rerun loads only when recording

            self.rerun_dir.mkdir(parents=True, exist_ok=True)
            recorder = EpisodeRecorder(self.rerun_dir / f"{name}.rrd", name, getattr(self.predictor, "generator", None))

        def grab() -> None:
            ticks[0] += 1
            if record and ticks[0] % GIF_EVERY == 0:
                frames.append(self.world.render(["front"])["front"].rgb)
            if recorder is not None and ticks[0] % HAND_EVERY == 0:
                recorder.hand(self.world.robot.state().ee_position, self.world.time)

        result = run_episode(self.predictor, self.world, self.runner, task, variation, seed, self.detector,
                             self.planner, grab, recorder)
        if record and frames:
            write_gif(self.gif_dir / f"{name}.gif", frames, frame_ms=80)
        return result


_rig: _Rig | None = None


def _init(checkpoint: str, settings: EvalSettings, label: str) -> None:
    global _rig
    if settings.workers > 1:
        # Each worker's torch would take every core: N workers oversubscribe them N times over,
        # and the motion planner's time budget then buys less search.
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // settings.workers))
    _rig = _Rig(checkpoint, settings, label)


def _episode(job: tuple[str, int, int]) -> EpisodeResult:
    return _rig.episode(job)


def _close() -> None:
    global _rig
    _rig.world.close()
    _rig.runner.close()
    _rig = None


def _roll_out(checkpoint: str, settings: EvalSettings, label: str, journal: EvalJournal | None) -> list[EpisodeResult]:
    """Every episode of the protocol, in the jobs' order: those in the journal as they were,
    the rest run (and journaled as each finishes)."""
    from tqdm import tqdm

    jobs = settings.jobs()
    done = {job: EpisodeResult(**e) for job, e in (journal.episodes(label) if journal else {}).items()}
    todo = [j for j in jobs if j not in done]
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=f"eval {label}", unit="episode")

    def keep(job: tuple[str, int, int], result: EpisodeResult) -> None:
        done[job] = result
        if journal is not None:
            journal.record(label, job, asdict(result))
        bar.update()

    if todo:
        with worker_results(_episode, todo, _init, (checkpoint, settings, label), _close, settings.workers,
                            settings.ray_address) as results:
            for job, result in zip(todo, results):
                keep(job, result)
    bar.close()
    return [done[j] for j in jobs]


def _summary(results: list[EpisodeResult], tasks: Sequence[str], seeds: int) -> dict:
    per_task = {}
    for t in tasks:
        mine = [r for r in results if r.task == t]
        rates = [float(np.mean([r.success for r in mine if r.seed // 10_000 == s + 1])) for s in range(seeds)]
        reasons = [r.reason.split(":")[0] for r in mine]
        per_task[t] = {
            "success_mean": float(np.mean(rates)), "success_std": float(np.std(rates)), "success_per_seed": rates,
            "keypose_ms_median": float(np.median([m for r in mine for m in r.keypose_ms] or [0.0])),
            "context_ms_median": float(np.median([r.context_ms for r in mine])),
            "episode_s_median": float(np.median([r.episode_s for r in mine])),
            "steps_mean": float(np.mean([r.steps for r in mine])),
            "reasons": {k: reasons.count(k) for k in sorted(set(reasons))},
            "limit_refusals": sum(r.limit_refusals for r in mine),
        }
    return {"tasks": per_task, "average_success": float(np.mean([v["success_mean"] for v in per_task.values()])),
            "limit_refusals": sum(r.limit_refusals for r in results), "episodes": [asdict(r) for r in results]}


def model_name(checkpoint: str, taken: set[str]) -> str:
    """A system's label in the tables: its policy configuration's name or the method's
    (numbered when several share one)."""
    name = system_name(checkpoint)
    return name if name not in taken else f"{name}-{len(taken) + 1}"


def evaluate(checkpoints: list[str], settings: EvalSettings, out_dir: str | Path | None = None,
             resume: bool = False) -> dict:
    """Every checkpoint on the same episodes: per-task success (mean and std over the seed
    sets), the average success, the average rank across the models (1 = best, ties share),
    timings, and every episode's outcome. With out_dir, each finished episode goes to its
    journal first (eval_journal.py); resume: continue the unfinished evaluation found there."""
    names: dict[str, str] = {}
    for ckpt in checkpoints:
        names[model_name(ckpt, set(names))] = ckpt
    if settings.ray_address is not None:
        connect_ray(settings.ray_address)  # before the journal: an unreachable cluster leaves nothing behind
    journal = None
    if out_dir is not None:
        # Where the episodes run and GIFs do not change them: a journal may be resumed with others.
        same = {k: v for k, v in _protocol(settings).items() if k not in ("workers", "ray_address", "gif_dir")}
        # The weights and the policy's configuration (its fast sampler's steps among them) are
        # what a resumed evaluation must still run.
        header = {"protocol": same, "models": {name: describe_system(ckpt) for name, ckpt in names.items()}}
        journal = EvalJournal(out_dir, header, resume)
    elif resume:
        raise ValueError("resume needs the folder of the evaluation's journal")
    models = {name: {"checkpoint": str(ckpt),
                     **_summary(_roll_out(ckpt, settings, name, journal), settings.tasks, settings.seeds)}
              for name, ckpt in names.items()}
    return _ranked({"protocol": _protocol(settings), "models": models})


def _protocol(settings: EvalSettings) -> dict:
    """What the report says of how it was made (the settings, JSON-ready)."""
    return {**asdict(settings), "tasks": list(settings.tasks)}


SAME_PROTOCOL = ("tasks", "episodes", "seeds")  # what makes evaluations comparable: the same episodes


def combine_reports(reports: list[dict], labels: list[str] | None = None) -> dict:
    """One report of the models of several, evaluated separately on the same episodes (the
    same tasks, episodes and seeds), ranks recomputed. Each model keeps the foundation backends
    it ran with (a detector is part of a system: VoxPoser is VoxPoser (Manual) with `som`); the
    combined protocol names them when all are the same. labels: a name for each model, in the
    reports' order, e.g. to tell samplers apart."""
    episodes = {k: reports[0]["protocol"][k] for k in SAME_PROTOCOL}
    foundations = [r["protocol"]["foundation"] for r in reports]
    same = all(f == foundations[0] for f in foundations)
    protocol = {**episodes, **({"foundation": foundations[0]} if same else {})}
    if labels is not None and len(labels) != sum(len(r["models"]) for r in reports):
        raise ValueError(f"{len(labels)} labels for {sum(len(r['models']) for r in reports)} models")
    names = iter(labels) if labels is not None else None
    models: dict[str, dict] = {}
    for k, r in enumerate(reports):
        theirs = {key: r["protocol"][key] for key in SAME_PROTOCOL}
        if theirs != episodes:
            raise ValueError(f"report {k} was made on other episodes: {theirs} vs {episodes}")
        for name, m in r["models"].items():
            name = next(names) if names is not None else name
            # A combined report keeps each model's sampling steps; a plain one has them in its protocol.
            steps = m["sampling_steps"] if "sampling_steps" in m else r["protocol"]["sampling_steps"]
            # Reports older than the floor lift were made without it.
            lift = m.get("floor_lift_m", r["protocol"].get("floor_lift_m", 0.0))
            models[name if name not in models else f"{name}-{len(models) + 1}"] = {
                **m, "sampling_steps": steps, "floor_lift_m": lift,
                "foundation": m.get("foundation", r["protocol"]["foundation"])}
    return _ranked({"protocol": protocol, "models": models})


def foundation_summary(report: dict) -> str:
    """How the report's systems got their context: "detector D, planner P" when all share them,
    else each system's."""
    used = {name: m.get("foundation", report["protocol"].get("foundation")) for name, m in report["models"].items()}
    pairs = {name: (f["detector"], f["planner"]) for name, f in used.items()}
    if len(set(pairs.values())) == 1:
        detector, planner = next(iter(pairs.values()))
        return f"detector {detector}, planner {planner}"
    return "per system: " + "; ".join(f"{name} detector {d}, planner {p}" for name, (d, p) in pairs.items())


def restrict_report(report: dict, episodes: int, seeds: int) -> dict:
    """The report its evaluation would have made with fewer episodes per seed set and fewer seed
    sets (the first of each: the same episodes a smaller run has), from its episodes' outcomes."""
    p = report["protocol"]
    if not (1 <= episodes <= p["episodes"] and 1 <= seeds <= p["seeds"]):
        raise ValueError(f"cannot restrict a report of {p['episodes']} episodes x {p['seeds']} seed sets "
                         f"to {episodes} x {seeds}")
    models = {}
    for name, m in report["models"].items():
        kept = [EpisodeResult(**e) for e in m["episodes"]
                if e["seed"] // 10_000 <= seeds and e["seed"] % 10_000 < episodes]
        extra = {k: v for k, v in m.items() if k in ("checkpoint", "sampling_steps", "floor_lift_m", "foundation")}
        models[name] = {**extra, **_summary(kept, p["tasks"], seeds)}
    return _ranked({"protocol": {**p, "episodes": episodes, "seeds": seeds}, "models": models})


def load_reports(folders: Sequence[str | Path], first: Sequence[int] | None = None) -> list[dict]:
    """The reports (report.json) that `gravmad-sim eval --out` wrote in `folders`; with first =
    (episodes, seeds), each restricted to those (restrict_report), to compare a larger evaluation
    with a smaller one on the episodes they share."""
    reports = [json.loads((Path(f) / "report.json").read_text()) for f in folders]
    return [restrict_report(r, *first) for r in reports] if first else reports


def _ranked(report: dict) -> dict:
    """Average ranks (1 = best, ties share) over all tasks, and success and rank per task group
    (the paper's tables: base, novel, additional) over the group's tasks in the report."""
    tasks = report["protocol"]["tasks"]
    models = report["models"].values()
    success = np.array([[m["tasks"][t]["success_mean"] for t in tasks] for m in models])
    ranks = np.stack([rankdata(-success[:, j]) for j in range(len(tasks))], axis=1)
    for k, m in enumerate(models):
        m["average_rank"] = float(ranks[k].mean())
        m["groups"] = {g: {"success": float(success[k, cols].mean()), "rank": float(ranks[k, cols].mean())}
                       for g, cols in _group_columns(tasks).items()}
    return report


def _group_columns(tasks: list[str]) -> dict[str, list[int]]:
    """Each task group's columns among `tasks` (tasks of no group: 'other'), empty groups left out."""
    columns = {g: [j for j, t in enumerate(tasks) if t in members] for g, members in TASK_GROUPS.items()}
    columns["other"] = [j for j, t in enumerate(tasks) if not any(t in m for m in TASK_GROUPS.values())]
    return {g: cols for g, cols in columns.items() if cols}


def report_table(report: dict) -> str:
    """The paper-style Markdown tables: success % (mean +- std over seeds) per task, one table
    per task group with its average and average rank, then the groups side by side when the
    report has several."""
    tasks = report["protocol"]["tasks"]
    tables = []
    groups = _group_columns(tasks)
    for g, cols in groups.items():
        names = [tasks[j] for j in cols]
        lines = [f"| model ({g}) | " + " | ".join(names) + " | average | avg. rank |", "|---" * (len(names) + 3) + "|"]
        for name, m in report["models"].items():
            cells = [f"{100 * m['tasks'][t]['success_mean']:.1f} ± {100 * m['tasks'][t]['success_std']:.1f}" for t in names]
            lines.append(f"| {name} | " + " | ".join(cells) + f" | {100 * m['groups'][g]['success']:.1f} | "
                         f"{m['groups'][g]['rank']:.2f} |")
        tables.append("\n".join(lines))
    if len(groups) > 1:
        lines = ["| model | " + " | ".join(f"{g} average" for g in groups) + " | all tasks | avg. rank |",
                 "|---" * (len(groups) + 3) + "|"]
        for name, m in report["models"].items():
            cells = [f"{100 * m['groups'][g]['success']:.1f}" for g in groups]
            lines.append(f"| {name} | " + " | ".join(cells) + f" | {100 * m['average_success']:.1f} | "
                         f"{m['average_rank']:.2f} |")
        tables.append("\n".join(lines))
    return "\n\n".join(tables)


# The paper's Table "Comparison of Inference Times" (one 4090, the 8 novel tasks): per system, the
# keypose prediction's and a task's average seconds (VoxPoser predicts no keyposes).
PAPER_TIMES_S = {"gravmad": (1.81, 97.04), "3d_diffuser_actor": (1.78, 49.45), "act3d": (0.04, 14.08),
                 "voxposer": (None, 448.01)}


def timing_table(report: dict) -> str:
    """Per system: keypose inference and detect + plan (medians), an episode's mean seconds, its
    keyposes, and the paper's times for the system (a model is the paper's system its name starts with,
    in any case, spaces for underscores)."""
    lines = ["| system | keypose ms (median) | detect + plan ms (median) | episode s (mean) | keyposes (mean) | "
             "paper: keypose s | paper: task s |", "|---|---|---|---|---|---|---|"]
    for name, m in report["models"].items():
        episodes = m.get("episodes", [])
        keypose_ms = [k for e in episodes for k in e["keypose_ms"]]
        label = name.lower().replace(" ", "_")  # "3D Diffuser Actor" is 3d_diffuser_actor
        paper = next((v for system, v in PAPER_TIMES_S.items() if label.startswith(system)), (None, None))
        cells = [f"{np.median(keypose_ms):.1f}" if keypose_ms else "-",
                 f"{np.median([e['context_ms'] for e in episodes]):.1f}" if episodes else "-",
                 f"{np.mean([e['episode_s'] for e in episodes]):.1f}" if episodes else "-",
                 f"{np.mean([e['steps'] for e in episodes]):.1f}" if episodes else "-",
                 "-" if paper[0] is None else f"{paper[0]:g}", "-" if paper[1] is None else f"{paper[1]:g}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# The paper's average success (%) on its 12 base and 8 novel tasks (Tables 1 and 2 and the appendix's
# additional baselines; None: not reported), by the label a system has in this project's tables.
PAPER_SUCCESS = {"GravMAD (Manual)": (69.17, None), "GravMAD (SoM)": (56.72, 62.92),
                 "3D Diffuser Actor": (55.81, 29.38), "Act3D": (34.11, 17.83), "VoxPoser": (15.11, 34.29),
                 "VoxPoser (Manual)": (22.06, None),
                 "ChainedDiffuser (Oracle)": (29.72, 43.22)}
PAPER_SUCCESS_NOTE = "the paper's GravMAD (VLM) is this project's GravMAD (SoM)"


def paper_table(report: dict) -> str:
    """Per system whose label is one of PAPER_SUCCESS: its base and novel averages here beside the
    paper's (empty when no model has such a label)."""
    lines = []
    for name, m in report["models"].items():
        if name not in PAPER_SUCCESS:
            continue
        ours = [m["groups"].get(g, {}).get("success") for g in ("base", "novel")]
        cells = [("-" if v is None else f"{100 * v:.1f}", "-" if p is None else f"{p:.2f}")
                 for v, p in zip(ours, PAPER_SUCCESS[name])]
        lines.append(f"| {name} | " + " | ".join(c for pair in cells for c in pair) + " |")
    if not lines:
        return ""
    return "\n".join([f"Beside the paper ({PAPER_SUCCESS_NOTE}):", "",
                      "| system | base 12 | paper: base 12 | novel 8 | paper: novel 8 |", "|---|---|---|---|---|",
                      *lines])


def eval_command(report: dict, name: str) -> str:
    """The `gravmad-sim eval` command line that reproduces one model's rows of a report."""
    p, m = report["protocol"], report["models"][name]
    steps = m.get("sampling_steps", p.get("sampling_steps"))
    lift = m.get("floor_lift_m", p.get("floor_lift_m", 0.0))
    f = m.get("foundation", p.get("foundation"))
    return (f"gravmad-sim eval --checkpoint {m['checkpoint']} --tasks {' '.join(p['tasks'])} "
            f"--episodes {p['episodes']} --seeds {p['seeds']}" + (f" --sampling-steps {steps}" if steps else "")
            + (f" --floor-lift-m {lift:g}" if lift != PlannerConfig.floor_lift_m else "")
            + f" --detector {f['detector']} --planner {f['planner']}")


def write_report(report: dict, out_dir: str | Path, preamble: str = "") -> list[Path]:
    """report.json, report.md (`preamble`, the table, the commands, each system's times beside the
    paper's, and the per-task timings) and success.png (a bar chart) in out_dir."""
    from gravmad_core.viz.figures import new_figure, save_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = report["protocol"]["tasks"]
    atomic_write_bytes(out / "report.json", json.dumps(report, indent=1).encode())
    timing = ["| model | task | keypose ms (median) | detect + plan ms | episode s (median) | steps | outcomes |",
              "|---|---|---|---|---|---|---|"]
    for name, m in report["models"].items():
        for t in tasks:
            v = m["tasks"][t]
            outcomes = ", ".join(f"{k} {n}" for k, n in v["reasons"].items())
            timing.append(f"| {name} | {t} | {v['keypose_ms_median']:.1f} | {v['context_ms_median']:.1f} | "
                          f"{v['episode_s_median']:.1f} | {v['steps_mean']:.1f} | {outcomes} |")
    commands = "\n".join(f"- {name}: `{eval_command(report, name)}`" for name in report["models"])
    parts = (preamble, report_table(report), paper_table(report), commands, timing_table(report), "\n".join(timing))
    text = "\n\n".join(part for part in parts if part)
    atomic_write_bytes(out / "report.md", (text + "\n").encode())
    fig, ax = new_figure(1, 1, figsize=(max(6.0, 1.1 * len(tasks) + 2), 3.6))
    width = 0.8 / len(report["models"])
    x = np.arange(len(tasks) + 1)
    for k, (name, m) in enumerate(report["models"].items()):
        means = [m["tasks"][t]["success_mean"] for t in tasks] + [m["average_success"]]
        stds = [m["tasks"][t]["success_std"] for t in tasks] + [0.0]
        ax.bar(x + (k - (len(report["models"]) - 1) / 2) * width, 100 * np.array(means), width,
               yerr=100 * np.array(stds), capsize=2, label=name)
    ax.set_xticks(x, [t.replace("_", "\n") for t in tasks] + ["average"], fontsize=7)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    save_png(fig, out / "success.png")
    return [out / "report.json", out / "report.md", out / "success.png"]
