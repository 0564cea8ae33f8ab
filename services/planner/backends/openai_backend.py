"""The `openai` backend: the three stages answered by a model behind any OpenAI-compatible endpoint,
and the perception service's `mllm` captions of candidate views through the same client.

It uses the official ``openai`` SDK's chat completions, so it talks to OpenAI itself or to a local
server (llama.cpp's ``python -m llama_cpp.server``, vLLM, Ollama...). Each stage renders its versioned
prompt (prompts/*.md) with the request written out as readable text lines, calls the model, and
parses the first JSON object of the reply with the stage's schema. An answer outside the schema gets
ONE retry with the validation error shown to the model; a second bad answer raises SchemaError, so the
planner core's deterministic fallback applies. Transport failures are raised as RuntimeError (and
timeouts as TimeoutError) for the same reason. A caption (`describe`) is plain text, never JSON mode;
an empty one raises SchemaError, so the perception service degrades it the same way.

Configuration comes from the arguments or the environment: ``OPENAI_BASE_URL``, ``TSNAV_OPENAI_MODEL``,
``OPENAI_API_KEY`` (a local server needs no real key; a placeholder is sent). Images of the candidates
are sent as base64 JPEG data URLs only with ``images=True`` (off by default, for text-only models).
An optional ResponseCache (cache.py) wraps the raw chat call, so a replay reproduces the exact raw
text and therefore the same parsed answers and fallbacks.
"""

from __future__ import annotations

import base64
import math
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from tsnav.services.planner.backends.base import (
    Backend,
    BackwardRequest,
    Candidate,
    ForwardRequest,
    NowRequest,
)
from tsnav.services.planner.backends.cache import ResponseCache
from tsnav.services.planner.prompts import PROMPTS, Prompt, load_prompt
from tsnav.services.planner.schemas import (
    BackwardAnswer,
    ForwardAnswer,
    NowAnswer,
    SchemaError,
    extract_json,
    parse_backward,
    parse_forward,
    parse_now,
)

PLACEHOLDER_KEY = "sk-no-key-needed"  # what a local server gets when no OPENAI_API_KEY is set


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):+.0f}°"


def format_candidate(k: int, c: Candidate) -> str:
    """One line per candidate: "2: slightly left (-20°), 2.1 m away: a doorway; room: hallway; ..."."""
    where = f"{c.heading_word} ({_deg(c.heading)})" if c.heading_word else _deg(c.heading)
    parts = [f"{k}: {where}, {c.distance:.1f} m away: {c.description or 'no description'}"]
    if c.room:
        parts.append(f"in the {c.room}")
    if c.leads_to:
        parts.append(f"leads into the {c.leads_to}")
    if c.objects:
        parts.append(
            "objects: " + ", ".join(f"{o.name} ({o.distance:.1f} m, {_deg(o.heading)})" for o in c.objects)
        )
    return "; ".join(parts)


def format_candidates(cands: tuple[Candidate, ...]) -> str:
    return "\n".join(format_candidate(k, c) for k, c in enumerate(cands)) or "none"


def format_lines(lines: tuple[str, ...]) -> str:
    return "none" if not lines else "\n" + "\n".join(f"{k}. {s}" for k, s in enumerate(lines, 1))


def encode_jpeg(image: np.ndarray, size: int = 512, quality: int = 85) -> str:
    """An (H, W, 3) RGB uint8 image as a base64 JPEG data URL, its longer side at most ``size``."""
    import cv2

    img = np.ascontiguousarray(image)
    h, w = img.shape[:2]
    scale = size / max(h, w)
    if scale < 1:
        img = cv2.resize(
            img, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA
        )
    ok, buf = cv2.imencode(".jpg", img[..., ::-1].copy(), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("the candidate image could not be encoded as JPEG")
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


class OpenAIBackend(Backend):
    name = "openai"

    def __init__(
        self,
        model: str | None = None,
        base_url: str | None = None,
        api_key: str | None = None,
        *,
        timeout: float = 60.0,
        max_retries: int = 2,
        json_mode: bool = True,
        images: bool = False,
        image_size: int = 512,
        image_detail: str = "low",
        max_tokens: int = 512,
        temperature: float = 0.0,
        seed: int | None = 0,
        prices: Mapping[str, tuple[float, float]] | None = None,
        cache: ResponseCache | None = None,
        client: Any = None,
    ) -> None:
        self.model = model or os.environ.get("TSNAV_OPENAI_MODEL")
        if not self.model:
            raise ValueError("the openai backend needs a model (argument or TSNAV_OPENAI_MODEL)")
        self.base_url = base_url or os.environ.get("OPENAI_BASE_URL") or None
        self.json_mode = json_mode
        self.images = images
        self.image_size = image_size
        self.image_detail = image_detail
        self.max_tokens = max_tokens
        self.temperature = temperature
        self.seed = seed
        self.prices = dict(prices or {})  # model -> (USD per 1k input tokens, per 1k output tokens)
        self.cache = cache
        self.calls = 0  # chat calls that reached the SDK (cache hits excluded), over the backend's life
        self.last_calls = 0  # the same, for the latest stage
        self.last_input_tokens = 0
        self.last_output_tokens = 0
        self.last_cost_usd: float | None = None
        self.last_text: str | None = None  # the latest raw reply
        self._json_ok = json_mode  # turned off once if the server rejects response_format
        self._prompts: dict[str, Prompt] = {s: load_prompt(s) for s in PROMPTS}
        if client is None:
            try:
                import openai
            except ImportError as exc:  # not a core dependency: only this backend needs it
                raise RuntimeError(
                    "the openai backend needs the `openai` package (pip install openai)"
                ) from exc
            client = openai.OpenAI(
                base_url=self.base_url,
                api_key=api_key or os.environ.get("OPENAI_API_KEY") or PLACEHOLDER_KEY,
                timeout=timeout,
                max_retries=max_retries,  # the SDK's own retries, with backoff, on 429/5xx and timeouts
            )
        self.client = client

    def prompt_id(self, stage: str) -> str:
        return self._prompts[stage].id

    # -- the stages --------------------------------------------------------------------------------

    def forward(self, request: ForwardRequest) -> ForwardAnswer:
        views = ""
        if request.initial_candidates:
            views = "Initial views around the agent:\n" + format_candidates(request.initial_candidates)
        return self._ask(
            "forward",
            {"instruction": request.instruction, "initial_views": views},
            request.initial_candidates,
            parse_forward,
        )

    def now(self, request: NowRequest) -> NowAnswer:
        values = {
            "sub_instruction": request.sub_instruction,
            "landmarks": ", ".join(request.landmarks) or "none",
            "next_sub_instruction": request.next_sub_instruction or "none (this is the last one)",
            "history": format_lines(request.history),
            "candidates": format_candidates(request.candidates),
        }
        n = len(request.candidates)
        return self._ask("now", values, request.candidates, lambda d: parse_now(d, n))

    def backward(self, request: BackwardRequest) -> BackwardAnswer:
        current = request.current
        if request.current_landmarks:
            current += f" (its landmarks: {', '.join(request.current_landmarks)})"
        steps = []
        for k, s in enumerate(request.replay, 1):
            line = f"{k}. turned {s.turn_deg:+.0f}°, walked {s.distance_m:.1f} m"
            if s.sub_goal is not None:
                line += f" (following sub-instruction {s.sub_goal + 1})"
            if s.room:
                line += f", in the {s.room}"
            line += f": {s.seen or 'nothing described'}"
            if s.objects:
                line += f"; objects: {', '.join(s.objects)}"
            steps.append(line)
        values = {
            "finished": "; ".join(request.finished) or "none",
            "current": current,
            "replay": "\n".join(steps) or "(no steps yet)",
        }
        return self._ask("backward", values, (), parse_backward)

    def describe(
        self, image: np.ndarray, heading_word: str, distance: float, max_tokens: int | None = None
    ) -> str:
        """A short caption of one candidate's (H, W, 3) uint8 view: objects, colours, room, doorways.

        The image is sent only with ``images=True``, as for the stages. Whitespace is collapsed; an
        empty caption raises SchemaError (the caller degrades to another description).
        """
        prompt = self._prompts["describe"]
        system, user = prompt.render(heading_word=heading_word, distance=f"{distance:.1f}")
        content: str | list[dict[str, Any]] = user
        if self.images:
            content = [{"type": "text", "text": user}, self._image_part(image)]
        self._start_stage()
        text = self._chat(
            prompt.id,
            [{"role": "system", "content": system}, {"role": "user", "content": content}],
            json_mode=False,
            max_tokens=max_tokens,
        )
        caption = " ".join(text.split())
        if not caption:
            raise SchemaError("the caption is empty")
        return caption

    # -- the calls ---------------------------------------------------------------------------------

    def _image_part(self, image: np.ndarray) -> dict[str, Any]:
        return {
            "type": "image_url",
            "image_url": {"url": encode_jpeg(image, self.image_size), "detail": self.image_detail},
        }

    def _user_content(self, user: str, cands: tuple[Candidate, ...]) -> str | list[dict[str, Any]]:
        with_images = [(k, c) for k, c in enumerate(cands) if c.image is not None] if self.images else []
        if not with_images:
            return user
        content: list[dict[str, Any]] = [{"type": "text", "text": user}]
        for k, c in with_images:
            content.append({"type": "text", "text": f"The view towards candidate {k}:"})
            content.append(self._image_part(c.image))
        return content

    def _start_stage(self) -> None:
        self.last_calls = self.last_input_tokens = self.last_output_tokens = 0
        self.last_cost_usd = 0.0 if self.model in self.prices else None

    def _ask(self, stage: str, values: dict[str, str], cands, parse: Callable[[dict], Any]):
        prompt = self._prompts[stage]
        system, user = prompt.render(**values)
        messages: list[dict[str, Any]] = [
            {"role": "system", "content": system},
            {"role": "user", "content": self._user_content(user, cands)},
        ]
        self._start_stage()
        text = self._chat(prompt.id, messages)
        try:
            return parse(extract_json(text))
        except SchemaError as exc:
            messages = [
                *messages,
                {"role": "assistant", "content": text},
                {"role": "user", "content": f"Your answer was invalid: {exc}. Answer again with JSON only."},
            ]
        text = self._chat(prompt.id, messages)
        return parse(extract_json(text))  # a second bad answer raises SchemaError: the core falls back

    def _chat(
        self,
        prompt_id: str,
        messages: list[dict[str, Any]],
        json_mode: bool = True,
        max_tokens: int | None = None,
    ) -> str:
        fresh = False

        def call() -> dict[str, Any]:
            nonlocal fresh
            fresh = True
            return self._raw_chat(messages, json_mode, max_tokens or self.max_tokens)

        if self.cache is not None:
            response = self.cache.fetch(self.name, self.model, prompt_id, messages, call)
        else:
            response = call()
        self.last_input_tokens += int(response.get("input_tokens") or 0)
        self.last_output_tokens += int(response.get("output_tokens") or 0)
        if fresh and self.last_cost_usd is not None:
            p_in, p_out = self.prices[self.model]
            self.last_cost_usd += (
                (response.get("input_tokens") or 0) * p_in + (response.get("output_tokens") or 0) * p_out
            ) / 1000
        self.last_text = response.get("text") or ""
        return self.last_text

    def _raw_chat(self, messages: list[dict[str, Any]], json_mode: bool, max_tokens: int) -> dict[str, Any]:
        """One chat completion: {"text", "input_tokens", "output_tokens"}, or RuntimeError/TimeoutError."""
        import openai

        kwargs: dict[str, Any] = {
            "model": self.model,
            "messages": messages,
            "max_tokens": max_tokens,
            "temperature": self.temperature,
        }
        if self.seed is not None:
            kwargs["seed"] = self.seed
        while True:
            if json_mode and self._json_ok:
                kwargs["response_format"] = {"type": "json_object"}
            else:
                kwargs.pop("response_format", None)
            self.calls += 1
            self.last_calls += 1
            try:
                resp = self.client.chat.completions.create(**kwargs)
                break
            except openai.BadRequestError as exc:
                if "response_format" in kwargs:  # the server may not know it: plain text from now on
                    self._json_ok = False
                    continue
                raise RuntimeError(f"the model endpoint refused the request: {exc}") from exc
            except openai.APITimeoutError as exc:
                raise TimeoutError(f"the model endpoint timed out: {exc}") from exc
            except openai.APIError as exc:
                raise RuntimeError(f"the model endpoint failed: {type(exc).__name__}: {exc}") from exc
        if not resp.choices:
            raise RuntimeError("the model endpoint answered no choices")
        usage = getattr(resp, "usage", None)
        return {
            "text": resp.choices[0].message.content or "",
            "input_tokens": int(getattr(usage, "prompt_tokens", 0) or 0),
            "output_tokens": int(getattr(usage, "completion_tokens", 0) or 0),
        }
