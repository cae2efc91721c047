"""The policy's configuration: one dataclass for GravMAD, its ablations and the 3D Diffuser
Actor and Act3D baselines. It is saved with the weights, so a checkpoint alone rebuilds the model."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

GUIDANCE = ("gravmap", "raw_subgoal", "none")
POSITION_FRAMES = ("workspace", "gravmap", "target")
ACTION_HEADS = ("diffusion", "ghost_points")


class SavedConfig:
    """A model configuration's dataclass as the JSON its checkpoint keeps, and back."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}")
        return cls(**data)


@dataclass
class GravMADConfig(SavedConfig):
    """Hyper-parameters (paper Table "hyper-parameters" where it gives them).

    guidance: what conditions the prediction heads.
      'gravmap' - GravMAD: a GravMap token (DP3 or PointNet encoder) in the heads.
      'raw_subgoal' - the "w/o GravMap" ablation: the raw g_pos and g_open, embedded.
      'none' - 3D Diffuser Actor: the heads attend to language tokens instead.
    position_frame: where the diffused position lives.
      'workspace' - the paper's: the keypose in the workspace, normalized to [-1, 1].
      'gravmap' - the keypose relative to the GravMap's lowest-cost point (the sub-goal it was
        built around), divided by offset_scale (m): the map tells where the target is, the
        network how far from it the next keypose lies.
      'target' - the same offset, from the position the GravMap was built around rather than
        from its voxel: the lowest-cost voxel is up to half a voxel (5 mm) from the sub-goal on
        each axis, an error the network cannot see in the voxelized map.
    action_head: how the keypose is made.
      'diffusion' - GravMAD's and 3D Diffuser Actor's denoising of position and rotation.
      'ghost_points' - Act3D's: ghost points scored against the scene, coarse to fine
        (ghost_points at each level: the first over the whole workspace, each next in a ball of
        ghost_radii metres around the best of the one before), rotation and openness read at
        the winner, which a regressed offset refines (modeling_act3d.py).
    """

    name: str = "gravmad"
    guidance: Literal["gravmap", "raw_subgoal", "none"] = "gravmap"
    gravmap_encoder: Literal["dp3", "pointnet"] = "dp3"
    gravmap_variant: Literal["full", "no_cost", "no_gripper"] = "full"  # which maps the GravMap carries
    aux_losses: bool = True  # auxiliary openness and position heads (sub-goal prediction)
    contrastive: bool = True
    guided_rotation: bool = False  # the rotation head also attends to the GravMap
    position_frame: Literal["workspace", "gravmap"] = "workspace"
    offset_scale: float = 0.4  # m: the offset from the GravMap's anchor that maps to 1 ('gravmap' frame)
    token_dim: int = 120
    num_heads: int = 4  # token_dim / num_heads must be a multiple of 6 (3D rotary pairs)
    fps_tokens: int = 64  # farthest-point-sampled scene tokens in self-attention
    language_tokens: int = 32
    num_layers: int = 2  # denoising trunk: cross-attention + self-attention blocks
    proprio_history: int = 1
    diffusion_steps: int = 100
    position_schedule: str = "scaled_linear"
    rotation_schedule: str = "squaredcos_cap_v2"
    # The paper predicts the noise (epsilon); we predict the sample, as DP3 does, for CPU budgets:
    # on a two-sample overfit the epsilon loss went 0.66 -> 0.54 in 500 steps, the sample loss
    # 0.49 -> 0.035 in 100 (tests/model/test_policy.py sizes).
    prediction_type: Literal["epsilon", "sample"] = "sample"
    fast_sampling_steps: int = 10  # DDIM steps at inference
    action_head: Literal["diffusion", "ghost_points"] = "diffusion"
    ghost_points: tuple[int, ...] = (1024, 128, 128)
    ghost_radii: tuple[float, ...] = (0.12, 0.04)  # m: the balls of the levels after the first (1 m³ workspace)
    contrastive_negatives: int = 7  # N - 1 randomly generated GravMaps per sample
    contrastive_temperature: float = 0.1
    loss_weights: dict[str, float] = field(default_factory=lambda: {
        "open": 1.0, "position": 30.0, "rotation": 10.0, "aux_position": 30.0, "aux_open": 1.0, "contrastive": 10.0,
    })

    def __post_init__(self) -> None:
        # JSON gives lists: tuples, so that a loaded configuration equals the one it was saved from.
        self.ghost_points, self.ghost_radii = tuple(self.ghost_points), tuple(self.ghost_radii)
        if self.action_head not in ACTION_HEADS:
            raise ValueError(f"action_head must be one of {ACTION_HEADS}, got {self.action_head!r}")
        if self.action_head == "ghost_points":
            if self.guidance != "none" or self.position_frame != "workspace" or self.aux_losses:
                raise ValueError("action_head 'ghost_points' (Act3D) takes no sub-goal: guidance 'none', "
                                 "position_frame 'workspace', no aux_losses")
            if (not self.ghost_points or len(self.ghost_radii) != len(self.ghost_points) - 1
                    or min(self.ghost_points) < 1 or not all(r > 0 for r in self.ghost_radii)):
                raise ValueError("ghost_points: a positive count per level; ghost_radii: a positive radius (m) "
                                 f"per level after the first; got {self.ghost_points}, {self.ghost_radii}")
        if self.guidance not in GUIDANCE:
            raise ValueError(f"guidance must be one of {GUIDANCE}, got {self.guidance!r}")
        if self.token_dim % self.num_heads or (self.token_dim // self.num_heads) % 6:
            raise ValueError("token_dim / num_heads must be a multiple of 6 for the 3D rotary encoding")
        if self.guidance != "gravmap" and (self.contrastive or self.guided_rotation):
            raise ValueError("contrastive loss and guided rotation need guidance='gravmap'")
        if self.position_frame not in POSITION_FRAMES:
            raise ValueError(f"position_frame must be one of {POSITION_FRAMES}, got {self.position_frame!r}")
        if self.position_frame == "gravmap" and (self.guidance != "gravmap" or self.gravmap_variant == "no_cost"):
            raise ValueError("position_frame 'gravmap' needs a GravMap with its cost map (guidance 'gravmap', "
                             "gravmap_variant 'full' or 'no_gripper'): its lowest-cost point is the anchor")
        if self.position_frame == "target" and self.guidance == "none":
            raise ValueError("position_frame 'target' needs a sub-goal (guidance 'gravmap' or 'raw_subgoal'): "
                             "without one the policy has no target to be relative to")
        if not self.offset_scale > 0:
            raise ValueError(f"offset_scale must be positive, got {self.offset_scale}")
        if self.guidance == "none" and self.aux_losses:
            raise ValueError("auxiliary sub-goal heads need a sub-goal: guidance 'gravmap' or 'raw_subgoal'")
        if self.prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"prediction_type must be 'epsilon' or 'sample', got {self.prediction_type!r}")
        missing = {"open", "position", "rotation", "aux_position", "aux_open", "contrastive"} - set(self.loss_weights)
        if missing:
            raise ValueError(f"loss_weights lacks {sorted(missing)}")
        for key in ("fps_tokens", "diffusion_steps", "fast_sampling_steps", "num_layers"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be positive")


# The paper's comparisons as configurations of the same code (no copies).
PRESETS: dict[str, dict[str, Any]] = {
    "gravmad": {},
    "3d_diffuser_actor": {"guidance": "none", "aux_losses": False, "contrastive": False},
    "act3d": {"guidance": "none", "aux_losses": False, "contrastive": False, "action_head": "ghost_points"},
    "wo_gravmap": {"guidance": "raw_subgoal", "contrastive": False},
    "wo_gripper_map": {"gravmap_variant": "no_gripper"},
    "wo_cost_map": {"gravmap_variant": "no_cost"},
    "wo_contrastive": {"contrastive": False},
    "wo_aux_losses": {"aux_losses": False},
    "guided_rotation": {"guided_rotation": True},
    "pointnet": {"gravmap_encoder": "pointnet"},
}


def preset(name: str, **overrides: Any) -> GravMADConfig:
    """A named configuration (PRESETS) with overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known: {sorted(PRESETS)}")
    return GravMADConfig(name=name, **{**PRESETS[name], **overrides})
