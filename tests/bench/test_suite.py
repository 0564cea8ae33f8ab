"""tsnav.bench.suite: every benchmark of `tsnav bench all` is a `tsnav bench` command, and takes the
options the suite gives it (a typo would fail only after minutes of the suite)."""

from __future__ import annotations

import typer

from tsnav.bench.suite import SUITE
from tsnav.cli.bench import app


def test_every_benchmark_of_the_suite_is_a_command_taking_its_options():
    group = typer.main.get_command(app)
    assert set(SUITE) == set(group.commands) - {"all"}  # and no benchmark is left out of the suite
    for name, args in SUITE.items():
        options = {o for p in group.commands[name].params for o in p.opts}
        given = [a for a in args if a.startswith("--")]
        assert set(given) <= options, (name, set(given) - options)
        assert "--json" in options
