"""`tsnav plan`: the look-forward stage's decomposition of an instruction, from the command line."""

from __future__ import annotations

import json
import sys
from enum import StrEnum

import typer
from rich.console import Console
from rich.table import Table

console = Console()


class PlanFormat(StrEnum):
    table = "table"
    json = "json"
    jsonl = "jsonl"


def plan(
    instruction: str = typer.Argument(..., help='The instruction, or "-" to read one per line from stdin.'),
    backend: str = typer.Option(
        "rules", help="Reasoner: rules (offline, deterministic) or openai (the [llm] endpoint)."
    ),
    fmt: PlanFormat = typer.Option(
        PlanFormat.table, "--format", "-f", help="table, json, or jsonl (one per line)."
    ),
    config: str | None = typer.Option(None, "--config", help="TOML configuration file (its [llm] section)."),
    overrides: list[str] = typer.Option([], "--set", help="section.key=value, e.g. llm.cache=replay."),
) -> None:
    """Split an instruction into sub-instructions with their landmarks (the look-forward stage).

    Example: [bold]tsnav plan "Walk out of the bedroom and turn left. Stop next to the fridge."[/]
    """
    from tsnav.kernel import protocol
    from tsnav.kernel.config import load
    from tsnav.kernel.errors import UserError
    from tsnav.services.planner.config import PlannerConfig
    from tsnav.services.planner.core import Planner

    cfg = load(config, overrides)
    try:
        planner = Planner(PlannerConfig(forward_backend=backend, now_backend="rules"), cfg.llm)
    except ValueError as exc:
        raise UserError(str(exc)) from exc

    def as_json(text: str) -> dict:
        if not text.strip():
            return {"sub_instructions": []}
        try:
            out = planner.forward({"instruction": text})
        except protocol.ProtocolError as exc:
            raise UserError(exc.message) from exc
        if backend == "rules":
            return {"sub_instructions": out["sub_instructions"]}
        return {"sub_instructions": out["sub_instructions"], "call": out["call"]}

    if instruction == "-":
        for line in sys.stdin:
            print(json.dumps(as_json(line.rstrip("\n"))), flush=True)
        return
    if not instruction.strip():
        raise UserError("the instruction is empty")
    result = as_json(instruction)
    if fmt is PlanFormat.table:
        table = Table(title=f"{len(result['sub_instructions'])} sub-instructions ({backend})")
        table.add_column("#", justify="right")
        table.add_column("sub-instruction")
        table.add_column("landmarks")
        for k, s in enumerate(result["sub_instructions"], 1):
            table.add_row(str(k), s["text"], ", ".join(s["landmarks"]))
        console.print(table)
    else:
        print(json.dumps(result, indent=2 if fmt is PlanFormat.json else None))
