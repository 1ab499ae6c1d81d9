"""A real HTTP server on 127.0.0.1 that speaks the OpenAI chat-completions and the Gemini generateContent APIs.

Tests script it: each entry of ``script`` is used by one request, in order -- ``("status", code,
headers)``, ``("sleep", seconds)`` (then answers normally), ``("text", raw answer text)`` -- and
once the script is used up, ``answer(system, text)`` gives the answer text. Every request's
path, headers and JSON body is kept in ``requests``.
"""

import json
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class ScriptedVLM:
    def __init__(self, answer: Callable[[str, str], str], script: list[tuple] | None = None):
        self.answer = answer
        self.script = list(script or [])
        self.requests: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    @property
    def port(self) -> int:
        return self.server.server_address[1]

    @property
    def openai_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    @property
    def root_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def __enter__(self) -> "ScriptedVLM":
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        vlm = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def _send(self, code: int, body: dict, headers: dict | None = None) -> None:
                data = json.dumps(body).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                for k, v in (headers or {}).items():
                    self.send_header(k, v)
                self.end_headers()
                try:
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def do_POST(self) -> None:  # noqa: N802 - http.server's naming
                body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
                gemini = ":generateContent" in self.path
                system, text = _texts(body, gemini)
                with vlm.lock:
                    vlm.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
                    step = vlm.script.pop(0) if vlm.script else None
                if step and step[0] == "status":
                    code, headers = step[1], (step[2] if len(step) > 2 else {})
                    error = {"error": {"code": code, "message": "slow down", "status": "RESOURCE_EXHAUSTED"}}
                    return self._send(code, error, headers)
                if step and step[0] == "sleep":
                    time.sleep(step[1])
                answer = step[1] if step and step[0] == "text" else vlm.answer(system, text)
                if gemini:
                    return self._send(200, {
                        "candidates": [{"content": {"parts": [{"text": answer}], "role": "model"},
                                        "finishReason": "STOP", "index": 0}],
                        "usageMetadata": {"promptTokenCount": 100, "candidatesTokenCount": 20, "totalTokenCount": 120}})
                return self._send(200, {
                    "id": "chatcmpl-1", "object": "chat.completion", "model": body.get("model"),
                    "choices": [{"index": 0, "message": {"role": "assistant", "content": answer},
                                 "finish_reason": "stop"}],
                    "usage": {"prompt_tokens": 100, "completion_tokens": 20, "total_tokens": 120}})

        return Handler


def _texts(body: dict, gemini: bool) -> tuple[str, str]:
    """(system instruction, user text) of a request in either API."""
    if gemini:
        system = " ".join(p.get("text", "") for p in body.get("systemInstruction", {}).get("parts", []))
        text = " ".join(p.get("text", "") for c in body.get("contents", []) for p in c.get("parts", []))
        return system, text
    messages = body.get("messages", [])
    system = " ".join(m["content"] for m in messages if m["role"] == "system")
    text = " ".join(part.get("text", "") for m in messages if m["role"] == "user" for part in m["content"]
                    if isinstance(part, dict))
    return system, text
