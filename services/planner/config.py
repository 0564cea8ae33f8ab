"""Planner and judge settings: the `[planner]` and `[judge]` sections of the configuration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def _help(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class LLMConfig:
    """The OpenAI-compatible endpoint (GPT-5/4o, vLLM, Ollama, llama.cpp, LM Studio) of the `openai` backend."""

    model: str = _help("model name; empty: $TSNAV_OPENAI_MODEL", "")
    base_url: str = _help("endpoint, e.g. http://127.0.0.1:8080/v1; empty: $OPENAI_BASE_URL or OpenAI's", "")
    api_key_env: str = _help(
        "environment variable holding the API key (never put keys in files)", "OPENAI_API_KEY"
    )
    timeout_s: float = _help("seconds per model call", 60.0)
    max_retries: int = _help("SDK retries with backoff on 429 and 5xx", 2)
    json_mode: bool = _help("ask for response_format json_object (dropped if the server refuses)", True)
    images: bool = _help("send candidate views as base64 JPEG data URLs (multimodal models)", False)
    image_size: int = _help("longest side of a sent image, pixels", 512)
    image_detail: str = _help("image detail hint: low, high or auto", "low")
    max_tokens: int = _help("answer length limit", 512)
    temperature: float = _help("sampling temperature", 0.0)
    cache: str = _help("response cache: off, record (call and store) or replay (no model calls)", "off")
    cache_dir: str = _help("where the response cache lives", "~/.cache/tsnav/llm")


@dataclass(frozen=True)
class PlannerConfig:
    forward_backend: str = _help(
        "reasoner for look forward: rules (offline, deterministic) or openai", "rules"
    )
    now_backend: str = _help("reasoner for look now: rules or openai", "rules")
    max_candidates: int = _help("candidates a look-now request may carry; more is a bad request", 12)
    max_instruction_words: int = _help("longer instructions are refused with a bad_request error", 5000)


@dataclass(frozen=True)
class JudgeConfig:
    backend: str = _help("reasoner for look backward: rules (offline, deterministic) or openai", "rules")
    max_replay: int = _help("replay steps kept (the most recent); older ones are dropped and counted", 200)
