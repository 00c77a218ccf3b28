# Recognize (paper §3.2): LLM reward generation and the reward-program gate
# Presets only: every default, with its reason, is a field of RecognizeConfig
# (robohorizon_nodes/recognize/config.py); a preset overrides some of them.
presets:
  cpu: {}
  paper:
    backend: openai                # model: gpt-4o, the default
    max_attempts: 5
  local_llm:
    # A model served by `python -m llama_cpp.server` (docs/local_llm.md); any non-empty key works.
    backend: openai
    base_url: http://127.0.0.1:8000/v1
    model: local
    api_key_env: ROBOHORIZON_LOCAL_LLM_KEY
    max_attempts: 5
    max_tokens: 1200
    # Measured with Qwen2.5-Coder-1.5B (docs/local_llm.md): at temperature 0 every retry repeated the rejected
    # program; the one gated program came at 0.7.
    temperature: 0.7
