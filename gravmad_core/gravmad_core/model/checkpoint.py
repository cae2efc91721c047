"""Checkpoints: a folder with model.safetensors, config.json (the policy's configuration,
its workspace bounds, the format version) and training state, written atomically."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from ..fileio import replace_folder
from .policies import ModelConfig, config_from_dict, make_policy

CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded as asked (missing, corrupt, another configuration)."""


def save_checkpoint(folder: str | os.PathLike, policy: torch.nn.Module, extra: dict[str, Any] | None = None,
                    optimizer: torch.optim.Optimizer | None = None) -> Path:
    """Write the policy (and optionally the optimizer) to `folder`, replacing it atomically: the
    weights, config.json and optimizer.pt of one save are never mixed with another's."""
    def fill(tmp: Path) -> None:
        state = {k: v.detach().contiguous() for k, v in policy.state_dict().items()}
        save_file(state, str(tmp / "model.safetensors"))
        meta = {"version": CHECKPOINT_VERSION, "policy": policy.config.to_dict(),
                "workspace_lower": policy.ws_lower.tolist(), "workspace_upper": policy.ws_upper.tolist(),
                "weights_sha256": _sha256(tmp / "model.safetensors"), **(extra or {})}
        (tmp / "config.json").write_text(json.dumps(meta, indent=1))
        if optimizer is not None:
            torch.save(optimizer.state_dict(), tmp / "optimizer.pt")

    replace_folder(folder, fill)
    return Path(folder)


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def read_checkpoint_meta(folder: str | os.PathLike) -> dict[str, Any]:
    path = Path(folder) / "config.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{folder}: no checkpoint here (config.json missing)") from None
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: corrupt ({e})") from None
    if not isinstance(meta, dict) or meta.get("version") != CHECKPOINT_VERSION:
        version = meta.get("version") if isinstance(meta, dict) else None
        raise CheckpointError(f"{path}: checkpoint version {version}, expected {CHECKPOINT_VERSION}")
    missing = sorted({"policy", "workspace_lower", "workspace_upper"} - set(meta))
    if missing:
        raise CheckpointError(f"{path}: corrupt (no {', '.join(missing)})")
    return meta


# Policy settings that do not shape the weights: the expected configuration's value is taken.
SAMPLER_SETTINGS = ("fast_sampling_steps",)


def load_checkpoint(folder: str | os.PathLike, expect: ModelConfig | None = None) -> tuple[torch.nn.Module, dict]:
    """Rebuild the policy from a checkpoint folder; `expect` refuses another configuration."""
    meta = read_checkpoint_meta(folder)
    try:
        config = config_from_dict(meta["policy"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{folder}: config.json does not describe a policy ({e})") from None
    if expect is not None:
        diff = sorted(k for k, v in expect.to_dict().items()
                      if k not in SAMPLER_SETTINGS and config.to_dict().get(k) != v)
        if diff:
            raise CheckpointError(f"{folder}: a checkpoint of another configuration (differs in {diff})")
        config = expect
    try:
        policy = make_policy(config, tuple(meta["workspace_lower"]), tuple(meta["workspace_upper"]))
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{folder}: config.json does not describe a policy ({e})") from None
    weights = Path(folder) / "model.safetensors"
    # Checkpoints written before the checksum existed have none to check.
    if "weights_sha256" in meta and weights.is_file() and _sha256(weights) != meta["weights_sha256"]:
        raise CheckpointError(f"{folder}: model.safetensors does not match its checksum in config.json (corrupt)")
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"{folder}: model.safetensors unreadable ({e})") from None
    try:
        missing, unexpected = policy.load_state_dict(state, strict=False)
    except RuntimeError as e:  # shapes differ
        raise CheckpointError(f"{folder}: weights do not match the configuration ({str(e)[:200]})") from None
    if missing or unexpected:
        raise CheckpointError(f"{folder}: weights do not match the configuration "
                              f"(missing {missing[:3]}..., unexpected {unexpected[:3]}...)")
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"{folder}: weights that are not finite ({bad[:3]})")
    return policy.eval(), meta
