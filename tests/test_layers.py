"""The package layers (docs/development.md): imports go downwards only, across the whole
import graph of ``src/hlstab`` (module-level, function-level and typing-only imports,
relative and absolute), and no module reads another module's private (underscore) names.

The graph is read with `ast` from the source files (nothing is imported).  Violations in
files that other helpers own are listed in the ``PENDING`` tables with the owner named; the
tests also fail when a listed violation no longer occurs, so the tables only shrink.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "hlstab"

#: layer of each top-level part of the package, from the bottom up (docs/development.md)
LAYERS: dict[str, int] = {
    "errors": 1, "_version": 1, "compiled": 1,
    "config": 2,
    "model": 3,
    "linear": 4,
    "nonlinear": 5,
    "plot": 6,
    "results": 7,
    "runs": 8,
    "api": 9,
    "cli": 10,
    "": 11,  # the package itself (hlstab/__init__.py, __main__.py): the top
    "__main__": 11,
}
#: the physics, which the plot layer must not import (it draws what it is handed)
PHYSICS = ("model", "linear", "nonlinear")

#: upward imports still in files other helpers own: (importer, imported module) -> owner
PENDING_UPWARD: dict[tuple[str, str], str] = {
}
#: physics imported by the plot layer, in files other helpers own -> owner
PENDING_PLOT_PHYSICS: dict[tuple[str, str], str] = {
}
#: pyplot imported (figures must be `matplotlib.figure.Figure`), in files others own -> owner
PENDING_PYPLOT: dict[tuple[str, str], str] = {
}
#: private names read across modules, in files other helpers own -> owner
PENDING_PRIVATE: dict[tuple[str, str], str] = {
}


@dataclass(frozen=True)
class Import:
    importer: str  # dotted module name
    module: str  # the imported module (the package for ``from pkg import name``)
    names: tuple[str, ...]  # the names of ``from module import a, b`` (empty for ``import``)
    line: int


def module_name(path: Path) -> tuple[str, bool]:
    """``(dotted name, is a package __init__)`` of a source file under `SRC`."""
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


@functools.cache
def _is_module(root: Path, dotted: str) -> bool:
    rel = Path(*dotted.split("."))
    return (root.parent / rel).with_suffix(".py").is_file() or (root.parent / rel / "__init__.py").is_file()


def is_module(dotted: str) -> bool:
    return _is_module(SRC, dotted)


@functools.cache
def _tree(path: Path, mtime: float) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def tree_of(path: Path) -> ast.Module:
    return _tree(path, path.stat().st_mtime)


def imports_of(path: Path) -> Iterator[Import]:
    """Every import statement of ``path``, anywhere in the file (functions, TYPE_CHECKING)."""
    name, package = module_name(path)
    base = name.split(".") if package else name.split(".")[:-1]
    for node in ast.walk(tree_of(path)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(name, alias.name, (), node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                target = ".".join([*anchor, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            yield Import(name, target, tuple(a.name for a in node.names), node.lineno)


def targets(imp: Import) -> list[str]:
    """The hlstab modules an import reaches: ``from pkg import mod`` reaches ``pkg.mod``."""
    if not (imp.module == "hlstab" or imp.module.startswith("hlstab.")):
        return []
    subs = [f"{imp.module}.{n}" for n in imp.names if is_module(f"{imp.module}.{n}")]
    plain = [n for n in imp.names if not is_module(f"{imp.module}.{n}")]
    return subs + ([imp.module] if plain or not imp.names else [])


def layer_part(dotted: str) -> str:
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else ""


def layer(dotted: str) -> int:
    part = layer_part(dotted)
    if part not in LAYERS:
        raise AssertionError(f"{dotted}: not in a layer of docs/development.md (add it to LAYERS)")
    return LAYERS[part]


def sources() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def upward_imports() -> dict[tuple[str, str], int]:
    """``(importer, imported module) -> line`` of every import into a higher layer."""
    found: dict[tuple[str, str], int] = {}
    for path in sources():
        for imp in imports_of(path):
            for target in targets(imp):
                if layer(target) > layer(imp.importer):
                    found.setdefault((imp.importer, target), imp.line)
    return found


def plot_physics_imports() -> dict[tuple[str, str], int]:
    found: dict[tuple[str, str], int] = {}
    for path in sources():
        for imp in imports_of(path):
            if layer_part(imp.importer) != "plot":
                continue
            for target in targets(imp):
                if layer_part(target) in PHYSICS:
                    found.setdefault((imp.importer, target), imp.line)
    return found


def pyplot_imports() -> dict[tuple[str, str], int]:
    """``(importer, "matplotlib.pyplot") -> line`` wherever pyplot or ``matplotlib.use`` is
    imported or called."""
    found: dict[tuple[str, str], int] = {}
    for path in sources():
        name, _ = module_name(path)
        for imp in imports_of(path):
            if imp.module == "matplotlib.pyplot" or (imp.module == "matplotlib"
                                                     and "pyplot" in imp.names):
                found.setdefault((name, "matplotlib.pyplot"), imp.line)
        for node in ast.walk(tree_of(path)):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "use" and isinstance(node.func.value, ast.Name)
                    and node.func.value.id in ("matplotlib", "mpl")):
                found.setdefault((name, "matplotlib.use"), node.lineno)
    return found


def private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_reads() -> dict[tuple[str, str], int]:
    """``(importer, module.name) -> line`` of every private name of another hlstab module read
    by ``from module import _name`` or ``alias._name`` (``alias`` bound to an hlstab module).
    A private *module* may be imported inside its own package (``from . import _kernels``)."""
    found: dict[tuple[str, str], int] = {}
    for path in sources():
        name, _ = module_name(path)
        tree = tree_of(path)
        aliases: dict[str, str] = {}
        for imp in imports_of(path):
            if not targets(imp):
                continue
            for n in imp.names:
                dotted = f"{imp.module}.{n}"
                if is_module(dotted):
                    aliases[n] = dotted
                    if private(n) and not name.startswith(imp.module + "."):
                        found.setdefault((name, dotted), imp.line)
                elif private(n) and imp.module != name:
                    found.setdefault((name, dotted), imp.line)
            if not imp.names:
                aliases[imp.module.split(".")[0]] = imp.module.split(".")[0]
        for node in ast.walk(tree):  # the aliases of ``from x import y as z`` too
            if isinstance(node, ast.ImportFrom):
                for a in node.names:
                    if a.asname and a.name in aliases:
                        aliases[a.asname] = aliases[a.name]
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and private(node.attr)
                    and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and aliases[node.value.id] != name):
                found.setdefault((name, f"{aliases[node.value.id]}.{node.attr}"), node.lineno)
    return found


def _check(found: dict[tuple[str, str], int], pending: dict[tuple[str, str], str],
           what: str) -> None:
    new = {k: v for k, v in found.items() if k not in pending}
    assert not new, f"{what}: " + "; ".join(f"{a} -> {b} (line {line})"
                                            for (a, b), line in sorted(new.items()))
    gone = sorted(set(pending) - set(found))
    assert not gone, (f"{what}: fixed, remove from the PENDING table: "
                      + "; ".join(f"{a} -> {b}" for a, b in gone))


def test_every_module_is_in_a_layer() -> None:
    for path in sources():
        layer(module_name(path)[0])


def test_imports_go_downwards_only() -> None:
    _check(upward_imports(), PENDING_UPWARD, "upward imports")


def test_plot_imports_no_physics() -> None:
    _check(plot_physics_imports(), PENDING_PLOT_PHYSICS, "physics imported by plot/")


def test_no_pyplot() -> None:
    _check(pyplot_imports(), PENDING_PYPLOT, "pyplot / matplotlib.use")


def test_no_private_names_across_modules() -> None:
    _check(private_reads(), PENDING_PRIVATE, "private names read across modules")


# ---- the checker itself: it finds what it must find (on small trees written here)


@pytest.fixture
def fake_tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "hlstab"
    for sub in ("config", "linear", "plot", "results"):
        (root / sub).mkdir(parents=True)
        (root / sub / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "_version.py").write_text("__version__ = '0'\n")
    monkeypatch.setitem(globals(), "SRC", root)
    return root


def test_checker_finds_function_level_relative_and_typing_imports(fake_tree: Path) -> None:
    (fake_tree / "results" / "hopf.py").write_text("X = 1\n_Y = 2\n")
    (fake_tree / "linear" / "a.py").write_text("_private = 1\n")
    (fake_tree / "config" / "schema.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from ..linear.a import thing\n"
        "def f():\n    import hlstab.plot\n    from .. import __version__\n")
    (fake_tree / "plot" / "draw.py").write_text(
        "from ..results import hopf as H\nfrom ..linear.a import _private\n"
        "from .._version import __version__\nY = H._Y\n")
    up = upward_imports()
    assert ("hlstab.config.schema", "hlstab.linear.a") in up  # typing-only, relative
    assert ("hlstab.config.schema", "hlstab.plot") in up  # function level, absolute
    assert ("hlstab.config.schema", "hlstab") in up  # the package's __init__ is the top
    assert ("hlstab.plot.draw", "hlstab.results.hopf") in up  # ``from pkg import module``
    assert ("hlstab.plot.draw", "hlstab._version") not in up
    assert ("hlstab.plot.draw", "hlstab.linear.a") in plot_physics_imports()
    priv = private_reads()
    assert ("hlstab.plot.draw", "hlstab.linear.a._private") in priv
    assert ("hlstab.plot.draw", "hlstab.results.hopf._Y") in priv
    with pytest.raises(AssertionError, match="remove from the PENDING"):
        _check(up, {**dict.fromkeys(up, "x"), ("hlstab.a", "hlstab.b"): "someone"}, "t")
