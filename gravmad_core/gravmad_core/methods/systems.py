"""A system to evaluate: a trained checkpoint's folder, or the name of a method that needs none."""

from __future__ import annotations

import os
from pathlib import Path

from ..episode import Policy
from ..model.checkpoint import read_checkpoint_meta
from ..model.inference import KeyposePredictor
from ..model.modeling_chained_diffuser import TrajectoryDiffuserConfig
from .chained_diffuser import ChainedDiffuserPolicy
from .voxposer import VoxPoserPolicy

METHODS = {"voxposer": VoxPoserPolicy}  # method name -> its policy class (built with its defaults)


def is_method(system: str | os.PathLike) -> bool:
    """Whether `system` names a method (and not a checkpoint folder of that name)."""
    return str(system) in METHODS and not (Path(system) / "config.json").exists()


def load_system(system: str | os.PathLike, sampling_steps: int | None = None) -> Policy:
    """The policy port of a checkpoint folder or a method's name (CheckpointError, a ValueError,
    for a folder that holds no checkpoint): a trajectory diffuser's checkpoint is ChainedDiffuser
    (Oracle), any other a keypose policy's."""
    if is_method(system):
        return METHODS[str(system)]()
    if read_checkpoint_meta(system)["policy"].get("name") == TrajectoryDiffuserConfig.name:
        return ChainedDiffuserPolicy.from_checkpoint(system, sampling_steps)
    return KeyposePredictor.from_checkpoint(system, sampling_steps)


def describe_system(system: str | os.PathLike) -> dict:
    """What an evaluation must still run when it resumes: a checkpoint's weights and policy
    configuration, or a method's settings."""
    if is_method(system):
        return {"method": METHODS[str(system)]().describe()}
    meta = read_checkpoint_meta(system)
    return {"checkpoint": str(system), "weights_sha256": meta.get("weights_sha256"), "policy": meta.get("policy")}


def system_name(system: str | os.PathLike) -> str:
    """A system's label in the tables: its policy configuration's name or the method's."""
    return str(system) if is_method(system) else read_checkpoint_meta(system)["policy"]["name"]
