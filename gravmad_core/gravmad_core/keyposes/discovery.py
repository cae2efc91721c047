"""Keypose discovery as in PerAct / 3D Diffuser Actor, which GravMAD builds on.

A frame is a keypose when the gripper state changes, or when the arm has stopped (all
joint velocities within `stopping_delta`) with the gripper stable around it and at least
`cooldown` frames after the last stop; the last frame always is.

One departure from the reference code: its gripper-stable test reads frame i - 2, which at
i = 1 is frame -1 (Python wraps to the last frame). Our experts start from rest, so frame 1
is nearly still; with the wrap it became a "stopped" keypose whenever the demo ends with
the gripper as it started (open_drawer, meat_off_grill): a keypose at the start pose, i.e.
a do-nothing training sample. Here the gripper-stable window never wraps.
"""

from __future__ import annotations

import numpy as np

STOPPING_DELTA = 0.1  # rad/s
COOLDOWN = 4  # frames between two "stopped" keyposes


def _is_stopped(i: int, gripper_open: np.ndarray, joint_velocities: np.ndarray,
                buffer: int, delta: float) -> bool:
    n = len(gripper_open)
    second_to_last = i == n - 2
    gripper_stable = (
        2 <= i < n - 2
        and gripper_open[i] == gripper_open[i + 1]
        and gripper_open[i] == gripper_open[i - 1]
        and gripper_open[i - 2] == gripper_open[i - 1]
    )
    small = bool(np.allclose(joint_velocities[i], 0.0, atol=delta))
    return buffer <= 0 and small and not second_to_last and gripper_stable


def discover_keyposes(gripper_open: np.ndarray, joint_velocities: np.ndarray,
                      stopping_delta: float = STOPPING_DELTA, cooldown: int = COOLDOWN) -> list[int]:
    """Keypose frame indices of a demo.

    gripper_open: (T,) 1 open / 0 closed; joint_velocities: (T, 7) rad/s.
    """
    gripper_open = np.asarray(gripper_open)
    keyposes: list[int] = []
    buffer = 0
    previous = gripper_open[0]
    for i in range(len(gripper_open)):
        stopped = _is_stopped(i, gripper_open, joint_velocities, buffer, stopping_delta)
        buffer = cooldown if stopped else buffer - 1
        last = i == len(gripper_open) - 1
        if i != 0 and (gripper_open[i] != previous or last or stopped):
            keyposes.append(i)
        previous = gripper_open[i]
    if len(keyposes) > 1 and keyposes[-1] - 1 == keyposes[-2]:
        keyposes.pop(-2)
    return keyposes


def may_become_keypose(gripper_changed: bool, joint_velocities: np.ndarray,
                       stopping_delta: float = STOPPING_DELTA) -> bool:
    """Whether a frame can turn out to be a keypose, knowing only the frames up to it.

    A superset of `discover_keyposes` (with the same delta) minus the last frame: a
    recorder renders images only for these frames (and the first and last).
    """
    return gripper_changed or bool(np.allclose(joint_velocities, 0.0, atol=stopping_delta))
