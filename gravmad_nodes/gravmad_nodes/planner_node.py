"""The planner node (planner + composer): the `plan` service, instruction + scene context ->
sub-goals (g_pos, gripper openness before and at, text, the skill and its objects).

Backends (parameter `backend`, gravmad_core.foundation): `offline` = the deterministic grammar
planner; `llm` = any OpenAI-compatible endpoint (settings in `llm_config`), whose JSON answer is
validated and never executed, falling back to offline when `fallback` is set. A refused plan
has no sub-goals: success is false and the message says why (also on ~/status).
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from gravmad_core.foundation import FoundationSettings, build_foundation
from gravmad_interfaces.srv import Plan

from .conversions import context_from_msg, sub_goal_to_msg
from .node_main import BoundedMultiThreadedExecutor, run_node
from .qos import SERVICE_QOS
from .status import StatusReporter

class PlannerNode(Node):
    """Plans one instruction per request; LLM requests run beside each other (reentrant)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("planner", **node_kwargs)
        self.declare_parameter("backend", "offline", ParameterDescriptor(
            read_only=True, description="offline (grammar planner) | llm (OpenAI-compatible endpoint)"))
        self.declare_parameter("llm_config", "", ParameterDescriptor(
            read_only=True, description="YAML of LLM settings (base_url, model, api_key_env, ...); '' = defaults "
                                        "and GRAVMAD_LLM_* variables"))
        self.declare_parameter("fallback", True, ParameterDescriptor(
            read_only=True, description="llm: plan offline when the model gives no usable answer"))
        backend = self.get_parameter("backend").value
        _, self._planner = build_foundation(FoundationSettings(
            planner=backend, llm_config=self.get_parameter("llm_config").value or None,
            fallback=self.get_parameter("fallback").value))
        self._report = StatusReporter(self)
        self.create_service(Plan, "plan", self.on_plan, qos_profile=SERVICE_QOS, callback_group=ReentrantCallbackGroup())
        self._report(f"ready: backend {backend}")

    def on_plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        try:
            context = context_from_msg(request.context)
        except ValueError as e:
            response.success, response.message = False, f"plan refused: bad scene context: {e}"
            self._report(f"error: {response.message}")
            return response
        plan = self._planner.plan(request.instruction, context)
        if not plan.ok:
            response.success, response.message = False, f"plan refused: {plan.error}"
            self._report(f"error: {response.message}")
            return response
        response.success = True
        response.sub_goals = [sub_goal_to_msg(g) for g in plan.subgoals]
        response.message = "; ".join([f"{len(plan.subgoals)} sub-goals ({plan.backend})", *plan.warnings])
        self._report(f"planned {plan.instruction!r}: {response.message}")
        return response


def main(args: list[str] | None = None) -> None:
    run_node(PlannerNode, args, executor=lambda: BoundedMultiThreadedExecutor(num_threads=2))


if __name__ == "__main__":
    main()
