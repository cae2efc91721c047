"""Motion planning for the Panda: model constants, collision checking and IK, OMPL planning and
time parameterisation. Pure Python (PyBullet DIRECT + OMPL), independent of ROS and the sim."""

from gravmad_core.motion.collision import CollisionChecker, Obstacle
from gravmad_core.motion.panda import (
    ACCELERATION_LIMITS,
    ARM_DOF,
    EE_LINK,
    FINGER_JOINTS,
    FINGER_MAX,
    HAND_LINK,
    HOME_Q,
    JOINT_LOWER,
    JOINT_UPPER,
    VELOCITY_LIMITS,
    LimitViolation,
    check_limits,
    panda_urdf_path,
)
from gravmad_core.motion.planner import MotionPlanner, PlannerConfig, PlanningError
from gravmad_core.motion.trajectory import JointTrajectory, time_parameterize

__all__ = [
    "ACCELERATION_LIMITS",
    "ARM_DOF",
    "EE_LINK",
    "FINGER_JOINTS",
    "FINGER_MAX",
    "HAND_LINK",
    "HOME_Q",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "VELOCITY_LIMITS",
    "CollisionChecker",
    "LimitViolation",
    "JointTrajectory",
    "MotionPlanner",
    "Obstacle",
    "PlannerConfig",
    "PlanningError",
    "check_limits",
    "panda_urdf_path",
    "time_parameterize",
]
