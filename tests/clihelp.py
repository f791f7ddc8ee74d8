"""The one CLI helper of the tests: run ``hlstab`` in-process (typer's runner) or in a real
process, and check a one-line user error. Also available as the ``cli`` fixture
(tests/conftest.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from hlstab.cli.app import app

runner = CliRunner()


def cli_invoke(command: str, *args: str | Path) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``hlstab COMMAND ARGS``, in-process.

    An exception other than the command's own exit is re-raised, so a bug shows its
    traceback instead of an exit code."""
    res = runner.invoke(app, [command, *map(str, args)])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stdout, res.stderr


def cli_process(*args: str | Path, cwd: Path | None = None,
                timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``python -m hlstab ARGS`` in a real process (exit codes, signals, start-up)."""
    return subprocess.run(
        [sys.executable, "-m", "hlstab", *map(str, args)],
        capture_output=True, text=True, timeout=timeout, cwd=cwd,
    )


def assert_user_error(code: int, out: str, err: str, *words: str) -> None:
    """Exit code 2, nothing on stdout, one ``hlstab: error: ...`` line on stderr that
    contains every one of ``words``, no traceback."""
    assert code == 2, (code, out, err)
    assert out == "", out
    assert err.startswith("hlstab: error: ") and err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in out + err
    for word in words:
        assert word in err, (word, err)


def cli_user_error(command: str, args: tuple[str | Path, ...], *words: str) -> None:
    """``hlstab COMMAND ARGS`` fails with exit 2 and one stderr line containing ``words``."""
    assert_user_error(*cli_invoke(command, *args), *words)


class Cli:
    """The helpers above as one object (the ``cli`` fixture): ``cli("info", "--json")``,
    ``cli.user_error("sweep", (path,), "[sweep]")``, ``cli.process("info")``."""

    __call__ = staticmethod(cli_invoke)
    process = staticmethod(cli_process)
    user_error = staticmethod(cli_user_error)
    assert_user_error = staticmethod(assert_user_error)
