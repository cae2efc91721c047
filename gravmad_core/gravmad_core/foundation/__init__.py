"""The foundation-model pipeline (paper Section 3.2, Appendix A.3.2): Detector -> Planner ->
Composer, from an instruction and a scene to sub-goals (g_pos, gripper openness), and the
progress tracker that walks them.

- context.py: the data exchanged (observation, scene context, sub-tasks, sub-goals, plans);
- detector.py: `ManualDetector` (ground truth) and `SomDetector` (som.py: Set-of-Mark on
  fused RGB-D; selector.py: the offline mark selector);
- planner.py + grammar.py + composer.py: the offline planner and composer;
- llm.py + llm_backend.py + prompts.py: the same over any OpenAI-compatible endpoint;
- pipeline.py: the backends chosen by name; progress.py, viz.py (`gravmad-sim plan` runs them in a
  simulated scene).
"""

from .composer import ComposeError, TargetSpec, realize
from .context import CameraView, GroundTruthObject, Observation, Plan, SceneContext, SceneObject, SubGoal, SubTask
from .detector import DetectionError, ManualDetector, SomDetector
from .llm import LlmClient, LlmConfig, LlmError
from .llm_backend import LlmPlanner, VlmSelector
from .pipeline import FoundationSettings, build_foundation
from .planner import OfflinePlanner
from .progress import ProgressTracker
from .selector import OfflineSelector

__all__ = [
    "CameraView", "ComposeError", "DetectionError", "FoundationSettings", "GroundTruthObject", "LlmClient",
    "LlmConfig", "LlmError", "LlmPlanner", "ManualDetector", "Observation", "OfflinePlanner", "OfflineSelector",
    "Plan", "ProgressTracker", "SceneContext", "SceneObject", "SomDetector", "SubGoal", "SubTask", "TargetSpec",
    "VlmSelector", "build_foundation", "realize",
]
