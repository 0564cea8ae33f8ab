"""`tsnav report`: evaluation runs side by side, as a markdown table like the paper's and charts.

Each run folder is read as `tsnav eval` wrote it (run.json and stats.json); the table recomputes
nothing, so a report always shows what the runs measured. `--plots` adds two per-episode charts from
episodes.jsonl (SR by path length, the length taken from the split; calls and tokens per episode):
numbers computed by pure functions, drawn by small OpenCV helpers (no plotting dependency), and every
episode or folder left out named in a note (docs/REPORT.md).
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from tsnav.dataset.episodes import dataset_id, load_split
from tsnav.kernel.errors import UserError

RATES = ("nDTW", "OSR", "SR", "SPL", "SDTW")
PLOTTED = ("SR", "SPL", "nDTW")
LENGTH_EDGES = (0.0, 6.0, 8.0, 10.0, 12.0, 14.0, math.inf)  # metres: the splits' paths run 5 to 17 m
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


# ------------------------------------------------------------------------------ per-episode numbers
@dataclass(frozen=True)
class Episodes:
    """A run's newest record of each episode, as `tsnav eval` keeps them, and what could not be read:
    the per-episode plots need these, where the table needs only the means of stats.json."""

    run: Run
    records: dict[str, dict[str, Any]]
    unreadable: int = 0  # lines that are not a whole record (a crash cuts the last one)
    missing: bool = False  # no episodes.jsonl (docs/results keeps only run.json and stats.json)

    @property
    def ok(self) -> list[dict[str, Any]]:
        """The scored episodes in id order; an `error` episode is counted, not plotted, as in stats.json."""
        return [self.records[i] for i in sorted(self.records) if self.records[i].get("status") == "ok"]

    @property
    def errors(self) -> int:
        """How many episodes' newest record is an error."""
        return sum(r.get("status") != "ok" for r in self.records.values())


def read_episodes(run: Run) -> Episodes:
    """The run's episodes.jsonl, the newest line of an episode winning (as eval reads it); a line that is
    not a record is counted and skipped, so a run a crash cut mid-line still plots."""
    path = run.folder / "episodes.jsonl"
    try:
        lines = path.read_bytes().split(b"\n")
    except FileNotFoundError:
        return Episodes(run, {}, missing=True)
    except OSError as exc:
        raise UserError(f"{path} cannot be read: {exc}") from exc
    records: dict[str, dict[str, Any]] = {}
    unreadable = 0
    for line in filter(bytes.strip, lines):
        record = _record(line)
        if record is None:
            unreadable += 1
        else:
            records[record["episode_id"]] = record
    return Episodes(run, records, unreadable)


def _record(line: bytes) -> dict[str, Any] | None:
    """One line as an episode record, or None where it is not one (cut short, or not what eval writes)."""
    try:
        record = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(record, dict) or not isinstance(record.get("episode_id"), str):
        return None
    scored = record.get("metrics")
    if record.get("status") == "ok" and not (isinstance(scored, dict) and _number(scored.get("SR"))):
        return None
    return record


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def split_lengths(runs: Sequence[Episodes]) -> tuple[dict[str, dict[str, float]], list[str]]:
    """{split: {episode id: geodesic start-to-goal metres}} for the runs' splits (a record holds no
    length, the split does), and notes: a split that cannot be read, or whose file is no longer the one
    the run was measured on (its lengths may then not be the episodes')."""
    lengths: dict[str, dict[str, float]] = {}
    notes: list[str] = []
    for split in dict.fromkeys(str(e.run.run.get("split")) for e in runs):
        try:
            lengths[split] = {ep.episode_id: ep.geodesic_distance for ep in load_split(split)}
        except UserError as exc:
            lengths[split] = {}
            notes.append(f"no path lengths for split {split}: {exc}")
    for e in runs:
        split, measured = str(e.run.run.get("split")), e.run.run.get("dataset")
        if lengths[split] and measured and measured != (now := dataset_id(split)):
            notes.append(f"{e.run.folder}: measured on {measured}, the split file is now {now}")
    return lengths, notes


def run_names(runs: Sequence[Run]) -> list[str]:
    """Each run's label (stages, backends, describer), its folder's name in front where two runs share a
    label (two readings of one setup), so no legend names two lines alike."""
    labels = [r.label for r in runs]
    return [
        f"{r.folder.name}: {lab}" if labels.count(lab) > 1 else lab
        for r, lab in zip(runs, labels, strict=True)
    ]


@dataclass(frozen=True)
class LengthRow:
    """One run's SR per path-length bin, and the episodes it leaves out."""

    name: str
    counts: tuple[int, ...]
    successes: tuple[float, ...]
    errors: int  # episodes that ended in an error: excluded, as stats.json excludes them
    unbinned: int  # scored episodes with no length (not in the split) or outside the bins

    @property
    def sr(self) -> tuple[float | None, ...]:
        """SR per bin (0-1); None where no episode fell in the bin."""
        return tuple(s / n if n else None for s, n in zip(self.successes, self.counts, strict=True))


def sr_by_length(
    runs: Sequence[Episodes], edges: Sequence[float], lengths: Mapping[str, Mapping[str, float]]
) -> list[LengthRow]:
    """Each run's scored episodes binned by path length, bin i holding edges[i] <= length < edges[i+1]:
    count and SR per bin, so a long-path weakness the mean hides shows."""
    if len(edges) < 2 or any(b <= a for a, b in itertools.pairwise(edges)):
        raise ValueError(f"bin edges must rise, at least two of them: {list(edges)}")
    rows = []
    for e, name in zip(runs, run_names([e.run for e in runs]), strict=True):
        of_split = lengths.get(str(e.run.run.get("split")), {})
        counts, successes = [0] * (len(edges) - 1), [0.0] * (len(edges) - 1)
        for record in e.ok:
            b = _bin(of_split.get(record["episode_id"]), edges)
            if b is not None:
                counts[b] += 1
                successes[b] += float(record["metrics"]["SR"])
        rows.append(LengthRow(name, tuple(counts), tuple(successes), e.errors, len(e.ok) - sum(counts)))
    return rows


def _bin(length: float | None, edges: Sequence[float]) -> int | None:
    """The bin a length falls in, None for no length or one outside the edges."""
    if length is None:
        return None
    i = bisect.bisect_right(edges, length) - 1
    return i if 0 <= i < len(edges) - 1 else None


@dataclass(frozen=True)
class UsageRow:
    """One run's reasoner usage per scored episode, each sorted ascending (plotted by rank, it reads as a
    distribution: median and tail straight off the line)."""

    name: str
    calls: tuple[int, ...]  # stage answers, the table's calls/ep
    model_calls: tuple[int, ...]  # of them, requests a model answered
    tokens: tuple[int, ...]  # input + output
    no_model: str | None  # why no model answers ("rules backend", "baseline"): 0 tokens is then the method


def usage_per_episode(runs: Sequence[Episodes]) -> list[UsageRow]:
    """Calls, model calls and tokens of each run's scored episodes, sorted."""
    rows = []
    for e, name in zip(runs, run_names([e.run for e in runs]), strict=True):
        ok = e.ok
        rows.append(
            UsageRow(
                name,
                tuple(sorted(_count(r, "calls") for r in ok)),
                tuple(sorted(_count(r, "model_calls") for r in ok)),
                tuple(sorted(_count(r, "input_tokens") + _count(r, "output_tokens") for r in ok)),
                _no_model(e.run.run),
            )
        )
    return rows


def _count(record: dict[str, Any], key: str) -> int:
    """A usage count of a record, 0 where it has none (runs made before it was counted)."""
    value = record.get(key, 0)
    return int(value) if _number(value) else 0


def _no_model(run: dict[str, Any]) -> str | None:
    """Why no model answers this run ("rules backend", "baseline"), None where one may."""
    if run.get("agent", "three-step") != "three-step":
        return "baseline"
    return "rules backend" if set((run.get("backends") or {}).values()) == {"rules"} else None


# ------------------------------------------------------------------ drawing (OpenCV: no plotting dependency)
Colour = tuple[int, int, int]  # BGR
FONT = cv2.FONT_HERSHEY_SIMPLEX
INK, MUTED, GRID = (30, 30, 30), (90, 90, 90), (225, 225, 225)
RUN_COLOURS: tuple[Colour, ...] = (
    (200, 120, 40),
    (60, 160, 60),
    (40, 90, 200),
    (150, 60, 160),
    (30, 160, 200),
    (110, 110, 110),
)
ROW = 17  # pixels per legend or count row


def _colour(i: int) -> Colour:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def _canvas(width: int, height: int) -> np.ndarray:
    return np.full((height, width, 3), 255, np.uint8)


def _text(img: np.ndarray, text: str, at: tuple[int, int], scale: float = 0.4, colour: Colour = INK) -> None:
    """Text with its baseline starting at `at`: one font and weight in every chart."""
    cv2.putText(img, text, (int(at[0]), int(at[1])), FONT, scale, colour, 1, cv2.LINE_AA)


def _width(text: str, scale: float = 0.4) -> int:
    return cv2.getTextSize(text, FONT, scale, 1)[0][0]


def _save(img: np.ndarray, path: Path) -> None:
    if not cv2.imwrite(str(path), img):
        raise UserError(f"cannot write the chart to {path}")


@dataclass(frozen=True)
class Axes:
    """A plot area in pixels and the data ranges it spans: the one place data becomes pixels."""

    left: int
    top: int
    right: int
    bottom: int
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    def px(self, x: float, y: float) -> tuple[int, int]:
        """The pixel of data point (x, y)."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return (
            round(self.left + (self.right - self.left) * (x - x0) / (x1 - x0)),
            round(self.bottom - (self.bottom - self.top) * (y - y0) / (y1 - y0)),
        )


def _axes(
    img: np.ndarray,
    ax: Axes,
    y_ticks: Iterable[float],
    y_label: Callable[[float], str] = "{:g}".format,
    x_ticks: Iterable[tuple[float, str]] = (),
    title: str = "",
    x_title: str = "",
) -> None:
    """Grid lines labelled at the y ticks, labels under the x ticks, the two axis lines, a title above
    and the x axis' name under its right end."""
    for tick in y_ticks:
        y = ax.px(ax.x_range[0], tick)[1]
        cv2.line(img, (ax.left, y), (ax.right, y), GRID, 1)
        _text(img, y_label(tick), (ax.left - 6 - _width(y_label(tick)), y + 4), colour=MUTED)
    for x, label in x_ticks:
        _text(img, label, (ax.px(x, 0)[0] - _width(label) // 2, ax.bottom + 16), colour=MUTED)
    cv2.line(img, (ax.left, ax.top), (ax.left, ax.bottom), MUTED, 1)
    cv2.line(img, (ax.left, ax.bottom), (ax.right, ax.bottom), MUTED, 1)
    _text(img, title, (ax.left, ax.top - 14), 0.5)
    _text(img, x_title, (ax.right - _width(x_title), ax.bottom + 34), colour=MUTED)


def _legend(
    img: np.ndarray, at: tuple[int, int], entries: Sequence[tuple[Colour, str]], across=False
) -> None:
    """A colour swatch and a name per entry, one per row (or all in one row), every chart keyed alike."""
    x, y = at
    for colour, name in entries:
        cv2.rectangle(img, (x, y - 10), (x + 12, y + 2), colour, -1)
        _text(img, name, (x + 18, y))
        x, y = (x + 48 + _width(name), y) if across else (x, y + ROW)


def _line(img: np.ndarray, ax: Axes, points: Sequence[tuple[float, float]], colour: Colour) -> None:
    """Data points joined in order, each marked, so a lone point still shows."""
    pixels = [ax.px(x, y) for x, y in points]
    if len(pixels) > 1:
        cv2.polylines(img, [np.array(pixels, np.int32)], False, colour, 2, cv2.LINE_AA)
    for p in pixels:
        cv2.circle(img, p, 3, colour, -1, cv2.LINE_AA)


def _ticks(high: float, most: int = 5) -> list[float]:
    """0 up to a round number at or above `high` (1 where it is 0), in at most `most` steps of 1, 2 or 5
    times a power of ten: tick labels a reader takes in at a glance."""
    high = max(high, 1.0)
    power = 10 ** math.floor(math.log10(high / most))
    step = next(m * power for m in (1, 2, 5, 10) if math.ceil(high / (m * power)) <= most)
    return [step * i for i in range(math.ceil(high / step) + 1)]


def _short(value: float) -> str:
    """A tick's number in few characters: 1500 -> 1.5k."""
    for size, unit in ((1e6, "M"), (1e3, "k")):
        if abs(value) >= size:
            return f"{value / size:g}{unit}"
    return f"{value:g}"


def _percent(value: float) -> str:
    return f"{value:g}%"


# --------------------------------------------------------------------------------------------- charts
def bar_chart(runs: list[Run], path: Path) -> None:
    """SR, SPL and nDTW per run as grouped bars, each run named by its stages, backends and describer
    (and its folder where two share those). Size: 140 px per run + 120 by 435."""
    width = 140 * len(runs) + 120
    img = _canvas(width, 435)
    ax = Axes(60, 40, width - 40, 330, (0.0, width - 100.0), (0.0, 100.0))  # x: pixels from the axis
    _axes(img, ax, range(0, 101, 20), _percent)
    for i, r in enumerate(runs):
        for j, name in enumerate(PLOTTED):
            value = 100 * float(r.stats.get(name, 0.0) or 0.0)
            left, top = ax.px(20 + 140 * i + 34 * j, value)
            cv2.rectangle(img, (left, top), (left + 28, ax.bottom), COLOURS[j], -1)
            _text(img, f"{value:.0f}", (left + 2, top - 4), 0.38)
    for i, name in enumerate(run_names(runs)):
        for k, part in enumerate(_wrap(name, 18)[:4]):
            _text(img, part, (ax.left + 20 + 140 * i, ax.bottom + 18 + 15 * k), 0.38)
    _legend(img, (ax.left + 20, 25), list(zip(COLOURS, PLOTTED, strict=True)), across=True)
    _save(img, path)


def _bin_label(edges: Sequence[float], i: int) -> str:
    low, high = edges[i], edges[i + 1]
    return f"{low:g}+ m" if math.isinf(high) else f"{low:g}-{high:g} m"


def _length_entry(row: LengthRow) -> str:
    """A run's legend line: how many episodes the curve holds and what it leaves out."""
    out = [_n(sum(row.counts), "episode"), _n(row.errors, "error") + " excluded"]
    return f"{row.name}: " + ", ".join(out + ([f"{row.unbinned} without a length"] if row.unbinned else []))


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}" + ("" if count == 1 else "s")


def length_chart(rows: Sequence[LengthRow], edges: Sequence[float], path: Path) -> None:
    """SR per path-length bin, a line per run, and under the axis each run's SR and episode count per bin:
    a bin of three episodes must not read like a bin of thirty. Size: width at least 110 px per bin + 110,
    height 394 + 34 px per run."""
    bins, entries = len(edges) - 1, [(_colour(i), _length_entry(r)) for i, r in enumerate(rows)]
    width = max(110 * bins + 110, 100 + max(_width(text) for _, text in entries))
    img = _canvas(width, 394 + 2 * ROW * len(rows))
    ax = Axes(70, 60, width - 40, 320, (-0.5, bins - 0.5), (0.0, 100.0))
    x_ticks = [(b, _bin_label(edges, b)) for b in range(bins)]
    _axes(
        img, ax, range(0, 101, 20), _percent, x_ticks, "SR by path length", "start to goal, geodesic (split)"
    )
    for i, row in enumerate(rows):
        for run in _contiguous([(b, 100 * sr) for b, sr in enumerate(row.sr) if sr is not None]):
            _line(img, ax, run, _colour(i))
        for b, (n, sr) in enumerate(zip(row.counts, row.sr, strict=True)):
            cell = "-" if sr is None else f"{100 * sr:.0f}% of {n}"
            _text(
                img,
                cell,
                (ax.px(b, 0)[0] - _width(cell, 0.35) // 2, ax.bottom + 52 + ROW * i),
                0.35,
                _colour(i),
            )
    _legend(img, (ax.left, ax.bottom + 64 + ROW * len(rows)), entries)
    _save(img, path)


def _contiguous(points: list[tuple[float, float]]) -> list[list[tuple[float, float]]]:
    """Points split where a bin is empty, so a line never bridges a bin no episode fell in."""
    runs: list[list[tuple[float, float]]] = []
    for p in points:
        if runs and p[0] == runs[-1][-1][0] + 1:
            runs[-1].append(p)
        else:
            runs.append([p])
    return runs


def _usage_entry(row: UsageRow) -> str:
    """A run's legend line: its means per episode, and why it has no tokens where it has none."""
    n = max(len(row.calls), 1)
    tokens = f"{sum(row.tokens) / n:.0f} tokens/ep"
    if not any(row.tokens):
        tokens = f"0 tokens ({row.no_model}: no model called)" if row.no_model else "0 tokens recorded"
    return (
        f"{row.name}: {sum(row.calls) / n:.1f} calls/ep ({sum(row.model_calls) / n:.1f} to a model), {tokens}"
    )


def _rank_panel(
    img: np.ndarray,
    box: tuple[int, int, int, int],
    series: Sequence[tuple[Colour, Sequence[int]]],
    title: str,
) -> None:
    """Each (colour, sorted values) as a line over the episodes' rank (0-100 %): runs of different sizes
    on one x axis."""
    ticks = _ticks(max(max(values) for _, values in series))
    ax = Axes(*box, (0.0, 100.0), (0.0, ticks[-1]))
    x_ticks = [(x, f"{x:g}%") for x in (0, 25, 50, 75, 100)]
    _axes(img, ax, ticks, _short, x_ticks, title, "episodes, sorted")
    for colour, values in series:
        _line(img, ax, [(100 * (k + 0.5) / len(values), v) for k, v in enumerate(values)], colour)


def usage_chart(rows: Sequence[UsageRow], path: Path) -> None:
    """Reasoner calls and tokens per episode side by side, each run's episodes sorted; where no run has a
    token the panel says why instead of drawing an empty axis, and a run with none is named so in the
    legend. Size: width at least 960 px, height 390 + 17 px per run."""
    entries = [(_colour(i), _usage_entry(r)) for i, r in enumerate(rows)]
    width = max(960, 100 + max(_width(text) for _, text in entries))
    img = _canvas(width, 390 + ROW * len(rows))
    half = (width - 60) // 2
    calls = [(_colour(i), r.calls) for i, r in enumerate(rows) if r.calls]
    _rank_panel(img, (70, 60, half - 10, 320), calls, "reasoner calls per episode")
    tokens = [(_colour(i), r.tokens) for i, r in enumerate(rows) if any(r.tokens)]
    if tokens:
        _rank_panel(img, (half + 90, 60, width - 40, 320), tokens, "tokens (in + out) per episode")
    else:
        kinds = {r.no_model for r in rows}
        why = f"no model was called ({', '.join(sorted(kinds))})" if None not in kinds else "none recorded"
        _text(img, "tokens per episode", (half + 90, 46), 0.5)
        _text(img, "0 tokens in every run:", (half + 90, 160), 0.5, MUTED)
        _text(img, why, (half + 90, 186), 0.5, MUTED)
    _legend(img, (70, 380), entries)
    _save(img, path)


# ---------------------------------------------------------------------------------------------- --plots
@dataclass(frozen=True)
class Plots:
    """What `write_plots` wrote, and what it left out and why."""

    written: list[Path]
    notes: list[str]


def _skipped(runs: Sequence[Episodes], rows: Sequence[LengthRow]) -> list[str]:
    """A note for each run folder the per-episode plots leave out or read only in part (rows: those of
    the runs that have an episodes.jsonl, in order)."""
    notes, binned = [], iter(rows)
    for e in runs:
        if e.missing:
            notes.append(f"{e.run.folder}: no episodes.jsonl, not in the per-episode plots")
            continue
        if e.unreadable:
            notes.append(
                f"{e.run.folder}: {_n(e.unreadable, 'line')} of episodes.jsonl unreadable (cut?), skipped"
            )
        if (unbinned := next(binned).unbinned) > 0:
            split = e.run.run.get("split")
            notes.append(
                f"{e.run.folder}: {_n(unbinned, 'episode')} with no length in split {split}, not binned"
            )
    return notes


NO_STATS = "no run's stats.json holds a scored episode"
NO_LENGTH = "no scored episode in an episodes.jsonl has a length in its split"
NO_RECORD = "no run's episodes.jsonl holds a scored episode"


def write_plots(runs: list[Run], out: Path, edges: Sequence[float] = LENGTH_EDGES) -> Plots:
    """metrics.png, sr_by_length.png and calls_tokens.png in `out`, each from what the runs hold: a chart
    with nothing to show is left out and said so; a UserError only when none can be drawn."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--plots {out}: cannot make the folder ({exc})") from exc
    read = [read_episodes(r) for r in runs]
    episodes = [e for e in read if not e.missing]  # the per-episode plots name only runs they show
    lengths, notes = split_lengths([e for e in episodes if e.ok])
    rows, usage = sr_by_length(episodes, edges, lengths), usage_per_episode(episodes)
    notes = _skipped(read, rows) + notes
    charts: list[tuple[str, bool, Callable[[Path], None], str]] = [
        ("metrics.png", any(r.stats.get("episodes") for r in runs), partial(bar_chart, runs), NO_STATS),
        ("sr_by_length.png", any(sum(r.counts) for r in rows), partial(length_chart, rows, edges), NO_LENGTH),
        ("calls_tokens.png", any(u.calls for u in usage), partial(usage_chart, usage), NO_RECORD),
    ]
    written = []
    for name, drawable, draw, why_not in charts:
        if drawable:
            draw(out / name)
            written.append(out / name)
        else:
            notes.append(f"{name} not drawn: {why_not}")
    if not written:
        raise UserError("nothing to plot: " + "; ".join(notes))
    return Plots(written, notes)


def _wrap(text: str, width: int) -> list[str]:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return [*lines, line] if line else lines
