"""Sub-goal keypose discovery (paper Appendix A.2, Algorithms 2-4) and sub-goal assignment.

The algorithms are followed literally: `touch_change` (Algorithm 2) compares the touch
signal of the `touch_threshold` frames before a keypose with the keypose's own, within a
tolerance `delta`; `gripper_change` (Algorithm 3) does the same for the gripper state over
`gripper_threshold` frames; Algorithm 4 keeps a keypose when touch changed (tasks that
touch without grasping) or when the gripper or touch changed (all other tasks), and always
keeps the last keypose.

The touch signal. The paper's thresholds (2 frames, delta 0.005) are on RLBench's scale,
where a button press reads 0.1-0.15 (its appendix). PyBullet gives the normal force on each
finger in newtons; it saturates at the finger motor force (40 N) while squeezing and reads
~3.8 N during a press. `touch_signal` therefore
  1. divides by that full scale and clips to [0, 1]: a squeeze reads 1, a press ~0.08-0.1
     (RLBench's range); delta = 0.005 is then 0.2 N, ~20x PyBullet's jitter in a steady
     grasp (~0.01 N) and ~1/20 of a press, as on RLBench;
  2. averages over the last `window` = 6 frames (0.3 s; a causal moving average, like a
     force sensor's averaging filter). Why: our experts brake for ~0.3 s before the stop
     that makes a keypose, so a contact made on arrival starts 2-4 frames before the
     keypose (measured on 40 presses: 10 at 2, 21 at 3, 9 at 4), outside the 2-frame
     window, and its force is then flat (the button's spring is force-limited); RLBench's
     experts arrive without such a braking phase. Averaged over w frames, a contact made
     g frames before a keypose changes the signal within the 2-frame window for g <= w
     (a press by ~0.013 a frame, 2.6x delta) and not for g > w: the contact lost when
     the arm lifts off a button is >= 11 frames before the next keypose, and a steady
     grasp leaves the signal flat.
  The cost: short force fluctuations are averaged down too. A slide_block push ends with
  a steady ~0.45 N friction force (0.011 on this scale), so its push end changed the signal
  on arrival in only 6 of 20 demos.

Departures from Algorithm 4, for touch tasks only (in a touch task the contact is the task):
  - a keypose is a sub-goal when the contact held at it ends before the next keypose
    (`contact_ends`: touch above `delta` at the keypose, within `delta` of zero at the next):
    where a push or press did its work (the slide_block push end in 19 of 20 demos,
    benchmarks/keyposes_subgoals.py). Without it the push end was a sub-goal in a third of
    the demos while the composer always plans it, and the policy failed every slide_block
    episode at the composer's sub-goal;
  - a keypose is a sub-goal when a push starts from it (`contact_starts`: no contact at the
    keypose, contact over at least PUSH_MIN_FRAMES frames up to the next keypose): the spot
    behind the block, or in front of the drawer's handle, that the push needs. Without it the
    policy, whose keypose is an offset from the current sub-goal, went straight to the push end
    and never pushed (0% on slide_block). A press is no push start: its contact is made on
    arrival, in the braking phase. Frames above `delta` from a contactless keypose to the next,
    on recorded demos: presses 3-5 (53 presses of push_buttons, push_button_light,
    push_buttons_shape: 12 at 3, 33 at 4, 8 at 5), pushes 8-22 (20 slide_block pushes 8-16, 6
    close_drawer pushes 13-22). PUSH_MIN_FRAMES = 7 is more than the 6-frame braking phase
    (TOUCH_WINDOW), 2 frames above the longest press and 1 below the shortest push.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .discovery import discover_keyposes

TOUCH_THRESHOLD = 2  # frames (paper hyper-parameter table)
TOUCH_DELTA = 0.005  # tolerance on the touch signal (paper hyper-parameter table)
GRIPPER_THRESHOLD = 4  # frames (paper hyper-parameter table)
TOUCH_FULL_SCALE_N = 40.0  # N: the simulated fingers' motor force, where a squeeze saturates
TOUCH_WINDOW = 6  # frames of the touch signal's moving average (20 Hz: 0.3 s)
PUSH_MIN_FRAMES = 7  # frames in contact after a contactless keypose that make it a push start (see above)
KINDS = ("grasping", "touch")  # sim_bridge.tasks.TaskKind values


class SubgoalError(ValueError):
    """Input that sub-goal discovery cannot use (no touch data, bad shapes, unknown kind)."""


@dataclass(frozen=True)
class SubgoalParams:
    """Sub-goal keypose discovery parameters (the paper's values by default)."""

    touch_threshold: int = TOUCH_THRESHOLD
    delta: float = TOUCH_DELTA
    gripper_threshold: int = GRIPPER_THRESHOLD
    touch_full_scale: float = TOUCH_FULL_SCALE_N
    touch_window: int = TOUCH_WINDOW
    push_min_frames: int = PUSH_MIN_FRAMES

    def __post_init__(self) -> None:
        for name in ("touch_threshold", "gripper_threshold", "touch_window", "push_min_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not (self.delta > 0 and self.touch_full_scale > 0):
            raise ValueError("delta and touch_full_scale must be positive")


def touch_signal(touch_force: np.ndarray, full_scale: float = TOUCH_FULL_SCALE_N,
                 window: int = TOUCH_WINDOW) -> np.ndarray:
    """The touch signal (T, F) in [0, 1] from per-finger touch force (T, F) in newtons.

    force / full_scale clipped to [0, 1], then averaged over the last `window` frames
    (fewer at the start). See the module docstring for why.
    """
    force = np.asarray(touch_force, dtype=np.float64)
    if force.ndim != 2 or force.shape[0] == 0:
        raise SubgoalError(f"touch force must be (T, fingers) with T > 0, got shape {force.shape}")
    if not np.all(np.isfinite(force)):
        raise SubgoalError("touch force has NaN or inf values")
    if np.any(force < 0):
        raise SubgoalError("touch force has negative values (normal forces are >= 0 N)")
    s = np.clip(force / full_scale, 0.0, 1.0)
    c = np.cumsum(np.vstack([np.zeros((1, s.shape[1])), s]), axis=0)  # (T + 1, F)
    t = np.arange(1, len(s) + 1)
    lo = np.maximum(t - window, 0)
    return (c[t] - c[lo]) / (t - lo)[:, None]


def touch_change(touch: np.ndarray, k: int, touch_threshold: int = TOUCH_THRESHOLD,
                 delta: float = TOUCH_DELTA) -> bool:
    """Algorithm 2: whether the touch signal (T, F) at any of the `touch_threshold` frames
    before frame k differs from frame k's by more than `delta`."""
    for j in range(max(0, k - touch_threshold), k):
        if not np.allclose(touch[j], touch[k], rtol=0.0, atol=delta):
            return True
    return False


def gripper_change(gripper_open: np.ndarray, k: int, gripper_threshold: int = GRIPPER_THRESHOLD) -> bool:
    """Algorithm 3: whether the gripper state (T,) differs at any of the `gripper_threshold`
    frames before frame k."""
    return any(gripper_open[j] != gripper_open[k] for j in range(max(0, k - gripper_threshold), k))


def contact_ends(touch: np.ndarray, k: int, k_next: int, delta: float = TOUCH_DELTA) -> bool:
    """Whether a contact held at frame k (touch signal above `delta`) is gone by frame
    k_next (the signal within `delta` of zero on every finger)."""
    return bool(np.max(touch[k]) > delta and np.max(touch[k_next]) <= delta)


def contact_starts(touch: np.ndarray, k: int, k_next: int, delta: float = TOUCH_DELTA,
                   min_frames: int = PUSH_MIN_FRAMES) -> bool:
    """Whether a push starts at frame k: no contact there (the touch signal within `delta` of
    zero on every finger) and contact (above `delta` on a finger) in at least `min_frames` of
    the frames after it up to k_next."""
    touching = np.max(touch[k + 1:k_next + 1], axis=1) > delta
    return bool(np.max(touch[k]) <= delta and np.count_nonzero(touching) >= min_frames)


def discover_subgoal_keyposes(keyposes: Sequence[int], gripper_open: np.ndarray, touch: np.ndarray,
                              kind: str, params: SubgoalParams = SubgoalParams()) -> list[int]:
    """Algorithm 4: the sub-goal keyposes (frame indices, ascending) among `keyposes`.

    gripper_open: (T,) 1 open / 0 closed; touch: (T, F) the touch signal (`touch_signal`);
    kind: 'touch' (touch without grasping: touch changes, contacts that end before the next
    keypose and pushes that start) or 'grasping'. The last keypose is always a sub-goal (once, even when it
    passed the test itself).
    """
    if kind not in KINDS:
        raise SubgoalError(f"task kind must be one of {KINDS}, got {kind!r}")
    if not keyposes:
        raise SubgoalError("no keyposes to choose sub-goals from")
    subgoals = []
    for k, k_next in zip(keyposes, [*keyposes[1:], None]):
        touched = touch_change(touch, k, params.touch_threshold, params.delta) or (
            kind == "touch" and k_next is not None
            and (contact_ends(touch, k, k_next, params.delta)
                 or contact_starts(touch, k, k_next, params.delta, params.push_min_frames)))
        if touched or (kind == "grasping" and gripper_change(gripper_open, k, params.gripper_threshold)):
            subgoals.append(int(k))
    if subgoals[-1:] != [keyposes[-1]]:
        subgoals.append(int(keyposes[-1]))
    return subgoals


@dataclass(frozen=True)
class Segmentation:
    """An episode's keyposes and sub-goal keyposes (frame indices) and the touch signal used."""

    keyposes: list[int]
    subgoals: list[int]
    touch: np.ndarray  # (T, F) in [0, 1]

    @property
    def keyframes(self) -> list[int]:
        """The observation frames of the training samples: frame 0 and every keypose but the last."""
        return [0, *self.keyposes[:-1]]

    def subgoal_for(self, frame: int) -> int:
        """The nearest future sub-goal of an observation at `frame`: the first sub-goal after it."""
        for s in self.subgoals:
            if s > frame:
                return s
        raise SubgoalError(f"frame {frame} is at or after the last sub-goal {self.subgoals[-1]}")


def segment_episode(gripper_open: np.ndarray, joint_velocities: np.ndarray, touch_force: np.ndarray | None,
                    kind: str, params: SubgoalParams = SubgoalParams()) -> Segmentation:
    """Keyposes, then sub-goal keyposes, of one demo from its low-dim data.

    gripper_open: (T,) 1 open / 0 closed; joint_velocities: (T, 7) rad/s; touch_force:
    (T, F) N per finger (None = the recording has no touch data: an error, since sub-goals
    of touch tasks cannot be found without it).
    """
    gripper_open = np.asarray(gripper_open)
    if touch_force is None:
        raise SubgoalError("the episode has no touch data (low_dim.touch_force); sub-goals need it")
    if len(touch_force) != len(gripper_open) or len(joint_velocities) != len(gripper_open):
        raise SubgoalError(
            f"low-dim lengths differ: gripper {len(gripper_open)}, joints {len(joint_velocities)}, "
            f"touch {len(touch_force)}"
        )
    if len(gripper_open) < 2:
        raise SubgoalError("an episode needs at least 2 frames")
    touch = touch_signal(touch_force, params.touch_full_scale, params.touch_window)
    keyposes = discover_keyposes(gripper_open, joint_velocities)
    return Segmentation(keyposes, discover_subgoal_keyposes(keyposes, gripper_open, touch, kind, params), touch)
