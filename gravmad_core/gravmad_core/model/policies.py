"""The policy class a configuration names: GravMAD's diffusion head (GravMAD, its ablations, 3D
Diffuser Actor) or Act3D's ghost points (config.action_head)."""

from __future__ import annotations

from .configuration_gravmad import GravMADConfig
from .modeling_act3d import Act3DPolicy
from .modeling_gravmad import GravMADPolicy
from .scene_encoder import ScenePolicy


def make_policy(config: GravMADConfig, workspace_lower: tuple[float, float, float],
                workspace_upper: tuple[float, float, float]) -> ScenePolicy:
    cls = Act3DPolicy if config.action_head == "ghost_points" else GravMADPolicy
    return cls(config, workspace_lower, workspace_upper)
