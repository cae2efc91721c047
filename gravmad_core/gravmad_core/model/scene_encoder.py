"""What every keypose policy here shares (GravMAD and its baselines, Act3D): the workspace
normalization, the scene encoder (per-point features of the front camera's cloud, each point
reading the instruction) and the proprioception features."""

from __future__ import annotations

import torch
from torch import nn

from ..data import dataset as K
from ..geometry.rotations import quat_xyzw_to_rot6d
from .configuration_gravmad import GravMADConfig
from .language import EMBEDDING_DIM, LanguageEncoder
from .layers import Block, Rotary3D

PROPRIO_DIM = 10  # position (3, normalized) + 6D rotation + openness


def mlp(in_dim: int, out_dim: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, out_dim))


class ScenePolicy(nn.Module):
    """The shared part of a policy; subclasses add the action head (compute_loss, predict_action)."""

    def __init__(self, config: GravMADConfig, workspace_lower: tuple[float, float, float],
                 workspace_upper: tuple[float, float, float]) -> None:
        super().__init__()
        self.config = c = config
        d = c.token_dim
        self.register_buffer("ws_lower", torch.tensor(workspace_lower, dtype=torch.float32))
        self.register_buffer("ws_upper", torch.tensor(workspace_upper, dtype=torch.float32))
        self.language = LanguageEncoder(c.language_tokens)
        self.rotary = Rotary3D(d // c.num_heads)
        self.point_mlp = mlp(6, d, d)
        self.language_proj = nn.Linear(EMBEDDING_DIM, d)
        self.scene_language = Block(d, c.num_heads)
        self.proprio_mlp = mlp(PROPRIO_DIM * c.proprio_history, d, d)

    def normalize_position(self, xyz: torch.Tensor) -> torch.Tensor:
        """Base-frame metres -> [-1, 1] over the workspace."""
        return 2 * (xyz - self.ws_lower) / (self.ws_upper - self.ws_lower) - 1

    def denormalize_position(self, xyz: torch.Tensor) -> torch.Tensor:
        return (xyz + 1) / 2 * (self.ws_upper - self.ws_lower) + self.ws_lower

    def proprio_features(self, proprio: torch.Tensor) -> torch.Tensor:
        """(B, H, 8) position (m), quaternion xyzw, open -> (B, H, 10) normalized position, 6D, open."""
        rot6d = torch.as_tensor(quat_xyzw_to_rot6d(proprio[..., 3:7].detach().cpu().numpy()), device=proprio.device)
        return torch.cat([self.normalize_position(proprio[..., :3]), rot6d, proprio[..., 7:8]], dim=-1)

    def encode_scene(self, obs: dict) -> tuple[torch.Tensor, ...]:
        """An observation -> normalized points (B, P, 3), their features (B, P, D) after reading the
        instruction, the language tokens (B, L, D) and mask (B, L), and the proprioception's
        conditioning vector (B, D)."""
        c = self.config
        if obs[K.PROPRIO].shape[1:] != (c.proprio_history, 8):
            raise ValueError(f"proprio must be (B, {c.proprio_history}, 8), got {tuple(obs[K.PROPRIO].shape)}")
        if not (torch.isfinite(obs[K.POINTS]).all() and obs[K.POINTS].shape[1] > 0):
            raise ValueError("the observation's point cloud is empty or not finite")
        xyz = self.normalize_position(obs[K.POINTS])
        scene = self.point_mlp(torch.cat([xyz, obs[K.COLORS]], dim=-1))
        tokens, mask = self.language.encode(list(obs[K.INSTRUCTION]))
        language = self.language_proj(tokens.to(scene.device))
        mask = mask.to(scene.device)
        cond = self.proprio_mlp(self.proprio_features(obs[K.PROPRIO]).flatten(1))
        return xyz, self.scene_language(scene, language, cond, context_mask=mask), language, mask, cond
