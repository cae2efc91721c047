"""`gravmad train --config FILE`: the training workspace for every policy configuration.

A YAML file gives the data, the policy preset and overrides, and the schedule. Progress bar,
periodic validation on held-out episodes, CSV and TensorBoard logs, atomic checkpoints
(safetensors + config + dataset stats), seeds, and exact resume: each step's batch, its
GravMap offsets and its diffusion noise are drawn from (seed, step, rank) alone, so a run
killed and resumed from its checkpoint continues with the losses the uninterrupted run has.
Several processes train with `torchrun --nproc_per_node N -m gravmad_core.cli train ...`
(DDP over gloo on CPU).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
import yaml
from torch.utils.data import DataLoader, Dataset, default_collate
from tqdm import tqdm

from ..data import dataset as K
from ..data.augmentation import Augmentation
from ..data.dataset import DatasetConfig, KeyposeDataset
from ..data.segments import PATH, SegmentConfig, SegmentDataset
from ..fileio import atomic_write_bytes, recover_folder, remove_temp_files
from ..geometry.rotations import rot6d_to_matrix
from ..geometry.workspace import WorkspaceBounds
from ..gravmap import GravMapConfig
from .checkpoint import load_checkpoint, read_checkpoint_meta, save_checkpoint
from .configuration_gravmad import PRESETS, preset
from .modeling_chained_diffuser import TrajectoryDiffuser, TrajectoryDiffuserConfig
from .policies import ModelConfig, make_policy
from .scene_encoder import ScenePolicy


@dataclass
class TrainConfig:
    """One training run. data: recording folders; out: the run folder (checkpoint, logs)."""

    data: list[str]
    out: str
    # A preset of GravMADConfig (configuration_gravmad.PRESETS), or "chained_diffuser": the
    # trajectory diffuser (modeling_chained_diffuser), trained on the demos' joint paths.
    policy_preset: str = "gravmad"
    policy: dict[str, Any] = field(default_factory=dict)  # overrides of the preset's configuration
    gravmap: dict[str, Any] = field(default_factory=dict)  # GravMapConfig overrides (not 'maps': the preset's)
    augment: dict[str, float] = field(default_factory=dict)  # Augmentation fields (data/augmentation.py); none by default
    subgoals: str = "demo"  # what conditions each sample: the demo's sub-goal keyposes or the plan's (DatasetConfig)
    init_from: str | None = None  # a checkpoint folder whose weights start the run (fine-tuning); same policy config
    num_points: int = 2048
    batch_size: int = 8
    steps: int = 2000
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    val_episodes: int = 2  # held out per recording folder
    val_every: int = 250
    checkpoint_every: int = 250
    checkpoint_minutes: float = 10.0  # also checkpoint when this much wall time passed since the last
    sampling_steps: int = 10  # DDIM steps used in validation
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.data:
            raise ValueError("train config: 'data' must list at least one recording folder")
        for key in ("batch_size", "steps", "val_every", "checkpoint_every"):
            if getattr(self, key) < 1:
                raise ValueError(f"train config: {key} must be positive")
        if not self.checkpoint_minutes > 0:
            raise ValueError("train config: checkpoint_minutes must be positive")
        if self.policy_preset not in (*PRESETS, TrajectoryDiffuserConfig.name):
            raise ValueError(f"train config: unknown policy_preset {self.policy_preset!r}; known: "
                             f"{sorted((*PRESETS, TrajectoryDiffuserConfig.name))}")
        if self.policy_preset == TrajectoryDiffuserConfig.name and (self.augment or self.gravmap):
            raise ValueError("train config: the trajectory diffuser takes no augment and no gravmap settings")
        if "maps" in self.gravmap:
            raise ValueError("train config: the GravMap's maps follow the policy preset (gravmap_variant)")
        unknown = set(self.gravmap) - {f.name for f in dataclasses.fields(GravMapConfig)}
        if unknown:
            raise ValueError(f"train config: unknown gravmap keys {sorted(unknown)}")
        unknown = set(self.augment) - {f.name for f in dataclasses.fields(Augmentation)}
        if unknown:
            raise ValueError(f"train config: unknown augment keys {sorted(unknown)}")
        Augmentation(**self.augment)  # its own checks
        try:
            DatasetConfig(subgoals=self.subgoals)  # its own checks
        except ValueError as e:
            raise ValueError(f"train config: {e}") from None


def load_train_config(path: str | os.PathLike, **overrides: Any) -> TrainConfig:
    """Read a YAML training config (safe_load: a config can never run code)."""
    try:
        raw = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: cannot read the training config ({e})") from None
    raw.update({k: v for k, v in overrides.items() if v is not None})
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = set(raw) - known
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    return TrainConfig(**raw)


class WithNegatives(Dataset):
    """Adds N-1 random GravMaps of the same scene to each sample, for the contrastive loss,
    then the augmentation (after the negatives, so that it moves them with the rest)."""

    def __init__(self, base: KeyposeDataset | SegmentDataset, negatives: int, seed: int,
                 augment: Augmentation = Augmentation()) -> None:
        self.base, self.negatives, self.seed, self.augment = base, negatives, seed, augment
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int) -> dict[str, Any]:
        sample = self.base[i]
        if self.negatives:
            rng = np.random.default_rng([self.seed, self.epoch, i])
            generator = self.base.gravmap_generator(sample[K.TASK])
            scene = self.base.scene(i)
            lo, hi = np.asarray(generator.bounds.lower), np.asarray(generator.bounds.upper)
            sample[K.GRAVMAP_NEGATIVES] = np.stack([
                generator.generate(scene, rng.uniform(lo, hi), float(rng.integers(0, 2)), float(rng.integers(0, 2)))
                for _ in range(self.negatives)
            ])
        if self.augment.active:
            # Its own stream: a run without negatives draws the same motions.
            sample = self.augment(sample, np.random.default_rng([self.seed, self.epoch, i, 1]))
        return sample


def model_config(cfg: TrainConfig) -> ModelConfig:
    """The configuration of the model a run trains: its preset with the run's overrides."""
    if cfg.policy_preset == TrajectoryDiffuserConfig.name:
        return TrajectoryDiffuserConfig(**cfg.policy)
    return preset(cfg.policy_preset, **cfg.policy)


def dataset_config(cfg: TrainConfig) -> DatasetConfig:
    """The samples a run trains and validates on."""
    policy_cfg = model_config(cfg)
    # The ablations without the cost or the gripper map change the GravMaps the data carry.
    gravmap_cfg = GravMapConfig(**{**cfg.gravmap, "maps": policy_cfg.gravmap_variant})
    return DatasetConfig(num_points=cfg.num_points, history=policy_cfg.proprio_history, gravmap=gravmap_cfg,
                         seed=cfg.seed, subgoals=cfg.subgoals)


def _datasets(cfg: TrainConfig, model_cfg: ModelConfig
              ) -> tuple[WithNegatives, KeyposeDataset | SegmentDataset, WorkspaceBounds, dict[str, Any]]:
    """The run's training data (with its negatives and augmentation), its held-out samples, the
    workspace they live in, and what the checkpoint keeps of them."""
    train_eps, val_eps = _split(cfg)
    if isinstance(model_cfg, TrajectoryDiffuserConfig):
        seg_cfg = SegmentConfig(num_points=cfg.num_points, horizon=model_cfg.horizon, seed=cfg.seed)
        train_set = SegmentDataset(train_eps, seg_cfg, train=True)
        return (WithNegatives(train_set, 0, cfg.seed), SegmentDataset(val_eps, seg_cfg, train=False), seg_cfg.bounds,
                {"dataset_stats": train_set.stats()})
    data_cfg = dataset_config(cfg)
    keyposes = KeyposeDataset(train_eps, data_cfg, train=True)
    negatives = model_cfg.contrastive_negatives if model_cfg.contrastive else 0
    return (WithNegatives(keyposes, negatives, cfg.seed, Augmentation(**cfg.augment)),
            KeyposeDataset(val_eps, data_cfg, train=False), data_cfg.bounds_for(""),
            {"gravmap": dataclasses.asdict(data_cfg.gravmap), "dataset_stats": keyposes.stats()})


def validation_set(cfg: TrainConfig) -> KeyposeDataset:
    """The run's held-out samples (the last `val_episodes` of each recording)."""
    return KeyposeDataset(_split(cfg)[1], dataset_config(cfg), train=False)


def _split(cfg: TrainConfig) -> tuple[list[Path], list[Path]]:
    """Episodes for training and validation: the last `val_episodes` of each folder are held out."""
    train, val = [], []
    for folder in cfg.data:
        if Path(folder).is_dir() and not (Path(folder) / "dataset.json").exists():  # written last, when complete
            raise ValueError(f"{folder}: no dataset.json, not a complete recording (gravmad-sim collect --resume "
                             "finishes an interrupted one)")
        paths = sorted(Path(folder).glob("episode_*.npz"))
        if len(paths) <= cfg.val_episodes:
            raise ValueError(f"{folder}: {len(paths)} episodes, need more than val_episodes={cfg.val_episodes}")
        train += paths[: len(paths) - cfg.val_episodes]
        val += paths[len(paths) - cfg.val_episodes:]
    return train, val


def _step_seed(seed: int, step: int, rank: int) -> int:
    return int(np.random.SeedSequence([seed, step, rank]).generate_state(1)[0])


def _batch(data: WithNegatives, cfg: TrainConfig, step: int, rank: int) -> dict[str, Any]:
    """The batch of `step` (counted from 0) on `rank`: samples drawn with replacement, their
    GravMap offsets and negatives, all from (seed, step, rank); the same on a resumed run."""
    data.epoch = step
    data.base.set_epoch(step)
    rng = np.random.default_rng([cfg.seed, step, rank])
    return _to_torch(default_collate([data[int(i)] for i in rng.integers(0, len(data), cfg.batch_size)]))


def _trim_log(path: Path, last_step: int) -> None:
    """Drop the rows logged after the checkpoint a run resumes from (a killed run logged them)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    # A row the kill cut short is dropped with the rest (only whole rows have every field).
    kept = rows[:1] + [r for r in rows[1:] if len(r) == len(rows[0]) and int(r[0]) <= last_step]
    if kept != rows:
        buffer = io.StringIO()
        csv.writer(buffer).writerows(kept)
        atomic_write_bytes(path, buffer.getvalue().encode())


def _tidy_run_folder(out: Path, ckpt_dir: Path, resume: bool) -> list[str]:
    """Undo what a killed run left in its folder and refuse to overwrite a checkpoint without
    `resume`; notes on what was tidied."""
    notes = []
    if recover_folder(ckpt_dir):
        notes.append("put back the checkpoint that an interrupted save had moved aside")
    removed = remove_temp_files(out)
    if removed:
        notes.append(f"removed the temporary files {removed} of an interrupted write")
    if ckpt_dir.exists() and not resume:
        step = read_checkpoint_meta(ckpt_dir).get("step")
        raise ValueError(f"{out} already holds a checkpoint (step {step}): --resume continues it, "
                         "another --out starts clean")
    return notes


def _to_torch(batch: dict[str, Any]) -> dict[str, Any]:
    return {k: v.float() if torch.is_tensor(v) and v.is_floating_point() else v for k, v in batch.items()}


KEYPOSE_METRICS = ("val_pos_lt_1cm", "val_rot_lt_0.025", "val_open_acc")
PATH_METRICS = ("val_path_err_rad", "val_path_lt_0.05rad")


def validate(policy: ScenePolicy | TrajectoryDiffuser, loader: DataLoader, steps: int) -> dict[str, float]:
    """Keypose policies: shares of position errors < 1 cm and rotation errors < 0.025, and
    openness accuracy (KEYPOSE_METRICS). Rotation error: mean absolute difference of the rotation
    matrices' entries (3D Diffuser Actor reports an L1 error on the rotation with this threshold).
    The trajectory diffuser: PATH_METRICS, below."""
    if isinstance(policy, TrajectoryDiffuser):
        return validate_paths(policy, loader, steps)
    policy.eval()
    pos_ok, rot_ok, open_ok, n = 0, 0, 0, 0
    generator = torch.Generator().manual_seed(0)
    for batch in loader:
        batch = _to_torch(batch)
        out = policy.predict_action(batch, steps=steps, generator=generator)
        pos_err = (out["position"] - batch[K.ACTION_POSITION]).norm(dim=-1)
        rot_err = (out["rotation"] - rot6d_to_matrix(batch[K.ACTION_ROT6D])).abs().mean(dim=(-1, -2))
        pos_ok += int((pos_err < 0.01).sum())
        rot_ok += int((rot_err < 0.025).sum())
        open_ok += int(((out["open"] > 0.5) == (batch[K.ACTION_OPEN].view(-1) > 0.5)).sum())
        n += len(pos_err)
    policy.train()
    return {"val_pos_lt_1cm": pos_ok / n, "val_rot_lt_0.025": rot_ok / n, "val_open_acc": open_ok / n}


def validate_paths(policy: TrajectoryDiffuser, loader: DataLoader, steps: int) -> dict[str, float]:
    """A path's error: the largest joint difference (rad) between the diffused path and the
    demo's, over its configurations; the mean error and the share of paths within 0.05 rad."""
    policy.eval()
    errors = []
    generator = torch.Generator().manual_seed(0)
    for batch in loader:
        batch = _to_torch(batch)
        path = policy.predict_action(batch, steps=steps, generator=generator)["path"]
        errors.append((path - batch[PATH]).abs().amax(dim=(-1, -2)))
    policy.train()
    err = torch.cat(errors)
    return {"val_path_err_rad": float(err.mean()), "val_path_lt_0.05rad": float((err < 0.05).float().mean())}


def train(cfg: TrainConfig, resume: bool = False) -> Path:
    """Train; return the checkpoint folder (`<out>/checkpoint`)."""
    distributed = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed:
        dist.init_process_group("gloo")
    rank = dist.get_rank() if distributed else 0
    torch.manual_seed(cfg.seed + rank)  # the weights' initialization
    out = Path(cfg.out)
    ckpt_dir = out / "checkpoint"
    if rank == 0:
        notes = _tidy_run_folder(out, ckpt_dir, resume)
    if distributed:
        dist.barrier()  # the other ranks read the checkpoint that rank 0 may have put back
    policy_cfg = model_config(cfg)
    train_data, val_set, bounds, data_meta = _datasets(cfg, policy_cfg)

    start_step = 0
    if resume and ckpt_dir.exists():
        policy, meta = load_checkpoint(ckpt_dir, expect=policy_cfg)
        start_step = int(meta["step"])
    elif cfg.init_from:
        policy, _ = load_checkpoint(cfg.init_from, expect=policy_cfg)  # CheckpointError (a ValueError) names it
        if not (np.allclose(policy.ws_lower.numpy(), bounds.lower) and np.allclose(policy.ws_upper.numpy(), bounds.upper)):
            raise ValueError(f"init_from {cfg.init_from}: its workspace bounds differ from this data's")
    else:
        policy = make_policy(policy_cfg, bounds.lower, bounds.upper)
    if rank == 0:  # say which: the next run of a killed one resumes or starts clean
        what = (f"resuming {out} from its checkpoint at step {start_step} of {cfg.steps}" if start_step
                else f"starting clean in {out}" + (" (no checkpoint to resume from)" if resume else "")
                + (f" from the weights of {cfg.init_from}" if cfg.init_from else ""))
        print("; ".join([what, *notes]), flush=True)
    policy.train()
    model = torch.nn.parallel.DistributedDataParallel(policy) if distributed else policy
    optimizer = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    if start_step and (ckpt_dir / "optimizer.pt").exists():
        optimizer.load_state_dict(torch.load(ckpt_dir / "optimizer.pt", weights_only=True))
    def lr_factor(s: int) -> float:  # linear warm-up, then cosine decay; s counts from start_step
        s += start_step
        return min(1.0, (s + 1) / cfg.warmup_steps) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / cfg.steps)))

    schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_factor)

    val_loader = DataLoader(val_set, batch_size=cfg.batch_size)
    writer = log = None
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        from torch.utils.tensorboard import SummaryWriter

        # purge_step also hides the events of a run killed before its first checkpoint on a clean start.
        writer = SummaryWriter(str(out / "tensorboard"), purge_step=start_step + 1)
        log_path = out / "log.csv"
        if resume:
            _trim_log(log_path, start_step)
        new_log = not log_path.exists() or not resume
        log = open(log_path, "w" if new_log else "a", newline="")
    extra = {"train_config": dataclasses.asdict(cfg), **data_meta}
    metrics = PATH_METRICS if isinstance(policy_cfg, TrajectoryDiffuserConfig) else KEYPOSE_METRICS

    step, t0 = start_step, time.perf_counter()
    saved_at = t0
    bar = tqdm(total=cfg.steps, initial=start_step, desc="train", unit="it", disable=rank != 0, dynamic_ncols=True)
    csv_writer = None
    while step < cfg.steps:
        batch = _batch(train_data, cfg, step, rank)
        torch.manual_seed(_step_seed(cfg.seed, step, rank))  # diffusion steps and noise
        loss, terms = model(batch)  # forward = compute_loss; DDP all-reduces its gradients
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        optimizer.step()
        schedule.step()
        step += 1
        bar.update()
        bar.set_postfix(loss=f"{float(loss.detach()):.3f}")
        if rank == 0:
            row = {"step": step, "loss": float(loss.detach()), "lr": schedule.get_last_lr()[0],
                   "seconds": round(time.perf_counter() - t0, 2), **terms}
            if step % cfg.val_every == 0 or step == cfg.steps:
                row.update(validate(policy, val_loader, cfg.sampling_steps))
            for k, v in row.items():
                if k != "step":
                    writer.add_scalar(k, v, step)
            if csv_writer is None:
                csv_writer = csv.DictWriter(log, fieldnames=list(row) + list(metrics), extrasaction="ignore")
                if log.tell() == 0:
                    csv_writer.writeheader()
            csv_writer.writerow(row)
            log.flush()
            due = time.perf_counter() - saved_at >= 60 * cfg.checkpoint_minutes
            if step % cfg.checkpoint_every == 0 or step == cfg.steps or due:
                save_checkpoint(ckpt_dir, policy, extra={**extra, "step": step}, optimizer=optimizer)
                saved_at = time.perf_counter()
    bar.close()
    if rank == 0:
        writer.close()
        log.close()
    if distributed:
        dist.destroy_process_group()
    return ckpt_dir

