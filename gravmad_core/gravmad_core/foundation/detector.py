"""The Detector: instruction + observation -> scene context (paper Algorithm 5, line 2).

- `ManualDetector`: the simulator's ground truth, the paper's Manual setting.
- `SomDetector`: Set-of-Mark on RGB-D. A class-agnostic segmenter fused over the cameras
  (som.py) numbers the marks and lifts them to 3D; a selector (selector.py: offline, or a
  VLM through the LLM backend) picks and names the marks the instruction needs.
Both refuse an instruction that fails `check_instruction` (InstructionError), as the planners do.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .context import Observation, SceneContext, SceneObject
from .instruction import check_instruction
from .selector import OfflineSelector
from .som import Segmentation, SomConfig, draw_marks, segment
from .vocabulary import kind_for_name, noun


class DetectionError(ValueError):
    """The observation cannot give a context (missing data); the message says what."""


class Detector(Protocol):
    name: str

    def detect(self, instruction: str, observation: Observation) -> SceneContext: ...


class ManualDetector:
    """Ground truth as the context: every object the simulator lists, marks numbered 1.."""

    name = "manual"

    def detect(self, instruction: str, observation: Observation) -> SceneContext:
        check_instruction(instruction)  # the ground truth ignores it, but garbage is refused as the planners refuse it
        if observation.ground_truth is None:
            raise DetectionError("the manual detector needs the simulator's ground truth in the observation")
        if observation.table_height is None:
            raise DetectionError("the manual detector needs the table height in the observation")
        objects = []
        for i, g in enumerate(observation.ground_truth):
            attributes = {k: v for k, v in g.attributes.items() if k != "kind"}
            kind = kind_for_name(g.name, dict(g.attributes))
            try:
                category = noun(kind).category
            except KeyError:
                category = None
            if category:
                attributes["category"] = category
            objects.append(SceneObject(
                name=g.name, mark=i + 1, kind=kind, position=np.asarray(g.position, dtype=float),
                extent=np.asarray(g.extent, dtype=float), color=g.color, attributes=attributes,
            ))
        return SceneContext(tuple(objects), table_height=float(observation.table_height), source=self.name)


class Selector(Protocol):
    name: str

    def select(self, instruction: str, segmentation: Segmentation,
               images: Mapping[str, np.ndarray]) -> SceneContext: ...


@dataclass(frozen=True, eq=False)
class SomResult:
    """The som detector's work: the context, the marks, and each view with its marks
    drawn (H, W, 3) uint8."""

    context: SceneContext
    segmentation: Segmentation
    images: dict[str, np.ndarray]


class SomDetector:
    """Set-of-Mark over the observation's RGB-D views, then a selector."""

    name = "som"

    def __init__(self, selector: Selector | None = None, config: SomConfig = SomConfig()) -> None:
        self.selector = selector if selector is not None else OfflineSelector()
        self.config = config

    def run(self, instruction: str, observation: Observation) -> SomResult:
        instruction = check_instruction(instruction)
        if not observation.views:
            raise DetectionError("the som detector needs camera views in the observation")
        try:
            seg = segment(observation.views, observation.joint_positions, self.config)
        except ValueError as e:
            raise DetectionError(f"segmentation failed: {e}") from None
        images = {v.name: draw_marks(v, seg.labels[v.name]) for v in observation.views}
        return SomResult(self.selector.select(instruction, seg, images), seg, images)

    def detect(self, instruction: str, observation: Observation) -> SceneContext:
        return self.run(instruction, observation).context
