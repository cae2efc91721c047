"""Records expert demonstrations into the episode format of gravmad_core.data.episodes.

Low-dimensional state at every control step; images of the configured cameras at the
first frame and at every keypose (what the keypose pipeline consumes). Frames that may
become keyposes are rendered as they happen and the others dropped once the episode's
keyposes are known, so one episode at most is held in memory.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from gravmad_core.data.episodes import FORMAT_VERSION, LOW_DIM_KEYS, Episode
from gravmad_core.keyposes import discover_keyposes, may_become_keypose

from .expert import ExpertFailed, ExpertRunner
from .tasks import make_task
from .world.cameras import CameraFrame
from .world.world import CONTROL_DT, World


class EpisodeRecorder:
    """Collects one episode's frames from a task's world."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.low_dim: dict[str, list[np.ndarray]] = {k: [] for k in LOW_DIM_KEYS}
        self.frames: dict[int, dict[str, CameraFrame]] = {}
        self._t0 = world.time

    def capture(self) -> None:
        s = self.world.robot.state()
        i = len(self.low_dim["time"])
        values = {
            "time": self.world.time - self._t0, "joint_positions": s.joint_positions,
            "joint_velocities": s.joint_velocities, "finger_positions": s.finger_positions,
            "ee_position": s.ee_position, "ee_orientation": s.ee_orientation,
            "gripper_open": s.gripper_open, "touch_force": s.touch_force,
        }
        gripper_changed = i > 0 and s.gripper_open != self.low_dim["gripper_open"][-1]
        for k, v in values.items():
            self.low_dim[k].append(np.asarray(v, dtype=np.float64))
        if i == 0 or may_become_keypose(gripper_changed, s.joint_velocities):
            self.frames[i] = self.world.render()

    def finish(self, meta: dict[str, Any]) -> Episode:
        last = len(self.low_dim["time"]) - 1
        if last not in self.frames:
            self.frames[last] = self.world.render()
        low_dim = {k: np.stack(v) for k, v in self.low_dim.items()}
        keyposes = discover_keyposes(low_dim["gripper_open"], low_dim["joint_velocities"])
        image_frames = np.array(sorted({0, *keyposes}), dtype=np.int64)
        images = {}
        for cam in self.world.cameras:
            frames = [self.frames[i][cam] for i in image_frames]
            images[cam] = {
                "rgb": np.stack([f.rgb for f in frames]),
                "depth_mm": np.stack([np.round(f.depth * 1000.0).clip(0, 65535).astype(np.uint16) for f in frames]),
                "seg": np.stack([f.seg for f in frames]),
                "T_base_cam": np.stack([f.T_base_cam for f in frames]),
            }
        meta = dict(meta, keyposes=[int(k) for k in keyposes])
        return Episode(meta=meta, low_dim=low_dim, image_frames=image_frames, images=images)


def record_episode(world: World, runner: ExpertRunner, task_name: str, variation: int, seed: int) -> tuple[Episode | None, str]:
    """Build the task, run its expert while recording; (episode, '') or (None, why it failed)."""
    task = make_task(task_name, world, variation, seed)
    objects = [asdict(o) for o in task.objects()]
    recorder = EpisodeRecorder(world)
    recorder.capture()
    try:
        runner.run(task, recorder.capture)
    except ExpertFailed as e:
        return None, str(e)
    if not task.success():
        return None, f"{task_name} v{variation} seed {seed}: the expert finished but the task is not done"
    meta = {
        "format_version": FORMAT_VERSION, "task": task_name, "variation": variation, "seed": seed,
        "instruction": task.instruction, "kind": task.kind.value, "max_steps": task.max_steps,
        "success": True, "control_dt": CONTROL_DT,
        "cameras": {n: {"width": c.spec.width, "height": c.spec.height, "K": c.spec.K.tolist()}
                    for n, c in world.cameras.items()},
        "objects": objects,
    }
    return recorder.finish(meta), ""
