"""The `llm` planner/composer and the VLM mark selector, over an OpenAI-compatible endpoint.

Answers are JSON validated against the schemas below (pydantic) and then against the
scene (object names must exist, sub-goals must lie in the workspace); an answer that
fails is sent back with the reason (llm.LlmClient retries). When the endpoint fails or
keeps answering garbage, the backend falls back to the offline one with a warning; with
no fallback the result is a refusal that says why. Model text is never executed.
"""

from __future__ import annotations

import base64
import json
import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .composer import ACTIONS, TargetSpec, realize
from .context import Plan, SceneContext, SubGoal, SubTask
from .instruction import InstructionError, check_instruction
from .llm import LlmClient, LlmError
from .planner import OfflinePlanner, Planner, check_pushes, check_subtask
from .prompts import (
    COMPOSER_EXAMPLES,
    COMPOSER_SYSTEM,
    PLANNER_EXAMPLES,
    PLANNER_SYSTEM,
    SELECTOR_SYSTEM,
    few_shot,
    user_message,
)
from .selector import OfflineSelector, build_context
from .som import Segmentation, mosaic
from .vocabulary import NOUNS

log = logging.getLogger(__name__)
_NAME = Field(min_length=1, max_length=100)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False)


class SubTaskAnswer(_Strict):
    action: Literal[tuple(ACTIONS)]  # type: ignore[valid-type]
    object: str = _NAME
    reference: str | None = Field(default=None, max_length=100)
    text: str = Field(min_length=1, max_length=200)


class PlannerAnswer(_Strict):
    subtasks: list[SubTaskAnswer] = Field(default_factory=list, max_length=20)
    refusal: str | None = Field(default=None, max_length=500)


class ComposerAnswer(_Strict):
    object: str = _NAME
    anchor: Literal["center", "top", "bottom", "grasp"]
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: Literal["none", "outward", "inward", "toward"] = "none"
    toward: str | None = Field(default=None, max_length=100)
    distance_m: float = Field(default=0.0, ge=0.0, le=1.0)
    z_m: float | None = Field(default=None, ge=-0.1, le=1.0)
    gripper_before: Literal[0, 1]
    gripper_at: Literal[0, 1]


class SelectedMark(_Strict):
    mark: int = Field(ge=1)
    kind: str = _NAME


class SelectorAnswer(_Strict):
    objects: list[SelectedMark] = Field(max_length=50)


def _planner_answer(data: object, ctx: SceneContext) -> PlannerAnswer:
    answer = PlannerAnswer.model_validate(data)
    names = {o.name for o in ctx.objects}
    if answer.refusal is None and not answer.subtasks:
        raise ValueError("no sub-tasks and no refusal")
    for t in answer.subtasks:
        for name in (t.object, t.reference):
            if name is not None and name not in names:
                raise ValueError(f"{name!r} is not an object of the scene; objects: {sorted(names)}")
        # the offline planner's own checks (PlanningError is a ValueError: the reason goes back to the model)
        check_subtask(t.action, ctx.get(t.object), ctx.get(t.reference) if t.reference is not None else None)
    check_pushes([SubTask(t.action, t.object, t.reference, t.text) for t in answer.subtasks])
    return answer


def _composer_goal(data: object, subtask: SubTask, ctx: SceneContext) -> SubGoal:
    a = ComposerAnswer.model_validate(data)
    spec = TargetSpec(a.object, a.anchor, tuple(a.offset_m), a.direction, a.toward, a.distance_m, a.z_m,
                      float(a.gripper_before), float(a.gripper_at))
    return realize(spec, subtask, ctx)  # ComposeError (a ValueError) goes back to the model


class LlmPlanner:
    """Planner and composer through a language model (paper: GPT-4o), JSON only."""

    name = "llm"

    def __init__(self, client: LlmClient, fallback: Planner | None = OfflinePlanner()) -> None:
        """fallback: used with a warning when the endpoint gives no usable answer; None
        makes that a refusal."""
        self.client = client
        self.fallback = fallback

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        try:
            text = check_instruction(instruction)
        except InstructionError as e:
            return Plan.refused(instruction if isinstance(instruction, str) else repr(instruction), self.name, str(e))
        try:
            messages = few_shot(PLANNER_SYSTEM, PLANNER_EXAMPLES, "instruction")
            messages.append({"role": "user", "content": user_message(text, context.to_prompt())})
            answer = self.client.complete(messages, lambda d: _planner_answer(d, context), "planner")
            if answer.refusal is not None:
                return Plan.refused(text, self.name, f"the model declined: {answer.refusal}")
            subtasks = tuple(SubTask(t.action, t.object, t.reference, t.text) for t in answer.subtasks)
            goals = tuple(self._compose(text, t, context) for t in subtasks)
        except LlmError as e:
            return self._fall_back(text, context, str(e))
        return Plan(instruction=text, subtasks=subtasks, subgoals=goals, backend=f"{self.name} ({self.client.config.model})")

    def _compose(self, instruction: str, subtask: SubTask, ctx: SceneContext) -> SubGoal:
        messages = few_shot(COMPOSER_SYSTEM, COMPOSER_EXAMPLES, "subtask")
        messages.append({"role": "user", "content": user_message(
            instruction, ctx.to_prompt(), subtask=subtask.text, action=subtask.action, object=subtask.object,
            reference=subtask.reference or "")})
        return self.client.complete(messages, lambda d: _composer_goal(d, subtask, ctx), f"composer ({subtask.text})")

    def _fall_back(self, text: str, context: SceneContext, reason: str) -> Plan:
        if self.fallback is None:
            return Plan.refused(text, self.name, f"the language model gave no usable answer: {reason}")
        warning = f"the llm planner gave no usable answer ({reason}); used the {self.fallback.name} planner instead"
        log.warning(warning)
        plan = self.fallback.plan(text, context)
        return Plan(instruction=plan.instruction, subtasks=plan.subtasks, subgoals=plan.subgoals,
                    backend=f"{plan.backend} (fallback from {self.name})", error=plan.error,
                    warnings=(warning,) + plan.warnings)


def png_data_url(image: np.ndarray) -> str:
    """An rgb (H, W, 3) uint8 image as a PNG data URL for a vision model."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("cannot encode the image")
    return "data:image/png;base64," + base64.b64encode(png.tobytes()).decode()


class VlmSelector:
    """Picks and names marks with a vision-language model shown the marked views."""

    name = "vlm"

    def __init__(self, client: LlmClient, fallback: OfflineSelector | None = OfflineSelector()) -> None:
        """fallback: used with a warning when the endpoint gives no usable answer; None
        makes that an LlmError."""
        self.client = client
        self.fallback = fallback

    def select(self, instruction: str, segmentation: Segmentation, images: Mapping[str, np.ndarray]) -> SceneContext:
        try:
            text = check_instruction(instruction)
        except InstructionError:
            # nothing to ask about: the planner refuses this instruction with the reason
            return OfflineSelector().select(instruction, segmentation, images)
        kinds = sorted(n.kind for n in NOUNS if n.recognised)
        marks = {m.mark for m in segmentation.marks}
        table = [{"mark": m.mark, "color": m.color, "size_cm": [round(float(v) * 100, 1) for v in m.extent],
                  "height_above_table_cm": round(float(m.lower[2] - segmentation.table_height) * 100, 1)}
                 for m in segmentation.marks]
        content = [
            {"type": "text", "text": json.dumps({"instruction": text, "marks": table})},
            {"type": "image_url", "image_url": {"url": png_data_url(mosaic(list(images.values())))}},
        ]
        messages = [{"role": "system", "content": SELECTOR_SYSTEM.format(kinds=", ".join(kinds))},
                    {"role": "user", "content": content}]

        def validate(data: object) -> dict[int, str]:
            answer = SelectorAnswer.model_validate(data)
            out = {}
            for s in answer.objects:
                if s.mark not in marks:
                    raise ValueError(f"there is no mark {s.mark}; marks: {sorted(marks)}")
                if s.kind not in kinds:
                    raise ValueError(f"unknown kind {s.kind!r}; kinds: {kinds}")
                out[s.mark] = s.kind
            return out

        try:
            chosen = self.client.complete(messages, validate, "selector")
        except LlmError as e:
            if self.fallback is None:
                raise
            warning = f"the vlm selector gave no usable answer ({e}); used the offline selector instead"
            log.warning(warning)
            ctx = self.fallback.select(instruction, segmentation, images)
            return replace(ctx, warnings=ctx.warnings + (warning,))
        return build_context(segmentation, chosen, source=f"som+vlm ({self.client.config.model})")
