"""Training augmentation that moves the scene, its GravMaps and the actions together.

A rigid motion of the whole sample (a yaw about the robot base's vertical axis, then a
translation) keeps every relation the policy must learn, the keypose relative to the
objects and to the GravMap, while the absolute coordinates vary: with about 20 demos a
task the policy otherwise learns positions by heart. Proprio noise perturbs only the
gripper pose the policy is told it is at, so that the next keypose cannot be read off
the current one (the "copycat" stall: predicting, near a target, where the gripper is).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix, quat_xyzw_to_rot6d
from . import dataset as K


@dataclass(frozen=True)
class Augmentation:
    """shift_m: translation drawn uniformly in [-shift_m, shift_m] on each axis (z: z_shift_m);
    yaw_deg: yaw drawn uniformly in [-yaw_deg, yaw_deg] about the base's z axis;
    proprio_noise_m: std of the Gaussian noise added to the proprio positions."""

    shift_m: float = 0.0
    z_shift_m: float = 0.0
    yaw_deg: float = 0.0
    proprio_noise_m: float = 0.0

    def __post_init__(self) -> None:
        for key in ("shift_m", "z_shift_m", "yaw_deg", "proprio_noise_m"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"augmentation {key} must be finite and >= 0, got {value}")

    @property
    def active(self) -> bool:
        return any((self.shift_m, self.z_shift_m, self.yaw_deg, self.proprio_noise_m))

    def __call__(self, sample: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
        """A new sample (the input is not changed); every geometric entry moved by one rigid motion."""
        yaw = np.deg2rad(rng.uniform(-self.yaw_deg, self.yaw_deg))
        shift = rng.uniform(-1, 1, 3) * [self.shift_m, self.shift_m, self.z_shift_m]
        noise = rng.normal(0.0, self.proprio_noise_m, (len(sample[K.PROPRIO]), 3)) if self.proprio_noise_m else 0.0
        matrix = Rotation.from_euler("z", yaw).as_matrix()

        def move(xyz: np.ndarray) -> np.ndarray:
            return (xyz @ matrix.T + shift).astype(np.float32)

        def turn_quat(quat: np.ndarray) -> np.ndarray:
            return matrix_to_quat_xyzw(matrix @ quat_xyzw_to_matrix(quat)).astype(np.float32)

        out = dict(sample)
        out[K.POINTS] = move(sample[K.POINTS])
        proprio = np.array(sample[K.PROPRIO], dtype=np.float32)
        proprio[:, :3] = move(proprio[:, :3]) + noise
        proprio[:, 3:7] = turn_quat(proprio[:, 3:7])
        out[K.PROPRIO] = proprio
        out[K.ACTION_POSITION] = move(sample[K.ACTION_POSITION])
        out[K.ACTION_QUAT] = turn_quat(sample[K.ACTION_QUAT])
        out[K.ACTION_ROT6D] = quat_xyzw_to_rot6d(out[K.ACTION_QUAT])
        out[K.SUBGOAL_POSITION] = move(sample[K.SUBGOAL_POSITION])
        if K.GRAVMAP_TARGET in sample:
            out[K.GRAVMAP_TARGET] = move(sample[K.GRAVMAP_TARGET])
        for key in (K.GRAVMAP, K.GRAVMAP_NEGATIVES):
            if key in sample:
                maps = np.array(sample[key], dtype=np.float32)
                maps[..., :3] = move(maps[..., :3])
                out[key] = maps
        return out
