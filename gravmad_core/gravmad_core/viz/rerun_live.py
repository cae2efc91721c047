"""A live episode as a Rerun recording (.rrd): what `gravmad-sim eval --rerun DIR` writes.

`EpisodeRecorder.wrap` wraps the episode loop's ports (gravmad_core.episode): every call goes
through unchanged, and what passes is logged: at each observation the front camera (image,
pinhole, pose) and the scene's point cloud in the base frame; the detected objects and the
plan's sub-goals as labelled boxes and points; at each step the GravMap of the current
sub-goal (coloured by cost, and by gripper openness), and the predicted keypose as a gripper
frame; the hand's executed path (`hand`, called by the motion as it moves); the outcome (success
and stop reason) as a log line on the timeline. Timelines: `step` (the keypose) and `time` (the
simulated seconds of the hand's samples). Base frame: metres, z up.

The GravMap shown is computed here from the observed depth, as the graph's GravMap node computes
the one it publishes: the policy's own is built inside its forward pass and never leaves it.
Written to a temporary and renamed by `close`: a file of that name is whole.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import rerun as rr
from matplotlib import colormaps

from ..episode import EpisodeOutcome, EpisodePorts, MotionResult, RobotState
from ..fileio import temp_file_beside
from ..foundation.context import CameraView, Plan, SceneContext, SubGoal
from ..geometry.pointcloud import depth_to_points
from ..gravmap import COLUMNS, GravMapGenerator
from .rerun_episode import log_camera

GRIPPER_AXIS_M = 0.06  # length of a keypose frame's axes in the viewer
_COST, _GRIPPER = COLUMNS.index("cost"), COLUMNS.index("gripper")


def _colours(values: np.ndarray, cmap: str) -> np.ndarray:
    """(N, 3) uint8 of values in [0, 1] (clipped) through a matplotlib colour map."""
    return (255 * colormaps[cmap](np.clip(values, 0.0, 1.0))[:, :3]).astype(np.uint8)


class EpisodeRecorder:
    """Logs one episode to ``out`` through wrapped ports; ``generator`` builds the GravMaps shown
    (the policy's own, for its grid and bounds, where it has one)."""

    def __init__(self, out: str | os.PathLike, recording_id: str, generator: GravMapGenerator | None = None) -> None:
        self.out = Path(out)
        fd, self._tmp = temp_file_beside(self.out)
        os.close(fd)
        self.generator = generator or GravMapGenerator()
        self.rec = rr.RecordingStream("gravmad", recording_id=recording_id)
        self.rec.save(self._tmp)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._points: np.ndarray | None = None  # (H, W, 3) of the last observation, NaN without depth
        self._path: list[np.ndarray] = []
        self._keyposes = 0

    def wrap(self, ports: EpisodePorts) -> EpisodePorts:
        """The same ports, each call logged on its way through."""
        return dataclasses.replace(
            ports, perception=_Observed(ports.perception, self), context=_Detected(ports.context, self),
            planner=_Planned(ports.planner, self), policy=_Predicted(ports.policy, self),
            motion=_Moved(ports.motion, self), gravmap=_Mapped(ports.gravmap, self))

    def on_stage(self, stage: str, step: int, sub_goal: int, keypose: object) -> None:
        """The loop's stage hook (episode.run_episode's ``on_stage``): moves the step timeline."""
        self.rec.set_time("step", sequence=step)
        self.rec.log("stages", rr.TextLog(f"step {step}, sub-goal {sub_goal}: {stage}"))

    def hand(self, position: np.ndarray, time_s: float) -> None:
        """One sample of the executed path (grasp-target position, base frame m; simulated s)."""
        self.rec.set_time("time", duration=float(time_s))
        self._path.append(np.asarray(position, dtype=np.float64))
        self.rec.log("world/hand", rr.Points3D([position], radii=0.006, colors=[[255, 255, 255]]))

    def close(self, outcome: EpisodeOutcome | None) -> Path | None:
        """End the recording: the executed path and the outcome logged, the file renamed into
        place; None (the temporary removed) when there is no outcome (the episode did not run,
        or raised)."""
        try:
            if outcome is not None:
                if len(self._path) > 1:
                    self.rec.log("world/executed_path",
                                 rr.LineStrips3D([np.stack(self._path)], colors=[[255, 255, 255]]), static=True)
                self.rec.log("outcome", rr.TextLog(f"success {outcome.success}: {outcome.reason} "
                                                   f"({outcome.steps} keyposes)",
                                                   level="INFO" if outcome.success else "WARN"))
            self.rec.flush()
            self.rec.disconnect()
            if outcome is None:
                return None
            os.replace(self._tmp, self.out)
            return self.out
        finally:
            Path(self._tmp).unlink(missing_ok=True)

    # -- what the wrapped ports log -------------------------------------------------------
    def _log_view(self, view: CameraView, robot: RobotState) -> None:
        cam = f"world/{view.name}"
        log_camera(self.rec, cam, view.K, view.T_base_cam, view.rgb)
        self._points = points = depth_to_points(view.depth, view.K, view.T_base_cam)
        valid = np.isfinite(points).all(axis=-1)
        self.rec.log("world/scene", rr.Points3D(points[valid], colors=view.rgb[valid], radii=0.002))
        self.rec.log("world/ee", rr.Transform3D(translation=robot.ee_position, quaternion=robot.ee_quat_xyzw))

    def _log_context(self, context: SceneContext) -> None:
        objects = context.objects
        if objects:
            self.rec.log("world/objects", rr.Boxes3D(centers=[o.position for o in objects],
                                                     sizes=[o.extent for o in objects], labels=[o.name for o in objects]))

    def _log_plan(self, plan: Plan) -> None:
        if plan.subgoals:
            self.rec.log("world/subgoals", rr.Points3D([g.position for g in plan.subgoals], radii=0.012,
                                                       colors=[[255, 200, 0]] * len(plan.subgoals),
                                                       labels=[f"{i}: {g.text}" for i, g in enumerate(plan.subgoals)]))
        self.rec.log("plan", rr.TextLog(plan.error or "; ".join(g.describe() for g in plan.subgoals)))

    def _log_gravmap(self, goal: SubGoal) -> None:
        if self._points is None:
            return
        scene = self.generator.prepare(self._points.reshape(-1, 3))
        gravmap = self.generator.generate(scene, goal.position, goal.gripper_at, goal.gripper_before)
        self.rec.log("world/gravmap/cost", rr.Points3D(gravmap[:, :3], colors=_colours(gravmap[:, _COST], "viridis"),
                                                       radii=0.004))
        self.rec.log("world/gravmap/gripper", rr.Points3D(gravmap[:, :3], radii=0.004,
                                                          colors=_colours(gravmap[:, _GRIPPER], "coolwarm")))

    def _log_keypose(self, keypose) -> None:
        n, self._keyposes = self._keyposes, self._keyposes + 1
        path = f"world/keyposes/K{n}"
        self.rec.log(path, rr.Transform3D(translation=keypose.position, quaternion=keypose.quat_xyzw),
                     rr.TransformAxes3D(GRIPPER_AXIS_M))
        self.rec.log(f"{path}/label", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.004,
                                                  labels=[f"K{n} open {keypose.gripper_open:.2f}"]))

    def _log_motion(self, result: MotionResult) -> None:
        if not result.reached:
            self.rec.log("stages", rr.TextLog(f"unreached: {result.error}", level="WARN"))


class _Observed:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def observe(self) -> tuple[CameraView, RobotState]:
        view, robot = self.port.observe()
        self.recorder._log_view(view, robot)
        return view, robot


class _Detected:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def detect(self, instruction: str) -> SceneContext:
        context = self.port.detect(instruction)
        self.recorder._log_context(context)
        return context


class _Planned:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        plan = self.port.plan(instruction, context)
        self.recorder._log_plan(plan)
        return plan


class _Mapped:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def make(self, goal: SubGoal) -> None:
        if self.port is not None:
            self.port.make(goal)
        self.recorder._log_gravmap(goal)


class _Predicted:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def reset(self, seed: int) -> None:
        self.port.reset(seed)

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal):
        keypose = self.port.next_keypose(view, robot, instruction, goal)
        self.recorder._log_keypose(keypose)
        return keypose


class _Moved:
    def __init__(self, port, recorder: EpisodeRecorder) -> None:
        self.port, self.recorder = port, recorder

    def execute(self, keypose) -> MotionResult:
        result = self.port.execute(keypose)
        self.recorder._log_motion(result)
        return result


__all__ = ["EpisodeRecorder"]
