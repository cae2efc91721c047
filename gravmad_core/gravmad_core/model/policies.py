"""The model a configuration names: GravMAD's diffusion head (GravMAD, its ablations, 3D Diffuser
Actor), Act3D's ghost points (config.action_head), or ChainedDiffuser's trajectory diffuser."""

from __future__ import annotations

from typing import Any

from torch import nn

from .configuration_gravmad import GravMADConfig
from .modeling_act3d import Act3DPolicy
from .modeling_chained_diffuser import TrajectoryDiffuser, TrajectoryDiffuserConfig
from .modeling_gravmad import GravMADPolicy

ModelConfig = GravMADConfig | TrajectoryDiffuserConfig


def make_policy(config: ModelConfig, workspace_lower: tuple[float, float, float],
                workspace_upper: tuple[float, float, float]) -> nn.Module:
    if isinstance(config, TrajectoryDiffuserConfig):
        return TrajectoryDiffuser(config, workspace_lower, workspace_upper)
    cls = Act3DPolicy if config.action_head == "ghost_points" else GravMADPolicy
    return cls(config, workspace_lower, workspace_upper)


def config_from_dict(data: dict[str, Any]) -> ModelConfig:
    """The configuration a checkpoint's config.json holds (its name tells the model)."""
    if data.get("name") == TrajectoryDiffuserConfig.name:
        return TrajectoryDiffuserConfig.from_dict(data)
    return GravMADConfig.from_dict(data)
