"""The GravMAD policy (and the 3D Diffuser Actor and Act3D baselines as configurations of it)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .configuration_gravmad import PRESETS, GravMADConfig, preset

if TYPE_CHECKING:
    from .modeling_gravmad import GravMADPolicy

__all__ = ["PRESETS", "GravMADConfig", "GravMADPolicy", "preset"]


def __getattr__(name: str) -> object:
    # torch and diffusers load on first use of the policy, not with the package: `gravmad --help`
    # and the other commands' parsers took 4 s more with them.
    if name == "GravMADPolicy":
        from .modeling_gravmad import GravMADPolicy

        return GravMADPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
