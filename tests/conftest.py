"""Shared fixtures of the test suite.

* ``cli``: the one CLI helper (tests/clihelp.py): ``cli(command, *args)`` in-process,
  ``cli.process(*args)`` in a real process, ``cli.user_error(command, args, *words)``.
* ``published_config`` and ``published_model``: the published case (docs/model.md section 3,
  R = 5 ohm) as a `hlstab.Config` and as the physics objects of ``build_model``.
* ``chart_set``: the published chart set (20 speeds x 201 x 201, with eigenvalues), the
  file of ``hlstab sweep`` on the default case, computed once per session (about 20 s on
  2 cores) by whichever test asks first.

Long runs carry the ``slow`` marker (registered in pyproject.toml):
``python -m pytest -q -m "not slow"`` is the quick local set, CI runs everything.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from clihelp import Cli, cli_invoke

if TYPE_CHECKING:
    from hlstab.config import Config
    from hlstab.model import Model


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli()


@pytest.fixture(scope="session")
def published_config() -> Config:
    from hlstab.config import Config

    return Config()


@pytest.fixture(scope="session")
def published_model(published_config: Config) -> Model:
    from hlstab.model import build_model

    return build_model(published_config)


@pytest.fixture(scope="session")
def chart_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The published chart set, written by ``hlstab sweep -o chart-set.h5 --jobs 2``."""
    path = tmp_path_factory.mktemp("chart-set") / "chart-set.h5"
    code, out, err = cli_invoke("sweep", "-o", path, "--jobs", "2", "--quiet")
    assert code == 0, (out, err)
    return path
