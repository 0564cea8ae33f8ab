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
        "rules", help="Reasoner for the forward stage (rules: offline, deterministic)."
    ),
    fmt: PlanFormat = typer.Option(
        PlanFormat.table, "--format", "-f", help="table, json, or jsonl (one per line)."
    ),
) -> None:
    """Split an instruction into sub-instructions with their landmarks (the look-forward stage).

    Example: [bold]tsnav plan "Walk out of the bedroom and turn left. Stop next to the fridge."[/]
    """
    from tsnav.errors import UserError
    from tsnav.services.planner.backends.rules_forward import split_instruction

    if backend != "rules":
        raise UserError(f"backend {backend!r} is not available for `tsnav plan` yet; use rules")

    def as_json(text: str) -> dict:
        if not text.strip():
            return {"sub_instructions": []}
        return {
            "sub_instructions": [
                {"text": s.text, "landmarks": list(s.landmarks)} for s in split_instruction(text)
            ]
        }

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
