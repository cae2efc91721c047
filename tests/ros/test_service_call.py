"""gravmad_nodes.service_call over real DDS: a request that went nowhere is sent again."""

from __future__ import annotations

import threading
import time

import pytest
from std_srvs.srv import Trigger

from gravmad_nodes.service_call import CallFailed, call_service


def test_a_lost_request_is_sent_again(graph) -> None:
    client = graph.node("caller").create_client(Trigger, "/late_service")
    answers: list[Trigger.Response] = []
    caller = threading.Thread(target=lambda: answers.append(
        call_service(client, Trigger.Request(), timeout=30.0, resend_after=0.2)))
    caller.start()
    time.sleep(1.0)  # the first requests go out while no server exists: nobody answers them
    served: list[int] = []

    def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        served.append(1)
        response.success, response.message = True, "late but here"
        return response

    graph.node("server").create_service(Trigger, "/late_service", serve)
    caller.join(timeout=40.0)
    assert answers and answers[0].success and answers[0].message == "late but here"
    assert served  # answered by the server started after the first send


def test_no_server_gives_a_clear_error_in_time(graph) -> None:
    client = graph.node("caller").create_client(Trigger, "/nobody_serves_this")
    start = time.monotonic()
    with pytest.raises(CallFailed, match=r"/nobody_serves_this: no answer within 1 s \(\d+ requests sent\)"):
        call_service(client, Trigger.Request(), timeout=1.0, resend_after=0.2)
    assert time.monotonic() - start < 5.0


def test_stop_ends_the_wait_with_its_reason(graph) -> None:
    client = graph.node("caller").create_client(Trigger, "/nobody_serves_this")
    with pytest.raises(CallFailed, match="preempted"):
        call_service(client, Trigger.Request(), timeout=30.0, stop=lambda: "preempted")
