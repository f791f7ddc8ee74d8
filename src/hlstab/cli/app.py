"""The `hlstab` command line (a thin layer: parse, call the library, report).

This module holds the typer ``app``, the entry point `main`, the one
wrapper that turns a library error into one line, and the helpers the
commands share (the CONFIG argument, loading, output-path checks).  Each
command lives in its own module (``cli/info.py``, ``cli/sweep.py``, ...)
and registers itself on ``app`` with ``@app.command()``; the import lines at
the end of this file are the whole list of commands.  A new command is a new
module plus one import line there.

Every user error (bad config, bad path, bad option, a usage error that
click detects) ends with one line on stderr, ``hlstab: error: ...`` naming
the file or flag and the problem, and exit code 2.  The library raises
`UserError` (a ``ValueError``) naming the parameter and
the problem; the commands add the file, and `user_errors` maps a
`hlstab.errors.ParameterError` of a run option (``jobs``, ``backend``, ``scheduler``,
...) to its flag (`FLAGS`).

Long commands share `long_run` (SIGINT and SIGTERM end the run as Ctrl-C does, with
one line and the quoted command to resume; exit 130 and 143, 1 for a dead worker) and
`check_backend` (``--backend``, ``--scheduler``, ``--jobs`` checked once, before any
work).
"""

from __future__ import annotations

import contextlib
import functools
import os
import shlex
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

# typer (0.29) ships its own copy of click; its exceptions are the ones the parser raises
from typer._click import exceptions as click_errors
from typer.core import TyperGroup

from .._version import __version__
from ..config.schema import Config, load_config, read_config_file
from ..errors import ConfigError, ParameterError, UserError
from ..results.files import disk_full, same_file, shown

__all__ = ["FLAGS", "ConfigArg", "app", "check_backend", "fail", "load", "long_run", "main",
           "refuse_same_file", "resume_hint", "same_file", "user_errors"]

#: the flag of each library parameter that is a command-line option
FLAGS = {"jobs": "--jobs", "backend": "--backend", "scheduler": "--scheduler",
         "resume": "--resume", "output": "--output", "solver": "--solver"}

F = TypeVar("F", bound=Callable[..., Any])


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class OneLineErrors(TyperGroup):
    """The command group: click's usage errors (``--jobs abc``, a missing argument, an
    unknown option) become the one-line ``hlstab: error: ...`` with exit code 2."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             windows_expand_args: bool = True, **extra: Any) -> Any:
        try:
            rv = super().main(args, prog_name, complete_var, False, windows_expand_args, **extra)
        except click_errors.NoArgsIsHelpError as exc:  # `hlstab` alone: the help text
            exc.show()
            code = exc.exit_code
        except click_errors.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = f" (see {ctx.command_path if ctx is not None else 'hlstab'} --help)"
            typer.echo(f"hlstab: error: {_one_line(exc.format_message())}{where}", err=True)
            code = 2
        except typer.Abort as exc:
            typer.echo("hlstab: interrupted", err=True)
            code = 128 + getattr(exc.__cause__ or exc.__context__, "signum", 2)
        else:
            code = rv if isinstance(rv, int) else 0
            if not standalone_mode:
                return rv
        if standalone_mode:
            sys.exit(code)
        raise typer.Exit(code)


app = typer.Typer(
    name="hlstab",
    cls=OneLineErrors,
    help=(
        "Stability of an electromagnetically suspended vehicle on a flexible guideway "
        "(infinite beam on a viscoelastic foundation, PD-controlled magnet).\n\n"
        "Start with `hlstab info` (the published case) or `hlstab init my.toml`, then "
        "`hlstab sweep my.toml` and `hlstab plot results.h5`. Every command works with no "
        "config: the published Hyperloop case is the built-in default."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def fail(message: str) -> None:
    """Print one error line and exit with code 2."""
    typer.echo(f"hlstab: error: {_one_line(message)}", err=True)
    raise typer.Exit(2)


def user_errors(func: F) -> F:
    """Turn `UserError` (and its subclasses) into one line on stderr, exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ParameterError as exc:
            flag = FLAGS.get(exc.parameter)
            fail(f"{flag}: {exc.problem}" if flag else str(exc))
        except UserError as exc:
            fail(str(exc))
        except OSError as exc:  # a path the system refuses (too long, a loop, a full disk...)
            if exc.filename is None and disk_full(exc) is None:
                raise
            where = shown(exc.filename) if exc.filename is not None else "output"
            reason = disk_full(exc)
            fail(f"{where}: no space left on device ({reason})" if reason else
                 f"{where}: {exc.strerror or exc}")

    return wrapper  # type: ignore[return-value]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"hlstab {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Stability charts and time histories for maglev vehicles on flexible guideways."""


# --------------------------------------------------------------------------- shared helpers

ConfigArg = Annotated[
    Path | None,
    typer.Argument(
        help="Config file (TOML or YAML). Omit it for the built-in published case.",
        show_default=False,
    ),
]


def load(path: Path | None) -> tuple[Config, dict[str, Any], str]:
    """The validated config, its raw mapping and a name for messages."""
    if path is None:
        return Config(), {}, "built-in default (the published Hyperloop case)"
    config = load_config(path)
    if config.vehicle.n_magnets > 1:  # a layout that needs a magnet to push: refused here
        from ..model.bridge import check_layout

        try:
            check_layout(config)
        except ConfigError as exc:
            raise exc.in_file(str(path)) from None
    return config, read_config_file(path), str(path)


def refuse_same_file(flag: str, output: Path, inputs: Sequence[tuple[str, Path | None]]) -> None:
    """Fail if the output ``flag`` (e.g. ``-o``) names one of ``inputs`` (``(what, path)``),
    so that no command ever overwrites the file it reads."""
    for what, path in inputs:
        if path is not None and same_file(Path(output), Path(path)):
            fail(f"{flag} {output}: is also the {what}; give a different output file")


def check_backend(backend: str, scheduler: str | None, jobs: int, choices: Sequence[str]) -> None:
    """Refuse, before any work, a ``--backend`` not in ``choices``, a ``--scheduler`` without
    ``--backend dask``, ``--backend dask`` without dask.distributed installed or without
    ``--scheduler``, and a ``--jobs`` that is not a number of workers or -1."""
    from ..runs.backends import check_jobs

    if backend not in choices:
        fail(f"--backend: must be one of {', '.join(choices)}, got {backend!r}")
    if scheduler is not None and backend != "dask":
        fail(f"--scheduler {scheduler}: applies only with --backend dask (the backend is {backend})")
    if backend == "dask":
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            fail("--backend dask: needs dask.distributed, which is not installed "
                 "(pip install 'hlstab[dask]')")
        if not scheduler:
            fail("--backend dask: needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    try:
        check_jobs(jobs)
    except ParameterError as exc:
        fail(f"--jobs: {exc.problem}")


def resume_hint(command: Sequence[str], output: Path | str, exc: BaseException) -> str:
    """The one line a command prints when a run stops early: what happened, where the
    finished parts are, and the command to resume (quoted for a POSIX shell)."""
    again = shlex.join([*map(str, command), "--resume"])
    what = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"error: {exc}"
    from ..runs.store import parts_dir

    parts = parts_dir(output)
    if not parts.is_dir():
        return f"hlstab: {what}; nothing was finished (run again: {shlex.join(map(str, command))})"
    return f"hlstab: {what}; finished parts are kept in {parts}. Resume with: {again}"


@contextlib.contextmanager
def long_run(command: Sequence[str | Path], output: Path) -> Iterator[None]:
    """The body of a long command (`hlstab.runs.engine`): SIGINT and SIGTERM stop it as
    Ctrl-C does, and an interruption or a dead worker ends the command with one line
    naming the kept parts and the quoted command to resume (``command``: this one,
    without ``--resume``); exit codes 130 (SIGINT), 143 (SIGTERM), 1 (a dead worker)."""
    from ..runs.backends import WorkerLost
    from ..runs.engine import interruptible

    try:
        with interruptible():
            yield
    except (KeyboardInterrupt, WorkerLost) as exc:
        typer.echo(resume_hint([str(c) for c in command], output, exc), err=True)
        code = 128 + getattr(exc, "signum", 2) if isinstance(exc, KeyboardInterrupt) else 1
        raise typer.Exit(code) from None


def main() -> None:
    """Entry point of the `hlstab` console script (numpy without the transparent-hugepage
    advice for the whole command: `hlstab.runs.pages`)."""
    from ..runs.pages import small_pages

    code: int | str | None = 0
    try:
        with small_pages():
            app()
    except KeyboardInterrupt:  # pragma: no cover - interactive
        typer.echo("hlstab: interrupted", err=True)
        code = 130
    except SystemExit as exc:
        code = exc.code
    _end(code)


def _end(code: int | str | None) -> None:
    """End the process with ``code`` (``sys.exit`` semantics), after a successful command
    without the interpreter's teardown.

    The teardown would only free the modules, which costs 0.2-0.3 s after an eigenvalue
    run (numba's compiled kernels; measured on the project machine).  It is skipped only
    when nothing can depend on it: the command succeeded (every output is written,
    closed and renamed inside its ``with`` blocks), no worker process is alive (a
    reusable process pool left running would be shut down by the teardown) and no
    other non-daemon thread runs.  The exit handlers still run (loky's clean-up of its
    semaphores among them)."""
    import atexit
    import multiprocessing
    import threading

    others = [t for t in threading.enumerate()
              if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if code not in (0, None) or others or multiprocessing.active_children():
        sys.exit(code)
    atexit._run_exitfuncs()  # what sys.exit would run, without the teardown
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


# --------------------------------------------------------------------------- the commands
# Each module defines one command and registers it on `app` when imported; the order here
# is the order of `hlstab --help`.  A new command: a module cli/NAME.py and one line here.
# isort: off
from . import info as _info  # noqa: E402,F401  (registers `hlstab info`)
from . import init as _init  # noqa: E402,F401  (registers `hlstab init`)
from . import sweep as _sweep  # noqa: E402,F401  (registers `hlstab sweep`)
from . import simulate as _simulate  # noqa: E402,F401  (registers `hlstab simulate`)
from . import plot as _plot  # noqa: E402,F401  (registers `hlstab plot`)
from . import hopf as _hopf  # noqa: E402,F401  (registers `hlstab hopf`)
from . import atlas as _atlas  # noqa: E402,F401  (registers `hlstab atlas`)
from . import basin as _basin  # noqa: E402,F401  (registers `hlstab basin`; basin helper)
from . import design as _design  # noqa: E402,F401  (registers `hlstab design`; basin helper)
# isort: on
from . import cycles as _cycles  # noqa: E402, F401  (registers `hlstab cycles`; issue 20)
