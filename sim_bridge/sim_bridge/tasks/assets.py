"""Objects built from primitives: colours, and articulated bodies as generated URDF.

A URDF string written to a cache file keeps joint limits and dynamics, which
`createMultiBody` does not report back (see the notes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gravmad_core.fileio import cached_text_file

# The RLBench colour set (name -> rgb), used for colour variations.
COLORS: dict[str, tuple[float, float, float]] = {
    "red": (1.0, 0.0, 0.0),
    "maroon": (0.5, 0.0, 0.0),
    "lime": (0.0, 1.0, 0.0),
    "green": (0.0, 0.5, 0.0),
    "blue": (0.0, 0.0, 1.0),
    "navy": (0.0, 0.0, 0.5),
    "yellow": (1.0, 1.0, 0.0),
    "cyan": (0.0, 1.0, 1.0),
    "magenta": (1.0, 0.0, 1.0),
    "silver": (0.75, 0.75, 0.75),
    "gray": (0.5, 0.5, 0.5),
    "orange": (1.0, 0.5, 0.0),
    "olive": (0.5, 0.5, 0.0),
    "purple": (0.5, 0.0, 0.5),
    "teal": (0.0, 0.5, 0.5),
    "azure": (0.0, 0.5, 1.0),
    "violet": (0.5, 0.0, 1.0),
    "rose": (1.0, 0.0, 0.5),
    "black": (0.0, 0.0, 0.0),
    "white": (1.0, 1.0, 1.0),
}
COLOR_NAMES: tuple[str, ...] = tuple(COLORS)


def rgba(color: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (*COLORS[color], alpha)


@dataclass(frozen=True)
class Box:
    """A box of a link: half extents and centre in the link frame (metres)."""

    half_extents: tuple[float, float, float]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)


@dataclass(frozen=True)
class PrismaticLink:
    """A child link of the base on a prismatic joint (drawer, button cap)."""

    name: str
    boxes: tuple[Box, ...]
    origin: tuple[float, float, float]  # joint origin in the base frame of the body
    axis: tuple[float, float, float]
    lower: float
    upper: float
    mass: float = 0.2
    damping: float = 1.0
    friction: float = 0.5


@dataclass(frozen=True)
class Articulated:
    name: str
    base_boxes: tuple[Box, ...]
    links: tuple[PrismaticLink, ...] = field(default_factory=tuple)
    base_mass: float = 0.0


def _vec(v: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _geometry(boxes: tuple[Box, ...]) -> str:
    parts = []
    for i, b in enumerate(boxes):
        size = _vec(tuple(2 * h for h in b.half_extents))
        origin = f'<origin xyz="{_vec(b.center)}" rpy="0 0 0"/>'
        parts.append(
            f'<visual>{origin}<geometry><box size="{size}"/></geometry>'
            f'<material name="m{i}"><color rgba="{_vec(b.rgba)}"/></material></visual>'
            f'<collision>{origin}<geometry><box size="{size}"/></geometry></collision>'
        )
    return "".join(parts)


def _inertial(mass: float) -> str:
    return (f'<inertial><mass value="{mass}"/><origin xyz="0 0 0"/>'
            '<inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>')


def articulated_urdf(spec: Articulated) -> str:
    """The URDF text of an articulated body made of boxes."""
    out = [f'<?xml version="1.0"?><robot name="{spec.name}">',
           f'<link name="base">{_inertial(spec.base_mass)}{_geometry(spec.base_boxes)}</link>']
    for link in spec.links:
        out.append(f'<link name="{link.name}">{_inertial(link.mass)}{_geometry(link.boxes)}</link>')
        out.append(
            f'<joint name="{link.name}_joint" type="prismatic"><parent link="base"/>'
            f'<child link="{link.name}"/><origin xyz="{_vec(link.origin)}" rpy="0 0 0"/>'
            f'<axis xyz="{_vec(link.axis)}"/>'
            f'<limit lower="{link.lower}" upper="{link.upper}" effort="100" velocity="1"/>'
            f'<dynamics damping="{link.damping}" friction="{link.friction}"/></joint>'
        )
    out.append("</robot>")
    return "".join(out)


def urdf_file(text: str) -> str:
    """Path of a cache file holding the URDF text."""
    return cached_text_file(text, "gravmad_asset_", ".urdf")
