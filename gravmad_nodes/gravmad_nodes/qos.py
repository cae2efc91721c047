"""QoS of the graph's services and action services (request, goal, result, cancel), and of
the instruction and episode result topics.

rclpy's default keeps the last 10 requests: of 20 goals sent at once, the ones past the
tenth were dropped before the server saw them, and their clients waited for ever. A deep
queue lets the server answer every one (accept, queue or refuse with a reason)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
ACTION_QOS_ARGS = {"goal_service_qos_profile": SERVICE_QOS, "result_service_qos_profile": SERVICE_QOS,
                   "cancel_service_qos_profile": SERVICE_QOS}

# The reader of /task_instruction: latched as its publishers (they keep the last one), and deep,
# because every instruction of a burst must end with a result: with a depth of 1, 2 of 50
# instructions sent within a second were overwritten before the policy read them.
INSTRUCTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The policy's ~/episode_result: latched (a late reader gets the latest results), and deep: a burst
# of instructions ends with results 0.3 ms apart, and a reliable writer that keeps only its last
# sample drops the ones its readers have not acknowledged yet.
EPISODE_RESULT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
