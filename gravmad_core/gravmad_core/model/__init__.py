"""The GravMAD policy (and the 3D Diffuser Actor baseline as one of its configurations)."""

from .configuration_gravmad import PRESETS, GravMADConfig, preset
from .modeling_gravmad import GravMADPolicy

__all__ = ["PRESETS", "GravMADConfig", "GravMADPolicy", "preset"]
