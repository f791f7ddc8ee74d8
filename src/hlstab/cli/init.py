"""`hlstab init`: write a commented starter config (TOML, or YAML for a .yaml/.yml name)."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Annotated

import typer

from .app import app, fail, user_errors

__all__ = ["init", "starter_text"]

_YAML_HEADER = """\
# hlstab configuration: the published Hyperloop case (every value here is the default).
#
# Values are plain numbers in SI or strings with units ("20 kV/m"); every section
# and every key is optional. Run `hlstab info THIS_FILE` to see the values in SI
# and the derived quantities (critical speed, steady current, Kp_min, ...).
# (The commented TOML version: `hlstab init my.toml`.)
"""


def starter_text(path: Path) -> str:
    """The starter config for ``path``: the commented TOML template, or the same values as
    YAML when the name ends in ``.yaml``/``.yml`` (the format hlstab reads by suffix)."""
    text = resources.files("hlstab").joinpath("config/paper.toml").read_text(encoding="utf-8")
    if path.suffix.lower() not in (".yaml", ".yml"):
        return text
    import tomllib

    import yaml  # type: ignore[import-untyped]

    return _YAML_HEADER + yaml.safe_dump(tomllib.loads(text), sort_keys=False, allow_unicode=True)


@app.command()
@user_errors
def init(
    path: Annotated[Path, typer.Argument(help="Where to write the starter config.", show_default=False)],
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write a commented starter config (the published case, every key spelled out).

    A name ending in .yaml or .yml gets YAML, any other name TOML.
    """
    if path.is_dir():
        fail(f"{path}: is a directory; give the name of the config file to write")
    if path.exists() and not force:
        fail(f"{path}: file exists; use --force to overwrite it")
    parent = path.parent
    if not parent.exists():
        fail(f"{path}: directory {parent} does not exist")
    if not parent.is_dir():
        fail(f"{path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK):
        fail(f"{path}: directory {parent} is not writable")
    text = starter_text(path)
    from ..results.files import write_safely

    try:  # lock, temporary and rename, a full disk as one line (as every writer)
        write_safely(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), what="config")
    except OSError as exc:
        fail(f"{path}: cannot write the config ({exc.strerror or exc})")
    typer.echo(f"wrote {path}; next: hlstab info {path}")
