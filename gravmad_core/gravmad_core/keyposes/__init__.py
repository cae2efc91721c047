"""Keypose discovery and sub-goal keypose discovery (paper Section 3.2, Appendix A.2)."""

from .discovery import discover_keyposes, may_become_keypose
from .subgoals import (
    Segmentation, SubgoalError, SubgoalParams, discover_subgoal_keyposes, gripper_change, segment_episode,
    touch_change, touch_signal,
)

__all__ = [
    "Segmentation", "SubgoalError", "SubgoalParams", "discover_keyposes", "discover_subgoal_keyposes",
    "gripper_change", "may_become_keypose", "segment_episode", "touch_change", "touch_signal",
]
