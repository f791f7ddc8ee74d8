"""Shared helpers of the pixel tests: render a figure and map data to image pixels."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import imread


def render(fig: Figure) -> np.ndarray:
    """Save ``fig`` as PNG at its own dpi and read the pixels back (rows top to bottom)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    buf.seek(0)
    return imread(buf)[..., :3]


def to_pixels(ax: Axes, x: np.ndarray, y: np.ndarray, height: int) -> np.ndarray:
    """Data coordinates -> (column, row) of the rendered image."""
    disp = ax.transData.transform(np.column_stack([x, y]))
    return np.column_stack([disp[:, 0], height - disp[:, 1]])


def distance_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (n, 2) to the polyline ``line`` (m, 2; NaN rows split it)."""
    a, b = line[:-1], line[1:]
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if len(a) == 0:
        return np.full(len(p), np.inf)
    ab = b - a
    t = np.einsum("mk,nmk->nm", ab, p[:, None, :] - a[None]) / np.maximum(
        np.einsum("mk,mk->m", ab, ab), 1e-300)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - closest, axis=-1), axis=1)


#: modules that plotting must never import (it reads result files only)
PHYSICS_MODULES = ("hlstab.model.guideway", "hlstab.model.characteristic", "hlstab.linear.eigenvalues", "hlstab.linear.counting",
                   "hlstab.runs.sweep", "hlstab.model.bridge", "hlstab.model.suspension", "hlstab.nonlinear.plant", "hlstab.nonlinear.solvers")


def _clean_env() -> dict[str, str]:
    """A bare environment (no rc files, no backend choice) that keeps the worktree's
    PYTHONPATH, so the fresh interpreter runs the code under test."""
    env = {"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}
    if "PYTHONPATH" in os.environ:
        env["PYTHONPATH"] = os.environ["PYTHONPATH"]
    return env


def assert_charts_without_physics(body: str, png: Path) -> None:
    """Run ``body`` in a fresh interpreter; it must load no physics module and write ``png``."""
    code = ("import sys\n" + textwrap.dedent(body)
            + f"\nloaded = [m for m in {PHYSICS_MODULES!r} if m in sys.modules]"
            + "\nassert not loaded, loaded\nprint('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_clean_env(), timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
