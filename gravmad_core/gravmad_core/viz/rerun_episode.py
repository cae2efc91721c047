"""A recorded episode as a Rerun recording (.rrd): what `gravmad viz rerun` writes.

On the `step` and `time` timelines: the hand's pose and path, the gripper command, the joint
angles; at each frame with images (the first and the keyposes) the front camera, its depth (a
point cloud in the base frame under the camera's pinhole and pose); the keyposes and sub-goal
keyposes (segment_episode, as training finds them) as labelled points; the outcome as a log
line. Base frame: metres, z up. Written to a temporary and renamed: a file of that name is whole.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr

from ..data.episodes import EpisodeReader
from ..fileio import temp_file_beside
from ..keyposes import segment_episode


def log_camera(rec: rr.RecordingStream, entity: str, K: np.ndarray, T_base_cam: np.ndarray, rgb: np.ndarray) -> None:
    """A camera at ``entity``: its optical frame's pose in the base frame, its pinhole (x right,
    y down, z forward) and its colour image at ``entity``/rgb."""
    rec.log(entity, rr.Transform3D(translation=T_base_cam[:3, 3], mat3x3=T_base_cam[:3, :3]))
    rec.log(entity, rr.Pinhole(image_from_camera=K, resolution=[rgb.shape[1], rgb.shape[0]],
                               camera_xyz=rr.ViewCoordinates.RDF))
    rec.log(f"{entity}/rgb", rr.Image(rgb))


def episode_to_rerun(episode: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the Rerun recording of an episode file; its path."""
    out = Path(out)
    with EpisodeReader(episode) as r:
        meta, frames = r.meta, np.asarray(r.image_frames)
        low = {k: r.low_dim(k) for k in ("time", "ee_position", "ee_orientation", "gripper_open", "joint_positions",
                                         "joint_velocities", "touch_force")}
        cameras = {name: {k: r.image(name, k) for k in ("rgb", "depth_mm", "T_base_cam")} for name in meta["cameras"]}
    seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], meta["kind"])
    fd, tmp = temp_file_beside(out)
    os.close(fd)
    try:
        rec = rr.RecordingStream("gravmad", recording_id=f"{meta['task']}-{meta['variation']}-{meta['seed']}")
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/path", rr.LineStrips3D([low["ee_position"]]), static=True)
        keyposes = list(seg.keyposes)
        rec.log("world/keyposes", rr.Points3D(low["ee_position"][keyposes], radii=0.008,
                                              labels=[("sub-goal " if k in seg.subgoals else "") + f"K{n}"
                                                      for n, k in enumerate(keyposes)]), static=True)
        for t in range(len(low["time"])):
            rec.set_time("step", sequence=t)
            rec.set_time("time", duration=float(low["time"][t]))
            rec.log("world/hand", rr.Transform3D(translation=low["ee_position"][t], quaternion=low["ee_orientation"][t]))
            rec.log("plots/gripper_open", rr.Scalars(float(low["gripper_open"][t])))
            rec.log("plots/joints", rr.Scalars(low["joint_positions"][t]))
        for i, t in enumerate(frames):
            rec.set_time("step", sequence=int(t))
            rec.set_time("time", duration=float(low["time"][t]))
            for name, data in cameras.items():
                log_camera(rec, f"world/{name}", np.asarray(meta["cameras"][name]["K"]), data["T_base_cam"][i],
                           data["rgb"][i])
                rec.log(f"world/{name}/depth", rr.DepthImage(data["depth_mm"][i], meter=1000.0))
        rec.log("outcome", rr.TextLog(f"{meta['task']} variation {meta['variation']} seed {meta['seed']}: "
                                      f"{meta['instruction']!r}, success {meta['success']}"))
        rec.flush()
        rec.disconnect()
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


__all__ = ["episode_to_rerun", "log_camera"]
