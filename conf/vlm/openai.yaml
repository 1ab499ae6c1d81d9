# Any OpenAI-compatible chat-completions server with image input: vLLM, Ollama, LM Studio, OpenAI.
#   vllm serve Qwen/Qwen2.5-VL-7B-Instruct --port 8000
#   python -m flows.compose example=glasses_head_hubs init.orientation=vlm vlm=openai \
#       vlm.base_url=http://127.0.0.1:8000/v1 vlm.model=Qwen/Qwen2.5-VL-7B-Instruct
# Answers are constrained by each agent's JSON schema (response_format json_schema, strict).
defaults:
  - schema
  - _self_

backend: openai
model: gpt-4o
base_url: http://127.0.0.1:8000/v1   # vLLM's default; Ollama: http://127.0.0.1:11434/v1; OpenAI: https://api.openai.com/v1
api_key_env: OPENAI_API_KEY    # unset is fine for a local server (127.0.0.1 / localhost)
transcript: null
temperature: 0.0
max_output_tokens: 4096
timeout_s: 120.0
max_retries: 6
backoff_s: 2.0
max_backoff_s: 60.0
max_reasks: 2
