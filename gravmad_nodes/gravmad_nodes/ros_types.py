"""ROS 2 type names ('sensor_msgs/msg/Image', as the graph reports them) to their Python classes
and to their definitions (the .msg text a bag carries so that other tools can decode it)."""

from __future__ import annotations

import importlib
import os
import re
import sys
from collections.abc import Iterable
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

# An action's parts, as topics carry them: RunEpisode_Result is RunEpisode.Result.
_ACTION_PARTS = ("Goal", "Result", "Feedback")
# In an .action or .srv file a bare type name is a message of the same package.
_BARE_TYPE = re.compile(r"^(\s*)([A-Z]\w*)(?=[\s\[<])", re.MULTILINE)


def interface_class(type_str: str) -> type:
    """'geometry_msgs/msg/Point' (or 'geometry_msgs/Point'), 'gravmad_interfaces/srv/Detect',
    'gravmad_interfaces/action/RunEpisode_Result' -> the Python class; ValueError if unknown."""
    parts = type_str.split("/")
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f"not a ROS type name: {type_str!r} (expected 'package/msg/Name')")
    pkg, kind, name = (parts[0], "msg", parts[1]) if len(parts) == 2 else parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError:
        raise ValueError(f"unknown ROS type {type_str!r}: no Python module {pkg}.{kind}") from None
    if hasattr(module, name):
        return getattr(module, name)
    base, _, part = name.rpartition("_")
    if kind == "action" and part in _ACTION_PARTS and hasattr(module, base):
        return getattr(getattr(module, base), part)
    raise ValueError(f"unknown ROS type {type_str!r}: {pkg}.{kind} has no {name}")


def share_dirs() -> list[Path]:
    """The share/ folders of the ROS prefixes: AMENT_PREFIX_PATH's, then this Python's own (the
    wheels and the colcon-built interfaces install there)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) / "share" for p in dict.fromkeys([*prefixes, sys.prefix])]


def _package_types(package: str) -> dict:
    """Every message of a package's installed interface files, actions' and services' parts included."""
    for share in share_dirs():
        root = share / package
        if not root.is_dir():
            continue
        types: dict = {}
        for path in sorted(root.glob("msg/*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{package}/msg/{path.stem}"))
        for kind, suffixes in (("action", _ACTION_PARTS), ("srv", ("Request", "Response"))):
            for path in sorted(root.glob(f"{kind}/*.{kind}")):
                text = _BARE_TYPE.sub(rf"\g<1>{package}/\g<2>", path.read_text())
                for suffix, part in zip(suffixes, text.split("\n---")):
                    types.update(get_types_from_msg(part, f"{package}/{kind}/{path.stem}_{suffix}"))
        return types
    raise ValueError(f"no interface files of package {package!r} under {[str(s) for s in share_dirs()]}")


def typestore_for(type_strs: Iterable[str]) -> Typestore:
    """rosbags' ROS 2 Jazzy type store, with the packages of any of ``type_strs`` it lacks added
    from their installed interface files (ValueError when a package's files are not found)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    missing = sorted({t.split("/")[0] for t in type_strs if t not in store.fielddefs})
    for package in missing:
        store.register(_package_types(package))
    return store


__all__ = ["interface_class", "share_dirs", "typestore_for"]
