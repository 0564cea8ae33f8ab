"""`tsnav report`: evaluation runs side by side, as a markdown table like the paper's and a bar chart.

Each run folder is read as `tsnav eval` wrote it (run.json and stats.json); nothing is recomputed
except the means stats.json already holds, so a report always shows what the runs measured.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from tsnav.kernel.errors import UserError

RATES = ("nDTW", "OSR", "SR", "SPL", "SDTW")
PLOTTED = ("SR", "SPL", "nDTW")
STAGE_ORDER = {"forward": 0, "now": 1, "backward": 2}
COLOURS = ((200, 120, 40), (60, 160, 60), (40, 90, 200))  # BGR per plotted metric
# what each describer reads, named in every row: the semantic one reads the simulator's ground truth
DESCRIBER_SEES = {
    "semantic": "privileged",
    "segmenter": "pixels-only",
    "tagger": "pixels-only",
    "mllm": "pixels-only",
    "none": "no descriptions",
}


@dataclass(frozen=True)
class Run:
    folder: Path
    run: dict[str, Any]
    stats: dict[str, Any]

    @property
    def sees(self) -> str | None:
        """What the reasoner's descriptions were made from, privileged or not ("semantic: privileged")."""
        describer = self.run.get("describer")
        return f"{describer}: {DESCRIBER_SEES.get(describer, 'unknown input')}" if describer else None

    @property
    def label(self) -> str:
        """The run's name in a table: the baseline, or its stages with their backends and what they saw."""
        r = self.run
        if r.get("agent", "three-step") != "three-step":
            return f"{r['agent']} baseline" + (" (oracle: reads ground truth)" if r.get("oracle") else "")
        backends = set((r.get("backends") or {}).values())
        parts = [", ".join(sorted(backends)) or "?", *([self.sees] if self.sees else [])]
        return f"{r.get('stages')} ({', '.join(parts)})"


def read_run(folder: Path) -> Run:
    """A finished `tsnav eval` folder's run and stats; UserError saying what is missing or unreadable."""
    folder = Path(folder)
    try:
        run = json.loads((folder / "run.json").read_text())
        stats = json.loads((folder / "stats.json").read_text())
    except FileNotFoundError as exc:
        raise UserError(f"{folder} is not a finished tsnav eval folder: {exc.filename} is missing") from exc
    except NotADirectoryError as exc:
        raise UserError(f"{folder} is not a folder: give the run folders tsnav eval wrote") from exc
    except json.JSONDecodeError as exc:
        raise UserError(f"{folder}: {exc}") from exc
    return Run(folder, run, stats)


def markdown(runs: list[Run]) -> str:
    """One row per run: the seven VLN-CE metrics (rates in %), errors and model usage per episode."""
    head = (
        "| run | split | episodes | errors | TL | NE | nDTW | OSR | SR | SPL | SDTW | calls/ep | tokens/ep "
        "| stay · backtrack · look-around /ep |"
    )
    lines = [head, "|" + "|".join(["---"] * 14) + "|"]
    for r in runs:
        s = r.stats
        if not s.get("episodes"):
            lines.append(f"| {r.label} | {r.run.get('split')} | 0 | {s.get('errors', 0)} |" + " - |" * 10)
            continue
        tokens = s.get("input_tokens_per_episode", 0) + s.get("output_tokens_per_episode", 0)
        cells = [
            r.label,
            str(r.run.get("split")),
            str(s["episodes"]),
            str(s.get("errors", 0)),
            f"{s['TL']:.2f}",
            f"{s['NE']:.2f}",
            *(f"{100 * s[k]:.1f}" for k in RATES),
            f"{s.get('calls_per_episode', 0):.1f}",
            f"{tokens:.0f}",
            " · ".join(
                f"{s.get(f'{k}_per_episode', 0):.2f}" for k in ("stays", "backtracks", "look_arounds")
            ),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *model_table(runs)]
    datasets = sorted({str(r.run.get("dataset")) for r in runs})
    lines.append("")
    lines.append(
        f"Dataset: {', '.join(datasets)}. Rates in %, TL and NE in metres. Folders: "
        + ", ".join(f"`{r.folder}`" for r in runs)
        + "."
    )
    return "\n".join(lines) + "\n"


def _reasoner(run: dict[str, Any]) -> str:
    """Backend and model as the paper's Table 5 names them: "openai gpt-4o", "rules", "openai + rules"."""
    llm = run.get("llm") or {}
    names = []
    backends = run.get("backends") or {}
    for stage, backend in sorted(backends.items(), key=lambda kv: STAGE_ORDER.get(kv[0], 9)):
        model = (llm.get(stage) or {}).get("model") or (run.get("model") if backend != "rules" else None)
        names.append(f"{backend} {model}" if model else backend)
    return " + ".join(dict.fromkeys(names)) or "?"


def model_table(runs: list[Run]) -> list[str]:
    """The paper's Table 5 for these runs: who reasons, how well, and what it costs per step and episode."""
    lines = [
        "| run | backend and model | SR | SPL | calls / step | tokens / episode | $ / episode | s / step |",
        "|" + "|".join(["---"] * 8) + "|",
    ]
    for r in runs:
        s = r.stats
        if not s.get("episodes") or r.run.get("agent", "three-step") != "three-step":
            continue
        tokens = s.get("input_tokens_per_episode", 0) + s.get("output_tokens_per_episode", 0)
        cost = s.get("cost_usd_per_episode")
        steps = s.get("decisions_per_episode") or 0
        calls = s.get("model_calls_per_step")  # absent from runs made before calls were counted
        per_step = s.get("wall_s_per_step", s.get("wall_s_per_episode", 0) / steps if steps else 0.0)
        cells = [
            r.label,
            _reasoner(r.run),
            f"{100 * s['SR']:.1f}",
            f"{100 * s['SPL']:.1f}",
            "-" if calls is None else f"{calls:.2f}",
            f"{tokens:.0f}",
            "-" if cost is None else f"{cost:.4f}",
            f"{per_step:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def bar_chart(runs: list[Run], path: Path) -> None:
    """SR, SPL and nDTW per run as grouped bars (drawn with OpenCV: no plotting dependency)."""
    width, height, left, bottom, top = 140 * len(runs) + 120, 420, 60, 90, 40
    img = np.full((height, width, 3), 255, np.uint8)
    span = height - bottom - top
    for tick in range(0, 101, 20):
        y = height - bottom - int(span * tick / 100)
        cv2.line(img, (left, y), (width - 20, y), (225, 225, 225), 1)
        cv2.putText(img, f"{tick}", (15, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1, cv2.LINE_AA)
    for i, r in enumerate(runs):
        x0 = left + 20 + 140 * i
        for j, name in enumerate(PLOTTED):
            value = 100 * float(r.stats.get(name, 0.0) or 0.0)
            x = x0 + 34 * j
            y = height - bottom - int(span * value / 100)
            cv2.rectangle(img, (x, y), (x + 28, height - bottom), COLOURS[j], -1)
            cv2.putText(
                img,
                f"{value:.0f}",
                (x + 2, y - 4),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.38,
                (30, 30, 30),
                1,
                cv2.LINE_AA,
            )
        for k, part in enumerate(_wrap(r.label, 18)[:3]):
            cv2.putText(
                img,
                part,
                (x0, height - bottom + 18 + 15 * k),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.38,
                (30, 30, 30),
                1,
                cv2.LINE_AA,
            )
    for j, name in enumerate(PLOTTED):
        x = left + 20 + 90 * j
        cv2.rectangle(img, (x, 12), (x + 14, 26), COLOURS[j], -1)
        cv2.putText(img, name, (x + 20, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (30, 30, 30), 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), img):
        raise UserError(f"cannot write the chart to {path}")


def _wrap(text: str, width: int) -> list[str]:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return [*lines, line] if line else lines
