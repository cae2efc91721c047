"""ChainedDiffuser's local trajectory diffuser (Xian et al., CoRL 2023): a short joint-space path
between two keyposes, denoised from noise conditioned on the start and goal configurations and
the scene.

The path has `horizon` configurations, the first the start and the last the goal. What is
diffused is its deviation from the straight joint-space line between them, over
`residual_scale_rad` (of the 1651 paths of the 20-demo base set, the median deviates 6 mrad
from its line at most, 99% less than 0.27 rad, the largest 0.91 rad); the two ends of the
deviation are zero by construction, so the path always starts where the arm is and ends at the
goal. The scene is the front camera's cloud, encoded by DP3's point encoder (the one GravMAD's
GravMap uses). Trained with the sample prediction the keypose policies use (configuration_gravmad).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from ..data import segments as S
from ..motion.panda import ARM_DOF, JOINT_LOWER, JOINT_UPPER
from .configuration_gravmad import SavedConfig
from .layers import DP3Encoder, sinusoidal_embedding


@dataclass
class TrajectoryDiffuserConfig(SavedConfig):
    """The trajectory diffuser's hyper-parameters; saved with its weights (checkpoint.py)."""

    name: str = "chained_diffuser"
    horizon: int = 16  # configurations of a path, its two ends included
    hidden: int = 512
    scene_dim: int = 128
    time_dim: int = 64
    residual_scale_rad: float = 0.25
    diffusion_steps: int = 100
    schedule: str = "squaredcos_cap_v2"
    fast_sampling_steps: int = 10  # DDIM steps at inference

    def __post_init__(self) -> None:
        if self.horizon < 3:
            raise ValueError(f"horizon must be at least 3 (start, a free configuration, goal), got {self.horizon}")
        for key in ("hidden", "scene_dim", "time_dim", "diffusion_steps", "fast_sampling_steps"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be positive")
        if not self.residual_scale_rad > 0:
            raise ValueError(f"residual_scale_rad must be positive, got {self.residual_scale_rad}")


class TrajectoryDiffuser(nn.Module):
    """compute_loss(batch) / predict_action(obs) over the segment schema of data/segments.py."""

    def __init__(self, config: TrajectoryDiffuserConfig, workspace_lower: tuple[float, float, float],
                 workspace_upper: tuple[float, float, float]) -> None:
        super().__init__()
        self.config = c = config
        self.register_buffer("ws_lower", torch.tensor(workspace_lower, dtype=torch.float32))
        self.register_buffer("ws_upper", torch.tensor(workspace_upper, dtype=torch.float32))
        self.register_buffer("q_lower", torch.tensor(JOINT_LOWER, dtype=torch.float32))
        self.register_buffer("q_upper", torch.tensor(JOINT_UPPER, dtype=torch.float32))
        self.scene_encoder = DP3Encoder(3, c.scene_dim)
        free = (c.horizon - 2) * ARM_DOF  # the deviations between the two fixed ends
        cond = 2 * ARM_DOF + 1 + c.scene_dim + c.time_dim
        self.denoiser = nn.Sequential(
            nn.Linear(free + cond, c.hidden), nn.GELU(), nn.Linear(c.hidden, c.hidden), nn.GELU(),
            nn.Linear(c.hidden, c.hidden), nn.GELU(), nn.Linear(c.hidden, free))
        self.scheduler = DDPMScheduler(num_train_timesteps=c.diffusion_steps, beta_schedule=c.schedule,
                                       prediction_type="sample", clip_sample=False)
        self.fast_scheduler = DDIMScheduler.from_config(self.scheduler.config)

    # -- the path's parameterization ----------------------------------------------------------
    def straight_line(self, q_start: torch.Tensor, q_goal: torch.Tensor) -> torch.Tensor:
        """(B, H, 7) the joint-space line from start to goal."""
        f = torch.linspace(0.0, 1.0, self.config.horizon, device=q_start.device)[None, :, None]
        return q_start[:, None] + f * (q_goal - q_start)[:, None]

    def encode_path(self, path: torch.Tensor, q_start: torch.Tensor, q_goal: torch.Tensor) -> torch.Tensor:
        """(B, H, 7) rad -> (B, (H - 2) * 7): the inner configurations' deviation from the line, scaled."""
        deviation = (path - self.straight_line(q_start, q_goal))[:, 1:-1]
        return deviation.flatten(1) / self.config.residual_scale_rad

    def decode_path(self, x: torch.Tensor, q_start: torch.Tensor, q_goal: torch.Tensor) -> torch.Tensor:
        """The inverse of encode_path, the ends exactly start and goal, every joint within its limits."""
        b, h = x.shape[0], self.config.horizon
        inner = x.view(b, h - 2, ARM_DOF) * self.config.residual_scale_rad
        deviation = F.pad(inner, (0, 0, 1, 1))
        path = self.straight_line(q_start, q_goal) + deviation
        return torch.maximum(torch.minimum(path, self.q_upper), self.q_lower)

    # -- conditioning ------------------------------------------------------------------------
    def condition(self, obs: dict) -> torch.Tensor:
        """(B, C) start and goal (normalized to the joint ranges), openness and the scene's feature."""
        span = self.q_upper - self.q_lower
        q = [2 * (obs[k] - self.q_lower) / span - 1 for k in (S.Q_START, S.Q_GOAL)]
        points = 2 * (obs[S.POINTS] - self.ws_lower) / (self.ws_upper - self.ws_lower) - 1
        return torch.cat([*q, obs[S.GRIPPER_OPEN], self.scene_encoder(points)], dim=-1)

    def denoise(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.denoiser(torch.cat([x, cond, sinusoidal_embedding(t, self.config.time_dim)], dim=-1))

    def compute_loss(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """The denoising loss of the batch's paths (sample prediction, mean squared error)."""
        x0 = self.encode_path(batch[S.PATH], batch[S.Q_START], batch[S.Q_GOAL])
        noise = torch.randn_like(x0)
        t = torch.randint(0, self.config.diffusion_steps, (x0.shape[0],), device=x0.device)
        pred = self.denoise(self.scheduler.add_noise(x0, noise, t), t, self.condition(batch))
        loss = F.mse_loss(pred, x0)
        return loss, {"path": float(loss.detach())}

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        return self.compute_loss(batch)

    @torch.no_grad()
    def predict_action(self, obs: dict, steps: int | None = None, generator: torch.Generator | None = None) -> dict:
        """{"path": (B, H, 7) rad}, from the start to the goal. steps: None or >= diffusion_steps =
        the full DDPM chain; fewer = DDIM with that many."""
        c = self.config
        cond = self.condition(obs)
        scheduler = self.scheduler if steps is None or steps >= c.diffusion_steps else self.fast_scheduler
        scheduler.set_timesteps(min(steps or c.diffusion_steps, c.diffusion_steps))
        x = torch.randn(cond.shape[0], (c.horizon - 2) * ARM_DOF, generator=generator, device=cond.device)
        for t in scheduler.timesteps:
            tt = torch.full((x.shape[0],), int(t), device=x.device, dtype=torch.long)
            x = scheduler.step(self.denoise(x, tt, cond), t, x, generator=generator).prev_sample
        return {"path": self.decode_path(x, obs[S.Q_START], obs[S.Q_GOAL])}
