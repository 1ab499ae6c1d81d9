# Google Gemini through the google-genai SDK (pip install 'meshon[vlm]'); key in $GEMINI_API_KEY.
#   python -m flows.compose example=glasses_head_hubs init.orientation=vlm vlm=gemini
defaults:
  - schema
  - _self_

backend: gemini
model: gemini-2.5-flash
base_url: null                 # null = Google's endpoint
api_key_env: GEMINI_API_KEY    # the variable's NAME: the key itself never enters a config, log or artifact
transcript: null
temperature: 0.0
max_output_tokens: 4096
timeout_s: 120.0
max_retries: 6                 # timeouts and 408/429/5xx
backoff_s: 2.0                 # 2, 4, 8, ... s (a longer Retry-After wins)
max_backoff_s: 60.0
max_reasks: 2                  # malformed or schema-invalid answers asked again, then the run fails
