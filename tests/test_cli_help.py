"""Every command and subcommand answers --help (exit 0), with readable metavars: no option of
any command may break the command line as a whole."""

from __future__ import annotations

import pytest
import typer

from raccoonsim.cli import main
from raccoonsim.cli.app import app


def _paths(cmd, prefix=()):
    yield prefix
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from _paths(sub, prefix + (name,))


@pytest.mark.parametrize("path", list(_paths(typer.main.get_command(app))), ids=lambda p: " ".join(p) or "raccoonsim")
def test_every_command_answers_help(path, capsys):
    assert main([*path, "--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage" in out and "<" not in out.split("Usage", 1)[1].splitlines()[0]
