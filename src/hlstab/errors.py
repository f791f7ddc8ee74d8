"""The errors a user can fix: ``ValueError`` subclasses whose ``str()`` is one line.

The library raises them naming the parameter and the problem and knows
nothing of files, flags or exit codes; the command line (`hlstab.cli`)
adds the file or the flag and reports ``hlstab: error: ...`` with exit code 2.

- `UserError`: the base (any problem with the user's input).
- `ParameterError`: one named input (``parameter``) and its ``problem``.
- `ConfigError`: a config that cannot be used, with the ``source``
  (file, or ``None`` while the library does not know it), the ``section`` and
  the ``field``: ``"FILE: [section] field: problem"``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["ConfigError", "ParameterError", "UserError"]


class UserError(ValueError):
    """A problem with the user's input; ``str(error)`` is one line naming what and where."""


class ParameterError(UserError):
    """A library error about one input: ``str(error)`` is ``"parameter: problem"``."""

    def __init__(self, parameter: str, problem: str) -> None:
        super().__init__(f"{parameter}: {problem}")
        self.parameter = parameter
        self.problem = problem

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across worker processes
        return (type(self), (self.parameter, self.problem))


class ConfigError(UserError):
    """A config that cannot be used; ``str(error)`` is one line for the user.

    ``ConfigError("problem", source="my.toml", section="vehicle", field="M")``
    reads ``my.toml: [vehicle] M: problem``; every part but the problem is
    optional (a whole message may be given as the problem alone).
    """

    def __init__(self, problem: str, *, source: str | None = None, section: str | None = None,
                 field: str | None = None) -> None:
        self.problem = problem
        self.source = source
        self.section = section
        self.field = field
        super().__init__(self._text())

    def _text(self) -> str:
        where = " ".join(p for p in (f"[{self.section}]" if self.section else "", self.field or "") if p)
        parts = [p for p in (self.source, where) if p]
        return ": ".join([*parts, self.problem])

    def in_file(self, source: str) -> ConfigError:
        """The same error naming the file (or other source) it came from."""
        return ConfigError(self.problem, source=source, section=self.section, field=self.field)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_config_error, (self.problem, self.source, self.section, self.field))


def _config_error(problem: str, source: str | None, section: str | None,
                  field: str | None) -> ConfigError:
    return ConfigError(problem, source=source, section=section, field=field)
