"""QoS of the graph's action services (goal, result, cancel).

rclpy's default keeps the last 10 requests: of 20 goals sent at once, the ones past the
tenth were dropped before the server saw them, and their clients waited for ever. A deep
queue lets the server answer every one (accept, queue or refuse with a reason)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ACTION_SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)
ACTION_QOS_ARGS = {"goal_service_qos_profile": ACTION_SERVICE_QOS, "result_service_qos_profile": ACTION_SERVICE_QOS,
                   "cancel_service_qos_profile": ACTION_SERVICE_QOS}
