"""From an observation to the next keypose, with the inputs built exactly as in training
(`gravmad_core.data.dataset`): one predictor for `gravmad-sim eval` and the policy node."""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..data import dataset as K
from ..data.dataset import gripper_pose, scene_points, subsample
from ..geometry.rotations import matrix_to_quat_xyzw
from ..geometry.workspace import WorkspaceBounds
from ..gravmap import GravMapConfig, GravMapGenerator
from .checkpoint import load_checkpoint
from .scene_encoder import ScenePolicy

if TYPE_CHECKING:
    from ..episode import RobotState
    from ..foundation.context import CameraView, SubGoal


@dataclass(frozen=True)
class PredictedKeypose:
    """position (3,) base frame m; quat_xyzw (4,) of the grasp-target link; gripper_open in [0, 1];
    how to get there: motion 'plan' (collision-free) or 'linear' (a straight line), and whether
    the objects may be pushed out of the way (ignore_collisions: planned against the table only).
    joint_path: (M, 7) rad, a path the method made itself (ChainedDiffuser's), from the arm's
    configuration to the keypose's: followed instead of a plan, once it is collision-checked."""

    position: np.ndarray
    quat_xyzw: np.ndarray
    gripper_open: float
    motion: str = "plan"
    ignore_collisions: bool = False
    joint_path: np.ndarray | None = None


class KeyposePredictor:
    """A trained policy with its GravMap generator and input sizes; the episode loop's policy port
    (gravmad_core.episode.Policy: `reset`, `next_keypose`)."""

    def __init__(self, policy: ScenePolicy, num_points: int, gravmap: GravMapConfig,
                 sampling_steps: int | None = None, seed: int = 0) -> None:
        self.policy = policy.eval()
        self.num_points = num_points
        self.bounds = WorkspaceBounds(tuple(policy.ws_lower.tolist()), tuple(policy.ws_upper.tolist()))
        self.generator = GravMapGenerator(gravmap, self.bounds)
        self.sampling_steps = sampling_steps or policy.config.fast_sampling_steps
        self.rng = np.random.default_rng(seed)
        self.torch_rng = torch.Generator().manual_seed(seed)
        self._rows: deque[np.ndarray] = deque(maxlen=self.history)  # proprioception of this episode

    @classmethod
    def from_checkpoint(cls, folder: str | os.PathLike, sampling_steps: int | None = None,
                        seed: int = 0) -> KeyposePredictor:
        policy, meta = load_checkpoint(folder)
        return cls(policy, int(meta["train_config"]["num_points"]), GravMapConfig(**meta["gravmap"]),
                   sampling_steps, seed)

    @property
    def history(self) -> int:
        return self.policy.config.proprio_history

    def proprio_row(self, ee_position: np.ndarray, ee_quat_xyzw: np.ndarray, gripper_open: float) -> np.ndarray:
        """(8,) one proprioception row, as the dataset writes it."""
        return gripper_pose(np.asarray(ee_position), np.asarray(ee_quat_xyzw), np.asarray(gripper_open))

    def reset(self, seed: int) -> None:
        """Start an episode: point sampling and diffusion noise seeded by ``seed``, no history."""
        self.rng = np.random.default_rng(seed)
        self.torch_rng.manual_seed(seed)
        self._rows.clear()

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        """The next keypose of the episode from the front camera, the arm and the current sub-goal."""
        row = self.proprio_row(robot.ee_position, robot.ee_quat_xyzw, robot.gripper_open)
        while len(self._rows) < self.history - 1:
            self._rows.append(row)  # the dataset repeats the first pose at the start of a demo
        self._rows.append(row)
        return self.predict(view.rgb, view.depth, view.K, view.T_base_cam, np.stack(self._rows), instruction,
                            goal.position, goal.gripper_at, goal.gripper_before)

    def predict(self, rgb: np.ndarray, depth_m: np.ndarray, K_cam: np.ndarray, T_base_cam: np.ndarray,
                proprio: np.ndarray, instruction: str, subgoal_position: np.ndarray, subgoal_open: float,
                initial_open: float) -> PredictedKeypose:
        """The next keypose from the front camera (rgb (H, W, 3) uint8, depth (H, W) m, K, optical
        pose (4, 4) in the base frame), proprioception (history, 8) and the current sub-goal.
        ValueError (DatasetError, GravMapError) with the reason on unusable input."""
        proprio = np.asarray(proprio, dtype=np.float64)
        if proprio.shape != (self.history, 8) or not np.isfinite(proprio).all():
            raise ValueError(f"proprioception must be finite, shape ({self.history}, 8); got {proprio.shape}")
        points, colors = scene_points(rgb, depth_m, K_cam, T_base_cam, self.bounds)
        points, colors = subsample(points, colors, self.num_points, self.rng)
        gravmap = self.generator.generate(self.generator.prepare(points), subgoal_position, subgoal_open, initial_open)
        obs = {
            K.POINTS: torch.as_tensor(points)[None], K.COLORS: torch.as_tensor(colors / 255.0, dtype=torch.float32)[None],
            K.INSTRUCTION: [instruction], K.PROPRIO: torch.as_tensor(proprio, dtype=torch.float32)[None],
            K.GRAVMAP: torch.as_tensor(gravmap)[None],
            K.GRAVMAP_TARGET: torch.as_tensor(subgoal_position, dtype=torch.float32)[None],
            K.SUBGOAL_POSITION: torch.as_tensor(subgoal_position, dtype=torch.float32)[None],
            K.SUBGOAL_OPEN: torch.tensor([[float(subgoal_open)]]),
        }
        out = self.policy.predict_action(obs, steps=self.sampling_steps, generator=self.torch_rng)
        return PredictedKeypose(out["position"][0].numpy().astype(np.float64),
                                matrix_to_quat_xyzw(out["rotation"][0].numpy().astype(np.float64)),
                                float(out["open"][0]))
