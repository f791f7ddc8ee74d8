"""Shared helpers of the CLI tests: run a command in-process, check a one-line user error."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from hlstab.cli.app import app

runner = CliRunner()


def cli_invoke(command: str, *args: str | Path) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``hlstab COMMAND ARGS``."""
    res = runner.invoke(app, [command, *map(str, args)])
    return res.exit_code, res.stdout, res.stderr


def cli_user_error(command: str, args: tuple[str | Path, ...], *words: str) -> None:
    """``hlstab COMMAND ARGS`` fails with exit 2 and one stderr line containing ``words``."""
    code, out, err = cli_invoke(command, *args)
    assert code == 2, (code, out, err)
    assert err.startswith("hlstab: error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, (word, err)
