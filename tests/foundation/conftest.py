"""Fixtures of the foundation-model pipeline tests: scenes built by hand, and a local
OpenAI-compatible HTTP server (http.server on 127.0.0.1, in a thread) that serves recorded
replies or a scripted misbehaviour (garbage, HTTP errors, delays)."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from foundation_helpers import BUTTON, context, obj
from gravmad_core.foundation.context import SceneContext

RECORDED = Path(__file__).parent / "data" / "recorded_llm_replies.json"


@pytest.fixture
def buttons() -> SceneContext:
    """Three buttons and a blue light."""
    return context(
        obj("button_red", "button", (0.40, -0.20, 0.02), BUTTON, "red"),
        obj("button_blue", "button", (0.50, 0.00, 0.02), BUTTON, "blue"),
        obj("button_green", "button", (0.45, 0.20, 0.02), BUTTON, "green"),
        obj("light", "light", (0.68, 0.26, 0.105), (0.05, 0.05, 0.05), "blue"),
    )


def _completion(model: str, content: str) -> bytes:
    return json.dumps({
        "id": "chatcmpl-recorded", "object": "chat.completion", "created": 0, "model": model,
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }).encode()


def purpose_of(body: dict) -> str:
    system = body["messages"][0]["content"]
    for purpose in ("planner", "composer", "detector"):
        if f"You are the {purpose}" in system:
            return purpose
    return "unknown"


class RecordedLlmServer:
    """Chat completions on 127.0.0.1. A request takes the next scripted action if any:
    ('content', text), ('garbage',), ('status', code), ('sleep', seconds); otherwise the
    first recorded reply whose purpose matches and whose 'match' text is in the request's
    question (HTTP 404 when none does)."""

    def __init__(self, replies: list[dict]) -> None:
        self.replies = replies
        self.script: list[tuple] = []
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                server.requests.append(body)
                server.headers.append({k.lower(): v for k, v in self.headers.items()})
                action = server.script.pop(0) if server.script else ("recorded",)
                if action[0] == "sleep":
                    time.sleep(action[1])
                    action = ("recorded",)
                if action[0] == "status":
                    self._send(action[1], b'{"error": {"message": "scripted failure"}}')
                elif action[0] == "garbage":
                    self._send(200, _completion(body["model"], "Sure! Here is the plan: press the red one."))
                elif action[0] == "content":
                    self._send(200, _completion(body["model"], action[1]))
                else:
                    self._send(*server.recorded(body))

            def _send(self, status: int, payload: bytes) -> None:
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
        self.thread.start()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def recorded(self, body: dict) -> tuple[int, bytes]:
        # the request's own question: the last user turn that is not a retry's feedback
        asked = [m["content"] for m in body["messages"] if m["role"] == "user"
                 and not str(m["content"]).startswith("That answer is not valid")][-1]
        text = asked if isinstance(asked, str) else " ".join(p.get("text", "") for p in asked)
        for r in self.replies:
            if r["purpose"] == purpose_of(body) and r["match"] in text:
                return 200, _completion(body["model"], r["content"])
        return 404, b'{"error": {"message": "no recorded reply"}}'

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def llm_server():
    server = RecordedLlmServer(json.loads(RECORDED.read_text()))
    yield server
    server.close()
