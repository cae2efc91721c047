"""The detector and planner chosen by name: the one place the CLI commands, the evaluation
and the nodes turn settings ("som", "llm", ...) into backends."""

from __future__ import annotations

from dataclasses import dataclass

from .detector import Detector, ManualDetector, SomDetector
from .llm import LlmClient, LlmConfig
from .llm_backend import LlmPlanner, VlmSelector
from .planner import OfflinePlanner, Planner
from .selector import OfflineSelector

DETECTORS = ("manual", "som")
SELECTORS = ("offline", "vlm")
PLANNERS = ("offline", "llm")


@dataclass(frozen=True)
class FoundationSettings:
    """detector: manual (ground truth) | som; selector (som only): offline | vlm; planner:
    offline | llm; llm_config: a YAML of LLM settings (LlmConfig.load; None = defaults and
    environment); fallback: answer with the offline backends when the model fails."""

    detector: str = "manual"
    selector: str = "offline"
    planner: str = "offline"
    llm_config: str | None = None
    fallback: bool = True

    def __post_init__(self) -> None:
        for key, known in (("detector", DETECTORS), ("selector", SELECTORS), ("planner", PLANNERS)):
            if getattr(self, key) not in known:
                raise ValueError(f"{key} must be one of {known}, got {getattr(self, key)!r}")
        if self.selector == "vlm" and self.detector != "som":
            raise ValueError("the vlm selector picks Set-of-Mark marks: use it with the som detector")


def build_foundation(settings: FoundationSettings) -> tuple[Detector, Planner]:
    """The detector and the planner of `settings` (ValueError on unusable LLM settings)."""
    client = None
    if settings.planner == "llm" or settings.selector == "vlm":
        try:
            client = LlmClient(LlmConfig.load(settings.llm_config))
        except (ValueError, OSError) as e:
            raise ValueError(f"LLM settings: {e}") from None
    if settings.detector == "som":
        selector = (VlmSelector(client, OfflineSelector() if settings.fallback else None)
                    if settings.selector == "vlm" else OfflineSelector())
        detector: Detector = SomDetector(selector)
    else:
        detector = ManualDetector()
    planner: Planner = (LlmPlanner(client, OfflinePlanner() if settings.fallback else None)
                        if settings.planner == "llm" else OfflinePlanner())
    return detector, planner
