"""The OpenAI-compatible endpoint as the stages use it: structured output, deadlines, retries, usage.

One `Endpoint` per backend, shared by the requests a service serves at once (it holds no per-call
state). Each chat call:
- asks for the answer's JSON Schema in the form the server understands (`llm.structured`): OpenAI's
  strict `json_schema` response format (OpenAI, vLLM, Ollama, llama.cpp's llama-server), llama.cpp's
  schema-constrained `json_object` (llama-cpp-python's server, llama-server), or none. `auto` probes the
  server once with a one-field schema, remembers the first mode it honours, and a response cache
  records the probe's outcome so a replay needs no server;
- runs within the stage's `Call`: at most `llm.attempts` requests, each timing out after the stage's
  `llm.timeout_s.<stage>` or when the call's deadline comes, whichever is first. A 429 waits its
  Retry-After, a 5xx, a timeout, a refused connection or a body that is not a chat completion waits
  `llm.backoff_s` (doubling), while the deadline allows; a wrong key (401/403) or an unknown model (404)
  is final at once. The SDK's own retries are off: they know nothing of the deadline.
- adapts once to a server that refuses a parameter reasoning models drop (OpenAI's GPT-5 and o-series
  want `max_completion_tokens` for `max_tokens`, and only their default temperature and no seed): the
  request is sent again without it, and the endpoint remembers.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from tsnav.llm.cache import ResponseCache
from tsnav.llm.calls import Call, DeadlineExpired
from tsnav.llm.config import BACKOFF_CAP_S, LLMConfig

PLACEHOLDER_KEY = "sk-no-key-needed"  # what a local server gets when no API key is set
PROBE_SCHEMA = {
    "type": "object",
    "properties": {"ok": {"type": "boolean"}},
    "required": ["ok"],
    "additionalProperties": False,
}
PROBE_MESSAGES = [{"role": "user", "content": 'Answer with the JSON object {"ok": true}.'}]
PROBE_TIMEOUT_S = 60.0
MIN_TRY_S = 1.0  # an attempt with less time than this left is not started

Schema = Callable[[str], dict[str, Any]]  # dialect ("strict" or "full") -> the answer's JSON Schema


class EndpointError(RuntimeError):
    """The endpoint cannot serve this configuration (unreachable, wrong key, unknown model)."""


def response_format(mode: str, name: str, schema: Schema) -> dict[str, Any] | None:
    """The `response_format` request field for a structured-output mode, or None (mode off)."""
    if mode == "json_schema":
        return {
            "type": "json_schema",
            "json_schema": {"name": name, "schema": schema("strict"), "strict": True},
        }
    if mode == "json_object":
        return {"type": "json_object", "schema": schema("full")}
    return None


def _retry_after(exc: Exception) -> float | None:
    response = getattr(exc, "response", None)
    value = response.headers.get("retry-after") if response is not None else None
    try:
        return max(0.0, float(value)) if value is not None else None
    except ValueError:
        return None


class Endpoint:
    """Chat completions against one OpenAI-compatible endpoint and model."""

    def __init__(
        self,
        llm: LLMConfig,
        cache: ResponseCache | None = None,
        client: Any = None,
        name: str = "openai",
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        """Takes the model and base URL from the configuration or the environment (a ValueError without a
        model) and, unless given a client, makes an OpenAI one with the SDK's retries off."""
        self.llm = llm
        self.name = name
        self.model = llm.model or os.environ.get("TSNAV_OPENAI_MODEL") or ""
        if not self.model:
            raise ValueError("the openai backend needs a model: set llm.model (or $TSNAV_OPENAI_MODEL)")
        self.base_url = llm.base_url or os.environ.get("OPENAI_BASE_URL") or None
        self.cache = cache
        self.sleep = sleep
        self._mode: str | None = None if llm.structured == "auto" else llm.structured
        self._probe_lock = threading.Lock()
        self._renamed: dict[str, str] = {}  # parameters this server wants under another name
        self._dropped: set[str] = set()  # parameters this server refuses
        if client is None:
            try:
                import openai
            except ImportError as exc:  # pragma: no cover - a core dependency
                raise RuntimeError("the openai backend needs the `openai` package") from exc
            client = openai.OpenAI(
                base_url=self.base_url,
                api_key=os.environ.get(llm.api_key_env) or PLACEHOLDER_KEY,
                max_retries=0,  # ours, bounded by the call's deadline
            )
        self.client = client

    @property
    def where(self) -> str:
        """The model and endpoint, as error messages name them."""
        return f"model {self.model!r} at {self.base_url or 'OpenAI'}"

    # -- structured output --------------------------------------------------------------------------
    def structured(self) -> str:
        """The structured-output mode in force: configured, or probed once (thread-safe)."""
        if self._mode is None:
            with self._probe_lock:
                if self._mode is None:
                    self._mode = self._probe()
        return self._mode

    def _probe(self) -> str:
        """The first structured-output mode the server honours for a one-field schema, or "off" once a
        plain request is answered; a replay cache gives the recorded outcome and a recording one stores it.
        EndpointError if the server cannot be reached or does not answer."""
        key_args = (self.name, self.model, "structured-probe", PROBE_MESSAGES)
        if self.cache is not None and self.cache.mode == "replay":
            return str(self.cache.fetch(*key_args, call=lambda: None)["mode"])
        mode = "off"
        for candidate in ("json_schema", "json_object"):
            kwargs = self._kwargs(
                PROBE_MESSAGES, 16, response_format(candidate, "probe", lambda _: PROBE_SCHEMA)
            )
            try:
                resp = self._create(kwargs, PROBE_TIMEOUT_S)
            except TimeoutError as exc:
                raise EndpointError(
                    f"{self.where} did not answer a probe within {PROBE_TIMEOUT_S:.0f} s"
                ) from exc
            except _Retryable as exc:
                if exc.unreachable:
                    raise EndpointError(f"{self.where} cannot be reached: {exc}") from exc
                continue  # a refusal of the format, even as a 500 (llama-cpp-python's), means "not this one"
            except RuntimeError:
                continue
            try:
                ok = isinstance(json.loads(resp["text"]).get("ok"), bool)
            except (ValueError, AttributeError):
                ok = False
            if ok:
                mode = candidate
                break
        if mode == "off":  # nothing honoured a format: the endpoint must still answer a plain request
            self._plain_request()
        if self.cache is not None and self.cache.mode == "record":
            self.cache.store(*key_args, {"mode": mode})
        return mode

    def preflight(self) -> dict[str, Any]:
        """What this endpoint serves, or EndpointError in one line: checked before any episode runs."""
        if self.cache is not None and self.cache.mode == "replay":
            return {"model": self.model, "structured": self.structured(), "replay": True}
        mode = self.structured()
        if self.llm.structured != "auto":  # no probe ran: one small request proves the endpoint answers
            self._plain_request()
        return {"model": self.model, "base_url": self.base_url, "structured": mode}

    def _plain_request(self) -> None:
        try:
            self._create(self._kwargs(PROBE_MESSAGES, 4, None), PROBE_TIMEOUT_S)
        except (TimeoutError, _Retryable, RuntimeError) as exc:
            raise EndpointError(f"{self.where} does not answer: {exc}") from exc

    # -- chat ---------------------------------------------------------------------------------------
    def chat(
        self,
        stage: str,
        prompt_id: str,
        messages: list[dict[str, Any]],
        schema: Schema | None,
        call: Call,
        max_tokens: int | None = None,
    ) -> tuple[str, bool]:
        """The reply's text, and whether the token limit cut it; the call is billed (or credited a cache
        hit). Raises TimeoutError when the deadline comes first, RuntimeError when every attempt failed,
        EndpointError when retrying is futile."""
        fmt = None
        if schema is not None:
            call.structured = self.structured()
            fmt = response_format(call.structured, stage, schema)
        limit = max_tokens or self.llm.max_tokens
        kwargs = self._kwargs(messages, limit, fmt)
        settings = {"format": fmt, "max_tokens": limit, "temperature": self.llm.temperature}
        fresh = False

        def request() -> dict[str, Any]:
            nonlocal fresh
            fresh = True
            return self._attempts(stage, kwargs, call)

        if self.cache is not None:
            reply = self.cache.fetch(self.name, self.model, prompt_id, messages, request, settings)
        else:
            reply = request()
        tokens = int(reply.get("input_tokens") or 0), int(reply.get("output_tokens") or 0)
        if fresh:
            call.bill(*tokens, self.llm.price(self.model))
        else:
            call.replayed(*tokens)
        return str(reply.get("text") or ""), reply.get("finish_reason") == "length"

    def _kwargs(self, messages: list[dict[str, Any]], max_tokens: int, fmt: dict | None) -> dict[str, Any]:
        kwargs: dict[str, Any] = {
            "model": self.model,
            "messages": messages,
            "max_tokens": max_tokens,
            "temperature": self.llm.temperature,
            "seed": 0,
        }
        if fmt is not None:
            kwargs["response_format"] = fmt
        return kwargs

    def _attempts(self, stage: str, kwargs: dict[str, Any], call: Call) -> dict[str, Any]:
        """One reply, within the stage's attempts and the call's deadline."""
        t0 = time.monotonic()
        last, timed_out = "no attempt was made", False
        while True:
            left = call.remaining()
            if call.tries >= self.llm.attempts:
                kind = TimeoutError if timed_out else RuntimeError
                raise kind(f"{stage}: {call.tries} attempt(s) failed, the last: {last}")
            if left < MIN_TRY_S:
                raise DeadlineExpired(
                    f"{stage}: its deadline came after {time.monotonic() - t0:.1f} s and {call.tries} "
                    f"attempt(s) (the last: {last})"
                )
            call.tries += 1
            timeout = min(self.llm.stage_timeout(stage), left)
            wait, timed_out = self._backoff(call.tries), False
            try:
                return self._create(kwargs, timeout)
            except EndpointError:
                raise
            except TimeoutError as exc:
                last, wait, timed_out = str(exc), 0.0, True
            except _Retryable as exc:
                last = str(exc)
                wait = exc.retry_after if exc.retry_after is not None else wait
            if wait > 0:
                if wait > call.remaining() - MIN_TRY_S:
                    raise DeadlineExpired(
                        f"{stage}: {last}; waiting {wait:.1f} s more would pass its deadline"
                    )
                self.sleep(wait)

    def _backoff(self, tries: int) -> float:
        return min(self.llm.backoff_s * 2 ** (tries - 1), BACKOFF_CAP_S)

    def _create(self, kwargs: dict[str, Any], timeout: float) -> dict[str, Any]:
        """One HTTP request: {text, input_tokens, output_tokens}; failures sorted into final
        (EndpointError, RuntimeError for a refused request), retryable and TimeoutError."""
        import openai

        sent = self._adapted(kwargs)
        try:
            resp = self.client.with_options(timeout=timeout, max_retries=0).chat.completions.create(**sent)
        except openai.BadRequestError as exc:
            if self._adapt(exc.message or str(exc), sent):
                return self._create(kwargs, timeout)
            raise RuntimeError(f"{self.where} refused the request (400): {exc.message}") from exc
        except openai.APITimeoutError as exc:
            raise TimeoutError(f"no answer within {timeout:.1f} s") from exc
        except openai.AuthenticationError as exc:
            raise EndpointError(
                f"{self.where} refused the API key (401): set the key in ${self.llm.api_key_env}"
            ) from exc
        except openai.PermissionDeniedError as exc:
            raise EndpointError(f"{self.where}: permission denied (403): {exc.message}") from exc
        except openai.NotFoundError as exc:
            raise EndpointError(f"{self.where}: not found (404), check llm.model and llm.base_url") from exc
        except openai.RateLimitError as exc:
            raise _Retryable(f"rate limited (429): {exc.message}", _retry_after(exc)) from exc
        except openai.APIConnectionError as exc:
            raise _Retryable(
                f"cannot reach {self.base_url or 'OpenAI'}: {exc.__cause__ or exc}", unreachable=True
            ) from exc
        except openai.APIStatusError as exc:
            if exc.status_code >= 500:
                raise _Retryable(f"server error ({exc.status_code}): {exc.message}") from exc
            raise RuntimeError(
                f"{self.where} refused the request ({exc.status_code}): {exc.message}"
            ) from exc
        except (openai.APIError, ValueError) as exc:  # a body that is not a chat completion
            raise _Retryable(f"a malformed reply: {type(exc).__name__}: {exc}") from exc
        choices = getattr(resp, "choices", None)
        if not choices or not isinstance(getattr(choices[0].message, "content", None), str):
            raise _Retryable("a reply without an answer (no choices or no content)")
        usage = getattr(resp, "usage", None)
        return {
            "text": choices[0].message.content,
            "finish_reason": getattr(choices[0], "finish_reason", None),
            "input_tokens": int(getattr(usage, "prompt_tokens", 0) or 0),
            "output_tokens": int(getattr(usage, "completion_tokens", 0) or 0),
        }

    def _adapted(self, kwargs: dict[str, Any]) -> dict[str, Any]:
        return {self._renamed.get(k, k): v for k, v in kwargs.items() if k not in self._dropped}

    def _adapt(self, message: str, sent: dict[str, Any]) -> bool:
        """Learns from a 400 that names a parameter this model refuses; True when there is one to fix."""
        text = message.lower()
        if "max_tokens" in sent and "max_completion_tokens" in text:
            self._renamed["max_tokens"] = "max_completion_tokens"
            return True
        for name in ("temperature", "seed"):
            if name in sent and name in text and ("unsupported" in text or "not support" in text):
                self._dropped.add(name)
                return True
        return False


class _Retryable(Exception):
    """A failed attempt worth another: rate limits, server errors, lost connections, malformed bodies."""

    def __init__(self, message: str, retry_after: float | None = None, unreachable: bool = False):
        super().__init__(message)
        self.retry_after = retry_after
        self.unreachable = unreachable
