"""ChainedDiffuser (Oracle) as an episode policy port: the ideal keyposes, given, and
ChainedDiffuser's trajectory diffuser (model/modeling_chained_diffuser.py) for the joint path
from the arm to each of them.

As in the paper's "ChainedDiffuser (Oracle)" row, the keyposes are not predicted: they are the
expert's, recorded for the same task, variation and seed (the simulator's evaluation records
them before the episode and hands them over with `set_oracle`), one per call in order, the last
repeated once they are spent. What this system is measured on is the diffused path: the motion
port follows it once it is collision-checked, instead of planning one.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
import torch

from ..data import segments as S
from ..data.dataset import scene_points, subsample
from ..geometry.workspace import WorkspaceBounds
from ..model.checkpoint import load_checkpoint
from ..model.inference import PredictedKeypose
from ..model.modeling_chained_diffuser import TrajectoryDiffuser

if TYPE_CHECKING:
    from ..episode import RobotState
    from ..foundation.context import CameraView, SubGoal


@dataclass(frozen=True, eq=False)
class OracleKeypose:
    """One of the expert's keyposes: grasp-target position (3,) m and quat_xyzw (4,) in the base
    frame, the gripper's openness after it, and the arm's configuration there (7,) rad."""

    position: np.ndarray
    quat_xyzw: np.ndarray
    gripper_open: float
    joint_positions: np.ndarray


@runtime_checkable
class OracleGuided(Protocol):
    """A policy port that is given each episode's ideal keyposes before it starts."""

    def set_oracle(self, keyposes: Sequence[OracleKeypose]) -> None: ...


class ChainedDiffuserPolicy:
    """The episode loop's policy port (`reset`, `next_keypose`) over a trained trajectory diffuser."""

    def __init__(self, model: TrajectoryDiffuser, num_points: int, sampling_steps: int | None = None) -> None:
        self.model = model.eval()
        self.num_points = num_points
        self.bounds = WorkspaceBounds(tuple(model.ws_lower.tolist()), tuple(model.ws_upper.tolist()))
        self.sampling_steps = sampling_steps or model.config.fast_sampling_steps
        self.rng = np.random.default_rng(0)
        self.torch_rng = torch.Generator().manual_seed(0)
        self._oracle: list[OracleKeypose] = []
        self._next = 0

    @classmethod
    def from_checkpoint(cls, folder: str | os.PathLike, sampling_steps: int | None = None) -> ChainedDiffuserPolicy:
        model, meta = load_checkpoint(folder)
        if not isinstance(model, TrajectoryDiffuser):
            raise ValueError(f"{folder}: not a trajectory diffuser's checkpoint (policy {meta['policy']['name']!r})")
        return cls(model, int(meta["train_config"]["num_points"]), sampling_steps)

    def set_oracle(self, keyposes: Sequence[OracleKeypose]) -> None:
        """The ideal keyposes of the episode about to start, in order."""
        self._oracle, self._next = list(keyposes), 0

    def reset(self, seed: int) -> None:
        """Start an episode (after `set_oracle`): noise and point sampling seeded by ``seed``."""
        self.rng = np.random.default_rng(seed)
        self.torch_rng.manual_seed(seed)
        self._next = 0

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        """The next oracle keypose, with the diffused joint path from the arm to it. ValueError
        without oracle keyposes, without the arm's joints, or without a point in the workspace."""
        if not self._oracle:
            raise ValueError("ChainedDiffuser (Oracle) was given no oracle keyposes for this episode")
        if robot.joint_positions is None:
            raise ValueError("ChainedDiffuser plans in joint space: the perception port gives no joint positions")
        target = self._oracle[min(self._next, len(self._oracle) - 1)]
        self._next += 1
        path = self.path(view, np.asarray(robot.joint_positions, dtype=np.float64), target.joint_positions,
                         robot.gripper_open)
        return PredictedKeypose(np.asarray(target.position, dtype=np.float64),
                                np.asarray(target.quat_xyzw, dtype=np.float64), float(target.gripper_open), joint_path=path)

    def path(self, view: CameraView, q_start: np.ndarray, q_goal: np.ndarray, gripper_open: float) -> np.ndarray:
        """(horizon, 7) rad: the diffused path from q_start to q_goal in the scene the camera sees."""
        points, colors = scene_points(view.rgb, view.depth, view.K, view.T_base_cam, self.bounds)
        points, _ = subsample(points, colors, self.num_points, self.rng)
        obs = {S.POINTS: torch.as_tensor(points)[None],
               S.Q_START: torch.as_tensor(q_start, dtype=torch.float32)[None],
               S.Q_GOAL: torch.as_tensor(q_goal, dtype=torch.float32)[None],
               S.GRIPPER_OPEN: torch.tensor([[float(gripper_open)]])}
        path = self.model.predict_action(obs, steps=self.sampling_steps, generator=self.torch_rng)["path"][0]
        out = path.numpy().astype(np.float64)
        # float32 rounding moves the ends by micro-radians: they are exactly where the arm is and the goal.
        out[0], out[-1] = q_start, q_goal
        return out
