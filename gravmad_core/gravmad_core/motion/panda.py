"""Franka Panda model constants and the URDF shared by the simulation and the planner.

Joint values are in radians (arm) and metres (fingers); the robot base frame is the world
frame. Indices are PyBullet joint/link indices of pybullet_data's ``franka_panda/panda.urdf``.
"""

from __future__ import annotations

import functools
import os
import re

import numpy as np
import pybullet_data

from gravmad_core.fileio import cached_text_file

ARM_DOF = 7
"""Arm joints 0-6 (revolute); the planner works in this 7-dof joint space."""

JOINT_LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671])
"""Arm joint lower limits from the URDF, rad."""

JOINT_UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671])
"""Arm joint upper limits from the URDF, rad."""

VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""Arm joint velocity limits from the URDF / Franka datasheet, rad/s."""

ACCELERATION_LIMITS = np.array([3.75, 1.875, 2.5, 3.125, 3.75, 5.0, 5.0])
"""Arm joint acceleration limits, rad/s^2: Franka's datasheet values (15, 7.5, 10, 12.5,
15, 20, 20) divided by 4, so that position-controlled tracking stays smooth."""

HOME_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""A ready pose with the hand above the table pointing down, rad."""

FINGER_JOINTS = (9, 10)
"""Prismatic finger joints, 0..FINGER_MAX m each."""

HAND_LINK = 8
"""``panda_hand``."""

EE_LINK = 11
"""``panda_grasptarget``: a fixed frame 0.105 m below the hand, the IK end effector."""

FINGER_MAX = 0.04
"""Maximum opening per finger, m."""

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, ARM_DOF + 1))
"""URDF names of joints 0-6, as franka_ros2 publishes them on /joint_states."""

FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
"""URDF names of FINGER_JOINTS."""

_MESH_RE = re.compile(r'filename="(?:package://)?meshes/(?:visual|collision)/([^"]+)"')


@functools.lru_cache(maxsize=1)
def _urdf_text() -> str:
    """The stock Panda URDF with every mesh (visual too) pointing at the absolute collision mesh."""
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf"), encoding="utf-8") as f:
        text = f.read()

    def to_collision(match: re.Match[str]) -> str:
        mesh = os.path.join(root, "meshes", "collision", match.group(1))
        if not os.path.isfile(mesh):
            raise FileNotFoundError(f"Panda collision mesh missing: {mesh}")
        return f'filename="{mesh}"'

    # The stock visual meshes (~100k triangles) dominate CPU rendering time; the convex
    # collision meshes look close enough and render several times faster.
    return _MESH_RE.sub(to_collision, text)


def panda_urdf_path() -> str:
    """Path of the Panda URDF (collision meshes as visuals, absolute mesh paths).

    The file lives in the system temp directory, named by a hash of its content, so every
    process of the same install shares one file; it is written atomically when missing.
    """
    return cached_text_file(_urdf_text(), "gravmad_panda_", ".urdf")
