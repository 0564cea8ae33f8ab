"""The model path every model-backed stage shares (planner, judge, the mllm describer): stage requests and
answers, their JSON Schemas, versioned prompts, the OpenAI-compatible endpoint with structured output,
deadlines and retries, the response cache, and the call records that bill tokens and dollars."""
