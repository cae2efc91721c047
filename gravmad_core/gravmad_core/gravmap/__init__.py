"""GravMaps (paper Section 3.2, Algorithm 1): a sub-goal as cost and gripper-openness maps
over the workspace, sampled into a (N_p, 5) point set (x, y, z, cost, gripper)."""

from .config import COLUMNS, GravMapConfig, GravMapError
from .generator import GravMapGenerator, SceneField
from .reference import reference_gravmap, reference_maps

__all__ = [
    "COLUMNS", "GravMapConfig", "GravMapError", "GravMapGenerator", "SceneField", "reference_gravmap",
    "reference_maps",
]
