"""Training samples for keypose policies (3D Diffuser Actor / GravMAD) from recorded episodes.

One sample per keyframe of a demo (frame 0 and every keypose but the last): the observation
there, and as the action the next keypose. A sample is a dict with the keys below (the
constants are the schema; the policy and the nodes use them, never string literals):

  POINTS            (N, 3) float32  front-camera point cloud, metres, base frame, inside the
                                    task's workspace bounds, N = config.num_points
  COLORS            (N, 3) float32  its RGB in [0, 1]
  PROPRIO           (H, 8) float32  gripper pose at the last H keyframes, oldest first, the
                                    current one last: position (3, m), quaternion xyzw (4),
                                    gripper open (1); repeated at the start of a demo
  INSTRUCTION       str
  ACTION_POSITION   (3,) float32    next keypose: grasp-target position, metres, base frame
  ACTION_QUAT       (4,) float32    its orientation, unit quaternion xyzw with w >= 0
  ACTION_ROT6D      (6,) float32    the same rotation, first two matrix columns (c1, c2)
  ACTION_OPEN       (1,) float32    gripper open after the keypose (1 open, 0 closed)
  SUBGOAL_POSITION  (3,) float32    g_pos: subgoals 'demo': position at the nearest future
                                    sub-goal keypose; 'plan': the current sub-goal of the plan
  SUBGOAL_OPEN      (1,) float32    g_open: gripper open there ('plan': the sub-goal's)
  SUBGOAL_INITIAL   (1,) float32    the GravMap's initial openness: 'demo' the gripper open now,
                                    'plan' the sub-goal's gripper_before (as at run time)
  GRAVMAP           (N_p, 5) float32  its GravMap (x, y, z, cost, gripper), gravmap.COLUMNS
  GRAVMAP_TARGET    (3,) float32    the position the GravMap was built around: g_pos, moved by
                                    the training offset (whole voxels) in training
  TASK, EPISODE     str; FRAME int  where the sample comes from
  GRAVMAP_NEGATIVES (N-1, N_p, 5)   training only: random GravMaps of the same scene, for
                                    the contrastive loss (added by the training workspace)

Quaternions are xyzw everywhere (PyBullet, scipy, the recordings): the only conversion is
to the 6D form (geometry.rotations), and signs are made w >= 0 so each rotation has one
quaternion. torch's default_collate batches samples (strings become lists).

Lazily loaded and cached: constructing a dataset reads only low-dim data (keyposes and
sub-goals are found then); the observation of an episode (point clouds, GravMap scene
fields) is built on first use, kept in memory, and, with a cache folder, written there once
and read back by later runs. In training mode each sample gets a fresh GravMap with random
sub-goal offsets (Algorithm 1; vary them per epoch with `set_epoch`) and then the
augmentation hooks; in evaluation mode neither. `stats()` gives the normalization stats
(write_stats / read_stats keep them as JSON).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..fileio import atomic_write_bytes
from ..geometry.pointcloud import depth_to_points
from ..geometry.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix, quat_xyzw_to_rot6d
from ..geometry.workspace import WORKSPACE, WorkspaceBounds
from ..gravmap import GravMapConfig, GravMapGenerator, SceneField
from ..foundation.context import GroundTruthObject, Observation, Plan
from ..foundation.detector import ManualDetector
from ..foundation.planner import OfflinePlanner
from ..foundation.progress import ProgressTracker
from ..gravmap.config import offset_target
from ..keyposes import Segmentation, SubgoalParams, segment_episode
from .episodes import EpisodeReader, episode_paths

POINTS = "observation.points"
COLORS = "observation.colors"
PROPRIO = "observation.proprio"
INSTRUCTION = "observation.instruction"
ACTION_POSITION = "action.position"
ACTION_QUAT = "action.quat_xyzw"
ACTION_ROT6D = "action.rot6d"
ACTION_OPEN = "action.gripper_open"
SUBGOAL_POSITION = "subgoal.position"
SUBGOAL_OPEN = "subgoal.gripper_open"
SUBGOAL_INITIAL = "subgoal.initial_open"
GRAVMAP = "subgoal.gravmap"
GRAVMAP_TARGET = "subgoal.gravmap_target"
TASK = "meta.task"
EPISODE = "meta.episode"
FRAME = "meta.frame"
GRAVMAP_NEGATIVES = "train.gravmap_negatives"
STATS_KEYS = (ACTION_POSITION, ACTION_QUAT, ACTION_ROT6D, SUBGOAL_POSITION, PROPRIO)
STATS_VERSION = 1
_CACHE_VERSION = 1
# Recordings are in the robot base frame, whose z = 0 is the table top (sim_bridge's world).
RECORDED_TABLE_HEIGHT = 0.0

Transform = Callable[[dict[str, Any], np.random.Generator], dict[str, Any]]


class DatasetError(ValueError):
    """Episodes that cannot become training samples, or stats that do not match."""


@dataclass(frozen=True)
class DatasetConfig:
    """How episodes become samples. bounds: per-task workspace bounds (default WORKSPACE).

    subgoals: which sub-goal conditions each sample.
      'demo' - the paper's: the nearest future sub-goal keypose discovered in the demo.
      'plan' - the one the policy is given at run time: the offline planner's sub-goals for the
        demo's instruction over its starting ground truth (the manual context), followed along
        the demo's keyposes by the episode loop's progress tracker. The discovered sub-goals
        often differ in number (a screw-in is two contacts, the plan one place) and place (the
        composer puts a bulb's place at the socket's top, the demo seats it 3 cm lower), which
        the 'demo' policy never saw.
    """

    camera: str = "front"
    num_points: int = 2048
    history: int = 3
    subgoal: SubgoalParams = SubgoalParams()
    gravmap: GravMapConfig = GravMapConfig()
    bounds: Mapping[str, WorkspaceBounds] = field(default_factory=dict)
    seed: int = 0
    subgoals: Literal["demo", "plan"] = "demo"

    def __post_init__(self) -> None:
        if self.num_points < 1 or self.history < 1:
            raise ValueError("num_points and history must be at least 1")
        if self.subgoals not in ("demo", "plan"):
            raise ValueError(f"subgoals must be 'demo' or 'plan', got {self.subgoals!r}")

    def bounds_for(self, task: str) -> WorkspaceBounds:
        return self.bounds.get(task, WORKSPACE)


# -- observations (shared with inference: one way to turn RGB-D into the policy's input) --------
def scene_points(rgb: np.ndarray, depth_m: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray,
                 bounds: WorkspaceBounds) -> tuple[np.ndarray, np.ndarray]:
    """The camera's points inside `bounds`: (M, 3) float64 metres in the base frame and
    (M, 3) uint8 RGB. rgb (H, W, 3) uint8; depth (H, W) metres (0 = no return); K (3, 3);
    T_base_cam (4, 4) optical-frame pose in the base frame."""
    points = depth_to_points(depth_m, K, T_base_cam).reshape(-1, 3)
    keep = bounds.contains(points)  # pixels without depth are NaN: outside
    return points[keep], np.asarray(rgb).reshape(-1, 3)[keep]


def subsample(points: np.ndarray, colors: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n points (float32) and colours (uint8): uniformly without replacement, or with
    replacement when fewer than n are there (none is an error)."""
    if len(points) == 0:
        raise DatasetError("no point of the camera falls inside the workspace")
    idx = rng.choice(len(points), n, replace=len(points) < n)
    return points[idx].astype(np.float32), colors[idx].astype(np.uint8)


def gripper_pose(position: np.ndarray, quat_xyzw: np.ndarray, gripper_open: np.ndarray) -> np.ndarray:
    """(..., 8) float32 proprio rows: position (3), canonical quaternion xyzw (4), open (1)."""
    quat = matrix_to_quat_xyzw(quat_xyzw_to_matrix(quat_xyzw))
    return np.concatenate([position, quat, np.asarray(gripper_open)[..., None]], axis=-1).astype(np.float32)


def recorded_plan(meta: Mapping[str, Any]) -> Plan:
    """The offline planner's plan for a recorded episode's instruction over the ground truth it
    starts from (meta 'objects'), as `gravmad-sim eval` plans it with the manual detector."""
    ground_truth = tuple(
        GroundTruthObject(o["name"], tuple(o["position"]), tuple(o["extent"]), o.get("color"),
                          tuple(o["rgba"]) if o.get("rgba") else None, dict(o.get("attributes", {})))
        for o in meta["objects"])
    observation = Observation(ground_truth=ground_truth, table_height=meta.get("table_height", RECORDED_TABLE_HEIGHT))
    return OfflinePlanner().plan(meta["instruction"], ManualDetector().detect(meta["instruction"], observation))


def demo_subgoals(segmentation: Segmentation, pose: np.ndarray) -> np.ndarray:
    """(keyframes, 5) the demo's nearest future sub-goal keypose at each keyframe: its position
    (3) and gripper openness, and the gripper's openness at the keyframe (the GravMap's initial)."""
    rows = []
    for t in segmentation.keyframes:
        s = segmentation.subgoal_for(t)
        rows.append([*pose[s, :3], pose[s, 7], pose[t, 7]])
    return np.asarray(rows, dtype=np.float32)


def tracked_subgoals(plan: Plan, segmentation: Segmentation, pose: np.ndarray) -> np.ndarray:
    """(keyframes, 5) the plan's sub-goal current at each keyframe of a demo: position (3),
    gripper_at, gripper_before (the GravMap's initial openness at run time). The tracker is fed the state at each keypose reached, as the
    episode loop feeds it after each motion (holding unknown); once done, the last sub-goal."""
    tracker = ProgressTracker(plan)
    rows = []
    for j in range(len(segmentation.keyframes)):
        if j:
            reached = pose[segmentation.keyposes[j - 1]]
            tracker.update(reached[:3], float(reached[7]))
        goal = tracker.current or plan.subgoals[-1]
        rows.append([*goal.position, goal.gripper_at, goal.gripper_before])
    return np.asarray(rows, dtype=np.float32)


# -- the dataset -------------------------------------------------------------------------
@dataclass(frozen=True)
class _Episode:
    path: Path
    task: str
    instruction: str
    segmentation: Segmentation
    image_frames: np.ndarray  # (K,) the frames that have images
    pose: np.ndarray  # (T, 8) gripper_pose of every frame
    cache_name: str  # file name in the cache folder
    # (keyframes, 5) the sub-goal conditioning each sample: position, gripper openness at it, the
    # GravMap's initial openness (demo_subgoals or tracked_subgoals, per DatasetConfig.subgoals)
    subgoals: np.ndarray


@dataclass(frozen=True)
class _Observation:
    points: np.ndarray  # (N, 3) float32
    colors: np.ndarray  # (N, 3) uint8
    scene: SceneField


class KeyposeDataset:
    """Samples of every episode in `sources` (recording folders or episode files).

    cache_dir: where processed observations are kept between runs (None: memory only).
    train: random GravMap offsets and the `transforms` hooks, seeded by (seed, epoch, index).
    """

    def __init__(self, sources: Sequence[str | os.PathLike], config: DatasetConfig = DatasetConfig(),
                 cache_dir: str | os.PathLike | None = None, train: bool = True,
                 transforms: Sequence[Transform] = ()) -> None:
        self.config, self.train, self.transforms = config, train, tuple(transforms)
        self.epoch = 0
        self._cache_dir = Path(cache_dir) if cache_dir is not None else None
        self._episodes = [self._index(p) for p in source_paths(sources)]
        if not self._episodes:
            raise DatasetError(f"no episode files in {[str(s) for s in sources]}")
        self._samples = [(e, j) for e, ep in enumerate(self._episodes) for j in range(len(ep.segmentation.keyframes))]
        self._generators: dict[WorkspaceBounds, GravMapGenerator] = {}
        self._memory: dict[int, dict[int, _Observation]] = {}

    def __len__(self) -> int:
        return len(self._samples)

    def set_epoch(self, epoch: int) -> None:
        """Training offsets and augmentations are drawn from (seed, epoch, index)."""
        self.epoch = epoch

    @property
    def episodes(self) -> list[Path]:
        return [e.path for e in self._episodes]

    def _index(self, path: Path) -> _Episode:
        with EpisodeReader(path) as r:
            meta = r.meta
            try:
                low = {k: r.low_dim(k) for k in ("gripper_open", "joint_velocities", "ee_position", "ee_orientation")}
                image_frames = r.image_frames
            except KeyError as e:
                raise DatasetError(f"{path}: missing member {e}") from None
            try:
                touch = r.low_dim("touch_force")
            except KeyError:
                touch = None  # segment_episode reports it
            try:
                r.image(self.config.camera, "T_base_cam")
            except KeyError:
                raise DatasetError(f"{path}: no images of camera {self.config.camera!r}") from None
        try:
            seg = segment_episode(low["gripper_open"], low["joint_velocities"], touch, meta["kind"], self.config.subgoal)
        except ValueError as e:
            raise DatasetError(f"{path}: {e}") from None
        missing = sorted(set(seg.keyframes) - set(image_frames.tolist()))
        if missing:
            raise DatasetError(f"{path}: keyframes {missing} have no images (recorded with other keypose rules?)")
        stat = path.stat()
        key = f"{path.resolve()}:{stat.st_size}:{stat.st_mtime_ns}:{self._observation_fingerprint(meta['task'])}"
        pose = gripper_pose(low["ee_position"], low["ee_orientation"], low["gripper_open"])
        if self.config.subgoals == "plan":
            plan = recorded_plan(meta)
            if not plan.ok or not plan.subgoals:
                raise DatasetError(f"{path}: the offline planner has no sub-goals for {meta['instruction']!r}: "
                                   f"{plan.error or 'empty plan'}")
            subgoals = tracked_subgoals(plan, seg, pose)
        else:
            try:
                subgoals = demo_subgoals(seg, pose)
            except ValueError as e:
                raise DatasetError(f"{path}: {e}") from None
        return _Episode(
            path=path, task=meta["task"], instruction=meta["instruction"], segmentation=seg,
            image_frames=image_frames, pose=pose,
            cache_name=f"{meta['task']}_{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz", subgoals=subgoals,
        )

    def _observation_fingerprint(self, task: str) -> str:
        cfg, gm = self.config, self.config.gravmap
        spec = {"version": _CACHE_VERSION, "camera": cfg.camera, "num_points": cfg.num_points, "seed": cfg.seed,
                "bounds": asdict(cfg.bounds_for(task)),
                "grid": [gm.map_size, gm.downsample, gm.sigma]}
        return json.dumps(spec, sort_keys=True)

    def gravmap_generator(self, task: str) -> GravMapGenerator:
        """The GravMap generator of a task's workspace (e.g. for extra maps of a sample's scene)."""
        bounds = self.config.bounds_for(task)
        if bounds not in self._generators:
            self._generators[bounds] = GravMapGenerator(self.config.gravmap, bounds)
        return self._generators[bounds]

    # -- observations, lazily ------------------------------------------------------------
    def _observations(self, e: int) -> dict[int, _Observation]:
        if e not in self._memory:
            self._memory[e] = self._load_cached(e) or self._build(e)
        return self._memory[e]

    def _build(self, e: int) -> dict[int, _Observation]:
        ep, cfg = self._episodes[e], self.config
        bounds, gen = cfg.bounds_for(ep.task), self.gravmap_generator(ep.task)
        out = {}
        with EpisodeReader(ep.path) as r:
            K = np.asarray(r.meta["cameras"][cfg.camera]["K"])
            rgb, depth, poses = (r.image(cfg.camera, k) for k in ("rgb", "depth_mm", "T_base_cam"))
            for i, frame in enumerate(ep.image_frames.tolist()):
                if frame not in ep.segmentation.keyframes:
                    continue
                points, colors = scene_points(rgb[i], depth[i] / 1000.0, K, poses[i], bounds)
                rng = np.random.default_rng([cfg.seed, zlib.crc32(ep.path.name.encode()), frame])
                sampled, sampled_colors = subsample(points, colors, cfg.num_points, rng)
                out[frame] = _Observation(sampled, sampled_colors, gen.prepare(points))
        if self._cache_dir is not None:
            arrays = {}
            for frame, o in out.items():
                arrays.update({f"{frame}.points": o.points, f"{frame}.colors": o.colors,
                               f"{frame}.occupied": o.scene.occupied, f"{frame}.smoothed": o.scene.smoothed})
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            self._cache_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(self._cache_dir / ep.cache_name, buf.getvalue())
        return out

    def _load_cached(self, e: int) -> dict[int, _Observation] | None:
        if self._cache_dir is None or not (self._cache_dir / self._episodes[e].cache_name).exists():
            return None
        with np.load(self._cache_dir / self._episodes[e].cache_name, allow_pickle=False) as z:
            return {
                f: _Observation(z[f"{f}.points"], z[f"{f}.colors"], SceneField(z[f"{f}.occupied"], z[f"{f}.smoothed"]))
                for f in self._episodes[e].segmentation.keyframes
            }

    def scene(self, i: int) -> SceneField:
        """The GravMap scene field of sample i's observation (loads it if needed)."""
        e, j = self._samples[i]
        return self._observations(e)[self._episodes[e].segmentation.keyframes[j]].scene

    # -- samples ---------------------------------------------------------------------------
    def _low_dim(self, i: int) -> tuple[_Episode, int, int, dict[str, Any]]:
        """The sample's episode (object and index), observation frame and low-dim entries."""
        e, j = self._samples[i]
        ep = self._episodes[e]
        seg = ep.segmentation
        t, a = seg.keyframes[j], seg.keyposes[j]
        history = [seg.keyframes[max(0, j - k)] for k in range(self.config.history - 1, -1, -1)]
        action = ep.pose[a]
        sample = {
            PROPRIO: ep.pose[history],
            INSTRUCTION: ep.instruction,
            ACTION_POSITION: action[:3],
            ACTION_QUAT: action[3:7],
            ACTION_ROT6D: quat_xyzw_to_rot6d(action[3:7]),
            ACTION_OPEN: action[7:8],
            SUBGOAL_POSITION: ep.subgoals[j, :3],
            SUBGOAL_OPEN: ep.subgoals[j, 3:4],
            SUBGOAL_INITIAL: ep.subgoals[j, 4:5],
            TASK: ep.task,
            EPISODE: str(ep.path),
            FRAME: t,
        }
        return ep, e, t, sample

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of {len(self)}")
        i %= len(self)
        ep, e, t, sample = self._low_dim(i)
        obs = self._observations(e)[t]
        rng = np.random.default_rng([self.config.seed, self.epoch, i]) if self.train else None
        sample[POINTS] = obs.points
        sample[COLORS] = obs.colors.astype(np.float32) / 255.0
        generator = self.gravmap_generator(ep.task)
        target = offset_target(sample[SUBGOAL_POSITION], generator.bounds, generator.cfg, rng)
        sample[GRAVMAP] = generator.generate(obs.scene, target, float(sample[SUBGOAL_OPEN][0]),
                                             float(sample[SUBGOAL_INITIAL][0]))
        sample[GRAVMAP_TARGET] = target.astype(np.float32)
        if rng is not None:
            for transform in self.transforms:
                sample = transform(sample, rng)
        return sample

    # -- normalization -----------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Per-dimension min, max, mean and std of STATS_KEYS over all samples (low-dim only)."""
        rows: dict[str, list[np.ndarray]] = {k: [] for k in STATS_KEYS}
        for i in range(len(self)):
            sample = self._low_dim(i)[-1]
            for k in STATS_KEYS:
                rows[k].append(np.asarray(sample[k], dtype=np.float64).reshape(-1, np.shape(sample[k])[-1]))
        out: dict[str, Any] = {"version": STATS_VERSION, "samples": len(self),
                               "tasks": sorted({e.task for e in self._episodes}), "keys": {}}
        for k, values in rows.items():
            v = np.concatenate(values)
            out["keys"][k] = {"min": v.min(0).tolist(), "max": v.max(0).tolist(),
                              "mean": v.mean(0).tolist(), "std": v.std(0).tolist()}
        return out


def source_paths(sources: Sequence[str | os.PathLike]) -> list[Path]:
    """The episode files of recording folders and episode files, in order."""
    paths: list[Path] = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            paths.extend(episode_paths(p))
        elif p.is_file():
            paths.append(p)
        else:
            raise DatasetError(f"{p}: no such recording folder or episode file")
    return paths


def write_stats(path: str | os.PathLike, stats: Mapping[str, Any]) -> None:
    """Write normalization stats as JSON (atomically)."""
    atomic_write_bytes(path, json.dumps(stats, indent=1, sort_keys=True).encode())


def read_stats(path: str | os.PathLike, keys: Sequence[str] = STATS_KEYS) -> dict[str, Any]:
    """Read stats written by write_stats; a missing key, a bad version or a field of the
    wrong length is an error, never a silent pass-through."""
    try:
        stats = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}: unreadable stats ({e})") from None
    if stats.get("version") != STATS_VERSION:
        raise DatasetError(f"{path}: stats version {stats.get('version')}, expected {STATS_VERSION}")
    for k in keys:
        entry = stats.get("keys", {}).get(k)
        if entry is None or set(entry) != {"min", "max", "mean", "std"}:
            raise DatasetError(f"{path}: stats lack {k!r} (or its min/max/mean/std)")
        if len({len(v) for v in entry.values()}) != 1:
            raise DatasetError(f"{path}: stats of {k!r} have fields of different lengths")
    return stats


__all__ = [
    "ACTION_OPEN", "ACTION_POSITION", "ACTION_QUAT", "ACTION_ROT6D", "COLORS", "EPISODE", "FRAME", "GRAVMAP",
    "INSTRUCTION", "POINTS", "PROPRIO", "STATS_KEYS", "SUBGOAL_INITIAL", "SUBGOAL_OPEN", "SUBGOAL_POSITION", "TASK",
    "DatasetConfig", "DatasetError", "KeyposeDataset", "gripper_pose", "read_stats",
    "scene_points", "subsample", "write_stats",
]
