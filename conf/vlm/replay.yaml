# Answers from a recorded transcript, no network: the transcript.json an earlier run's initialize stage wrote
# (in its stage folder, <store>/stages/initialize/<key>/, and in the output folder).
#   python -m flows.compose example=glasses_head_hubs init.orientation=vlm vlm=replay vlm.transcript=path/to/transcript.json
defaults:
  - schema
  - _self_

backend: replay
model: replay
base_url: null
api_key_env: null
transcript: ???
temperature: 0.0
max_output_tokens: 4096
timeout_s: 120.0
max_retries: 0
backoff_s: 1.0
max_backoff_s: 1.0
max_reasks: 0
