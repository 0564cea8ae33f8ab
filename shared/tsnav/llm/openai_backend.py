"""The `openai` backend: the three stages, and the mllm describer's captions, answered by a model behind
any OpenAI-compatible endpoint (OpenAI, vLLM, Ollama, llama.cpp) through `client.Endpoint`.

Each stage renders its versioned prompt (prompts/*.md) with the request written out as readable text
lines and the answer's JSON Schema, asks the endpoint in the structured-output mode it honours, and
parses the first JSON object of the reply. Schema-valid is not yet correct, so the parsers keep their
semantic checks (a choice among the candidates offered, a distance in range, a stay that completes);
an answer failing them gets ONE retry quoting the error, within the stage's attempts, and then
SchemaError, so the service's deterministic fallback applies and is recorded. Transport failures
reach the service as RuntimeError and deadlines as TimeoutError, for the same reason.

With ``llm.images`` the candidate views go as base64 JPEG image parts of the one user message (look
now, and the describer's one call per step). A ResponseCache wraps each raw request, so a replay
reproduces the exact text, and so the same answers, retries and fallbacks, with no server.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tsnav.llm.cache import ResponseCache
from tsnav.llm.calls import Call
from tsnav.llm.client import Endpoint
from tsnav.llm.config import LLMConfig
from tsnav.llm.prompts import PROMPTS, Prompt, load_prompt
from tsnav.llm.schemas import (
    BackwardAnswer,
    ForwardAnswer,
    NowAnswer,
    SchemaError,
    answer_schema,
    extract_json,
    parse_backward,
    parse_captions,
    parse_forward,
    parse_now,
)
from tsnav.llm.stages import Backend, BackwardRequest, Candidate, ForwardRequest, NowRequest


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
    """The candidates, one `format_candidate` line each, or "none"."""
    return "\n".join(format_candidate(k, c) for k, c in enumerate(cands)) or "none"


def format_lines(lines: tuple[str, ...]) -> str:
    """The lines numbered from 1, starting on a new line, or "none"."""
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

    def __init__(self, llm: LLMConfig, cache: ResponseCache | None = None, client: Any = None) -> None:
        self.llm = llm
        self.endpoint = Endpoint(llm, cache, client, self.name)
        self.model = self.endpoint.model
        self._prompts: dict[str, Prompt] = {s: load_prompt(s) for s in PROMPTS}

    @classmethod
    def from_config(cls, llm: LLMConfig) -> OpenAIBackend:
        """The backend for the `[llm]` settings, with a response cache unless llm.cache is off."""
        cache = None if llm.cache == "off" else ResponseCache(Path(llm.cache_dir).expanduser(), llm.cache)
        return cls(llm, cache)

    def prompt_id(self, stage: str) -> str:
        """The stage's prompt id (stage@version:digest)."""
        return self._prompts[stage].id

    def preflight(self) -> dict[str, Any]:
        """What the endpoint serves (model, structured-output mode); EndpointError when it cannot."""
        return self.endpoint.preflight()

    # -- the stages --------------------------------------------------------------------------------

    def forward(self, request: ForwardRequest, call: Call) -> ForwardAnswer:
        """The instruction's sub-instructions from the model, shown the initial views when there are any."""
        views = ""
        if request.initial_candidates:
            views = "Initial views around the agent:\n" + format_candidates(request.initial_candidates)
        return self._ask(
            "forward",
            {"instruction": request.instruction, "initial_views": views},
            request.initial_candidates,
            parse_forward,
            0,
            call,
        )

    def now(self, request: NowRequest, call: Call) -> NowAnswer:
        """The model's look-now answer: a candidate (or HERE), the landmark's distance, whether it is done."""
        values = {
            "sub_instruction": request.sub_instruction,
            "landmarks": ", ".join(request.landmarks) or "none",
            "next_sub_instruction": request.next_sub_instruction or "none (this is the last one)",
            "history": format_lines(request.history),
            "candidates": format_candidates(request.candidates),
        }
        n = len(request.candidates)
        return self._ask("now", values, request.candidates, lambda d: parse_now(d, n), n, call)

    def backward(self, request: BackwardRequest, call: Call) -> BackwardAnswer:
        """The model's audit of the replay against the finished and current sub-instructions."""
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
        return self._ask("backward", values, (), parse_backward, 0, call)

    def describe(
        self, views: list[tuple[np.ndarray, str, float]], call: Call, max_tokens_each: int = 96
    ) -> tuple[str, ...]:
        """One caption per (view image, heading word, distance), all from ONE call: objects, colours,
        room, doorways. The images go only with ``llm.images``, as for the stages."""
        lines = "\n".join(f"View {k}: {word}, {d:.1f} m away" for k, (_, word, d) in enumerate(views))
        cands = tuple(Candidate(k, 0.0, word, d, "", image=image) for k, (image, word, d) in enumerate(views))
        n = len(views)
        return self._ask(
            "describe",
            {"count": str(n), "views": lines},
            cands,
            lambda d: parse_captions(d, n),
            n,
            call,
            max_tokens=64 + max_tokens_each * n,
        )

    # -- the calls ---------------------------------------------------------------------------------

    def _image_part(self, image: np.ndarray) -> dict[str, Any]:
        return {
            "type": "image_url",
            "image_url": {"url": encode_jpeg(image, self.llm.image_size), "detail": self.llm.image_detail},
        }

    def _user_content(self, user: str, cands: tuple[Candidate, ...]) -> str | list[dict[str, Any]]:
        with_images = [(k, c) for k, c in enumerate(cands) if c.image is not None] if self.llm.images else []
        if not with_images:
            return user
        content: list[dict[str, Any]] = [{"type": "text", "text": user}]
        for k, c in with_images:
            content.append({"type": "text", "text": f"The view towards candidate {k}:"})
            content.append(self._image_part(c.image))
        return content

    def _ask(
        self,
        stage: str,
        values: dict[str, str],
        cands: tuple[Candidate, ...],
        parse: Callable[[dict], Any],
        options: int,
        call: Call,
        max_tokens: int | None = None,
    ):
        """The stage's parsed answer to its rendered prompt; an answer that fails ``parse`` is asked again
        once, quoting the error, while the call has attempts left, and then raises SchemaError."""
        prompt = self._prompts[stage]

        def schema(dialect: str) -> dict[str, Any]:
            return answer_schema(stage, options, dialect)

        system, user = prompt.render(schema=json.dumps(schema("strict")), **values)
        messages: list[dict[str, Any]] = [
            {"role": "system", "content": system},
            {"role": "user", "content": self._user_content(user, cands)},
        ]
        text, cut = self.endpoint.chat(stage, prompt.id, messages, schema, call, max_tokens)
        try:
            return parse(extract_json(text))
        except SchemaError as exc:
            if call.tries >= self.llm.attempts:
                raise SchemaError(
                    f"{exc} (the answer was cut at the token limit)" if cut else str(exc)
                ) from exc
            why = "it was cut off at the token limit: answer again, much shorter" if cut else f"{exc}"
            messages = [
                *messages,
                {"role": "assistant", "content": text},
                {"role": "user", "content": f"Your answer was invalid: {why}. Answer again with JSON only."},
            ]
        text, cut = self.endpoint.chat(stage, prompt.id, messages, schema, call, max_tokens)
        try:
            return parse(extract_json(text))  # a second bad answer: the service falls back
        except SchemaError as exc:
            raise SchemaError(f"{exc} (the answer was cut at the token limit)" if cut else str(exc)) from exc
