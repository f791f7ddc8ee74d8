"""The README stays true: its config reference is the schema's, its commands exist."""

from __future__ import annotations

import re
from pathlib import Path

from hlstab.config.schema import reference_table

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_config_reference_is_current() -> None:
    start, end = "<!-- config-reference:start -->", "<!-- config-reference:end -->"
    table = README.split(start, 1)[1].split(end, 1)[0].strip()
    assert table == reference_table(), "run scripts/update-readme-reference"


def test_readme_starts_with_the_two_commands() -> None:
    blocks = re.findall(r"```bash\n(.*?)```", README, flags=re.S)
    first, second = blocks[0], blocks[1]
    assert "pip install -e ." in first and "hlstab sweep" in first
    assert 'pip install -e ".[test]"' in second and "python -m pytest -q" in second


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci/run").read_text()
    assert "python -m pytest -q" in ci and 'pip install --quiet -e ".[test]"' in ci


def test_every_config_in_configs_loads() -> None:
    from hlstab.config.schema import load_config

    for path in sorted((ROOT / "configs").glob("*.toml")):
        load_config(path)
