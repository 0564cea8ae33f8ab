"""Versioned prompt templates, one per stage (prompts/*.md): the planner's and judge's three stages and
the mllm describer's captions (`describe`), each answering JSON in its schema (schemas.answer_schema).

A template file has a front matter (`stage`, `version`) and two sections, `## system` and `## user`,
with `{placeholders}` filled by `render`. The prompt's identity for caches and results is
`<stage>@<version>:<first 8 hex digits of the file's SHA-256>`, so an edited template never replays
answers recorded for another text.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from importlib import resources

STAGES = ("forward", "now", "backward")  # the reasoning stages
PROMPTS = (*STAGES, "describe")


@dataclass(frozen=True)
class Prompt:
    stage: str
    version: int
    digest: str
    system: str
    user: str

    @property
    def id(self) -> str:
        """The prompt's identity for caches and results: `<stage>@<version>:<digest>`."""
        return f"{self.stage}@{self.version}:{self.digest}"

    def render(self, **values: str) -> tuple[str, str]:
        """(system, user) messages with the placeholders filled (`schema` among them); a missing value is
        an error."""
        try:
            return self.system.format(**values).strip(), self.user.format(**values).strip()
        except KeyError as exc:
            raise ValueError(f"prompt {self.id} needs a value for {exc}") from exc


def load_prompt(stage: str) -> Prompt:
    """The stage's packaged template, parsed; ValueError for an unknown stage or a malformed file."""
    if stage not in PROMPTS:
        raise ValueError(f"unknown stage {stage!r} ({', '.join(PROMPTS)})")
    text = (resources.files("tsnav.llm") / "prompts" / f"{stage}.md").read_text()
    m = re.match(r"---\n(.*?)\n---\n(.*)", text, re.S)
    if not m:
        raise ValueError(f"prompt {stage}.md has no front matter")
    meta = dict(line.split(":", 1) for line in m.group(1).splitlines() if ":" in line)
    body = m.group(2)
    parts = re.split(r"^## (system|user)\s*$", body, flags=re.M)
    sections = dict(zip(parts[1::2], parts[2::2], strict=True))
    if set(sections) != {"system", "user"}:
        raise ValueError(f"prompt {stage}.md needs a '## system' and a '## user' section")
    digest = hashlib.sha256(text.encode()).hexdigest()[:8]
    return Prompt(stage, int(meta["version"].strip()), digest, sections["system"], sections["user"])
