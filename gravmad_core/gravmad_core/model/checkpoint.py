"""Checkpoints: a folder with model.safetensors, config.json (the policy's configuration,
its workspace bounds, the format version) and training state, written atomically."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from .configuration_gravmad import GravMADConfig
from .modeling_gravmad import GravMADPolicy

CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded as asked (missing, corrupt, another configuration)."""


def save_checkpoint(folder: str | os.PathLike, policy: GravMADPolicy, extra: dict[str, Any] | None = None,
                    optimizer: torch.optim.Optimizer | None = None) -> Path:
    """Write the policy (and optionally the optimizer) to `folder`, replacing it atomically."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        state = {k: v.detach().contiguous() for k, v in policy.state_dict().items()}
        save_file(state, str(tmp / "model.safetensors"))
        meta = {"version": CHECKPOINT_VERSION, "policy": policy.config.to_dict(),
                "workspace_lower": policy.ws_lower.tolist(), "workspace_upper": policy.ws_upper.tolist(),
                **(extra or {})}
        (tmp / "config.json").write_text(json.dumps(meta, indent=1))
        if optimizer is not None:
            torch.save(optimizer.state_dict(), tmp / "optimizer.pt")
        old = folder.with_name(f".{folder.name}.old")
        if folder.exists():
            os.replace(folder, old)
        os.replace(tmp, folder)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def read_checkpoint_meta(folder: str | os.PathLike) -> dict[str, Any]:
    path = Path(folder) / "config.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{folder}: no checkpoint here (config.json missing)") from None
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: corrupt ({e})") from None
    if meta.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: checkpoint version {meta.get('version')}, expected {CHECKPOINT_VERSION}")
    return meta


def load_checkpoint(folder: str | os.PathLike, expect: GravMADConfig | None = None) -> tuple[GravMADPolicy, dict]:
    """Rebuild the policy from a checkpoint folder; `expect` refuses another configuration."""
    meta = read_checkpoint_meta(folder)
    config = GravMADConfig.from_dict(meta["policy"])
    if expect is not None and expect.to_dict() != config.to_dict():
        diff = sorted(k for k, v in expect.to_dict().items() if config.to_dict().get(k) != v)
        raise CheckpointError(f"{folder}: a checkpoint of another configuration (differs in {diff})")
    policy = GravMADPolicy(config, tuple(meta["workspace_lower"]), tuple(meta["workspace_upper"]))
    try:
        state = load_file(str(Path(folder) / "model.safetensors"))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"{folder}: model.safetensors unreadable ({e})") from None
    try:
        missing, unexpected = policy.load_state_dict(state, strict=False)
    except RuntimeError as e:  # shapes differ
        raise CheckpointError(f"{folder}: weights do not match the configuration ({str(e)[:200]})") from None
    if missing or unexpected:
        raise CheckpointError(f"{folder}: weights do not match the configuration "
                              f"(missing {missing[:3]}..., unexpected {unexpected[:3]}...)")
    return policy.eval(), meta
