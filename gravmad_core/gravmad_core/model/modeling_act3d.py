"""Act3D (Gervet et al., CoRL 2023), the paper's baseline, over the scene encoder GravMAD uses.

No diffusion and no sub-goal: the next keypose's position is found by scoring "ghost" points
against the scene's feature cloud, coarse to fine. Level 0 scatters ghost points over the whole
workspace; each later level scatters them in a ball around the best point of the level before
(around the demonstrated position in training, as Act3D trains its finer levels). Each ghost
point is a query that reads the scene with 3D relative (rotary) attention, then the instruction,
and is scored; a cross-entropy picks, at each level, the ghost point nearest the demonstrated
one. Rotation (6D), openness and a small offset from the winner (which Act3D has not: it brings
the position below the finest level's spacing) are read at the winner.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..data import dataset as K
from ..geometry.rotations import rot6d_to_matrix
from .configuration_gravmad import GravMADConfig
from .layers import Block
from .scene_encoder import ScenePolicy, mlp


class Act3DPolicy(ScenePolicy):
    """The ghost-point policy (config.action_head 'ghost_points'); the verbs of GravMADPolicy."""

    def __init__(self, config: GravMADConfig, workspace_lower: tuple[float, float, float],
                 workspace_upper: tuple[float, float, float]) -> None:
        super().__init__(config, workspace_lower, workspace_upper)
        c, d = config, config.token_dim
        self.level_embedding = nn.Parameter(0.02 * torch.randn(len(c.ghost_points), d))
        self.ghost_scene = nn.ModuleList(Block(d, c.num_heads) for _ in range(c.num_layers))
        self.ghost_language = Block(d, c.num_heads)
        self.score_head = mlp(d, 1, d)
        self.offset_head = mlp(d, 3, d)
        self.rotation_head = mlp(d, 6, d)
        self.open_head = mlp(d, 1, d)

    def encode_context(self, obs: dict) -> dict:
        """The scene's keys and values for each ghost layer, the language and the conditioning:
        once per observation for all levels."""
        xyz, scene, language, mask, cond = self.encode_scene(obs)
        scene_rot = self.rotary(xyz)
        return {"scene_kv": [block.attn.context_kv(scene, scene_rot) for block in self.ghost_scene],
                "language": language, "language_mask": mask, "cond": cond}

    def level_radius(self, level: int) -> torch.Tensor:
        """(3,) the ball of a level after the first, in normalized workspace units per axis."""
        return 2 * self.config.ghost_radii[level - 1] / (self.ws_upper - self.ws_lower)

    def sample_ghosts(self, centre: torch.Tensor | None, level: int, batch: int,
                      generator: torch.Generator | None) -> torch.Tensor:
        """(B, G, 3) normalized ghost points: uniform over the workspace (level 0) or in the
        level's ball around centre (B, 3)."""
        n, device = self.config.ghost_points[level], self.ws_lower.device
        if level == 0:
            return 2 * torch.rand(batch, n, 3, generator=generator, device=device) - 1
        direction = F.normalize(torch.randn(batch, n, 3, generator=generator, device=device), dim=-1)
        radius = torch.rand(batch, n, 1, generator=generator, device=device) ** (1 / 3)  # uniform in the ball
        return centre[:, None] + direction * radius * self.level_radius(level)

    def score(self, ctx: dict, ghosts: torch.Tensor, level: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Ghost points (B, G, 3) -> their features (B, G, D) and scores (B, G)."""
        g = self.level_embedding[level].expand(*ghosts.shape[:2], -1)
        rot = self.rotary(ghosts)
        for block, kv in zip(self.ghost_scene, ctx["scene_kv"]):
            g = block(g, None, ctx["cond"], x_rot=rot, kv=kv)
        g = self.ghost_language(g, ctx["language"], ctx["cond"], context_mask=ctx["language_mask"])
        return g, self.score_head(g)[..., 0]

    def _metres(self, normalized: torch.Tensor) -> torch.Tensor:
        return normalized * (self.ws_upper - self.ws_lower) / 2

    def compute_loss(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """Cross-entropy of each level's scores (the ghost point nearest the demonstrated
        position is the label) + the paper's weights on position (the winner's offset), rotation
        and openness."""
        w = self.config.loss_weights
        ctx = self.encode_context(batch)
        target = self.normalize_position(batch[K.ACTION_POSITION])
        b = target.shape[0]
        rows = torch.arange(b, device=target.device)
        ghost_loss = target.new_zeros(())
        for level in range(len(self.config.ghost_points)):
            ghosts = self.sample_ghosts(target, level, b, None)
            features, scores = self.score(ctx, ghosts, level)
            nearest = self._metres(ghosts - target[:, None]).norm(dim=-1).argmin(dim=1)
            ghost_loss = ghost_loss + F.cross_entropy(scores, nearest)
        best = features[rows, nearest]
        offset = (target - ghosts[rows, nearest]) / self.level_radius(len(self.config.ghost_points) - 1)
        terms = {
            "ghosts": ghost_loss / len(self.config.ghost_points),
            "position": F.l1_loss(self.offset_head(best), offset),
            "rotation": F.l1_loss(self.rotation_head(best), batch[K.ACTION_ROT6D]),
            "open": F.binary_cross_entropy_with_logits(self.open_head(best)[:, 0],
                                                       batch[K.ACTION_OPEN].view(-1).float()),
        }
        loss = terms["ghosts"] + sum(w[k] * terms[k] for k in ("position", "rotation", "open"))
        return loss, {k: float(v.detach()) for k, v in terms.items()}

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """compute_loss, so that DistributedDataParallel can wrap the policy."""
        return self.compute_loss(batch)

    @torch.no_grad()
    def predict_action(self, obs: dict, steps: int | None = None, generator: torch.Generator | None = None) -> dict:
        """The next keypose: position (B, 3) base frame metres, rotation (B, 3, 3), open prob (B,).
        steps: unused (no diffusion); the generator draws the ghost points."""
        ctx = self.encode_context(obs)
        b = ctx["cond"].shape[0]
        rows = torch.arange(b, device=ctx["cond"].device)
        centre = None
        for level in range(len(self.config.ghost_points)):
            ghosts = self.sample_ghosts(centre, level, b, generator)
            features, scores = self.score(ctx, ghosts, level)
            winner = scores.argmax(dim=1)
            centre, best = ghosts[rows, winner], features[rows, winner]
        position = centre + self.offset_head(best) * self.level_radius(len(self.config.ghost_points) - 1)
        return {"position": self.denormalize_position(position),
                "rotation": rot6d_to_matrix(self.rotation_head(best)),
                "open": torch.sigmoid(self.open_head(best)[:, 0])}
