"""The simulated Franka Panda: position control, a geared gripper and per-finger touch force."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from gravmad_core.motion import panda

_ARM = list(range(panda.ARM_DOF))
_FINGERS = list(panda.FINGER_JOINTS)
ARM_POSITION_GAIN = 0.3  # tracks within ~0.015 rad under load (see the notes)
FINGER_FORCE = 40.0  # N per finger: the touch signal saturates here while squeezing


@dataclass
class PandaState:
    """Proprioception at one instant (base frame, metres, radians, newtons)."""

    joint_positions: np.ndarray  # (7,)
    joint_velocities: np.ndarray  # (7,)
    finger_positions: np.ndarray  # (2,) metres per finger, 0 closed .. 0.04 open
    ee_position: np.ndarray  # (3,) grasp-target link
    ee_orientation: np.ndarray  # (4,) xyzw
    gripper_open: float  # commanded: 1 open, 0 closed
    touch_force: np.ndarray  # (2,) summed normal force on each finger from other bodies


class PandaSim:
    """Loads the Panda at the base origin and drives it like its position controllers."""

    def __init__(self, client: int) -> None:
        self._client = client
        self.body_id = p.loadURDF(
            panda.panda_urdf_path(), useFixedBase=True, physicsClientId=client
        )
        # Without the gear the fingers drift apart and grasped objects slide out.
        gear = p.createConstraint(
            self.body_id, _FINGERS[0], self.body_id, _FINGERS[1], p.JOINT_GEAR,
            [1, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=client,
        )
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=client)
        for link in _FINGERS:
            p.changeDynamics(
                self.body_id, link, lateralFriction=1.5, spinningFriction=0.01,
                physicsClientId=client,
            )
        self._efforts = [p.getJointInfo(self.body_id, j, physicsClientId=client)[10] for j in _ARM]
        self._gripper_open = 1.0
        self.reset(panda.HOME_Q, gripper_open=True)

    def reset(self, q: np.ndarray, gripper_open: bool = True) -> None:
        """Teleport the arm (only when building a scene, before any physics)."""
        width = panda.FINGER_MAX if gripper_open else 0.0
        for j, qj in zip(_ARM, q):
            p.resetJointState(self.body_id, j, float(qj), physicsClientId=self._client)
        for j in _FINGERS:
            p.resetJointState(self.body_id, j, width, physicsClientId=self._client)
        self.command_arm(np.asarray(q, float))
        self.command_gripper(gripper_open)

    def command_arm(self, q: np.ndarray) -> None:
        """Position targets (7,) rad for the arm joints, clamped to the joint limits."""
        q = np.clip(q, panda.JOINT_LOWER, panda.JOINT_UPPER)
        p.setJointMotorControlArray(
            self.body_id, _ARM, p.POSITION_CONTROL, targetPositions=q.tolist(),
            forces=self._efforts, positionGains=[ARM_POSITION_GAIN] * len(_ARM),
            physicsClientId=self._client,
        )

    def command_gripper(self, open_: bool) -> None:
        """Open fully or close with FINGER_FORCE per finger."""
        self._gripper_open = 1.0 if open_ else 0.0
        target = panda.FINGER_MAX if open_ else 0.0
        p.setJointMotorControlArray(
            self.body_id, _FINGERS, p.POSITION_CONTROL, targetPositions=[target, target],
            forces=[FINGER_FORCE, FINGER_FORCE], physicsClientId=self._client,
        )

    def touch_force(self) -> np.ndarray:
        """(2,) N: normal force on each finger link from bodies other than the robot."""
        forces = np.zeros(2)
        for i, link in enumerate(_FINGERS):
            for c in p.getContactPoints(bodyA=self.body_id, linkIndexA=link, physicsClientId=self._client):
                if c[2] != self.body_id:
                    forces[i] += c[9]
        return forces

    def state(self) -> PandaState:
        joints = p.getJointStates(self.body_id, _ARM + _FINGERS, physicsClientId=self._client)
        ee = p.getLinkState(
            self.body_id, panda.EE_LINK, computeForwardKinematics=True, physicsClientId=self._client
        )
        return PandaState(
            joint_positions=np.array([s[0] for s in joints[:7]]),
            joint_velocities=np.array([s[1] for s in joints[:7]]),
            finger_positions=np.array([s[0] for s in joints[7:]]),
            ee_position=np.array(ee[4]),
            ee_orientation=np.array(ee[5]),
            gripper_open=self._gripper_open,
            touch_force=self.touch_force(),
        )
