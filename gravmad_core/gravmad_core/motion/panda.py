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

# The Franka Panda's documented limits (datasheet / libfranka), the one definition every part
# uses: IK, the OMPL state space, time parameterisation, the simulated Panda (its URDF limits
# are rewritten to these) and the checks of the bridge and the executor. pybullet_data's URDF
# has wider hard limits (joint 4 up to 0.0 rad, joint 6 down to -0.0873 rad) that a real Panda
# refuses; its soft limits are these.
JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
"""Arm joint lower limits, rad (Franka datasheet q_min)."""

JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
"""Arm joint upper limits, rad (Franka datasheet q_max)."""

VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""Arm joint velocity limits, rad/s (Franka datasheet dq_max)."""

ACCELERATION_LIMITS = np.array([3.75, 1.875, 2.5, 3.125, 3.75, 5.0, 5.0])
"""Arm joint acceleration limits, rad/s^2: Franka's datasheet values (15, 7.5, 10, 12.5,
15, 20, 20) divided by 4, so that position-controlled tracking stays smooth."""

POSITION_TOLERANCE = 1e-9
"""rad over a joint limit that check_limits lets pass: float rounding only."""

VELOCITY_TOLERANCE = 1e-5
"""Relative excess over a velocity limit that check_limits lets pass: rounding only (the time
parameterisation's own slack is 1e-6, a message's nanosecond stamps add ~2e-8 at 20 Hz)."""


class LimitViolation(ValueError):
    """A joint command outside the Panda's joint or velocity limits: never executed."""


def check_limits(times: np.ndarray, positions: np.ndarray) -> None:
    """LimitViolation, with the first offending point or segment, unless every point of the
    piecewise-linear trajectory (times (M,) s, positions (M, 7) rad) lies inside
    [JOINT_LOWER, JOINT_UPPER] and no segment moves a joint faster than VELOCITY_LIMITS.

    Linear interpolation between points inside the (box) limits stays inside them, so the
    points and the segments' speeds are the whole check.
    """
    t, q = np.asarray(times, dtype=float), np.asarray(positions, dtype=float)
    if q.ndim != 2 or q.shape[1] != ARM_DOF or t.shape != (len(q),) or not (
            np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        raise ValueError(f"a trajectory needs finite times (M,) and positions (M, {ARM_DOF}), "
                         f"got shapes {t.shape} and {q.shape}")
    out = (q < JOINT_LOWER - POSITION_TOLERANCE) | (q > JOINT_UPPER + POSITION_TOLERANCE)
    if out.any():
        k, j = (int(v[0]) for v in np.nonzero(out))
        raise LimitViolation(f"point {k}: {ARM_JOINT_NAMES[j]} = {q[k, j]:.4f} rad outside the Panda's "
                             f"limits [{JOINT_LOWER[j]}, {JOINT_UPPER[j]}] rad")
    if len(q) < 2:
        return
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        raise ValueError("trajectory times must increase strictly from point to point")
    speed = np.abs(np.diff(q, axis=0)) / dt[:, None]
    too_fast = speed > VELOCITY_LIMITS * (1.0 + VELOCITY_TOLERANCE)
    if too_fast.any():
        k, j = (int(v[0]) for v in np.nonzero(too_fast))
        raise LimitViolation(f"segment {k} moves {ARM_JOINT_NAMES[j]} at {speed[k, j]:.3f} rad/s, over the "
                             f"Panda's limit {VELOCITY_LIMITS[j]} rad/s")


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
_ARM_JOINT_RE = re.compile(r'<joint name="panda_joint([1-7])" type="revolute">.*?</joint>', re.S)
_LIMIT_RE = re.compile(r'lower="[^"]*" upper="[^"]*" velocity="[^"]*"')


@functools.lru_cache(maxsize=1)
def _urdf_text() -> str:
    """The stock Panda URDF with every mesh (visual too) pointing at the absolute collision mesh,
    and the arm joints' limits set to the datasheet's (JOINT_LOWER, JOINT_UPPER, VELOCITY_LIMITS)."""
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf"), encoding="utf-8") as f:
        text = f.read()

    def to_collision(match: re.Match[str]) -> str:
        mesh = os.path.join(root, "meshes", "collision", match.group(1))
        if not os.path.isfile(mesh):
            raise FileNotFoundError(f"Panda collision mesh missing: {mesh}")
        return f'filename="{mesh}"'

    def with_limits(match: re.Match[str]) -> str:
        j = int(match.group(1)) - 1
        limits = f'lower="{JOINT_LOWER[j]}" upper="{JOINT_UPPER[j]}" velocity="{VELOCITY_LIMITS[j]}"'
        joint, n = _LIMIT_RE.subn(limits, match.group(0))
        if n != 1:
            raise ValueError(f"the Panda URDF's panda_joint{j + 1} has {n} limit tags, expected 1")
        return joint

    # PyBullet enforces a URDF's joint limits in the physics: the simulated arm then stops
    # where a real Panda's limits are, and getJointInfo reports them.
    text, n = _ARM_JOINT_RE.subn(with_limits, text)
    if n != ARM_DOF:
        raise ValueError(f"the Panda URDF has {n} revolute arm joints, expected {ARM_DOF}")
    # The stock visual meshes (~100k triangles) dominate CPU rendering time; the convex
    # collision meshes look close enough and render several times faster.
    return _MESH_RE.sub(to_collision, text)


def panda_urdf_path() -> str:
    """Path of the Panda URDF (collision meshes as visuals, absolute mesh paths).

    The file lives in the system temp directory, named by a hash of its content, so every
    process of the same install shares one file; it is written atomically when missing.
    """
    return cached_text_file(_urdf_text(), "gravmad_panda_", ".urdf")
