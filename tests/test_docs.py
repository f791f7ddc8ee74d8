"""The README and the docs stay true: every Python example runs, every command named exists,
the config reference is the schema's, and CI runs the README's test command.

Each page's Python blocks run in order, in one fresh interpreter (one namespace, as in a
notebook), in a temporary directory that holds small versions of the files the examples
read: ``results.h5`` (a gain-plane sweep at 0.5 and 1.3 c_cr), ``compare.h5`` (the same
over ``guideway_model``), ``limit-cycle.h5`` (1 s of the limit-cycle case) and a copy of
``configs/``, as in the repository's root. A block
preceded by ``<!-- docs-test: no-run -->`` (it needs a cluster) is only compiled.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from clihelp import cli_invoke

from hlstab.config.schema import reference_table

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
NO_RUN = "<!-- docs-test: no-run -->"
PAGE_TIMEOUT = 180  # s, one page's examples together (they take a few seconds)

# Small versions of the files the examples read (fast: a few seconds in all).
_SWEEP = """
[sweep]
v_ratio = [0.5, 1.3]
Kp = { start = "0 kV/m", stop = "60 kV/m", num = 31 }
Kd = { start = "0 kV*s/m", stop = "100 kV*s/m", num = 31 }
"""
_COMPARE = _SWEEP + 'guideway_model = ["beam", "lumped", "rigid"]\n'
_LIMIT_CYCLE = """
[control]
Kp = "20 kV/m"
Kd = "20 kV*s/m"
[simulation]
v_ratio = 1.3
duration = "1 s"
gap_offset = "1 mm"
"""


def code_blocks(text: str, language: str) -> list[tuple[str, bool]]:
    """The fenced blocks of ``language`` in ``text``, each with whether it is to run."""
    blocks = []
    for m in re.finditer(rf"^```{language}[^\n]*\n(.*?)^```", text, flags=re.S | re.M):
        before = text[: m.start()].rstrip().rsplit("\n", 1)[-1]
        blocks.append((m.group(1), before.strip() != NO_RUN))
    return blocks


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


PYTHON_PAGES = [p for p in PAGES if code_blocks(p.read_text(), "python")]


@pytest.fixture(scope="module")
def example_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with the small ``results.h5``, ``compare.h5`` and ``limit-cycle.h5``."""
    d = tmp_path_factory.mktemp("doc-files")
    for name, text, command in (
        ("results", _SWEEP, "sweep"),
        ("compare", _COMPARE, "sweep"),
        ("limit-cycle", _LIMIT_CYCLE, "simulate"),
    ):
        (d / f"{name}.toml").write_text(text)
        extra = ("--jobs", "1", "--quiet") if command == "sweep" else ()
        code, out, err = cli_invoke(command, d / f"{name}.toml", "-o", d / f"{name}.h5", *extra)
        assert code == 0, (name, out, err)
        (d / f"{name}.toml").unlink()
    return d


def test_the_docs_have_python_examples() -> None:
    names = {_rel(p) for p in PYTHON_PAGES}
    assert {"README.md", "docs/python.md"} <= names, names


@pytest.mark.slow
@pytest.mark.parametrize("page", PYTHON_PAGES, ids=_rel)
def test_python_examples_run(page: Path, example_files: Path, tmp_path: Path) -> None:
    blocks = code_blocks(page.read_text(), "python")
    for name in ("results.h5", "compare.h5", "limit-cycle.h5"):
        shutil.copy(example_files / name, tmp_path / name)
    shutil.copytree(ROOT / "configs", tmp_path / "configs")  # the examples name configs/*.toml
    parts = []
    for i, (code, run) in enumerate(blocks):
        compile(code, f"{_rel(page)} block {i + 1}", "exec")  # every block at least compiles
        if run:
            parts.append(f"print('--- block {i + 1}', flush=True)\n{code}")
    script = tmp_path / "examples.py"
    script.write_text("\n".join(parts))
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
        timeout=PAGE_TIMEOUT, env={**_env(), "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, f"{_rel(page)}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"


def _env() -> dict[str, str]:
    import os

    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _commands(page: Path) -> list[list[str]]:
    """Every ``hlstab ...`` command line of the page's bash blocks, as argument lists."""
    found = []
    for code, _ in code_blocks(page.read_text(), "bash"):
        for line in code.splitlines():
            for part in re.split(r"&&|;|\s\|\s", line.split(" #", 1)[0]):
                words = [w.strip("[]") for w in shlex.split(part.strip().rstrip("&"), comments=True)]
                if words[:1] == ["hlstab"]:
                    found.append(words[1:])
    return found


@pytest.mark.parametrize("page", [p for p in PAGES if _commands(p)], ids=_rel)
def test_every_command_named_exists_with_its_options(page: Path) -> None:
    """``hlstab CMD --help`` works for each command named, and lists every option used."""
    for words in _commands(page):
        assert words, f"{_rel(page)}: a bare 'hlstab'"
        code, out, err = cli_invoke(words[0], "--help")
        assert code == 0, (words, out, err)
        help_text = re.sub(r"\s+", " ", out)
        for word in words[1:]:
            option = word.split("=", 1)[0]
            if option.startswith("-") and option not in ("-", "--"):
                assert re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", help_text), (
                    f"{_rel(page)}: 'hlstab {' '.join(words)}': {option} not in the help"
                )


def test_config_reference_is_current() -> None:
    text = (ROOT / "docs" / "config.md").read_text()
    start, end = "<!-- config-reference:start -->", "<!-- config-reference:end -->"
    table = text.split(start, 1)[1].split(end, 1)[0].strip()
    assert table == reference_table(), "run scripts/update-config-reference"


def _readme_setup() -> tuple[str, str]:
    blocks = [code for code, _ in code_blocks(README.read_text(), "bash")]
    return blocks[0], blocks[1]


def test_readme_starts_with_the_two_commands() -> None:
    first, second = _readme_setup()
    assert "pip install -e ." in first and "hlstab sweep" in first
    assert 'pip install -e ".[test]"' in second and "python -m pytest -q -n 2" in second


def test_readme_is_short() -> None:
    assert len(README.read_bytes()) <= 10_000


def test_ci_runs_the_readme_test_command() -> None:
    """.ci/run installs at least the README's extras and runs exactly its test command."""
    second = _readme_setup()[1]
    test_command = second.split("&&")[-1].split("#")[0].strip()
    ci = (ROOT / ".ci/run").read_text()
    lines = [line.strip() for line in ci.splitlines()]
    assert test_command in lines, (test_command, ci)
    extras = re.search(r'pip install -e "\.\[([\w,]+)\]"', second)
    assert extras is not None
    installed = re.search(r'pip install --quiet -c \.ci/constraints\.txt -e "\.\[([\w,]+)\]"', ci)
    assert installed is not None, ci
    assert set(extras.group(1).split(",")) | {"lint"} <= set(installed.group(1).split(","))
    assert "set -euo pipefail" in ci and "mkdocs build --strict" in ci
    assert "mypy" in lines or any(line.startswith("mypy ") for line in lines), ci
    assert "pip freeze" in ci, "CI records the resolved versions"


def test_lint_tools_are_pinned_exactly_and_alike() -> None:
    """ruff and mypy: exact pins in the `lint` extra, the same in .ci/constraints.txt (so a new
    release of either cannot break a green main), and none of them in the test extra."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    lint = dict(req.split("==") for req in extras["lint"])
    assert set(lint) == {"ruff", "mypy"} and all(re.fullmatch(r"[\d.]+", v) for v in lint.values())
    constraints = {}
    for line in (ROOT / ".ci/constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            constraints[name.lower()] = version
    assert all(constraints[name] == version for name, version in lint.items()), constraints
    assert {"mkdocs", "mkdocs-material", "mkdocstrings", "mkdocstrings-python"} <= set(constraints)
    assert not any(req.split("[")[0].split(">")[0] in lint for req in extras["test"])
    assert isinstance(project["license"], str), "an SPDX string, not a table (setuptools >= 77)"


def test_readme_links_and_figures_exist() -> None:
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#\s]+)", text)
    local = [t for t in targets if not re.match(r"\w+://", t)]
    assert local, "the README links to the docs pages"
    for target in local:
        assert (ROOT / target).exists(), target


def test_every_config_in_configs_loads() -> None:
    from hlstab.config.schema import load_config

    for path in sorted((ROOT / "configs").glob("*.toml")):
        load_config(path)


def test_code_blocks_parser() -> None:
    text = textwrap.dedent(f"""\
        ```python
        a = 1
        ```
        {NO_RUN}
        ```python
        b = 2
        ```
        """)
    assert code_blocks(text, "python") == [("a = 1\n", True), ("b = 2\n", False)]


# ---- the repository names no build machine, and the init template is complete ----------

#: absolute paths of the machine the project was built on (or of any one machine)
MACHINE_PATHS = re.compile("|".join(("/" + "work/", "/" + "home/", "/" + "root/", "/" + "Users/",
                                     "/" + "mnt/", "/" + "ref/")))


def _tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True,
                             timeout=60).stdout.decode()
        files = [ROOT / name for name in out.split("\0") if name]
    except (OSError, subprocess.SubprocessError):  # not a git checkout (an sdist)
        skip = {".git", ".venv", "site", "build", "dist", "out", "__pycache__", ".ci-venv"}
        files = [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.parts)]
    return [p for p in files if p.is_file() and p.suffix not in {".png", ".h5", ".npz", ".pdf"}]


def test_no_build_machine_paths_in_the_repository() -> None:
    """Docs, scripts, tests and configs name files by arguments or temporary directories, never
    by a path that exists only on one machine (a clone has no reference file of the build box)."""
    found = []
    for path in _tracked_text_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if MACHINE_PATHS.search(line):
                found.append(f"{_rel(path)}:{i}: {line.strip()}")
    assert not found, "\n".join(found)


def test_docs_cite_the_model_page_not_a_file_outside() -> None:
    for page in PAGES:
        text = page.read_text()
        assert "MODEL.md" not in text and "../shared" not in text, _rel(page)
    model = (ROOT / "docs" / "model.md").read_text()
    sections = re.findall(r"^## (\d+)\. ", model, flags=re.M)
    assert sections == [str(n) for n in range(1, 15)], sections  # the numbers the code cites


def test_every_section_cited_by_the_code_exists() -> None:
    model = (ROOT / "docs" / "model.md").read_text()
    present = {int(n) for n in re.findall(r"^## (\d+)\. ", model, flags=re.M)}
    cited = set()
    for path in (ROOT / "src").rglob("*.py"):
        for m in re.finditer(r"docs/model\.md,? (?:sec(?:tion)?s?\.?) ?([\d\s,and-]+)", path.read_text()):
            cited |= {int(n) for n in re.findall(r"\d+", m.group(1))}
    assert cited and cited <= present, sorted(cited - present)


TEMPLATE = ROOT / "src" / "hlstab" / "config" / "paper.toml"


def _template_sections(text: str) -> dict[str, str]:
    """``{section: its lines}`` of the template (headers ``[name]``, or ``# [name]`` for a
    section that is all commented out: a command's settings that the template cannot spell
    before that command's schema exists)."""
    parts = re.split(r"^(?:# )?\[(\w+)\][^\n]*$", text, flags=re.M)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts), 2)}


def _names_a_key(body: str, key: str) -> bool:
    """``key = ...`` in the section (commented or not), or ``key`` listed on its line
    ``# not keys here: ...`` (inherited fields the section refuses)."""
    if re.search(rf"(?<![\w.]){re.escape(key)}\s*=", body):
        return True
    refused = re.findall(r"^# not keys here: ([^(\n]*)", body, flags=re.M)
    return any(key in [w.strip() for w in line.split(",")] for line in refused)


def test_init_template_has_every_section_and_key_of_the_schema() -> None:
    """`hlstab init` writes every section and every key of the schema, each commented (a key
    that is off by default as a commented line), and loads to the defaults."""
    from hlstab.config.schema import Config, load_config

    sections = _template_sections(TEMPLATE.read_text())
    missing = []
    for name, info in Config.model_fields.items():
        model = info.annotation
        assert isinstance(model, type), (name, model)
        if name not in sections:
            missing.append(f"[{name}]")
            continue
        for key in model.model_fields:
            if not _names_a_key(sections[name], key):
                missing.append(f"[{name}] {key}")
    assert not missing, f"the init template lacks: {', '.join(missing)}"
    for name, body in sections.items():
        for line in body.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                assert "#" in line, f"[{name}]: no comment on {line.strip()!r}"
    assert load_config(TEMPLATE) == Config()
    assert (ROOT / "configs" / "paper.toml").read_text() == TEMPLATE.read_text(), (
        "configs/paper.toml is the init template's copy")
