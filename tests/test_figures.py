"""The figures of the docs are current: drawn by ``scripts/make_figures.py`` from the configs,
listed in ``docs/figures/manifest.json`` with the config text, the plot options, the PNG and a
tolerant fingerprint of the data they were drawn from. A config, an option or the code
changing what a figure shows fails here until ``python scripts/make_figures.py`` is run."""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_figures", ROOT / "scripts" / "make_figures.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_figures", module)
    spec.loader.exec_module(module)
    return module


MF = _script()
MANIFEST = MF.load_manifest()["figures"]
STALE = "docs/figures is stale: run `python scripts/make_figures.py`"


def test_manifest_lists_exactly_the_figures() -> None:
    """Every PNG of docs/figures and docs/figures/cycles (but those drawn elsewhere, each
    with its reason: ``UNMANAGED``) is in the manifest, and nothing else."""
    figures = ROOT / "docs" / "figures"
    pngs = {p.relative_to(figures).with_suffix("").as_posix()
            for p in [*figures.glob("*.png"), *figures.glob("cycles/*.png")]} - set(MF.UNMANAGED)
    assert pngs == set(MANIFEST) == set(MF.BY_NAME), (pngs ^ set(MANIFEST)) | (pngs ^ set(MF.BY_NAME))
    for name, why in MF.UNMANAGED.items():
        assert (figures / f"{name}.png").is_file() and why


def test_every_figure_is_shown_somewhere() -> None:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    text = "\n".join(p.read_text() for p in pages)
    for name in MF.BY_NAME:
        assert re.search(rf"figures/{re.escape(name)}\.png", text), f"{name}.png is in no page"


@pytest.mark.parametrize("name", sorted(MF.BY_NAME))
def test_figure_matches_its_config_options_and_png(name: str) -> None:
    figure, entry = MF.BY_NAME[name], MANIFEST[name]
    config = ROOT / figure.data.config
    assert entry["config"] == figure.data.config, STALE
    assert entry["config_sha256"] == hashlib.sha256(config.read_bytes()).hexdigest(), (
        f"{figure.data.config} changed since {name}.png was drawn; {STALE}")
    assert (entry["kind"], entry["options"], entry["plot"]) == (
        figure.data.kind, figure.data.options, MF.json.loads(MF.json.dumps(figure.plot))), STALE
    overlay = figure.cycles  # a cycles file drawn on top: its computation is recorded too
    assert entry.get("cycles") == (None if overlay is None else {
        "config": overlay.config, "kind": overlay.kind, "options": overlay.options}), STALE
    png = ROOT / "docs" / "figures" / f"{name}.png"
    assert entry["png_sha256"] == hashlib.sha256(png.read_bytes()).hexdigest(), (
        f"{name}.png is not the one the manifest records; {STALE}")


def test_compare_tolerates_rounding_and_catches_changes() -> None:
    """The comparison itself: equal and rounded fingerprints pass, a changed one does not."""
    stored = MANIFEST["eigenvalues-vs-speed"]["data"]
    assert MF.compare(stored, copy.deepcopy(stored)) == []
    rounded = copy.deepcopy(stored)
    name = next(k for k, v in rounded.items() if v.get("stats") and not v.get("boundary"))
    rounded[name]["stats"] = [x * (1 + 1e-9) for x in rounded[name]["stats"]]
    assert MF.compare(stored, rounded) == []
    changed = copy.deepcopy(stored)
    changed[name]["stats"] = [x * (1 + 1e-3) + 1e-3 for x in changed[name]["stats"]]
    assert MF.compare(stored, changed)
    counted = copy.deepcopy(stored)
    name = next(k for k, v in counted.items() if "counts" in v and not v.get("boundary"))
    value = next(iter(counted[name]["counts"]))
    counted[name]["counts"][value] += 50
    assert MF.compare(stored, counted)
    missing = copy.deepcopy(stored)
    missing.pop(name)
    assert MF.compare(stored, missing)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(f.name for f in MF.ALL if f.cheap))
def test_cheap_figures_are_drawn_from_current_results(name: str) -> None:
    """Recompute the data of the cheap figures (a few seconds each) and compare."""
    figure = MF.BY_NAME[name]
    problems = MF.compare(MANIFEST[name]["data"], MF.fingerprint(MF.compute(figure.data)))
    assert not problems, f"{name}: {'; '.join(problems[:10])}; {STALE}"
