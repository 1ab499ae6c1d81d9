"""The servers the agents can talk to: Gemini (google-genai), any OpenAI-compatible endpoint (httpx), a replay.

Every backend turns a :class:`~meshon.vlm.client.Request` into the server's wire format, raises
:class:`~meshon.vlm.client.Retryable` for what is worth retrying and :class:`ServiceError` for
what is not (a refused key, an unknown model). Keys are read from the environment variable named
by ``vlm.api_key_env`` when the backend is made, kept on the backend only, and scrubbed from any
server text that reaches an error message.
"""

import base64
import json
import os
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from meshon.core.errors import ConfigError, InputError, ServiceError
from meshon.vlm.client import Reply, Request, Retryable, parse_retry_after
from meshon.vlm.config import VLMConfig

RETRY_STATUS = {408, 409, 425, 429, 500, 502, 503, 504}
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1", "0.0.0.0"}


def is_local(url: str | None) -> bool:
    return bool(url) and (urlparse(url).hostname or "") in LOCAL_HOSTS


def api_key(cfg: VLMConfig) -> str | None:
    """The key from ``$<vlm.api_key_env>``; a hosted server without one is a configuration error."""
    key = os.environ.get(cfg.api_key_env) if cfg.api_key_env else None
    needs_key = cfg.backend in ("gemini", "openai") and not is_local(cfg.base_url)
    if not key and needs_key:
        where = f"${cfg.api_key_env}" if cfg.api_key_env else "an environment variable named by vlm.api_key_env"
        raise ConfigError(f"vlm={cfg.backend} ({cfg.base_url or 'Google'}) needs an API key in {where}; export it, "
                          f"or point vlm.base_url at a local server, or run offline with init.orientation=search")
    return key or None


def _scrub(text: str, secret: str | None) -> str:
    text = " ".join(text.split())[:300]
    return text.replace(secret, "***") if secret else text


class OpenAIBackend:
    """An OpenAI-compatible ``/chat/completions`` endpoint (vLLM, Ollama, LM Studio, OpenAI) with structured output."""

    sends_requests = True

    def __init__(self, cfg: VLMConfig):
        import httpx

        self.cfg = cfg
        self._key = api_key(cfg)
        self.name = f"openai-compatible server {cfg.base_url}, model {cfg.model}"
        headers = {"Authorization": f"Bearer {self._key}"} if self._key else {}
        self._client = httpx.Client(base_url=str(cfg.base_url).rstrip("/") + "/", headers=headers,
                                    timeout=cfg.timeout_s)

    def payload(self, request: Request) -> dict[str, Any]:
        images = [{"type": "image_url", "image_url": {"url": "data:image/png;base64," + base64.b64encode(p).decode()}}
                  for p in request.images]
        return {
            "model": self.cfg.model,
            "messages": [{"role": "system", "content": request.system},
                         {"role": "user", "content": [{"type": "text", "text": request.text}, *images]}],
            "temperature": self.cfg.temperature,
            "max_tokens": self.cfg.max_output_tokens,
            "response_format": {"type": "json_schema", "json_schema": {
                "name": request.schema_name, "schema": request.schema, "strict": True}},
        }

    def send(self, request: Request) -> Reply:
        import httpx

        try:
            response = self._client.post("chat/completions", json=self.payload(request))
        except httpx.TimeoutException:
            raise Retryable(f"no answer within vlm.timeout_s={self.cfg.timeout_s:g} s") from None
        except httpx.TransportError as error:
            raise Retryable(f"cannot reach {self.cfg.base_url} ({type(error).__name__})") from None
        if response.status_code in RETRY_STATUS:
            raise Retryable(f"HTTP {response.status_code}", parse_retry_after(response.headers.get("retry-after")))
        if response.status_code != 200:
            raise ServiceError(f"vlm: {self.name} answered HTTP {response.status_code}: "
                               f"{_scrub(response.text, self._key)}")
        try:
            body = response.json()
            message = body["choices"][0]["message"]
            text = message.get("content") or ""
        except (ValueError, KeyError, IndexError, TypeError):
            return Reply(response.text)  # not a chat completion: handed on as a malformed answer
        usage = body.get("usage") or {}
        return Reply(text, {k: int(usage[k]) for k in ("prompt_tokens", "completion_tokens")
                            if isinstance(usage.get(k), int)})


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema with every ``$ref`` to ``$defs`` replaced by its definition (for servers without $ref)."""
    defs = schema.get("$defs", {})

    def resolve(node: Any) -> Any:
        if isinstance(node, dict):
            if "$ref" in node:
                return resolve(defs[node["$ref"].rsplit("/", 1)[-1]])
            return {k: resolve(v) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [resolve(v) for v in node]
        return node

    return resolve(schema)


def _http_errors() -> tuple[tuple[type[BaseException], ...], tuple[type[BaseException], ...]]:
    """(timeout, transport) exception classes of httpx and of httpx2, the fork newer google-genai uses."""
    import importlib

    timeouts: list[type[BaseException]] = []
    transports: list[type[BaseException]] = []
    for name in ("httpx", "httpx2"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        timeouts.append(module.TimeoutException)
        transports.append(module.TransportError)
    return tuple(timeouts), tuple(transports)


class GeminiBackend:
    """Google's Gemini API through the ``google-genai`` SDK, JSON output constrained by the answer's schema."""

    sends_requests = True

    def __init__(self, cfg: VLMConfig):
        try:
            from google import genai
            from google.genai import types
        except ImportError:
            raise ConfigError("vlm=gemini needs the google-genai package: pip install 'meshon[vlm]' "
                              "(or pip install google-genai)") from None
        self.cfg, self._types = cfg, types
        self._key = api_key(cfg)
        self.name = f"gemini {cfg.model}" + (f" at {cfg.base_url}" if cfg.base_url else "")
        options = types.HttpOptions(base_url=cfg.base_url, timeout=int(cfg.timeout_s * 1000),
                                    retry_options=types.HttpRetryOptions(attempts=1))  # retries are ours
        self._client = genai.Client(api_key=self._key or "none", http_options=options)

    def send(self, request: Request) -> Reply:
        from google.genai import errors

        timeouts, transports = _http_errors()
        types = self._types
        parts = [types.Part.from_text(text=request.text)]
        parts += [types.Part.from_bytes(data=p, mime_type="image/png") for p in request.images]
        config = types.GenerateContentConfig(
            system_instruction=request.system, temperature=self.cfg.temperature,
            max_output_tokens=self.cfg.max_output_tokens, response_mime_type="application/json",
            response_json_schema=inline_refs(request.schema))
        try:
            response = self._client.models.generate_content(
                model=self.cfg.model, contents=[types.Content(role="user", parts=parts)], config=config)
        except timeouts:
            raise Retryable(f"no answer within vlm.timeout_s={self.cfg.timeout_s:g} s") from None
        except transports as error:
            raise Retryable(f"cannot reach {self.cfg.base_url or 'Gemini'} ({type(error).__name__})") from None
        except errors.APIError as error:
            if error.code in RETRY_STATUS:
                raise Retryable(f"HTTP {error.code}", _gemini_retry_after(error)) from None
            raise ServiceError(f"vlm: {self.name} answered HTTP {error.code}: "
                               f"{_scrub(str(error.message or error), self._key)}") from None
        meta = response.usage_metadata
        usage = {}
        if meta is not None:
            usage = {k: int(v) for k, v in (("prompt_tokens", meta.prompt_token_count),
                                             ("completion_tokens", meta.candidates_token_count)) if v is not None}
        try:
            text = response.text or ""
        except ValueError:  # no candidate text (blocked): a malformed answer
            text = ""
        return Reply(text, usage)


def _gemini_retry_after(error: Any) -> float | None:
    """Retry-After header, else the ``RetryInfo.retryDelay`` ("12s") Google puts in a 429's details."""
    response = getattr(error, "response", None)
    headers = getattr(response, "headers", None)
    if headers is not None and headers.get("retry-after"):
        return parse_retry_after(headers.get("retry-after"))
    details = (error.details or {}).get("error", {}).get("details", []) if isinstance(error.details, dict) else []
    for detail in details:
        delay = detail.get("retryDelay") if isinstance(detail, dict) else None
        if isinstance(delay, str) and delay.endswith("s"):
            try:
                return float(delay[:-1])
            except ValueError:
                return None
    return None


class ReplayBackend:
    """Answers from a recorded transcript: by the request's content hash, else the same agent's next answer in order.

    The fallback (with a warning in the transcript's "replay" field) lets a transcript recorded on
    another machine, whose renders differ in a few pixels, still replay.
    """

    sends_requests = False

    def __init__(self, cfg: VLMConfig):
        path = Path(str(cfg.transcript)).expanduser()
        try:
            data = json.loads(path.read_text())
            exchanges = data["exchanges"]
            self._by_key = {e["key"]: e["answer"] for e in exchanges}
            self._by_agent: dict[str, list[str]] = {}
            for e in exchanges:
                self._by_agent.setdefault(e["agent"], []).append(e["answer"])
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise InputError(f"{path}: not a readable VLM transcript ({type(error).__name__}: {error})") from None
        self.name = f"replay of {path}"
        self._seen: dict[str, int] = {}
        self.unmatched = 0  # answers found by order, not by content

    def send(self, request: Request) -> Reply:
        n = self._seen.get(request.agent, 0)
        self._seen[request.agent] = n + 1
        if request.key() in self._by_key:
            return Reply(self._by_key[request.key()])
        answers = self._by_agent.get(request.agent, [])
        if n >= len(answers):
            raise ServiceError(f"vlm {request.agent}: {self.name} has no answer for request {n + 1} of this agent "
                               f"(it recorded {len(answers)}); record a new transcript with a live backend")
        self.unmatched += 1
        return Reply(answers[n])


def make_backend(cfg: VLMConfig) -> Any:
    """The backend ``vlm.backend`` names."""
    backends = {"openai": OpenAIBackend, "gemini": GeminiBackend, "replay": ReplayBackend}
    if cfg.backend not in backends:
        raise ConfigError(f"vlm.backend must be one of {sorted(backends)}, got {cfg.backend!r}")
    return backends[cfg.backend](cfg)
