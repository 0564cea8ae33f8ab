"""Fixtures of the model path's tests: a scripted, recording HTTP endpoint, named as such — NOT a model
server.

It answers OpenAI-style chat requests from a queue of scripted replies (a status, headers and a raw
body, so it can send a 429 with Retry-After, a 500, a truncated or non-JSON body, or a stall) and keeps
every request it got. It stands in for what the real llama.cpp server cannot be made to do on demand
(faults) or cannot do here at all (a multimodal model: the request's image parts are checked).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest


@dataclass
class Scripted:
    status: int = 200
    body: bytes | str | dict = b""
    headers: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0
    truncate: bool = False  # declare a longer body than is sent, then close


def completion(text: str, prompt_tokens: int = 100, completion_tokens: int = 20) -> Scripted:
    return Scripted(
        body={
            "id": "c1",
            "object": "chat.completion",
            "created": 0,
            "model": "scripted",
            "choices": [
                {"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}
            ],
            "usage": {
                "prompt_tokens": prompt_tokens,
                "completion_tokens": completion_tokens,
                "total_tokens": prompt_tokens + completion_tokens,
            },
        }
    )


class ScriptedEndpoint:
    def __init__(self) -> None:
        self.replies: list[Scripted] = []
        self.requests: list[dict[str, Any]] = []
        self.times: list[float] = []
        endpoint = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                endpoint.requests.append(json.loads(self.rfile.read(length) or b"{}"))
                endpoint.times.append(time.monotonic())
                reply = endpoint.replies.pop(0) if endpoint.replies else Scripted(500, {"error": "no script"})
                time.sleep(reply.delay_s)
                body = reply.body
                if isinstance(body, dict):
                    body = json.dumps(body)
                data = body.encode() if isinstance(body, str) else body
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", "application/json")
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.send_header("Content-Length", str(len(data) * (2 if reply.truncate else 1)))
                    self.end_headers()
                    self.wfile.write(data)
                    if reply.truncate:
                        self.close_connection = True
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (a timeout test)
                    pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    Reply = Scripted
    completion = staticmethod(completion)

    def script(self, *replies: Scripted | str) -> None:
        """Queues replies; a plain string is a chat completion with that text."""
        self.replies.extend(completion(r) if isinstance(r, str) else r for r in replies)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def scripted():
    endpoint = ScriptedEndpoint()
    yield endpoint
    endpoint.close()
