"""Building blocks of the policy: 3D rotary relative attention (as in 3D Diffuser Actor),
FiLM-conditioned attention blocks, and the point encoders (DP3, PointNet)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Rotary3D(nn.Module):
    """Rotary position encoding of 3D points for relative-position attention.

    Positions are normalized to [-1, 1]; each axis gets head_dim / 6 frequencies (pi * 2^k),
    each frequency rotates one pair of channels, so q.k depends on relative position only.
    """

    def __init__(self, head_dim: int) -> None:
        super().__init__()
        n = head_dim // 6
        self.register_buffer("freqs", math.pi * 2.0 ** torch.arange(n, dtype=torch.float32), persistent=False)

    def forward(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3) -> cos, sin (B, N, head_dim)."""
        angles = (xyz[..., None] * self.freqs).flatten(-2)  # (B, N, 3n)
        angles = angles.repeat_interleave(2, dim=-1)  # one angle per channel pair
        return angles.cos(), angles.sin()


def _rotate(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """x (B, H, N, d) rotated pairwise by the angles (B, N, d)."""
    pairs = x.unflatten(-1, (-1, 2))
    rotated_half = torch.stack([-pairs[..., 1], pairs[..., 0]], dim=-1).flatten(-2)
    return x * cos[:, None] + rotated_half * sin[:, None]


class Attention(nn.Module):
    """Multi-head attention with optional 3D rotary positions on queries and keys."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q, self.k, self.v, self.out = (nn.Linear(dim, dim) for _ in range(4))

    def context_kv(self, context: torch.Tensor,
                   context_rot: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys (rotated) and values of a context (B, Nk, D): computed once when the same
        context serves many queries (every denoising step reads the same scene)."""
        b, n, _ = context.shape
        k = self.k(context).view(b, n, self.heads, -1).transpose(1, 2)
        v = self.v(context).view(b, n, self.heads, -1).transpose(1, 2)
        if context_rot is not None:
            k = _rotate(k, *context_rot)
        return k, v

    def forward(self, x: torch.Tensor, context: torch.Tensor | None,
                x_rot: tuple[torch.Tensor, torch.Tensor] | None = None,
                context_rot: tuple[torch.Tensor, torch.Tensor] | None = None,
                context_mask: torch.Tensor | None = None,
                kv: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """x (B, Nq, D) attends to context (B, Nk, D), or to its precomputed `kv`
        (context_kv); context_mask (B, Nk) True = keep. Rotary positions apply when given
        for both sides."""
        b, nq, d = x.shape
        q = self.q(x).view(b, nq, self.heads, -1).transpose(1, 2)
        rotary = x_rot is not None and (context_rot is not None or kv is not None)
        k, v = kv if kv is not None else self.context_kv(context, context_rot if rotary else None)
        if rotary:
            q = _rotate(q, *x_rot)
        mask = None if context_mask is None else context_mask[:, None, None, :]
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.out(y.transpose(1, 2).reshape(b, nq, d))


class FiLM(nn.Module):
    """Feature-wise scale and shift from a conditioning vector (zero-initialized: identity)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dim, 2 * dim)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, shift = self.proj(cond).unsqueeze(1).chunk(2, dim=-1)
        return x * (1 + scale) + shift


class Block(nn.Module):
    """Pre-norm attention + feed-forward, both FiLM-conditioned."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.film1, self.film2 = FiLM(dim), FiLM(dim)
        self.attn = Attention(dim, heads)
        self.ff = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None, cond: torch.Tensor, **attn_kwargs) -> torch.Tensor:
        h = self.film1(self.norm1(x), cond)
        if context is None and "kv" not in attn_kwargs:
            context = h  # self-attention
        x = x + self.attn(h, context, **attn_kwargs)
        return x + self.ff(self.film2(self.norm2(x), cond))

    def self_attend_first(self, x: torch.Tensor, cond: torch.Tensor, n: int,
                          rot: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """The first n tokens of x (B, N, D) after rotary self-attention over all of x: the same
        as forward(x, None, cond, x_rot=rot, context_rot=rot)[:, :n], without the outputs of the
        other tokens (keys and values only), which the caller would drop."""
        h = self.film1(self.norm1(x), cond)
        y = x[:, :n] + self.attn(h[:, :n], h, x_rot=tuple(a[:, :n] for a in rot), context_rot=rot)
        return y + self.ff(self.film2(self.norm2(y), cond))


def sinusoidal_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) diffusion steps -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    angles = t.float()[:, None] * freqs
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class DP3Encoder(nn.Module):
    """DP3's point encoder: per-point MLP with LayerNorm, max-pool, projection."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        widths = (64, 128, 256)
        layers: list[nn.Module] = []
        prev = in_dim
        for w in widths:
            layers += [nn.Linear(prev, w), nn.LayerNorm(w), nn.ReLU()]
            prev = w
        self.mlp = nn.Sequential(*layers)
        self.proj = nn.Sequential(nn.Linear(prev, out_dim), nn.LayerNorm(out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, in_dim) -> (B, out_dim)."""
        return self.proj(self.mlp(points).max(dim=1).values)


class PointNetEncoder(nn.Module):
    """PointNet (shared MLP with batch norm, max-pool, MLP): the ablation of DP3."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv1d(in_dim, 64, 1), nn.BatchNorm1d(64), nn.ReLU(),
            nn.Conv1d(64, 128, 1), nn.BatchNorm1d(128), nn.ReLU(),
            nn.Conv1d(128, 256, 1), nn.BatchNorm1d(256), nn.ReLU(),
        )
        self.head = nn.Sequential(nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.head(self.convs(points.transpose(1, 2)).max(dim=2).values)


def farthest_point_indices(xyz: torch.Tensor, k: int) -> torch.Tensor:
    """(B, N, 3) -> (B, k) indices of a farthest point sample, starting at point 0."""
    b, n, _ = xyz.shape
    idx = torch.zeros(b, k, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device)
    last = torch.zeros(b, dtype=torch.long, device=xyz.device)
    rows = torch.arange(b, device=xyz.device)
    for i in range(1, k):
        dist = torch.minimum(dist, ((xyz - xyz[rows, last][:, None]) ** 2).sum(-1))
        last = dist.argmax(dim=1)
        idx[:, i] = last
    return idx
