"""Service calls that survive a lost response, from a thread other than the executor's."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.client import Client

# s: the request goes again this long after the last send, then twice as long, and so on.
# Fast DDS drops a response when the client's response reader has not been matched at the
# server within 100 ms of sending (rmw_fastrtps#704, "client will not receive response"); under
# load, or just after a node (re)started, discovery takes longer, and the client would wait
# for ever. Every service of this graph is safe to ask twice.
RESEND_AFTER_S = 5.0


class CallFailed(RuntimeError):
    """No answer in time, or the caller stopped waiting; the message says which."""


def call_service(client: Client, request: Any, timeout: float, stop: Callable[[], str | None] = lambda: None,
                 resend_after: float = RESEND_AFTER_S) -> Any:
    """The service's answer to ``request``, sent again after ``resend_after`` s without an
    answer, then after twice that, and so on. CallFailed after ``timeout`` s, or as soon as
    ``stop()`` gives a reason. The executor spinning the client's node must run on another
    thread."""
    answered = threading.Event()
    futures = []
    deadline = time.monotonic() + timeout
    next_send, wait = time.monotonic(), resend_after
    try:
        while True:
            now = time.monotonic()
            if now >= next_send:
                future = client.call_async(request)
                future.add_done_callback(lambda _: answered.set())
                futures.append(future)
                next_send, wait = now + wait, 2 * wait
            if answered.wait(0.05):
                return next(f for f in futures if f.done()).result()
            reason = stop()
            if reason is not None:
                raise CallFailed(reason)
            if time.monotonic() > deadline:
                raise CallFailed(f"{client.srv_name}: no answer within {timeout:.0f} s"
                                 f" ({len(futures)} request{'s' if len(futures) > 1 else ''} sent)")
    finally:
        for future in futures:
            if not future.done():
                client.remove_pending_request(future)
