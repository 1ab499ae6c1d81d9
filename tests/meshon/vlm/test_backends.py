"""Both HTTP backends against a real server on 127.0.0.1: rate limits, timeouts, malformed and invalid answers."""

import base64
import json
import time

import pytest

from benchmarks.vlm_oracle import scorer_answer
from meshon.core.errors import ConfigError, ServiceError
from meshon.vlm.backends import GeminiBackend, OpenAIBackend, ReplayBackend, api_key
from meshon.vlm.client import AgentSession
from meshon.vlm.config import VLMConfig
from meshon.vlm.schemas import MaterialAnswer, ScorerAnswer
from tests.meshon.vlm.server import ScriptedVLM

KEY = "sk-test-4f9c2a7be1"  # must never show up anywhere but the Authorization / x-goog-api-key header
GOOD = json.dumps({"E": 5.0e3, "nu": 0.3, "mu": 1.9e3})
PNG = b"\x89PNG\r\n\x1a\n-not-really"


def config(backend: str, url: str, **kw) -> VLMConfig:
    values = dict(backend=backend, model="test-model", base_url=url, api_key_env="MESHON_TEST_KEY", transcript=None,
                  temperature=0.0, max_output_tokens=256, timeout_s=2.0, max_retries=3, backoff_s=0.01,
                  max_backoff_s=5.0, max_reasks=2)
    return VLMConfig(**{**values, **kw})


@pytest.fixture(autouse=True)
def key(monkeypatch):
    monkeypatch.setenv("MESHON_TEST_KEY", KEY)


def session(backend_name: str, server: ScriptedVLM, **kw) -> AgentSession:
    if backend_name == "openai":
        cfg = config("openai", server.openai_url, **kw)
        return AgentSession(OpenAIBackend(cfg), cfg)
    cfg = config("gemini", server.root_url, **kw)
    return AgentSession(GeminiBackend(cfg), cfg)


BACKENDS = ["openai", "gemini"]


@pytest.mark.parametrize("name", BACKENDS)
def test_rate_limit_then_success_honours_retry_after(name):
    with ScriptedVLM(lambda s, t: GOOD, [("status", 429, {"Retry-After": "0.6"}), ("status", 503)]) as server:
        s = session(name, server)
        tic = time.perf_counter()
        answer = s.ask("material_verifier", "sys", "text", [PNG], MaterialAnswer)
        waited = time.perf_counter() - tic
    assert answer.E == 5.0e3
    assert len(server.requests) == 3 and s.usage.retries == 2 and s.usage.requests == 3
    assert waited >= 0.6  # the server's Retry-After, not our 0.01 s backoff
    assert s.usage.prompt_tokens == 100 and s.usage.completion_tokens == 20  # the last reply's usage
    header = "authorization" if name == "openai" else "x-goog-api-key"
    assert KEY in {k.lower(): v for k, v in server.requests[-1]["headers"].items()}[header]


@pytest.mark.parametrize("name", BACKENDS)
def test_timeout_is_retried_then_fails_clearly(name):
    with ScriptedVLM(lambda s, t: GOOD, [("sleep", 1.5)]) as server:
        s = session(name, server, timeout_s=0.5)
        assert s.ask("material_verifier", "sys", "text", [], MaterialAnswer).nu == 0.3
        assert s.usage.retries == 1
    with ScriptedVLM(lambda s, t: GOOD, [("sleep", 1.0)] * 3) as server:
        s = session(name, server, timeout_s=0.3, max_retries=1)
        with pytest.raises(ServiceError, match=r"material_verifier .*timeout_s=0.3.*gave up after 2 tries"):
            s.ask("material_verifier", "sys", "text", [], MaterialAnswer)


@pytest.mark.parametrize("name", BACKENDS)
def test_malformed_and_schema_invalid_answers_are_asked_again(name):
    invalid = json.dumps({"view_analysis": [{"view_pair": 0, "visible_face": "sideways", "projected_up": "up",
                                             "face_confidence": 0.5, "up_confidence": 0.5, "reason": "x"}]})
    missing_view = json.dumps({"view_analysis": scorer_answer([])["view_analysis"]})
    from meshon.vlm.labels import ViewLabel

    good = json.dumps(scorer_answer([ViewLabel("front", "up")] * 2))
    script = [("text", "Sure! Here is the answer: {oops"), ("text", invalid), ("text", missing_view)]
    with ScriptedVLM(lambda s, t: good, script) as server:
        s = session(name, server, max_reasks=3)
        answer = s.ask("scorer_target", "sys", "text", [PNG, PNG], ScorerAnswer, lambda a: a.for_views(2))
    assert [v.visible_face for v in answer.view_analysis] == ["front", "front"]
    assert s.usage.reasks == 3 and len(server.requests) == 4
    assert "previous answer was rejected" in json.dumps(server.requests[-1]["body"])
    exchange = s.exchanges[-1]
    assert [("rejected" in a) for a in exchange["attempts"]] == [True, True, True, False]


@pytest.mark.parametrize("name", BACKENDS)
def test_persistently_invalid_answer_fails_naming_agent_and_answer(name):
    with ScriptedVLM(lambda s, t: '{"E": "stiff"}') as server:
        s = session(name, server, max_reasks=1)
        with pytest.raises(ServiceError, match=r"vlm material_verifier .*no valid answer after 2 tries; last answer "
                                               r"'\{\"E\": \"stiff\"\}'"):
            s.ask("material_verifier", "sys", "text", [], MaterialAnswer)
        assert len(server.requests) == 2


def test_openai_request_is_standard_structured_output():
    with ScriptedVLM(lambda s, t: GOOD) as server:
        s = session("openai", server)
        s.ask("material_verifier", "be a materials expert", "infer", [PNG], MaterialAnswer)
    request = server.requests[0]
    assert request["path"] == "/v1/chat/completions"
    body = request["body"]
    assert body["model"] == "test-model"
    fmt = body["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["strict"] is True
    schema = fmt["json_schema"]["schema"]
    assert schema["additionalProperties"] is False and set(schema["required"]) == {"E", "nu", "mu"}
    image = body["messages"][1]["content"][1]["image_url"]["url"]
    assert base64.b64decode(image.removeprefix("data:image/png;base64,")) == PNG


@pytest.mark.parametrize("name", BACKENDS)
def test_refused_key_fails_at_once_without_the_key(name):
    with ScriptedVLM(lambda s, t: GOOD, [("status", 401)]) as server:
        s = session(name, server)
        with pytest.raises(ServiceError, match="HTTP 401") as error:
            s.ask("describer", "sys", "text", [], MaterialAnswer)
        assert len(server.requests) == 1 and KEY not in str(error.value)


def test_key_is_required_for_hosted_servers_only(monkeypatch):
    monkeypatch.delenv("MESHON_TEST_KEY")
    assert api_key(config("openai", "http://127.0.0.1:9/v1")) is None
    with pytest.raises(ConfigError, match=r"\$MESHON_TEST_KEY"):
        api_key(config("openai", "https://api.openai.com/v1"))
    with pytest.raises(ConfigError, match="GEMINI"):
        api_key(config("gemini", None, api_key_env="GEMINI_KEY_FOR_TEST_UNSET".replace("KEY", "GEMINI")))


def test_unreachable_server_is_a_clear_failure():
    s = AgentSession(OpenAIBackend(config("openai", "http://127.0.0.1:9/v1", max_retries=1)),
                     config("openai", "http://127.0.0.1:9/v1", max_retries=1))
    with pytest.raises(ServiceError, match=r"cannot reach http://127.0.0.1:9/v1"):
        s.ask("describer", "sys", "text", [], MaterialAnswer)


def test_transcript_replays_without_network(tmp_path):
    with ScriptedVLM(lambda s, t: GOOD) as server:
        s = session("openai", server)
        s.ask("material_verifier", "sys", "text", [PNG], MaterialAnswer)
    transcript = tmp_path / "transcript.json"
    transcript.write_text(json.dumps(s.transcript()))
    assert KEY not in transcript.read_text()
    cfg = config("replay", None, transcript=str(transcript))
    replay = AgentSession(ReplayBackend(cfg), cfg)
    assert replay.ask("material_verifier", "sys", "text", [PNG], MaterialAnswer).E == 5.0e3
    assert replay.usage.requests == 0 and replay.usage.answers == 1
    with pytest.raises(ServiceError, match="has no answer for request 1 of this agent"):
        replay.ask("describer", "sys", "text", [], MaterialAnswer)
