"""Asking an agent: one request, retried when the server is busy, re-asked when the answer is not valid.

:class:`AgentSession` is what the semantic initialization talks to. It sends a :class:`Request`
through a :class:`Backend` (Gemini, an OpenAI-compatible server, a replayed transcript), retries
timeouts and 408/429/5xx answers with exponential backoff that honours the server's
``Retry-After``, validates every answer against the agent's pydantic model (plus an optional
check), re-asks a malformed or invalid answer up to ``max_reasks`` times, and records every
exchange -- the transcript a replay answers from. API keys live in the backends only: they are
never in a request, a log line, an error message or the transcript.
"""

import hashlib
import json
import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

from pydantic import BaseModel, ValidationError

from meshon.core.errors import ServiceError
from meshon.vlm.config import VLMConfig
from meshon.vlm.schemas import wire_schema

log = logging.getLogger(__name__)

M = TypeVar("M", bound=BaseModel)
TRANSCRIPT_VERSION = 1


def image_hash(png: bytes) -> str:
    return hashlib.sha256(png).hexdigest()[:24]


@dataclass(frozen=True)
class Request:
    """One question to one agent: instructions, text, PNG images (in order) and the answer's JSON schema."""

    agent: str
    system: str
    text: str
    images: tuple[bytes, ...]
    schema_name: str
    schema: dict[str, Any]

    def key(self) -> str:
        """Content hash of the question (images by their hashes): how a replay finds the answer."""
        payload = [self.agent, self.system, self.text, [image_hash(i) for i in self.images], self.schema_name,
                   self.schema]
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:24]

    def with_note(self, note: str) -> "Request":
        return Request(self.agent, self.system, f"{self.text}\n\n{note}", self.images, self.schema_name, self.schema)


@dataclass(frozen=True)
class Reply:
    text: str
    usage: dict[str, int] = field(default_factory=dict)  # prompt_tokens / completion_tokens when the server reports them


class Retryable(Exception):
    """A transient failure (timeout, 408/429/5xx, connection refused): the request may be sent again."""

    def __init__(self, message: str, retry_after: float | None = None):
        super().__init__(message)
        self.retry_after = retry_after  # seconds the server asked us to wait, if it said


class Backend(Protocol):
    """Sends one request and returns the raw answer text; raises :class:`Retryable` or :class:`ServiceError`."""

    name: str  # for messages: "openai at http://127.0.0.1:8000/v1", "gemini", "replay of <file>"
    sends_requests: bool  # False for a replay (nothing goes over the network)

    def send(self, request: Request) -> Reply: ...


def parse_retry_after(value: str | None) -> float | None:
    """Seconds from a ``Retry-After`` header (delta-seconds, possibly fractional, or an HTTP date)."""
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    from email.utils import parsedate_to_datetime

    try:
        when = parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def extract_json(text: str) -> Any:
    """The JSON object of an answer, tolerating a Markdown code fence or prose around it.

    Raises ValueError (json.JSONDecodeError) when there is no parsable object.
    """
    fenced = re.search(r"```(?:json)?\s*(.*?)```", text, re.DOTALL)
    body = fenced.group(1) if fenced else text
    try:
        return json.loads(body)
    except json.JSONDecodeError:
        start, end = body.find("{"), body.rfind("}")
        if start < 0 or end <= start:
            raise
        return json.loads(body[start : end + 1])  # "Here is the answer: {...}. Hope it helps."


@dataclass
class Usage:
    """What the agents cost: requests sent, retries, re-asks, tokens and seconds spent waiting."""

    requests: int = 0  # HTTP requests sent (retries included)
    answers: int = 0  # accepted answers (replayed ones included)
    retries: int = 0
    reasks: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    wait_seconds: float = 0.0  # in requests and in backoff sleeps

    def as_metrics(self) -> dict[str, float | int]:
        return {f"vlm_{k}": v for k, v in self.__dict__.items()}


class AgentSession:
    """Asks agents through one backend and keeps the transcript (see the module docstring)."""

    def __init__(self, backend: Backend, cfg: VLMConfig, sleep: Callable[[float], None] = time.sleep):
        self.backend, self.cfg, self.sleep = backend, cfg, sleep
        self.usage = Usage()
        self.exchanges: list[dict[str, Any]] = []
        self.images: dict[str, bytes] = {}  # hash -> PNG, every image sent

    def ask(self, agent: str, system: str, text: str, images: list[bytes], model: type[M],
            check: Callable[[M], object] | None = None) -> M:
        """The agent's validated answer; raises :class:`ServiceError` naming the agent and its last answer."""
        request = Request(agent, system, text, tuple(images), model.__name__, wire_schema(model))
        for png in images:
            self.images.setdefault(image_hash(png), png)
        attempts: list[dict[str, Any]] = []
        tic = time.perf_counter()
        current = request
        for reask in range(self.cfg.max_reasks + 1):
            reply = self._send(current, agent)
            try:
                answer = model.model_validate(extract_json(reply.text))
                if check is not None:
                    check(answer)
            except (ValueError, ValidationError) as error:  # json.JSONDecodeError is a ValueError
                problem = " ".join(str(error).split())[:600]
                attempts.append({"answer": reply.text, "rejected": problem})
                log.warning("vlm %s: answer rejected (%s)%s", agent, problem[:200],
                            ", asking again" if reask < self.cfg.max_reasks else "")
                if reask == self.cfg.max_reasks:
                    raise ServiceError(
                        f"vlm {agent} ({self.backend.name}): no valid answer after {reask + 1} tries; last answer "
                        f"{reply.text[:300]!r} was rejected: {problem[:300]}") from None
                self.usage.reasks += 1
                current = request.with_note(
                    f"Your previous answer was rejected ({problem[:300]}). Answer again with only one JSON object "
                    f"that follows the schema {request.schema_name} exactly.")
                continue
            attempts.append({"answer": reply.text})
            self.usage.answers += 1
            self.exchanges.append({
                "agent": agent, "key": request.key(), "system": system, "text": text,
                "images": [image_hash(p) for p in images], "schema_name": request.schema_name,
                "answer": reply.text, "attempts": attempts, "usage": reply.usage,
                "seconds": time.perf_counter() - tic,
            })
            return answer
        raise AssertionError("unreachable")

    def _send(self, request: Request, agent: str) -> Reply:
        """One answer from the backend, retrying transient failures with backoff."""
        for attempt in range(self.cfg.max_retries + 1):
            tic = time.perf_counter()
            try:
                if self.backend.sends_requests:
                    self.usage.requests += 1
                reply = self.backend.send(request)
                self.usage.wait_seconds += time.perf_counter() - tic
                self.usage.prompt_tokens += reply.usage.get("prompt_tokens", 0)
                self.usage.completion_tokens += reply.usage.get("completion_tokens", 0)
                return reply
            except Retryable as error:
                self.usage.wait_seconds += time.perf_counter() - tic
                if attempt == self.cfg.max_retries:
                    raise ServiceError(f"vlm {agent} ({self.backend.name}): {error}; gave up after "
                                       f"{attempt + 1} tries (vlm.max_retries={self.cfg.max_retries})") from None
                wait = min(self.cfg.max_backoff_s, max(self.cfg.backoff_s * 2**attempt, error.retry_after or 0.0))
                log.warning("vlm %s: %s; retrying in %.2f s (%d/%d)", agent, error, wait, attempt + 1,
                            self.cfg.max_retries)
                self.usage.retries += 1
                self.sleep(wait)
                self.usage.wait_seconds += wait
        raise AssertionError("unreachable")

    def transcript(self) -> dict[str, Any]:
        """The record of every exchange (images by hash), in the form a replay reads."""
        return {"version": TRANSCRIPT_VERSION, "backend": self.backend.name, "model": self.cfg.model,
                "exchanges": self.exchanges}
