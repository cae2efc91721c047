"""Scenes built by hand for the foundation-model pipeline tests."""

from __future__ import annotations

import numpy as np

from gravmad_core.foundation.context import SceneContext, SceneObject


def obj(name: str, kind: str, position, extent, color=None, **attributes) -> SceneObject:
    return SceneObject(name=name, mark=0, kind=kind, position=np.asarray(position, float),
                       extent=np.asarray(extent, float), color=color, attributes=attributes)


def context(*objects: SceneObject) -> SceneContext:
    numbered = [SceneObject(o.name, i + 1, o.kind, o.position, o.extent, o.color, o.attributes, o.axis)
                for i, o in enumerate(objects)]
    return SceneContext(tuple(numbered), table_height=0.0, source="test")


BUTTON = (0.07, 0.07, 0.04)
