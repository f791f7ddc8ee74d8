"""The look of every hlstab chart: rc style, colours, figures, axis display units and
labels, short text helpers."""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..config.parameters import chart_labels

__all__ = ["GainAxis", "new_figure", "shown_axis", "style"]

Float = NDArray[np.float64]

LAYOUTS = ("panels", "overlay")
FIELDS = ("verdict", "abscissa")
FORMATS = ("png", "pdf", "svg")

#: Speeds up to this ``v/c_cr`` go in the first panel of the overlay layout, the
#: rest in the second (the published two-panel figure: 0.1-1.1 and 1.2-2 c_cr).
OVERLAY_SPLIT = 1.1

# Colours: unstable grey, an Okabe-Ito palette (colour-blind safe) for lines.
GREY = "#a8a8a8"
STABLE = "#ffffff"
MARGINAL = "#e69f00"
NO_DATA = "#d9d9d9"
BLUE, VERMILION, GREEN, ORANGE, SKY, PURPLE = (
    "#0072b2", "#d55e00", "#009e73", "#e69f00", "#56b4e9", "#cc79a7",
)
CURRENT_ZERO = "#f3d9a6"
CURRENT_ZERO_BAR = "#e3a83a"
UNSTABLE_ALL = "#8a8a8a"
#: with more current-zero intervals than this, the full-history panels mark them with a
#: bar at their foot instead of shading (the zoom always shades)
MAX_SHADED_INTERVALS = 12
#: with more oscillation cycles than this, the full histories show each cycle's range
#: (a band) instead of the individual cycles, which would only draw moire
MAX_DRAWN_CYCLES = 60
SAVE_DPI = 200
#: Marginal cells are also marked with a cross when there are at most this many in a
#: chart (isolated cells are smaller than a pixel; large marginal areas show as colour).
MAX_MARGINAL_MARKERS = 200

_STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "figure.titlesize": 11.0,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.3,
    "xtick.direction": "in",
    "ytick.direction": "in",
    "xtick.top": True,
    "ytick.right": True,
    "xtick.major.size": 3.5,
    "ytick.major.size": 3.5,
    "xtick.minor.visible": True,
    "ytick.minor.visible": True,
    "mathtext.fontset": "dejavusans",
    "axes.formatter.use_mathtext": True,
    "figure.dpi": 100.0,
    "savefig.dpi": SAVE_DPI,
    "svg.hashsalt": "hlstab",
    "image.interpolation": "nearest",
    "pdf.fonttype": 42,
}

V_LABEL = r"$v/c_\mathrm{cr}$"


@contextmanager
def style() -> Iterator[None]:
    """The rc settings of every hlstab chart (a context, so nothing global changes)."""
    with mpl.rc_context(_STYLE):  # type: ignore[arg-type]
        yield


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    engine: Any = fig.get_layout_engine()  # constrained: takes the pads and spaces
    engine.set(h_pad=0.04, w_pad=0.04, hspace=0.02, wspace=0.02)
    return fig



#: display of the gain axes: symbol, SI unit of the file -> (unit shown, factor)
_GAIN_DISPLAY: dict[str, tuple[str, dict[str, tuple[str, float]]]] = {
    "v_ratio": (r"$v/c_\mathrm{cr}$", {}),
    **chart_labels(),  # the gains and every swept parameter, from the parameter table
}


def unit_label(unit: str) -> str:
    """An SI unit string of the file as shown to users ("N*s/m" -> "N s/m", ohm -> Omega,
    "m^2" -> m with a superscript 2)."""
    text = unit.replace("*", " ").replace("ohm", r"$\Omega$")
    text = re.sub(r"\^(-?\d+)", r"$^{\1}$", text)
    return "" if text in ("1", "") else text


@dataclass(frozen=True)
class GainAxis:
    """One axis of the gain plane: its name in the file, SI values and SI unit."""

    name: str
    values: Float
    units: str

    @property
    def symbol(self) -> str:
        return _GAIN_DISPLAY.get(self.name, (self.name, {}))[0]

    @property
    def _shown(self) -> tuple[str, float]:
        fixed = _GAIN_DISPLAY.get(self.name, ("", {}))[1]
        if self.units in fixed:
            return fixed[self.units]
        # other gains (contact stiffness, damping): an SI prefix for values of 1-1000
        values = np.abs(np.asarray(self.values, dtype=float))
        values = values[np.isfinite(values)]
        big = float(values.max()) if values.size else 0.0
        if self.units not in ("1", "") and not self.units.startswith("kg"):
            for prefix, factor in (("G", 1e-9), ("M", 1e-6), ("k", 1e-3)):
                if big * factor >= 1.0:
                    return prefix + unit_label(self.units), factor
        return unit_label(self.units), 1.0

    @property
    def unit_text(self) -> str:
        return self._shown[0]

    @property
    def factor(self) -> float:
        """Multiply SI values by this to get the shown unit."""
        return self._shown[1]

    @property
    def label(self) -> str:
        return f"{self.symbol} ({self.unit_text})" if self.unit_text else self.symbol

    def shown(self, values: Any) -> Any:
        return np.asarray(values, dtype=float) * self.factor

    def text(self, value: float) -> str:
        if not math.isfinite(value):
            return f"{self.symbol} = " + (r"$\infty$" if value > 0 else r"$-\infty$")
        if self.name == "v_ratio":
            return f"{self.symbol} = {v_text(value)}"
        return f"{self.symbol} = {value * self.factor:.3g} {self.unit_text}".rstrip()


def legend_columns(handles: Sequence[Any], width: float) -> int:
    """The most legend columns whose entries fit across ``width`` inches (8 pt text)."""
    def plain(label: str) -> str:
        label = re.sub(r"\\(mathrm|min|max|,)", "", label)
        return re.sub(r"[${}_\\]", "", label)

    sizes = np.array([0.06 * len(plain(str(h.get_label()))) + 0.55 for h in handles])
    for ncols in range(len(handles), 1, -1):
        columns = np.array_split(sizes, ncols)  # as matplotlib splits the entries
        if sum(float(c.max()) for c in columns if c.size) <= width - 0.3:
            return ncols
    return 1


def grid_shape(n: int) -> tuple[int, int]:
    ncols = n if n <= 4 else math.ceil(math.sqrt(1.25 * n))
    return math.ceil(n / ncols), ncols


def v_text(v: float) -> str:
    """A speed ratio with as few decimals as it needs (at least one): 2.0, 0.25, 1.3."""
    for d in range(1, 5):
        if abs(round(v, d) - v) <= 1e-9 * max(1.0, abs(v)):
            return f"{v:.{d}f}"
    return f"{v:.4g}"


def v_title(v: float) -> str:
    return rf"$v/c_\mathrm{{cr}}$ = {v_text(v)}"


# =========================================================================== gain plane



def shown_axis(axis: Any) -> GainAxis:
    """The display of a result's axis (anything with ``name``, ``values``, ``units``)."""
    return GainAxis(axis.name, np.asarray(axis.values, dtype=float), axis.units)


def dim_axis(data: Any, name: str) -> GainAxis:
    """The display of dimension ``name`` of a sweep (numeric)."""
    return GainAxis(name, np.asarray(data.coord(name), dtype=float), data.units_of(name))
