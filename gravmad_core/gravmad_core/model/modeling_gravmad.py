"""The GravMAD policy: a 3D scene encoder, a GravMap encoder, and a GravMap-guided
denoising network over the next keypose (position + 6D rotation), trained as a diffusion
model, with openness, auxiliary sub-goal and contrastive objectives (paper Section 3.3).

Verbs (diffusion_policy / lerobot style): `compute_loss(batch)` for training and
`predict_action(obs)` for inference. The batch / observation keys are the dataset's schema
(`gravmad_core.data.dataset`), GRAVMAP_NEGATIVES included for the contrastive loss. Positions
are normalized to [-1, 1] with the workspace bounds held by the policy (saved with the
weights); the diffused keypose position is that, or its offset over config.offset_scale from
the GravMap's lowest-cost point (position_frame 'gravmap') or from the position the GravMap
was built around (position_frame 'target').
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from ..data import dataset as K
from ..geometry.rotations import rot6d_to_matrix
from .configuration_gravmad import GravMADConfig
from .layers import Attention, Block, DP3Encoder, PointNetEncoder, farthest_point_indices, sinusoidal_embedding
from .scene_encoder import ScenePolicy, mlp

GRAVMAP_DIM = 5  # x, y, z (normalized), cost, gripper


def gravmap_anchor(gravmap: torch.Tensor) -> torch.Tensor:
    """(B, N, 5) GravMaps -> (B, 3) base-frame position of each one's lowest-cost point: the
    sub-goal voxel it was built around (the cost there is 0, and grows with the distance)."""
    rows = torch.arange(gravmap.shape[0], device=gravmap.device)
    return gravmap[rows, gravmap[..., 3].argmin(dim=1), :3]


class GravMADPolicy(ScenePolicy):
    """One class for GravMAD, its ablations and the 3D Diffuser Actor baseline (by config)."""

    def __init__(self, config: GravMADConfig, workspace_lower: tuple[float, float, float],
                 workspace_upper: tuple[float, float, float]) -> None:
        super().__init__(config, workspace_lower, workspace_upper)
        c, d = config, config.token_dim
        # Guidance for the heads.
        if c.guidance == "gravmap":
            encoder = DP3Encoder if c.gravmap_encoder == "dp3" else PointNetEncoder
            self.guidance_encoder = encoder(GRAVMAP_DIM, d)
        elif c.guidance == "raw_subgoal":
            self.guidance_encoder = mlp(4, d, d)
        # Denoising trunk.
        self.time_mlp = mlp(d, d, d)
        self.action_in = mlp(9, d, d)
        self.cross = nn.ModuleList(Block(d, c.num_heads) for _ in range(c.num_layers))
        self.self_attn = nn.ModuleList(Block(d, c.num_heads) for _ in range(c.num_layers))
        # Heads: position and openness read the guidance; rotation reads the scene.
        self.position_attn = Attention(d, c.num_heads)
        self.rotation_attn = Attention(d, c.num_heads)
        self.position_head = mlp(d, 3, d)
        self.rotation_head = mlp(d, 6, d)
        self.open_head = mlp(d, 1, d)
        if c.aux_losses:
            self.aux_position_head = mlp(d, 3, d)
            self.aux_open_head = mlp(d, 1, d)
        if c.contrastive:
            self.contrastive_proj = nn.Linear(d, d)
        # Positions are normalized to [-1, 1] and 6D rotations are unit columns: clip x0 there.
        self.position_scheduler = DDPMScheduler(num_train_timesteps=c.diffusion_steps, beta_schedule=c.position_schedule,
                                                prediction_type=c.prediction_type, clip_sample=True)
        self.rotation_scheduler = DDPMScheduler(num_train_timesteps=c.diffusion_steps, beta_schedule=c.rotation_schedule,
                                                prediction_type=c.prediction_type, clip_sample=True)
        # The fast sampler on the same noise schedules, made once: building one costs ~15 ms a keypose.
        self.fast_schedulers = tuple(DDIMScheduler.from_config(s.config)
                                     for s in (self.position_scheduler, self.rotation_scheduler))

    # -- the diffused position's frame ----------------------------------------------------
    def encode_action_position(self, xyz: torch.Tensor, anchor: torch.Tensor | None) -> torch.Tensor:
        """Base-frame metres -> the diffused position (workspace-normalized, or the offset from
        the anchor over offset_scale)."""
        if anchor is None:
            return self.normalize_position(xyz)
        return (xyz - anchor) / self.config.offset_scale

    def decode_action_position(self, pos: torch.Tensor, anchor: torch.Tensor | None) -> torch.Tensor:
        if anchor is None:
            return self.denormalize_position(pos)
        return anchor + pos * self.config.offset_scale

    def position_anchor(self, obs: dict) -> torch.Tensor | None:
        """(B, 3) base-frame point the diffused position is an offset from; None in the workspace frame."""
        if self.config.position_frame == "gravmap":
            return gravmap_anchor(obs[K.GRAVMAP])
        if self.config.position_frame == "target":
            return obs[K.GRAVMAP_TARGET]
        return None

    # -- encoders --------------------------------------------------------------------------
    def encode_context(self, obs: dict) -> dict[str, torch.Tensor]:
        """Scene tokens, language tokens, guidance token and conditioning, from an observation."""
        c = self.config
        xyz, scene, language, mask, cond0 = self.encode_scene(obs)
        fps = farthest_point_indices(xyz, min(c.fps_tokens, xyz.shape[1]))  # (B, S)
        rows = torch.arange(xyz.shape[0], device=xyz.device)[:, None]
        fps_xyz = xyz[rows, fps]
        # Rotary angles of the context are computed once per observation, not per denoising step.
        scene_rot = self.rotary(xyz)
        # The scene's keys and values in each cross-attention layer, once for all denoising steps.
        scene_kv = [cross.attn.context_kv(scene, scene_rot) for cross in self.cross]
        out = {"scene_kv": scene_kv, "fps": scene[rows, fps], "fps_rot": self.rotary(fps_xyz),
               "language": language, "language_mask": mask, "proprio": cond0}
        out["anchor"] = self.position_anchor(obs)
        if c.guidance == "gravmap":
            out["guidance"] = self.encode_gravmap(obs[K.GRAVMAP])[:, None]  # (B, 1, D)
        elif c.guidance == "raw_subgoal":
            raw = torch.cat([self.normalize_position(obs[K.SUBGOAL_POSITION]), obs[K.SUBGOAL_OPEN].view(-1, 1)], dim=-1)
            out["guidance"] = self.guidance_encoder(raw)[:, None]
        # The heads' contexts do not change over the denoising steps either.
        guide = language if c.guidance == "none" else out["guidance"]
        out["position_kv"] = self.position_attn.context_kv(guide)
        rot_context = torch.cat([out["fps"], out["guidance"]], dim=1) if c.guided_rotation else out["fps"]
        out["rotation_kv"] = self.rotation_attn.context_kv(rot_context)
        return out

    def encode_gravmap(self, gravmap: torch.Tensor) -> torch.Tensor:
        """(B, N, 5) base-frame (x, y, z, cost, gripper) -> (B, D)."""
        return self.guidance_encoder(torch.cat([self.normalize_position(gravmap[..., :3]), gravmap[..., 3:]], dim=-1))

    # -- denoising network ------------------------------------------------------------------
    def denoise(self, ctx: dict[str, torch.Tensor], noisy_pos: torch.Tensor, noisy_rot: torch.Tensor,
                t: torch.Tensor) -> dict[str, torch.Tensor]:
        """noisy_pos (B, 3) in the position frame, noisy_rot (B, 6), t (B,) -> the diffusion heads'
        predictions (noise or sample, by config.prediction_type), the features the other heads
        read (`heads`) and the action state (the contrastive loss's query)."""
        c = self.config
        cond = self.time_mlp(sinusoidal_embedding(t, c.token_dim)) + ctx["proprio"]
        q = self.action_in(torch.cat([noisy_pos, noisy_rot], dim=-1))[:, None]  # (B, 1, D)
        # The query sits where its position lies in the workspace, for the relative attention.
        query_xyz = noisy_pos if ctx["anchor"] is None else \
            self.normalize_position(self.decode_action_position(noisy_pos, ctx["anchor"]))
        q_rot = self.rotary(query_xyz[:, None].clamp(-1.5, 1.5))
        fps_rot = ctx["fps_rot"]
        for cross, self_block, scene_kv in zip(self.cross, self.self_attn, ctx["scene_kv"]):
            q = cross(q, None, cond, x_rot=q_rot, kv=scene_kv)
            joint = torch.cat([q, ctx["fps"]], dim=1)
            joint_rot = tuple(torch.cat([a, b], dim=1) for a, b in zip(q_rot, fps_rot))
            q = self_block.self_attend_first(joint, cond, 1, joint_rot)
        mask = ctx["language_mask"] if c.guidance == "none" else None
        pos_feat = (q + self.position_attn(q, None, context_mask=mask, kv=ctx["position_kv"]))[:, 0]
        rot_feat = (q + self.rotation_attn(q, None, kv=ctx["rotation_kv"]))[:, 0]
        return {"position_pred": self.position_head(pos_feat), "rotation_pred": self.rotation_head(rot_feat),
                "features": pos_feat, "state": q[:, 0]}

    def heads(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        """Openness logit (and the auxiliary sub-goal heads' outputs) from denoise's features:
        apart, because inference reads openness only after the last denoising step."""
        out = {"open_logit": self.open_head(features)[:, 0]}
        if self.config.aux_losses:
            out["aux_position"] = self.aux_position_head(features)
            out["aux_open_logit"] = self.aux_open_head(features)[:, 0]
        return out

    # -- training ---------------------------------------------------------------------------
    def compute_loss(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """The paper's loss: L_open + 30 L_pos + 10 L_rot + 30 L_aux_pos + L_aux_open + 10 L_con."""
        c, w = self.config, self.config.loss_weights
        ctx = self.encode_context(batch)
        pos = self.encode_action_position(batch[K.ACTION_POSITION], ctx["anchor"])  # (B, 3)
        rot = batch[K.ACTION_ROT6D]  # (B, 6)
        b = pos.shape[0]
        t = torch.randint(0, c.diffusion_steps, (b,), device=pos.device)
        pos_noise, rot_noise = torch.randn_like(pos), torch.randn_like(rot)
        noisy_pos = self.position_scheduler.add_noise(pos, pos_noise, t)
        noisy_rot = self.rotation_scheduler.add_noise(rot, rot_noise, t)
        out = self.denoise(ctx, noisy_pos, noisy_rot, t)
        out.update(self.heads(out["features"]))
        sample = c.prediction_type == "sample"
        terms = {
            "position": F.l1_loss(out["position_pred"], pos if sample else pos_noise),
            "rotation": F.l1_loss(out["rotation_pred"], rot if sample else rot_noise),
            "open": F.binary_cross_entropy_with_logits(out["open_logit"], batch[K.ACTION_OPEN].view(-1).float()),
        }
        if c.aux_losses:
            terms["aux_position"] = F.l1_loss(out["aux_position"], self.normalize_position(batch[K.SUBGOAL_POSITION]))
            terms["aux_open"] = F.binary_cross_entropy_with_logits(out["aux_open_logit"],
                                                                   batch[K.SUBGOAL_OPEN].view(-1).float())
        if c.contrastive:
            terms["contrastive"] = self._contrastive(out["state"], ctx["guidance"][:, 0], batch[K.GRAVMAP_NEGATIVES])
        loss = sum(w[k] * v for k, v in terms.items())
        return loss, {k: float(v.detach()) for k, v in terms.items()}

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """compute_loss, so that DistributedDataParallel can wrap the policy."""
        return self.compute_loss(batch)

    def _contrastive(self, state: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor) -> torch.Tensor:
        """InfoNCE: the state must pick its own GravMap among N-1 random ones.

        state (B, D), positive (B, D), negatives (B, N-1, 1024, 5) GravMaps.
        """
        b, n = negatives.shape[:2]
        neg = self.encode_gravmap(negatives.flatten(0, 1)).view(b, n, -1)
        candidates = F.normalize(torch.cat([positive[:, None], neg], dim=1), dim=-1)  # (B, N, D)
        query = F.normalize(self.contrastive_proj(state), dim=-1)[:, None]  # (B, 1, D)
        logits = (query * candidates).sum(-1) / self.config.contrastive_temperature
        return F.cross_entropy(logits, torch.zeros(b, dtype=torch.long, device=logits.device))

    # -- inference --------------------------------------------------------------------------
    @torch.no_grad()
    def predict_action(self, obs: dict, steps: int | None = None, generator: torch.Generator | None = None) -> dict:
        """The next keypose: position (B, 3) base frame metres, rotation (B, 3, 3), open prob (B,).

        steps: None = the full DDPM chain (diffusion_steps); k < diffusion_steps = DDIM with k steps.
        """
        c = self.config
        ctx = self.encode_context(obs)
        b, device = ctx["fps"].shape[0], ctx["fps"].device
        if steps is None or steps >= c.diffusion_steps:
            schedulers = (self.position_scheduler, self.rotation_scheduler)
            steps = c.diffusion_steps
        else:
            schedulers = self.fast_schedulers
        for s in schedulers:
            s.set_timesteps(steps)
        pos = torch.randn(b, 3, generator=generator, device=device)
        rot = torch.randn(b, 6, generator=generator, device=device)
        for t in schedulers[0].timesteps:
            tt = torch.full((b,), int(t), device=device, dtype=torch.long)
            out = self.denoise(ctx, pos, rot, tt)
            pos = schedulers[0].step(out["position_pred"], t, pos, generator=generator).prev_sample
            rot = schedulers[1].step(out["rotation_pred"], t, rot, generator=generator).prev_sample
        return {
            "position": self.decode_action_position(pos, ctx["anchor"]),
            "rotation": rot6d_to_matrix(rot),
            "open": torch.sigmoid(self.heads(out["features"])["open_logit"]),
        }

