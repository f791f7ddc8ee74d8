"""Charts of hlstab result files (``hlstab plot``).

Plotting only *reads* result files: it never imports the physics modules and
never recomputes a verdict, an eigenvalue or a boundary.  Everything drawn is
in the file (derived display quantities, such as a gap rate from the sampled
gap, are finite differences of stored data).

The functions here are pure: they take the data read from a file and return a
:class:`matplotlib.figure.Figure` (created without pyplot, so they are
headless and leave no global state).  :func:`plot_file` recognises a file's
kind and writes the default chart for it.

Charts
------
* gain-plane sweep (``kind = "sweep"``, several ``Kp`` and ``Kd``):
  :func:`gain_plane_figure` (one chart per speed, ``field`` verdict or
  spectral abscissa) and :func:`gain_plane_overlay_figure` (the boundaries of
  many speeds on one axes, as in the published two-panel figure);
* speed sweep at one gain pair (``Kp`` and ``Kd`` of length 1):
  :func:`eigenvalue_figure`;
* simulation (``kind = "simulation"``): :func:`simulation_figure`.

Units shown to users: gains in kV/m and kV s/m, speeds as ``v/c_cr``,
eigenvalues in 1/s (real part) and rad/s (imaginary part).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import h5py
import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap, TwoSlopeNorm, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from .. import __version__
from ..errors import UserError
from ..results.io import atomic_output, read_kind

__all__ = [
    "Boundary",
    "LAYOUTS",
    "FIELDS",
    "SimulationData",
    "SweepData",
    "axes_figure",
    "clip_polyline",
    "comparison_categories",
    "default_output",
    "eigenvalue_figure",
    "figure_for",
    "find_jumps",
    "gain_plane_figure",
    "gain_plane_overlay_figure",
    "guideway_comparison_figure",
    "open_result",
    "plot_file",
    "read_simulation",
    "read_sweep",
    "select_speeds",
    "simulation_figure",
    "style",
]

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
    with mpl.rc_context(_STYLE):
        yield


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    fig.get_layout_engine().set(h_pad=0.04, w_pad=0.04, hspace=0.02, wspace=0.02)  # type: ignore[union-attr]
    return fig


# =========================================================================== reading


@dataclass(frozen=True)
class Boundary:
    """The D-decomposition curve of one slice (SI gains, rad/s); NaN rows split pieces."""

    v_ratio: float
    kp_min: float
    kp: Float
    kd: Float
    omega: Float


#: display of the gain axes: symbol, SI unit of the file -> (unit shown, factor)
_GAIN_DISPLAY: dict[str, tuple[str, dict[str, tuple[str, float]]]] = {
    "kp": (r"$K_p$", {"V/m": ("kV/m", 1e-3)}),
    "kd": (r"$K_d$", {"V*s/m": ("kV s/m", 1e-3)}),
    "k_c": (r"$k_c$", {}),
    "c_c": (r"$c_c$", {}),
    # the other axes a sweep may have (speed, swept parameters)
    "v_ratio": (r"$v/c_\mathrm{cr}$", {}),
    "EI": (r"$EI$", {}),
    "rho": (r"$\rho$", {}),
    "k_d": (r"$k_d$", {}),
    "c_d": (r"$c_d$", {}),
    "M": (r"$M$", {}),
    "C": (r"$C$", {}),
    "R": (r"$R$", {}),
    "gap": (r"$\Delta_\mathrm{ss}$", {"m": ("mm", 1e3)}),
    "m_g": (r"$m_g$", {}),
    "k_g": (r"$k_g$", {}),
    "c_g": (r"$c_g$", {}),
}


def _unit_text(unit: str) -> str:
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
                    return prefix + _unit_text(self.units), factor
        return _unit_text(self.units), 1.0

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
            return f"{self.symbol} = {_v_text(value)}"
        return f"{self.symbol} = {value * self.factor:.3g} {self.unit_text}".rstrip()


@dataclass(frozen=True)
class SweepData:
    """What the charts need from a sweep file, in SI units.

    The file's outer axes (``v_ratio`` first, then any swept parameter) are
    flattened into *slices* in C order, the order of ``/boundaries/<i>``:
    ``n_unstable`` has shape ``(slices, n_d, n_p)``, ``v_ratio[i]`` and
    ``params[i]`` (``{name: value}``) say what slice ``i`` is.  ``p`` (columns,
    ``Kp``) and ``d`` (rows, ``Kd``) are the gain axes.  ``outer_axes`` and
    ``outer_coords`` keep the grid of the outer axes (a string coordinate such
    as ``guideway_model`` is an object array of ``str``), so that :meth:`grid`
    gives any per-point array back with the file's dimensions.

    :meth:`plot` draws the chart ``hlstab plot`` would (see :func:`figure_for`).
    """

    path: Path
    v_ratio: Float
    p: GainAxis
    d: GainAxis
    n_unstable: NDArray[np.int8]
    c_cr: float
    R: float
    Kp_min: float
    interface: str = "ems"
    params: tuple[dict[str, float | str], ...] = ()
    param_units: dict[str, str] = field(default_factory=dict)
    kp_min: Float | None = None  #: per slice
    spectral_abscissa: Float | None = None
    eigenvalues: NDArray[np.complex128] | None = None
    boundaries: dict[int, Boundary] = field(default_factory=dict)
    outer_axes: tuple[str, ...] = ("v_ratio",)
    outer_coords: dict[str, NDArray[Any]] = field(default_factory=dict)

    def plot(
        self,
        speeds: Sequence[float | str] | float | str | None = None,
        layout: str | None = None,
        field: str | None = None,
        axes: str | Sequence[str] | None = None,
        at: Mapping[str, float | str] | Sequence[str] | None = None,
    ) -> Figure:
        """The chart of this sweep, as ``hlstab plot`` draws it, with the same options
        (``speeds``, ``layout``, ``field``, ``axes``, ``at``: see :func:`figure_for`)."""
        with style():
            return figure_for(self, speeds=speeds, layout=layout, field=field, axes=axes, at=at)

    # ------------------------------------------------------------------ the file's grid

    @property
    def dims(self) -> tuple[str, ...]:
        """Every dimension of the file's per-point arrays (outer axes, then row and column)."""
        return (*self.outer_axes, self.d.name, self.p.name)

    def coord(self, name: str) -> NDArray[Any]:
        """The coordinate values of dimension ``name`` (SI; ``str`` for a text coordinate)."""
        if name == self.p.name:
            return self.p.values
        if name == self.d.name:
            return self.d.values
        if name in self.outer_coords:
            return self.outer_coords[name]
        if name == "v_ratio":
            return self.speeds
        raise KeyError(name)

    def units_of(self, name: str) -> str:
        if name == self.p.name:
            return self.p.units
        if name == self.d.name:
            return self.d.units
        return self.param_units.get(name, "1")

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return tuple(self.coord(a).size for a in self.outer_axes)

    def grid(self, per_slice: NDArray[Any]) -> NDArray[Any]:
        """``per_slice`` (slices first, as ``n_unstable``) with the outer axes unflattened:
        the dimensions :attr:`dims` (then any trailing ones)."""
        return per_slice.reshape(self.outer_shape + per_slice.shape[1:])

    def slice_index(self, **index: int) -> int:
        """The flat slice number of the outer-axis indices ``index`` (missing ones: 0)."""
        unknown = set(index) - set(self.outer_axes)
        if unknown:
            raise KeyError(", ".join(sorted(unknown)))
        at = tuple(index.get(a, 0) for a in self.outer_axes)
        return int(np.ravel_multi_index(at, self.outer_shape))

    @property
    def models(self) -> list[str]:
        """The guideway models of a ``guideway_model`` axis ([] without one)."""
        if "guideway_model" not in self.outer_coords:
            return []
        return [str(m) for m in self.outer_coords["guideway_model"]]

    def take(self, keep: Mapping[str, Sequence[int]]) -> SweepData:
        """The sweep restricted to the outer-axis indices ``keep`` (``{axis: [indices]}``;
        axes not named are kept whole), with the slices renumbered."""
        flat = np.arange(self.v_ratio.size).reshape(self.outer_shape)
        sel = tuple(np.asarray(keep.get(a, range(flat.shape[k])), dtype=int)
                    for k, a in enumerate(self.outer_axes))
        old = flat[np.ix_(*sel)].ravel() if sel else flat.ravel()

        def pick(a: NDArray[Any] | None) -> Any:
            return None if a is None else a[old]

        return replace(
            self,
            v_ratio=self.v_ratio[old],
            n_unstable=self.n_unstable[old],
            params=tuple(self.params[i] for i in old) if self.params else (),
            kp_min=pick(self.kp_min),
            spectral_abscissa=pick(self.spectral_abscissa),
            eigenvalues=pick(self.eigenvalues),
            boundaries={k: self.boundaries[int(i)] for k, i in enumerate(old)
                        if int(i) in self.boundaries},
            outer_coords={a: self.coord(a)[s] for a, s in zip(self.outer_axes, sel, strict=True)},
        )

    @property
    def kp(self) -> Float:
        return self.p.values

    @property
    def kd(self) -> Float:
        return self.d.values

    @property
    def speeds(self) -> Float:
        """The distinct speeds ``v/c_cr`` of the file, increasing."""
        return np.unique(self.v_ratio)

    @property
    def n_combinations(self) -> int:
        """How many value combinations of the swept parameters besides the speed."""
        return len({tuple(sorted(p.items())) for p in self.params}) if self.params else 1

    @property
    def is_speed_sweep(self) -> bool:
        """One gain pair and several speeds: the eigenvalue-versus-speed chart."""
        return self.kp.size == 1 and self.kd.size == 1 and self.v_ratio.size > 1

    @property
    def is_gain_plane(self) -> bool:
        return self.kp.size > 1 and self.kd.size > 1

    @property
    def has_kp_min_line(self) -> bool:
        """The magnet's omega = 0 boundary ``Kp = Kp_min`` (not for a contact spring)."""
        return self.interface == "ems"

    def slice_kp_min(self, i: int) -> float:
        if i in self.boundaries and np.isfinite(self.boundaries[i].kp_min):
            return self.boundaries[i].kp_min
        if self.kp_min is not None:
            return float(self.kp_min[i])
        return self.Kp_min

    def param_text(self, i: int) -> str:
        """``"R = 4 ohm, ..."`` for the swept parameters of slice ``i`` ('' if none)."""
        if not self.params:
            return ""
        parts = []
        for name, value in self.params[i].items():
            if isinstance(value, str):
                parts.append(f"{value} guideway" if name == "guideway_model" else f"{name} = {value}")
                continue
            sym = f"${name}$" if len(name) <= 3 else name
            unit = _unit_text(self.param_units.get(name, ""))
            parts.append(f"{sym} = {value:.4g}" + (f" {unit}" if unit else ""))
        return ", ".join(parts)

    def slice_label(self, i: int) -> str:
        """The label of slice ``i``'s axes (``v_ratio=0.5``; the parameters appended)."""
        extra = "".join(f",{k}={v}" if isinstance(v, str) else f",{k}={v:.12g}"
                        for k, v in (self.params[i] if self.params else {}).items())
        return f"v_ratio={self.v_ratio[i]:.12g}{extra}"


def _attr(obj: h5py.File | h5py.Group | h5py.Dataset, name: str, path: Path) -> Any:
    if name not in obj.attrs:
        raise UserError(
            f"{path}: incomplete hlstab result: attribute {name!r} missing on {obj.name}"
        )
    value = obj.attrs[name]
    if isinstance(value, bytes):
        value = value.decode()
    return value


def _text_attr(obj: h5py.File | h5py.Group | h5py.Dataset, name: str, default: str) -> str:
    value = obj.attrs.get(name, default)
    return value.decode() if isinstance(value, bytes) else str(value)


def _read(f: h5py.File, name: str, dims: Sequence[str], path: Path) -> NDArray[Any]:
    """Dataset ``name`` as an array with its axes in the order ``dims`` (checked against
    its ``dims`` attribute, transposed if stored in another order)."""
    if name not in f:
        raise UserError(f"{path}: incomplete hlstab result: dataset /{name} missing")
    ds = f[name]
    if not isinstance(ds, h5py.Dataset):
        raise UserError(f"{path}: /{name} is not a dataset")
    data = ds[()]
    stored = ds.attrs.get("dims")
    if isinstance(stored, bytes):
        stored = stored.decode()
    if stored is not None:
        have = [d.strip() for d in str(stored).split(",")]
        if have != list(dims):
            if sorted(have) != sorted(dims) or len(have) != np.ndim(data):
                raise UserError(
                    f"{path}: /{name} has dims ({', '.join(have)}), expected ({', '.join(dims)})"
                )
            data = np.transpose(data, [have.index(d) for d in dims])
    if np.ndim(data) != len(dims):
        raise UserError(f"{path}: /{name} has {np.ndim(data)} dimensions, expected {len(dims)}")
    return np.asarray(data)


def _coordinate(values: NDArray[Any], name: str, path: Path) -> NDArray[Any]:
    """A coordinate of the file: float64, or (string coordinates such as
    ``guideway_model``) an object array of ``str``."""
    if values.dtype.kind in "OSU":
        return np.array([v.decode() if isinstance(v, bytes) else str(v) for v in values.ravel()],
                        dtype=object)
    try:
        return values.astype(float)
    except (TypeError, ValueError):
        raise UserError(f"{path}: /stability/{name} is neither numeric nor text") from None


def _scalar(value: Any) -> float | str:
    return value if isinstance(value, str) else float(value)


def sweep_axes(f: h5py.File) -> tuple[list[str], str, str]:
    """``(outer axes, gain row axis, gain column axis)`` of an open sweep file."""
    axes = [a.strip() for a in _text_attr(f, "axes", "v_ratio,kd,kp").split(",") if a.strip()]
    if len(axes) < 3 or axes[0] != "v_ratio":
        raise UserError(f"{f.filename}: unreadable sweep axes {','.join(axes)!r}")
    return axes[:-2], axes[-2], axes[-1]


def read_sweep(
    path: str | Path,
    eigenvalues: bool | None = None,
    boundaries: Sequence[int] | None = None,
) -> SweepData:
    """Read a sweep file (``kind = "sweep"``).

    ``eigenvalues`` also loads the eigenvalue array (large for gain planes;
    ``None``: only for a speed sweep at one gain pair, which charts them);
    ``boundaries`` lists the slices whose D-decomposition curves to load
    (``None``: all).  Raises :class:`UserError` for anything that is not a
    complete sweep file.
    """
    path = Path(path)
    kind = read_kind(path)
    if kind != "sweep":
        raise UserError(f"{path}: a {kind} file, not a sweep")
    with h5py.File(path, "r") as f:
        outer, d_name, p_name = sweep_axes(f)
        coords: dict[str, NDArray[Any]] = {}
        units: dict[str, str] = {}
        for name in (*outer, d_name, p_name):
            coords[name] = _coordinate(_read(f, f"stability/{name}", [name], path), name, path)
            units[name] = _text_attr(f[f"stability/{name}"], "units", "")
        for name in (d_name, p_name, "v_ratio"):
            if coords[name].dtype == object:
                raise UserError(f"{path}: /stability/{name} must be numeric")
        outer_shape = tuple(coords[a].size for a in outer)
        n_slices = int(np.prod(outer_shape))
        nd, np_ = coords[d_name].size, coords[p_name].size
        grid = [*outer, d_name, p_name]

        def sliced(name: str, extra: Sequence[str] = ()) -> NDArray[Any]:
            a = _read(f, f"stability/{name}", [*grid, *extra], path)
            want = (*outer_shape, nd, np_)
            if a.shape[: len(want)] != want:
                raise UserError(f"{path}: /stability/{name} has shape {a.shape}, expected {want}")
            return a.reshape((n_slices, nd, np_, *a.shape[len(want):]))

        n = sliced("n_unstable").astype(np.int8)
        idx = np.unravel_index(np.arange(n_slices), outer_shape) if outer_shape else ()
        v = coords["v_ratio"][idx[0]] if outer else np.empty(0)
        params = tuple(
            {a: _scalar(coords[a][idx[k][i]]) for k, a in enumerate(outer) if k > 0}
            for i in range(n_slices)
        ) if len(outer) > 1 else ()
        absc = None
        if "stability/spectral_abscissa" in f:
            absc = sliced("spectral_abscissa").astype(float)
        if eigenvalues is None:
            eigenvalues = nd == 1 and np_ == 1 and coords["v_ratio"].size > 1
        ev = None
        if eigenvalues and "stability/eigenvalues" in f:
            ev = sliced("eigenvalues", ["mode"]).astype(np.complex128)
        kp_min = None
        if "stability/kp_min" in f:
            kp_min = _read(f, "stability/kp_min", outer, path).astype(float).reshape(n_slices)
        bounds: dict[int, Boundary] = {}
        wanted = range(n_slices) if boundaries is None else boundaries
        if "boundaries" in f:
            for i in wanted:
                key = f"boundaries/{i}"
                if key not in f:
                    continue
                g = f[key]
                bounds[int(i)] = Boundary(
                    v_ratio=float(g.attrs.get("v_ratio", v[i])),
                    kp_min=float(g.attrs.get("kp_min", np.nan)),
                    kp=np.asarray(g["kp"][()], dtype=float),
                    kd=np.asarray(g["kd"][()], dtype=float),
                    omega=np.asarray(g["omega"][()], dtype=float),
                )
        return SweepData(
            path=path,
            v_ratio=np.asarray(v, dtype=float),
            p=GainAxis(p_name, coords[p_name], units[p_name]),
            d=GainAxis(d_name, coords[d_name], units[d_name]),
            n_unstable=n,
            c_cr=float(_attr(f, "c_cr", path)),
            R=float(_attr(f, "R", path)),
            Kp_min=float(_attr(f, "Kp_min", path)),
            interface=_text_attr(f, "interface", "ems"),
            params=params,
            param_units={a: units[a] for a in outer[1:]},
            outer_axes=tuple(outer),
            outer_coords={a: coords[a] for a in outer},
            kp_min=kp_min,
            spectral_abscissa=absc,
            eigenvalues=ev,
            boundaries=bounds,
        )


@dataclass(frozen=True)
class SimulationData:
    """A nonlinear time history (SI units)."""

    path: Path
    time: Float
    gap: Float
    force: Float
    current: Float
    voltage: Float
    w0: Float
    u: Float
    gap_rate: Float | None = None
    current_off: Float | None = None  #: (n, 2) [start, end] of current-zero intervals (s)
    attrs: dict[str, Any] = field(default_factory=dict)

    def plot(self, **options: Any) -> Figure:
        """The time histories and phase portrait, as ``hlstab plot`` draws them.  The
        sweep options (``speeds``, ``layout``, ``field``, ``axes``, ``at``) do not
        apply: giving one raises :class:`UserError`."""
        unknown = set(options) - {"speeds", "layout", "field", "axes", "at"}
        if unknown:
            raise TypeError(f"plot() got unexpected keyword arguments {', '.join(sorted(unknown))}")
        _check_options("simulation", *(options.get(k) for k in
                                       ("speeds", "layout", "field", "axes", "at")))
        with style():
            return simulation_figure(self)

    def attr(self, *names: str, default: Any = None) -> Any:
        """The first of ``names`` present among the root attributes."""
        for name in names:
            if name in self.attrs:
                return self.attrs[name]
        return default


SIMULATION_DATASETS = ("time", "gap", "force", "current", "voltage", "w0", "u")


def read_simulation(path: str | Path) -> SimulationData:
    """Read a simulation file (``kind = "simulation"``)."""
    path = Path(path)
    kind = read_kind(path)
    if kind != "simulation":
        raise UserError(f"{path}: a {kind} file, not a simulation")
    with h5py.File(path, "r") as f:
        arrays: dict[str, Float] = {}
        for name in SIMULATION_DATASETS:
            arrays[name] = _read(f, name, ["time"], path).astype(float)
        n = arrays["time"].size
        for name, a in arrays.items():
            if a.size != n:
                raise UserError(f"{path}: /{name} has {a.size} samples, /time has {n}")
        rate = None
        if "gap_rate" in f:
            rate = _read(f, "gap_rate", ["time"], path).astype(float)
        off = None
        if "current_off" in f:
            off = _read(f, "current_off", ["interval", "bound"], path).astype(float)
            if off.ndim != 2 or off.shape[1] != 2:
                raise UserError(f"{path}: /current_off must have shape (n, 2), got {off.shape}")
        attrs = {}
        for key, value in f.attrs.items():
            attrs[key] = value.decode() if isinstance(value, bytes) else value
    return SimulationData(path=path, gap_rate=rate, current_off=off, attrs=attrs, **arrays)


def open_result(path: str | Path) -> SweepData | SimulationData:
    """The hlstab result file at ``path``: a :class:`SweepData` or a
    :class:`SimulationData`, each with a ``.plot(**options)`` method returning a
    :class:`~matplotlib.figure.Figure` (the options of ``hlstab plot``)."""
    path = Path(path)
    kind = read_kind(path)
    if kind == "simulation":
        return read_simulation(path)
    if kind == "sweep":
        return read_sweep(path)
    raise UserError(f"{path}: a {kind} file; hlstab can chart sweeps and simulations")


# =========================================================================== helpers


def select_speeds(requested: Sequence[float | str] | None, grid: Float) -> list[int]:
    """Indices into ``grid`` (the file's ``v/c_cr`` values) for the requested speeds.

    Each item is a number, a comma-separated list (``"0.5,1.3"``) or an
    inclusive range ``"a:b"``; a number selects the nearest grid speed and is an
    error if it is far (more than a quarter of the grid spacing) from every
    grid speed.  ``None`` selects every speed.  The result is sorted.
    """
    grid = np.asarray(grid, dtype=float)
    if requested is None or len(requested) == 0:
        return list(range(grid.size))
    steps = np.diff(grid)
    tol = 0.25 * float(steps.min()) if grid.size > 1 else 0.01
    tol = max(tol, 1e-9)
    have = ", ".join(f"{x:g}" for x in grid) if grid.size <= 12 else (
        f"{grid.size} speeds from {grid[0]:g} to {grid[-1]:g}"
    )
    chosen: set[int] = set()

    def number(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise UserError(f"--speeds: {text!r} is not a number (v/c_cr)") from None
        if not math.isfinite(value):
            raise UserError(f"--speeds: {text!r} is not a finite number")
        return value

    items: list[str] = []
    for item in requested:
        items.extend(p.strip() for p in str(item).split(",") if p.strip())
    if not items:
        raise UserError("--speeds: no speed given")
    for item in items:
        if ":" in item:
            lo_text, _, hi_text = item.partition(":")
            lo, hi = number(lo_text), number(hi_text)
            if hi < lo:
                raise UserError(
                    f"--speeds: empty range {item!r} (the upper end is below the lower)"
                )
            hits = np.flatnonzero((grid >= lo - tol) & (grid <= hi + tol))
            if hits.size == 0:
                raise UserError(f"--speeds: no speed of the file in {item} (the file has {have})")
            chosen.update(int(i) for i in hits)
        else:
            value = number(item)
            i = int(np.argmin(np.abs(grid - value)))
            if abs(grid[i] - value) > tol:
                raise UserError(
                    f"--speeds: v/c_cr = {value:g} is not a speed of the file (the file has {have})"
                )
            chosen.add(i)
    return sorted(chosen)


def clip_polyline(
    x: Float, y: Float, xlim: tuple[float, float], ylim: tuple[float, float]
) -> tuple[Float, Float]:
    """The polyline ``(x, y)`` clipped to the box ``xlim x ylim``, pieces split by NaN.

    Segments that leave the box end on its edge (exact straight-line clipping,
    Liang-Barsky), so a curve that runs far outside the chart is drawn
    identically inside it without sending huge coordinates to the renderer.
    NaN in the input separates pieces.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 2:
        return np.empty(0), np.empty(0)
    x0, x1, y0, y1 = x[:-1], x[1:], y[:-1], y[1:]
    dx, dy = x1 - x0, y1 - y0
    t0 = np.zeros(dx.shape)
    t1 = np.ones(dx.shape)
    ok = np.isfinite(x0) & np.isfinite(x1) & np.isfinite(y0) & np.isfinite(y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        sides = ((-dx, x0 - xlim[0]), (dx, xlim[1] - x0), (-dy, y0 - ylim[0]), (dy, ylim[1] - y0))
        for p, q in sides:
            par = p == 0
            ok &= ~(par & (q < 0))
            r = q / p
            enter = ~par & (p < 0)
            leave = ~par & (p > 0)
            t0 = np.where(enter, np.maximum(t0, r), t0)
            t1 = np.where(leave, np.minimum(t1, r), t1)
    ok &= t0 <= t1
    n = dx.size
    # slots per segment: [separator, start point, end point]
    px = np.full((n, 3), np.nan)
    py = np.full((n, 3), np.nan)
    px[:, 1], py[:, 1] = x0 + t0 * dx, y0 + t0 * dy
    px[:, 2], py[:, 2] = x0 + t1 * dx, y0 + t1 * dy
    prev_joined = np.zeros(n, dtype=bool)
    prev_joined[1:] = ok[:-1] & (t1[:-1] >= 1.0) & (t0[1:] <= 0.0)
    keep = np.zeros((n, 3), dtype=bool)
    keep[:, 0] = ok & ~prev_joined
    keep[:, 1] = ok & ~prev_joined
    keep[:, 2] = ok
    keep[int(np.argmax(ok)), 0] = False  # no separator before the first piece
    return px[keep], py[keep]


def find_jumps(
    values: NDArray[np.complex128], x: Float | None = None, factor: float = 6.0
) -> NDArray[np.bool_]:
    """``jump[i]`` is True where the step from sample ``i`` to ``i + 1`` is a jump.

    A jump (an eigenvalue crossing a cut of the physical sheet, MODEL.md
    section 5) is a step whose rate ``|ds| / dx`` is much larger (``factor``
    times) than the median rate of the steps around it (four on each side);
    such steps are not joined by lines.  ``x`` (the speeds) defaults to the
    sample index.  Steps touching a NaN are not jumps (the line breaks there
    anyway).
    """
    z = np.asarray(values, dtype=np.complex128)
    xs = np.arange(z.size, dtype=float) if x is None else np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.abs(np.diff(z)) / np.abs(np.diff(xs))
    jump = np.zeros(rate.shape, dtype=bool)
    finite = np.isfinite(rate)
    if finite.sum() < 3:
        return jump
    scale = float(np.nanmax(np.abs(z[np.isfinite(z)])))
    floor = 1e-9 * max(scale, 1e-300) / max(float(np.nanmax(np.abs(np.diff(xs)))), 1e-300)
    for i in np.flatnonzero(finite):
        lo, hi = max(0, i - 4), min(rate.size, i + 5)
        around = np.concatenate([rate[lo:i], rate[i + 1 : hi]])
        around = around[np.isfinite(around)]
        if around.size == 0:
            continue
        if rate[i] > factor * max(float(np.median(around)), floor):
            jump[i] = True
    return jump


def _broken_line(
    x: Float, y: Float, breaks: NDArray[np.bool_]
) -> tuple[Float, Float]:
    """``x, y`` with NaN inserted after every ``i`` where ``breaks[i]``."""
    idx = np.flatnonzero(breaks) + 1
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    return np.insert(xs, idx, np.nan), np.insert(ys, idx, np.nan)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive index ranges ``(first, last)`` of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _edges(c: Float) -> Float:
    """Cell edges around the centres ``c`` (midpoints; half a step beyond the ends)."""
    c = np.asarray(c, dtype=float)
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _is_uniform(c: Float) -> bool:
    d = np.diff(c)
    return bool(np.allclose(d, d[0], rtol=1e-6, atol=0.0))


def _draw_cells(ax: Axes, data: SweepData, rgba: NDArray[np.float64], **kw: Any) -> None:
    """Draw an image of cells centred on the grid points (in the axes' display units)."""
    x, y = data.p.shown(data.kp), data.d.shown(data.kd)
    if _is_uniform(x) and _is_uniform(y):
        ex, ey = _edges(x), _edges(y)
        ax.imshow(
            rgba, origin="lower", extent=(ex[0], ex[-1], ey[0], ey[-1]), aspect="auto",
            interpolation="nearest", **kw,
        )
    else:
        ax.pcolormesh(_edges(x), _edges(y), rgba, shading="flat", rasterized=True, **kw)


def _verdict_rgba(n: NDArray[np.int8]) -> NDArray[np.float64]:
    """White where stable, grey where ``n_unstable > 0``, the marginal colour where -1."""
    out = np.empty(n.shape + (4,))
    out[...] = to_rgba(STABLE)
    out[n > 0] = to_rgba(GREY)
    out[n < 0] = to_rgba(MARGINAL)
    return out


INTERFACES = {"spring": "spring-dashpot contact", "mass": "rigid contact (moving mass)"}


def _parameter_line(data: SweepData) -> str:
    """The file-wide parameters for a chart's title (a swept parameter is not file-wide)."""
    swept = set(data.params[0]) if data.params else set()
    parts = []
    if data.interface == "ems":
        if "R" not in swept:
            parts.append(rf"$R$ = {data.R:g} $\Omega$")
        kp_mins = [data.slice_kp_min(i) for i in range(data.v_ratio.size)]
        if kp_mins and np.allclose(kp_mins, kp_mins[0], rtol=1e-9, atol=0.0):
            parts.append(rf"$K_{{p,\min}}$ = {kp_mins[0] / 1e3:.3g} kV/m")
    else:
        parts.append(INTERFACES.get(data.interface, data.interface))
    if not swept & {"EI", "rho", "k_d"}:
        parts.append(rf"$c_\mathrm{{cr}}$ = {data.c_cr:.0f} m/s")
    return ",  ".join(parts)


def _gain_axes(ax: Axes, data: SweepData, left: bool, bottom: bool) -> None:
    ax.set_xlim(*data.p.shown([data.kp[0], data.kp[-1]]))
    ax.set_ylim(*data.d.shown([data.kd[0], data.kd[-1]]))
    if left:
        ax.set_ylabel(data.d.label)
    else:
        ax.tick_params(labelleft=False)
    if bottom:
        ax.set_xlabel(data.p.label)
    else:
        ax.tick_params(labelbottom=False)


def _kp_min_line(ax: Axes, data: SweepData, i: int, **kw: Any) -> None:
    if data.has_kp_min_line:
        ax.axvline(float(data.p.shown(data.slice_kp_min(i))), color="black", ls=(0, (4, 2.5)),
                   lw=1.0, **kw)


def _draw_boundary(ax: Axes, data: SweepData, b: Boundary, **kw: Any) -> None:
    """The boundary curve clipped to (a margin around) the chart window."""
    x0, x1 = data.p.shown([data.kp[0], data.kp[-1]])
    y0, y1 = data.d.shown([data.kd[0], data.kd[-1]])
    xr, yr = x1 - x0, y1 - y0
    xlim = (x0 - 0.05 * xr, x1 + 0.05 * xr)
    ylim = (y0 - 0.05 * yr, y1 + 0.05 * yr)
    x, y = clip_polyline(data.p.shown(b.kp), data.d.shown(b.kd), xlim, ylim)
    if x.size:
        ax.plot(x, y, solid_capstyle="round", **kw)


def _legend_columns(handles: Sequence[Any], width: float) -> int:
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


def _grid_shape(n: int) -> tuple[int, int]:
    ncols = n if n <= 4 else math.ceil(math.sqrt(1.25 * n))
    return math.ceil(n / ncols), ncols


def _v_text(v: float) -> str:
    """A speed ratio with as few decimals as it needs (at least one): 2.0, 0.25, 1.3."""
    for d in range(1, 5):
        if abs(round(v, d) - v) <= 1e-9 * max(1.0, abs(v)):
            return f"{v:.{d}f}"
    return f"{v:.4g}"


def _v_title(v: float) -> str:
    return rf"$v/c_\mathrm{{cr}}$ = {_v_text(v)}"


# =========================================================================== gain plane


def gain_plane_figure(
    data: SweepData, indices: Sequence[int] | None = None, field: str = "verdict"
) -> Figure:
    """One chart per speed of a gain-plane sweep.

    ``field = "verdict"``: grey where ``n_unstable > 0``, marginal cells marked,
    the D-decomposition boundary on top, ``Kp_min`` dashed.  ``field =
    "abscissa"``: the spectral abscissa on a diverging colour map centred on
    zero (one scale for all charts), with its zero contour.
    Axes are labelled ``v_ratio=<value>`` (used by tests to find them).
    """
    if field not in FIELDS:
        raise UserError(f"--field: {field!r} is not one of {', '.join(FIELDS)}")
    if not data.is_gain_plane:
        raise UserError(f"{data.path}: not a gain-plane sweep (needs several Kp and Kd values)")
    idx = list(range(data.v_ratio.size)) if indices is None else list(indices)
    if field == "abscissa" and data.spectral_abscissa is None:
        raise UserError(
            f"{data.path}: no spectral abscissa in this file (a verdicts-only sweep); "
            "use --field verdict or rerun the sweep without --verdicts-only"
        )
    nrows, ncols = _grid_shape(len(idx))
    panel = 2.55 if len(idx) > 4 else (3.1 if len(idx) > 1 else 4.4)
    width = panel * ncols + (0.9 if field == "abscissa" else 0.35)
    fig = _new_figure(width, panel * nrows + 0.9)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    norm = None
    if field == "abscissa":
        sel = data.spectral_abscissa[idx]  # type: ignore[index]
        norm = _abscissa_norm(sel)
    any_marginal = False
    image = None
    for k, ax in enumerate(axes.flat):
        if k >= len(idx):
            ax.set_visible(False)
            continue
        i = idx[k]
        row, col = divmod(k, ncols)
        last_in_col = row == nrows - 1 or (row + 1) * ncols + col >= len(idx)
        n = data.n_unstable[i]
        if field == "verdict":
            _draw_cells(ax, data, _verdict_rgba(n), zorder=0)
            marg = n < 0
            if marg.any():
                any_marginal = True
                if marg.sum() <= MAX_MARGINAL_MARKERS:  # isolated cells: too small to see
                    jj, kk = np.nonzero(marg)
                    ax.plot(data.p.shown(data.kp[kk]), data.d.shown(data.kd[jj]), "x",
                            color=MARGINAL, ms=3.5, mew=1.0, zorder=4, clip_on=True)
            b = data.boundaries.get(i)
            if b is not None:
                _draw_boundary(ax, data, b, color="black", lw=1.0, zorder=3)
        else:
            sigma = data.spectral_abscissa[i]  # type: ignore[index]
            image = _draw_abscissa(ax, data, sigma, norm)  # type: ignore[arg-type]
        _kp_min_line(ax, data, i, zorder=3)
        _gain_axes(ax, data, left=col == 0, bottom=last_in_col)
        extra = data.param_text(i)
        ax.set_title(_v_title(data.v_ratio[i]) + (f",  {extra}" if extra else ""), pad=3)
        ax.set_label(data.slice_label(i))
    if field == "verdict":
        handles = [
            Patch(facecolor=GREY, edgecolor="none", label=r"unstable ($n_\mathrm{unstable} > 0$)"),
            Patch(facecolor=STABLE, edgecolor="0.4", lw=0.6, label="stable"),
            Line2D([], [], color="black", lw=1.0, label="D-decomposition boundary"),
        ]
        if data.has_kp_min_line:
            handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                                  label=r"$K_p = K_{p,\min}$"))
        if any_marginal:
            handles.append(Line2D([], [], color=MARGINAL, marker="s", ls="none", ms=6,
                                  mec=MARGINAL, label=r"marginal ($n_\mathrm{unstable} = -1$)"))
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=_legend_columns(handles, width), handlelength=2.2, columnspacing=1.6)
        fig.suptitle("Linear stability in the gain plane\n" + _parameter_line(data))
    else:
        cb = fig.colorbar(image, ax=axes[_axes_in_use(axes, len(idx))], shrink=0.9,
                          extend="both", aspect=40 if nrows > 2 else 25)
        cb.set_label(r"spectral abscissa $\max\,\mathrm{Re}\,s$ (1/s)")
        cb.set_ticks(_two_sided_ticks(norm.vmin, norm.vmax))  # type: ignore[union-attr]
        cb.minorticks_off()
        cb.ax.axhline(0.0, color="black", lw=1.2)
        handles = [
            Line2D([], [], color="black", lw=1.0, label=r"zero contour ($\max\,\mathrm{Re}\,s = 0$)"),
        ]
        if data.has_kp_min_line:
            handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                                  label=r"$K_p = K_{p,\min}$"))
        if not np.isfinite(data.spectral_abscissa[idx]).all():  # type: ignore[index]
            handles.append(Patch(facecolor=NO_DATA, label="no eigenvalue located"))
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=_legend_columns(handles, width), handlelength=2.2, columnspacing=1.6)
        fig.suptitle("Spectral abscissa in the gain plane (red: unstable)\n" + _parameter_line(data))
    return fig


def _axes_in_use(axes: NDArray[Any], n: int) -> Any:
    """Boolean mask of the first ``n`` axes of a grid (the ones in use)."""
    mask = np.zeros(axes.shape, dtype=bool)
    mask.flat[:n] = True
    return mask


def _abscissa_norm(sigma: Float) -> TwoSlopeNorm:
    """A norm centred on zero, each side scaled to a robust (2 %/98 %) extreme."""
    finite = sigma[np.isfinite(sigma)]
    if finite.size == 0:
        return TwoSlopeNorm(vcenter=0.0, vmin=-1.0, vmax=1.0)
    lo = float(np.percentile(finite, 2.0))
    hi = float(np.percentile(finite, 98.0))
    span = max(abs(lo), abs(hi), 1e-12)
    lo = min(lo, -0.02 * span)
    hi = max(hi, 0.02 * span)
    return TwoSlopeNorm(vcenter=0.0, vmin=lo, vmax=hi)


def _two_sided_ticks(lo: float, hi: float) -> Float:
    """Nice ticks on both sides of zero for a colour bar centred on zero."""
    from matplotlib.ticker import MaxNLocator

    loc = MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10])
    neg = -loc.tick_values(0.0, -lo)
    pos = loc.tick_values(0.0, hi)
    ticks = np.concatenate([neg[(neg >= lo) & (neg < 0)], [0.0], pos[(pos <= hi) & (pos > 0)]])
    return np.unique(ticks)


def _draw_abscissa(ax: Axes, data: SweepData, sigma: Float, norm: TwoSlopeNorm) -> Any:
    cmap = mpl.colormaps["RdBu_r"].with_extremes(bad=NO_DATA)
    x, y = data.p.shown(data.kp), data.d.shown(data.kd)
    masked = np.ma.masked_invalid(sigma)
    if _is_uniform(x) and _is_uniform(y):
        ex, ey = _edges(x), _edges(y)
        image = ax.imshow(masked, origin="lower", extent=(ex[0], ex[-1], ey[0], ey[-1]),
                          aspect="auto", cmap=cmap, norm=norm, interpolation="nearest", zorder=0)
    else:
        image = ax.pcolormesh(_edges(x), _edges(y), masked, cmap=cmap, norm=norm,
                              shading="flat", rasterized=True, zorder=0)
    finite = np.isfinite(sigma)
    if finite.any() and np.nanmin(sigma) < 0 < np.nanmax(sigma):
        ax.contour(x, y, np.where(finite, sigma, np.nan), levels=[0.0], colors="black",
                   linewidths=1.0, zorder=3)
    return image


def gain_plane_overlay_figure(data: SweepData, indices: Sequence[int] | None = None) -> Figure:
    """The boundaries of many speeds on one axes, coloured by speed.

    Speeds up to ``OVERLAY_SPLIT`` (1.1 c_cr) and above it go in separate panels
    (the published two-panel figure).  The grey level of a cell is the share of
    the panel's speeds at which it is unstable (darkest: unstable at all of them);
    cells marginal at any of them are tinted with the marginal colour.
    """
    if not data.is_gain_plane:
        raise UserError(f"{data.path}: not a gain-plane sweep (needs several Kp and Kd values)")
    idx = list(range(data.v_ratio.size)) if indices is None else list(indices)
    groups = [
        [i for i in idx if data.v_ratio[i] <= OVERLAY_SPLIT + 1e-9],
        [i for i in idx if data.v_ratio[i] > OVERLAY_SPLIT + 1e-9],
    ]
    groups = [g for g in groups if g]
    width = 4.3 * len(groups) + 0.2 if len(groups) > 1 else 6.0
    fig = _new_figure(width, 4.5 if len(groups) > 1 else 5.6)
    axes = fig.subplots(1, len(groups), squeeze=False, sharey=True)[0]
    grey = mpl.colors.LinearSegmentedColormap.from_list("unstable", ["#ffffff", UNSTABLE_ALL])
    cmap = mpl.colormaps["viridis"]
    any_marginal = False
    for k, (ax, group) in enumerate(zip(axes, groups, strict=True)):
        share = np.mean([data.n_unstable[i] > 0 for i in group], axis=0)
        rgba = grey(share)
        marginal = np.any([data.n_unstable[i] < 0 for i in group], axis=0)
        if marginal.any():
            any_marginal = True
            rgba[marginal] = 0.55 * rgba[marginal] + 0.45 * np.array(to_rgba(MARGINAL))
        _draw_cells(ax, data, rgba, zorder=0)
        vs = data.v_ratio[group]
        colours = _speed_colours(vs, cmap)
        for i, c in zip(group, colours, strict=True):
            b = data.boundaries.get(i)
            if b is not None:
                _draw_boundary(ax, data, b, color=c, lw=1.1, zorder=3)
        drawn: set[float] = set()
        for i in group:
            kpm = round(data.slice_kp_min(i), 6)
            if kpm not in drawn:
                drawn.add(kpm)
                _kp_min_line(ax, data, i, zorder=4)
        _gain_axes(ax, data, left=k == 0, bottom=True)
        ax.set_title(rf"$v/c_\mathrm{{cr}}$ = {_v_text(vs[0])} to {_v_text(vs[-1])}"
                     if len(vs) > 1 else _v_title(vs[0]), pad=3)
        ax.set_label(f"v_ratio={vs[0]:.12g}..{vs[-1]:.12g}")
        sm, norm = _speed_mappable(vs, cmap)
        cb = fig.colorbar(sm, ax=ax, location="right", pad=0.02, shrink=0.92, aspect=30)
        cb.set_label(V_LABEL)
        ticks = vs if len(vs) <= 11 else vs[:: math.ceil(len(vs) / 10)]
        cb.set_ticks(ticks, labels=[_v_text(float(x)) for x in ticks])
        cb.minorticks_off()
        cb.ax.tick_params(labelsize=7.5)
    handles = [
        Patch(facecolor=UNSTABLE_ALL, edgecolor="none",
              label="unstable at every speed of the panel"),
        Patch(facecolor=grey(0.4), edgecolor="none", label="unstable at some of them"),
        Line2D([], [], color=cmap(0.5), lw=1.1, label="boundary at each speed (colour)"),
    ]
    if data.has_kp_min_line:
        handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                              label=r"$K_p = K_{p,\min}$"))
    if any_marginal:
        handles.append(Patch(facecolor=MARGINAL, alpha=0.6, edgecolor="none",
                             label="marginal at some speed of the panel"))
    fig.legend(handles=handles, loc="outside lower center", ncols=_legend_columns(handles, width),
               handlelength=2.2, columnspacing=1.4)
    fig.suptitle("Stability boundaries in the gain plane\n" + _parameter_line(data))
    return fig


def _speed_colours(vs: Float, cmap: Any) -> list[Any]:
    if len(vs) == 1:
        return [cmap(0.5)]
    return [cmap(t) for t in np.linspace(0.0, 1.0, len(vs))]


def _speed_mappable(vs: Float, cmap: Any) -> tuple[Any, Any]:
    """A discrete colour scale with one colour per speed."""
    colours = _speed_colours(vs, cmap)
    lc = ListedColormap(colours)
    if len(vs) == 1:
        bounds = np.array([vs[0] - 0.05, vs[0] + 0.05])
    else:
        bounds = _edges(np.asarray(vs, float))
    norm = BoundaryNorm(bounds, lc.N)
    return mpl.cm.ScalarMappable(norm=norm, cmap=lc), norm


# =========================================================================== guideway comparison

#: Fills of the guideway comparison: the verdicts of every model at a cell, seen from the
#: reference model (the beam): what the simpler models miss stands out in vermilion.
COMPARE_STABLE = "#ffffff"
COMPARE_UNSTABLE_ALL = GREY
COMPARE_REF_ONLY = "#e1662a"  #: unstable on the beam, stable on every simpler model
COMPARE_REF_SOME = "#f6c6a6"  #: unstable on the beam and on some simpler models
COMPARE_OTHERS_ONLY = "#c4dcef"  #: stable on the beam, unstable on a simpler model
COMPARE_MARGINAL = MARGINAL
#: category codes of :func:`comparison_categories`
(CAT_STABLE, CAT_UNSTABLE_ALL, CAT_REF_ONLY, CAT_REF_SOME, CAT_OTHERS_ONLY,
 CAT_MARGINAL) = range(6)
COMPARE_FILLS = (COMPARE_STABLE, COMPARE_UNSTABLE_ALL, COMPARE_REF_ONLY, COMPARE_REF_SOME,
                 COMPARE_OTHERS_ONLY, COMPARE_MARGINAL)
#: boundary colours of the models (the reference, the beam, in black)
MODEL_COLOURS = {"beam": "black", "lumped": BLUE, "rigid": GREEN}
_EXTRA_MODEL_COLOURS = (PURPLE, SKY, ORANGE)
MODEL_NAMES = {"beam": "beam", "lumped": "lumped (1 DOF)", "rigid": "rigid"}


def reference_model(models: Sequence[str]) -> int:
    """Index of the reference model of a comparison: the beam if swept, else the first."""
    return list(models).index("beam") if "beam" in models else 0


def comparison_categories(n: NDArray[np.int8], ref: int = 0) -> NDArray[np.int8]:
    """Per cell, how the models' verdicts relate to the reference model's.

    ``n`` has shape ``(models, ...)`` (the file's ``n_unstable``); the result has
    ``n.shape[1:]`` and holds :data:`CAT_STABLE` (stable on every model),
    :data:`CAT_UNSTABLE_ALL`, :data:`CAT_REF_ONLY` (unstable on the reference
    only: every other model misses the instability), :data:`CAT_REF_SOME`
    (unstable on the reference and some, not all, others),
    :data:`CAT_OTHERS_ONLY` (stable on the reference, unstable on another) or
    :data:`CAT_MARGINAL` (marginal on some model).
    """
    n = np.asarray(n)
    unstable = n > 0
    ref_u = unstable[ref]
    others = np.delete(unstable, ref, axis=0)
    any_o, all_o = others.any(axis=0), others.all(axis=0)
    out = np.full(n.shape[1:], CAT_STABLE, dtype=np.int8)
    out[ref_u & all_o] = CAT_UNSTABLE_ALL
    out[ref_u & ~any_o] = CAT_REF_ONLY
    out[ref_u & any_o & ~all_o] = CAT_REF_SOME
    out[~ref_u & any_o] = CAT_OTHERS_ONLY
    out[(n < 0).any(axis=0)] = CAT_MARGINAL
    return out


def _model_colour(models: Sequence[str], k: int) -> Any:
    name = models[k]
    if name in MODEL_COLOURS:
        return MODEL_COLOURS[name]
    extra = [m for m in models if m not in MODEL_COLOURS]
    return _EXTRA_MODEL_COLOURS[extra.index(name) % len(_EXTRA_MODEL_COLOURS)]


def _model_name(name: str) -> str:
    return MODEL_NAMES.get(name, name)


def _joined(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _comparison_labels(models: Sequence[str], ref: int,
                       subsets: dict[int, set[tuple[str, ...]]]) -> dict[int, str]:
    """Legend text of each category; ``subsets[cat]`` holds the sets of non-reference
    models that are unstable in the cells of that category (to name them when unique)."""
    r = models[ref]
    the = "the beam" if r == "beam" else f"the {r} model"
    others = [m for k, m in enumerate(models) if k != ref]
    labels = {
        CAT_STABLE: "stable on every model",
        CAT_UNSTABLE_ALL: "unstable on every model",
        CAT_REF_ONLY: f"unstable on {the} only: missed by {_joined(others)}",
        CAT_REF_SOME: f"unstable on {the} and some simpler models",
        CAT_OTHERS_ONLY: f"stable on {the}, unstable on a simpler model",
        CAT_MARGINAL: r"marginal on some model ($n_\mathrm{unstable} = -1$)",
    }
    if len(subsets.get(CAT_REF_SOME, ())) == 1:
        (u,) = subsets[CAT_REF_SOME]
        missed = [m for m in others if m not in u]
        labels[CAT_REF_SOME] = f"unstable on {the} and {_joined(list(u))}, missed by {_joined(missed)}"
    if len(subsets.get(CAT_OTHERS_ONLY, ())) == 1:
        (u,) = subsets[CAT_OTHERS_ONLY]
        labels[CAT_OTHERS_ONLY] = f"stable on {the}, unstable on {_joined(list(u))}"
    return labels


def guideway_comparison_figure(data: SweepData, speeds: Sequence[int] | None = None) -> Figure:
    """The guideway models of a ``guideway_model`` sweep axis compared, one axes per speed.

    Each axes overlays the D-decomposition boundaries of the models (the beam in
    black, the lumped model blue, the rigid one green) over a categorical map of
    :func:`comparison_categories`: white where every model is stable, grey where
    every model is unstable, vermilion where only the beam is unstable (the
    wave-induced instability the simpler models miss), pale vermilion where the
    beam and some simpler models are, pale blue where the beam is stable and a
    simpler model is not; ``Kp = Kp_min`` dashed.  The right of each title gives
    the share of the chart unstable on the beam only.  ``speeds`` are indices
    into :attr:`SweepData.speeds` (default: all).  Every outer axis other than
    the speed and the model must have one value (:meth:`SweepData.take`).
    Axes are labelled ``compare:v_ratio=<value>``.
    """
    models = data.models
    if len(models) < 2:
        raise UserError(f"{data.path}: the comparison chart needs a guideway_model axis with "
                        "two or more models")
    if not data.is_gain_plane:
        raise UserError(f"{data.path}: not a gain-plane sweep (needs several Kp and Kd values)")
    multi = [a for a in data.outer_axes if a not in ("v_ratio", "guideway_model")
             and data.coord(a).size > 1]
    if multi:
        raise UserError(f"{data.path}: the comparison chart takes one value of {', '.join(multi)}; "
                        f"fix it with --at {multi[0]}=VALUE")
    grid = data.coord("v_ratio")
    chosen = list(range(grid.size)) if speeds is None else list(speeds)
    ref = reference_model(models)
    order = [ref] + [k for k in range(len(models)) if k != ref]
    n_all = data.grid(data.n_unstable)  # (v_ratio, guideway_model, [1, ...], kd, kp)
    n_all = n_all.reshape(n_all.shape[:2] + n_all.shape[-2:]) if n_all.ndim > 4 else n_all
    cats = {iv: comparison_categories(n_all[iv], ref) for iv in chosen}
    subsets: dict[int, set[tuple[str, ...]]] = {CAT_REF_SOME: set(), CAT_OTHERS_ONLY: set()}
    for iv in chosen:
        unstable = n_all[iv] > 0
        for cat in subsets:
            mask = cats[iv] == cat
            if mask.any():
                others = [k for k in order[1:]]
                pattern = unstable[others][:, mask]
                for col in np.unique(pattern, axis=1).T:
                    subsets[cat].add(tuple(models[k] for k, u in zip(others, col, strict=True) if u))
    labels = _comparison_labels(models, ref, subsets)
    present = set().union(*(set(np.unique(c).tolist()) for c in cats.values()))

    npan = len(chosen)
    ncols = min(npan, 3)
    nrows = math.ceil(npan / ncols)
    panel = 4.4 if npan > 1 else 5.0
    width = panel * ncols + 0.3 if npan > 1 else 7.0
    fig = _new_figure(width, (panel - 0.3) * nrows + 1.7)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    palette = np.array([to_rgba(c) for c in COMPARE_FILLS])
    the = "beam" if models[ref] == "beam" else models[ref]
    for k, ax in enumerate(axes.flat):
        if k >= npan:
            ax.set_visible(False)
            continue
        iv = chosen[k]
        row, col = divmod(k, ncols)
        last_in_col = row == nrows - 1 or (row + 1) * ncols + col >= npan
        c = cats[iv]
        _draw_cells(ax, data, palette[c], zorder=0)
        marg = c == CAT_MARGINAL
        if 0 < marg.sum() <= MAX_MARGINAL_MARKERS:
            jj, kk = np.nonzero(marg)
            ax.plot(data.p.shown(data.kp[kk]), data.d.shown(data.kd[jj]), "x",
                    color=MARGINAL, ms=3.5, mew=1.0, zorder=4, clip_on=True)
        drawn: set[float] = set()
        for m in reversed(order):  # the reference last, on top
            i = data.slice_index(v_ratio=iv, guideway_model=m)
            b = data.boundaries.get(i)
            if b is not None:
                _draw_boundary(ax, data, b, color=_model_colour(models, m),
                               lw=1.6 if m == ref else 1.4, zorder=3 + (m == ref))
            kpm = round(data.slice_kp_min(i), 6)
            if kpm not in drawn:
                drawn.add(kpm)
                _kp_min_line(ax, data, i, zorder=5)
        _gain_axes(ax, data, left=col == 0, bottom=last_in_col)
        ax.set_title(_v_title(float(grid[iv])), loc="left", pad=3)
        share = float(np.mean(c == CAT_REF_ONLY))
        ax.set_title(f"unstable on the {the} only: {100 * share:.1f} % of the chart", loc="right",
                     pad=3, fontsize=8.0, color="#a0410f" if share > 0 else "0.3")
        ax.set_label(f"compare:v_ratio={float(grid[iv]):.12g}")

    fills = [CAT_STABLE, CAT_UNSTABLE_ALL, CAT_REF_ONLY] + [
        cat for cat in (CAT_REF_SOME, CAT_OTHERS_ONLY, CAT_MARGINAL) if cat in present]
    region_handles = [
        Patch(facecolor=COMPARE_FILLS[cat], edgecolor="0.4" if cat == CAT_STABLE else "none",
              lw=0.6, label=labels[cat]) for cat in fills]
    line_handles: list[Any] = [
        Line2D([], [], color=_model_colour(models, m), lw=1.6 if m == ref else 1.4,
               label=f"boundary, {_model_name(models[m])}") for m in order]
    if data.has_kp_min_line:
        line_handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                                   label=r"$K_p = K_{p,\min}$"))
    # one legend below the axes: the regions in the left column, the lines in the right
    rows = max(len(region_handles), len(line_handles))

    def blank() -> Line2D:
        return Line2D([], [], ls="none", label=" ")

    handles = (region_handles + [blank() for _ in range(rows - len(region_handles))]
               + line_handles + [blank() for _ in range(rows - len(line_handles))])
    fig.legend(handles=handles, loc="outside lower center", ncols=2, handlelength=2.2,
               columnspacing=2.5)
    names = ", ".join(_model_name(models[m]) for m in order)
    fig.suptitle(f"Guideway models compared: {names}\n" + _parameter_line(data))
    return fig


# =========================================================================== any two axes


#: how ``--axes`` / ``--at`` may also spell the gains (the config's names)
_AXIS_ALIASES = {"Kp": "kp", "Kd": "kd"}
_CATEGORY_LABELS = {"guideway_model": "guideway model"}
#: a chart axis with at most this many grid values has its ticks at the values
MAX_LABELLED_VALUES = 8


def parse_at(at: Mapping[str, float | str] | Sequence[str] | str | None) -> dict[str, float | str]:
    """``--at`` values as ``{name: value}``: from a mapping, or from ``"name=value"`` items."""
    if at is None:
        return {}
    if isinstance(at, Mapping):
        return {_AXIS_ALIASES.get(str(k), str(k)): v for k, v in at.items()}
    items = [at] if isinstance(at, str) else list(at)
    out: dict[str, float | str] = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise UserError(f"--at: {item!r} is not NAME=VALUE (e.g. --at kp=20e3)")
        name = _AXIS_ALIASES.get(name, name)
        if name in out:
            raise UserError(f"--at: {name} is fixed twice")
        out[name] = value
    return out


def parse_axes(axes: str | Sequence[str], data: SweepData) -> tuple[str, str]:
    """``(x, y)`` dimension names of ``--axes X,Y``, checked against the file."""
    parts = [p.strip() for p in axes.split(",")] if isinstance(axes, str) else [
        str(p).strip() for p in axes]
    if len(parts) != 2 or not all(parts):
        raise UserError(f"--axes: give two axes of the file as X,Y (e.g. v_ratio,kd), got "
                        f"{','.join(parts)!r}")
    x, y = (_AXIS_ALIASES.get(p, p) for p in parts)
    for name in (x, y):
        if name not in data.dims:
            raise UserError(f"--axes: {name!r} is not an axis of {data.path}; its axes are "
                            f"{', '.join(data.dims)}")
    if x == y:
        raise UserError(f"--axes: give two different axes, got {x} twice")
    for name in (x, y):
        if data.coord(name).size < 2:
            raise UserError(f"--axes: {name} has one value in {data.path} "
                            f"({_value_text(data, name, data.coord(name)[0])}); chart an axis "
                            "with several values")
    return x, y


def _value_text(data: SweepData, name: str, value: Any) -> str:
    """``value`` of dimension ``name`` as shown in titles (display units)."""
    if isinstance(value, str):
        return f"{value} guideway" if name == "guideway_model" else f"{name} = {value}"
    return _dim_axis(data, name).text(float(value))


def _dim_axis(data: SweepData, name: str) -> GainAxis:
    return GainAxis(name, np.asarray(data.coord(name), dtype=float), data.units_of(name))


def _grid_text(data: SweepData, name: str) -> str:
    values = data.coord(name)
    if values.dtype == object:
        return ", ".join(str(v) for v in values)
    unit = data.units_of(name)
    unit = "" if unit in ("1", "") else f" {unit}"
    if values.size <= 6:
        return ", ".join(f"{v:.6g}" for v in values) + unit
    return f"{values.size} values from {values[0]:.6g} to {values[-1]:.6g}{unit}"


def nearest_index(data: SweepData, name: str, value: float | str) -> int:
    """Index of the grid value of ``name`` nearest to ``value`` (SI, as in the file, or a
    quantity with units such as ``"20 kV/m"``; a model name for a text axis)."""
    values = data.coord(name)
    if values.dtype == object:
        text = str(value).strip()
        hits = [k for k, v in enumerate(values) if str(v) == text]
        if not hits:
            raise UserError(f"--at: {name}={text!r} is not in {data.path} "
                            f"(it has {_grid_text(data, name)})")
        return hits[0]
    unit = data.units_of(name)
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            from ..config.units import UnitError, to_si

            try:
                number = to_si(value, unit if unit not in ("", "1") else "dimensionless")
            except UnitError as exc:
                raise UserError(f"--at: {name}: {exc}") from None
    else:
        number = float(value)
    if not math.isfinite(number):
        raise UserError(f"--at: {name}={value!r} is not a finite number")
    v = np.asarray(values, dtype=float)
    k = int(np.argmin(np.abs(v - number)))
    if v.size == 1:
        ok = abs(number - v[0]) <= 1e-6 * max(abs(v[0]), abs(number)) + 1e-12
    else:
        lo = v[0] - 0.5 * abs(v[1] - v[0])
        hi = v[-1] + 0.5 * abs(v[-1] - v[-2])
        ok = min(lo, hi) <= number <= max(lo, hi)
    if not ok:
        raise UserError(f"--at: {name}={value} is outside the file's grid "
                        f"({_grid_text(data, name)}; values in SI, as in the file)")
    return k


def resolve_at(data: SweepData, at: Mapping[str, float | str],
               chart: Sequence[str] = ()) -> dict[str, int]:
    """``{dimension: grid index}`` of the ``--at`` values (not the chart's own axes)."""
    out: dict[str, int] = {}
    for name, value in at.items():
        if name not in data.dims:
            raise UserError(f"--at: {name!r} is not an axis of {data.path}; its axes are "
                            f"{', '.join(data.dims)}")
        if name in chart:
            raise UserError(f"--at: {name} is an axis of the chart; fix only the other axes")
        out[name] = nearest_index(data, name, value)
    return out


def _is_log_uniform(c: Float) -> bool:
    c = np.asarray(c, dtype=float)
    if c.size < 3 or np.any(c <= 0) or not np.all(np.isfinite(c)):
        return False
    return _is_uniform(np.log(c)) and c[-1] / c[0] > 20.0


def _log_edges(c: Float) -> Float:
    return np.exp(_edges(np.log(np.asarray(c, dtype=float))))


@dataclass(frozen=True)
class _ChartAxis:
    """A dimension of the file as an axis of :func:`axes_figure`, in display units."""

    centres: Float  #: a text axis: positions 0, 1, ...
    edges: Float
    scale: str
    label: str
    uniform: bool
    factor: float  #: display value = SI value x factor
    categories: tuple[str, ...] = ()  #: tick labels of an axis of equal cells, one per value


def _chart_axis(data: SweepData, name: str) -> _ChartAxis:
    """A text coordinate, or a numeric one with at most :data:`MAX_LABELLED_VALUES`
    values (a list such as ``v_ratio = [0.5, 1.3]``), gives equal cells labelled
    with the values; a finer grid a numeric axis (log-scaled if log-spaced)."""
    values = data.coord(name)
    pos = np.arange(values.size, dtype=float)
    cells = np.arange(values.size + 1) - 0.5
    if values.dtype == object:
        return _ChartAxis(pos, cells, "linear", _CATEGORY_LABELS.get(name, name), True, 1.0,
                          tuple(_model_name(str(v)) for v in values))
    ax = _dim_axis(data, name)
    if values.size <= MAX_LABELLED_VALUES:
        return _ChartAxis(pos, cells, "linear", ax.label, True, ax.factor,
                          tuple(f"{v:.4g}" for v in ax.shown(values)))
    if _is_log_uniform(values):  # a log axis: the SI unit itself, decades as ticks
        unit = _unit_text(ax.units)
        shown = np.asarray(values, dtype=float)
        return _ChartAxis(shown, _log_edges(shown), "log",
                          f"{ax.symbol} ({unit})" if unit else ax.symbol, False, 1.0)
    shown = ax.shown(values)
    return _ChartAxis(shown, _edges(shown), "linear", ax.label, _is_uniform(shown), ax.factor)


def axes_figure(data: SweepData, x: str, y: str, at: Mapping[str, int] | None = None,
                field: str = "verdict") -> Figure:
    """``n_unstable`` (or the spectral abscissa) over any two dimensions ``x``, ``y`` of
    the file, every other dimension fixed at the grid index ``at[name]``.

    Grey where unstable, white where stable, marginal cells in orange (marked with
    a cross when few); ``v = c_cr`` dotted when the speed is an axis; on the gain
    plane itself the file's boundary and ``Kp = Kp_min``.  Text axes (the guideway
    model) are categorical; a log-spaced axis is drawn on a log scale.  The axes is
    labelled ``axes=<x>,<y>``.
    """
    if field not in FIELDS:
        raise UserError(f"--field: {field!r} is not one of {', '.join(FIELDS)}")
    at = dict(at or {})
    index: list[Any] = []
    for name in data.dims:
        if name in (x, y):
            index.append(slice(None))
        elif name in at:
            index.append(at[name])
        elif data.coord(name).size == 1:
            index.append(0)
            at[name] = 0
        else:
            raise UserError(f"--axes {x},{y}: fix {name} ({_grid_text(data, name)}) with "
                            f"--at {name}=VALUE")
    if field == "abscissa":
        if data.spectral_abscissa is None:
            raise UserError(f"{data.path}: no spectral abscissa in this file (a verdicts-only "
                            "sweep); use --field verdict or rerun the sweep without "
                            "--verdicts-only")
        values = data.grid(data.spectral_abscissa)[tuple(index)]
    else:
        values = data.grid(data.n_unstable)[tuple(index)]
    dims_left = [d for d in data.dims if d in (x, y)]
    if dims_left != [y, x]:
        values = values.T  # rows: y, columns: x
    cx_, cy_ = _chart_axis(data, x), _chart_axis(data, y)
    xc, xe, xscale, xlabel, xuni = cx_.centres, cx_.edges, cx_.scale, cx_.label, cx_.uniform
    yc, ye, yscale, ylabel, yuni = cy_.centres, cy_.edges, cy_.scale, cy_.label, cy_.uniform

    fig = _new_figure(6.0, 5.4)
    ax = fig.add_subplot()
    image = None
    norm = None
    if field == "verdict":
        rgba = _verdict_rgba(values)
        if xuni and yuni:
            ax.imshow(rgba, origin="lower", extent=(xe[0], xe[-1], ye[0], ye[-1]), aspect="auto",
                      interpolation="nearest", zorder=0)
        else:
            ax.pcolormesh(xe, ye, rgba, shading="flat", rasterized=True, zorder=0)
    else:
        norm = _abscissa_norm(values)
        cmap = mpl.colormaps["RdBu_r"].with_extremes(bad=NO_DATA)
        masked = np.ma.masked_invalid(values)
        if xuni and yuni:
            image = ax.imshow(masked, origin="lower", extent=(xe[0], xe[-1], ye[0], ye[-1]),
                              aspect="auto", cmap=cmap, norm=norm, interpolation="nearest",
                              zorder=0)
        else:
            image = ax.pcolormesh(xe, ye, masked, cmap=cmap, norm=norm, shading="flat",
                                  rasterized=True, zorder=0)
    ax.set_xscale(xscale)
    ax.set_yscale(yscale)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    for spec, axis in ((cx_, ax.xaxis), (cy_, ax.yaxis)):
        if spec.categories:
            axis.set_ticks(spec.centres, labels=list(spec.categories))
            axis.set_minor_locator(mpl.ticker.NullLocator())
            axis.set_tick_params(which="both", length=0)
            for k in range(1, spec.centres.size):  # the values as separate columns (rows)
                (ax.axvline if axis is ax.xaxis else ax.axhline)(k - 0.5, color="white", lw=2.5,
                                                                  zorder=2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)

    handles: list[Any] = []
    if field == "verdict":
        handles += [
            Patch(facecolor=GREY, edgecolor="none", label=r"unstable ($n_\mathrm{unstable} > 0$)"),
            Patch(facecolor=STABLE, edgecolor="0.4", lw=0.6, label="stable"),
        ]
        marg = values < 0
        if marg.any():
            handles.append(Line2D([], [], color=MARGINAL, marker="s", ls="none", ms=6,
                                  mec=MARGINAL, label=r"marginal ($n_\mathrm{unstable} = -1$)"))
            if marg.sum() <= MAX_MARGINAL_MARKERS:
                jj, kk = np.nonzero(marg)
                ax.plot(xc[kk], yc[jj], "x", color=MARGINAL, ms=3.5, mew=1.0, zorder=4)
    for name, spec, line in ((x, cx_, ax.axvline), (y, cy_, ax.axhline)):
        if (name == "v_ratio" and not spec.categories
                and data.coord(name)[0] <= 1.0 <= data.coord(name)[-1]):
            line(1.0, color="0.25", ls=(0, (1, 1.5)), lw=1.0, zorder=3)
            if not any(h.get_label() == r"$v = c_\mathrm{cr}$" for h in handles):
                handles.append(Line2D([], [], color="0.25", ls=(0, (1, 1.5)),
                                      label=r"$v = c_\mathrm{cr}$"))
    if {x, y} == {data.p.name, data.d.name} and not (cx_.categories or cy_.categories):
        i = data.slice_index(**{a: at[a] for a in data.outer_axes})
        b = data.boundaries.get(i)
        swap = x == data.d.name
        if b is not None and field == "verdict":
            bx, by = (b.kd, b.kp) if swap else (b.kp, b.kd)
            xr, yr = xe[-1] - xe[0], ye[-1] - ye[0]
            cx, cy = clip_polyline(bx * cx_.factor, by * cy_.factor,
                                   (xe[0] - 0.05 * xr, xe[-1] + 0.05 * xr),
                                   (ye[0] - 0.05 * yr, ye[-1] + 0.05 * yr))
            ax.plot(cx, cy, color="black", lw=1.0, zorder=3)
            handles.append(Line2D([], [], color="black", lw=1.0, label="D-decomposition boundary"))
        if data.has_kp_min_line:
            kpm = data.slice_kp_min(i) * (cy_.factor if swap else cx_.factor)
            (ax.axhline if swap else ax.axvline)(kpm, color="black", ls=(0, (4, 2.5)), lw=1.0,
                                                 zorder=3)
            handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                                  label=r"$K_p = K_{p,\min}$"))
    if field == "abscissa":
        cb = fig.colorbar(image, ax=ax, shrink=0.92, extend="both", aspect=30)
        cb.set_label(r"spectral abscissa $\max\,\mathrm{Re}\,s$ (1/s)")
        cb.set_ticks(_two_sided_ticks(norm.vmin, norm.vmax))  # type: ignore[union-attr]
        cb.minorticks_off()
        finite = np.isfinite(values)
        if finite.any() and np.nanmin(values) < 0 < np.nanmax(values):
            ax.contour(xc, yc, np.where(finite, values, np.nan), levels=[0.0], colors="black",
                       linewidths=1.0, zorder=3)
            handles.insert(0, Line2D([], [], color="black", lw=1.0,
                                     label=r"zero contour ($\max\,\mathrm{Re}\,s = 0$)"))
        if not finite.all():
            handles.append(Patch(facecolor=NO_DATA, label="no eigenvalue located"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=_legend_columns(handles, 6.0), handlelength=2.2, columnspacing=1.4)
    ax.set_label(f"axes={x},{y}")
    order = [*data.outer_axes, data.p.name, data.d.name]
    fixed = [_value_text(data, d, data.coord(d)[at[d]]) for d in order if d not in (x, y)]
    what = "Linear stability" if field == "verdict" else "Spectral abscissa (red: unstable)"
    lines = [f"{what} over {_axis_symbol(data, x)} and {_axis_symbol(data, y)}"]
    if fixed:
        lines.append("at " + ",  ".join(fixed))
    lines.append(_parameter_line(data))
    fig.suptitle("\n".join(line for line in lines if line))
    return fig


def _axis_symbol(data: SweepData, name: str) -> str:
    if data.coord(name).dtype == object:
        return _CATEGORY_LABELS.get(name, name)
    return _dim_axis(data, name).symbol


# =========================================================================== eigenvalues


@dataclass(frozen=True)
class Crossing:
    """An eigenvalue crossing ``Re s = 0`` between two speed samples (linear interpolation)."""

    v_ratio: float
    omega: float
    mode: int
    destabilising: bool


def axis_crossings(
    v: Float, ev: NDArray[np.complex128], jumps: NDArray[np.bool_]
) -> list[Crossing]:
    """Sign changes of ``Re s`` of one mode between consecutive speeds (not across jumps)."""
    out: list[Crossing] = []
    re = ev.real
    for i in range(v.size - 1):
        a, b = re[i], re[i + 1]
        if not (np.isfinite(a) and np.isfinite(b)) or jumps[i]:
            continue
        if (a < 0 <= b) or (a >= 0 > b) or (a <= 0 < b) or (a > 0 >= b):
            if a == b:
                continue
            t = a / (a - b)
            vv = v[i] + t * (v[i + 1] - v[i])
            w = ev.imag[i] + t * (ev.imag[i + 1] - ev.imag[i])
            out.append(Crossing(float(vv), float(w), -1, bool(b > a)))
    return out


def _mode_roles(ev: NDArray[np.complex128]) -> tuple[int | None, int | None]:
    """``(real, upper)``: the modes holding the real eigenvalue and the upper member of the
    complex pair, when the file's first three modes have that structure (MODEL.md
    section 6: one real eigenvalue and a complex pair); ``(None, None)`` otherwise."""
    if ev.shape[1] < 3:
        return None, None
    veh = ev[:, :3]
    finite = np.isfinite(veh)
    if not finite.any():
        return None, None
    scale = float(np.nanmax(np.abs(veh[finite])))
    tol = 1e-9 * max(scale, 1e-300)
    real_ok = np.all(np.abs(veh[:, 1].imag[np.isfinite(veh[:, 1])]) <= tol)
    up = veh[:, 2]
    pair_ok = np.all(up.imag[np.isfinite(up)] > tol)
    return (1, 2) if real_ok and pair_ok else (None, None)


def _cluster(values: Sequence[float], gap: float) -> list[float]:
    """Means of groups of sorted values closer than ``gap``."""
    out: list[list[float]] = []
    for x in sorted(values):
        if out and x - out[-1][-1] <= gap:
            out[-1].append(x)
        else:
            out.append([x])
    return [float(np.mean(g)) for g in out]


def eigenvalue_figure(data: SweepData) -> Figure:
    """Eigenvalues versus ``v/c_cr`` at one gain pair (a speed sweep).

    Three panels sharing the speed axis: (a) real parts, (b) imaginary parts
    of the complex pair (its conjugate is not drawn), (c) the real eigenvalue
    zoomed (its change from the lowest speed).  ``c_cr`` is marked, speeds
    where the file reports ``n_unstable > 0`` shaded, Hopf crossings
    annotated; jumps (cut crossings) are not joined by lines.  If the file's
    first three modes are not one real eigenvalue and a complex pair, every
    mode is drawn as it is.
    """
    if data.eigenvalues is None:
        raise UserError(
            f"{data.path}: no eigenvalues in this file (a verdicts-only sweep); "
            "rerun the sweep without --verdicts-only"
        )
    v = data.v_ratio
    ev = data.eigenvalues[:, 0, 0, :]
    n_unst = data.n_unstable[:, 0, 0]
    n_modes = ev.shape[1]
    n_vehicle = min(3, n_modes)
    real_mode, upper = _mode_roles(ev)
    structured = real_mode is not None

    fig = _new_figure(6.8, 7.6)
    gs = fig.add_gridspec(3, 1, height_ratios=[1.3, 0.9, 0.8])
    ax_re = fig.add_subplot(gs[0])
    ax_im = fig.add_subplot(gs[1], sharex=ax_re)
    ax_zoom = fig.add_subplot(gs[2], sharex=ax_re)
    panels = (ax_re, ax_im, ax_zoom)

    # unstable speeds from the file's verdicts (run edges at the sample midpoints)
    edges = _edges(v)
    for first, last in _runs(n_unst > 0):
        for ax in panels:
            ax.axvspan(edges[first], edges[last + 1], color="#e8e8e8", lw=0, zorder=0)
    for ax in panels:
        ax.axvline(1.0, color="0.35", ls=(0, (1, 1.5)), lw=1.0, zorder=1)
    ax_re.axhline(0.0, color="black", lw=0.7, zorder=1)

    pair_colour, real_colour = BLUE, VERMILION
    line_kw: dict[str, Any] = dict(lw=1.3, marker="o", ms=1.8, mew=0, zorder=3)
    crossings: list[Crossing] = []
    jump_at: list[tuple[float, float]] = []
    if structured:
        drawn = [m for m in (upper, real_mode) if m is not None]
    else:
        drawn = list(range(n_vehicle))
    for m in drawn:
        z = ev[:, m]
        if not np.isfinite(z).any():
            continue
        jumps = find_jumps(z, v)
        colour = real_colour if m == real_mode else (pair_colour if structured else
                                                     (BLUE, VERMILION, GREEN)[m % 3])
        xr, yr = _broken_line(v, z.real, jumps)
        ax_re.plot(xr, yr, color=colour, **line_kw)
        if m != real_mode:
            xi, yi = _broken_line(v, z.imag, jumps)
            ax_im.plot(xi, yi, color=colour, **line_kw)
            for i in np.flatnonzero(jumps):
                jump_at.append((0.5 * (v[i] + v[i + 1]), 0.5 * (z.real[i] + z.real[i + 1])))
            if not structured or m == upper:
                crossings += axis_crossings(v, z, jumps)
        if m == real_mode or (not structured and m == 1):
            ref_i = int(np.flatnonzero(np.isfinite(z))[0])
            ref = float(z.real[ref_i])
            dev = yr - ref
            big = float(np.nanmax(np.abs(dev))) if np.isfinite(dev).any() else 0.0
            e = int(math.floor(math.log10(big))) if big > 0 else 0
            e = e if abs(e) >= 3 else 0
            ax_zoom.plot(xr, dev / 10.0**e, color=colour, **line_kw)
            unit = "1/s" if e == 0 else rf"$10^{{{e}}}$ 1/s"
            sign = "+" if ref < 0 else "-"
            ax_zoom.set_ylabel(rf"$\mathrm{{Re}}\,s {sign} {abs(ref):.5g}$ ({unit})")
            zoom_ref_v = v[ref_i]
    if n_modes > n_vehicle:
        extra = ev[:, n_vehicle:]
        if np.isfinite(extra).any():
            vv = np.broadcast_to(v[:, None], extra.shape)
            ax_re.plot(vv.ravel(), extra.real.ravel(), ls="none", marker="o", ms=2.5, color=GREEN,
                       zorder=3)
            pos = extra.imag > 0
            ax_im.plot(vv[pos], extra.imag[pos], ls="none", marker="o", ms=2.5, color=GREEN,
                       zorder=3)

    _annotate_crossings(ax_re, crossings)
    step = float(np.median(np.diff(v))) if v.size > 1 else 0.0
    for vj in _cluster([a for a, _ in jump_at], 3.5 * step):
        near = [y for a, y in jump_at if abs(a - vj) <= 3.5 * step]
        ax_re.annotate("jump (cut crossing)", xy=(vj, float(np.mean(near))), xytext=(-9, -3),
                       textcoords="offset points", ha="right", va="center", fontsize=7.5,
                       color="0.2")

    ax_re.set_ylabel(r"$\mathrm{Re}\,s$ (1/s)")
    ax_im.set_ylabel(r"$\mathrm{Im}\,s$ (rad/s)")
    ax_zoom.set_xlabel(V_LABEL)
    ax_zoom.ticklabel_format(axis="y", useOffset=False)
    for ax in (ax_re, ax_im):
        ax.tick_params(labelbottom=False)
    ax_re.set_xlim(min(0.0, float(v[0])), float(v[-1]))
    ax_re.set_title("(a) real parts", loc="left", pad=3, fontsize=9)
    if structured:
        ax_im.set_title("(b) imaginary part of the complex pair (its conjugate not drawn)",
                        loc="left", pad=3, fontsize=9)
        ax_zoom.set_title(
            "(c) the real eigenvalue: change from its value at "
            rf"$v/c_\mathrm{{cr}}$ = {zoom_ref_v:.3g}",
            loc="left", pad=3, fontsize=9)
    else:
        ax_im.set_title("(b) imaginary parts", loc="left", pad=3, fontsize=9)
        ax_zoom.set_title("(c) mode 1: change from the lowest speed", loc="left", pad=3,
                          fontsize=9)
    ax_re.annotate(r"$c_\mathrm{cr}$", xy=(1.0, 1.0), xycoords=("data", "axes fraction"),
                   xytext=(0, 2), textcoords="offset points", ha="center", va="bottom",
                   fontsize=8.5, color="0.25")

    if structured:
        handles = [
            Line2D([], [], color=pair_colour, lw=1.3, label="complex pair"),
            Line2D([], [], color=real_colour, lw=1.3, label="real eigenvalue"),
        ]
    else:
        handles = [Line2D([], [], color=c, lw=1.3, label=f"mode {m}")
                   for m, c in zip(drawn, (BLUE, VERMILION, GREEN), strict=False)]
    if n_modes > n_vehicle and np.isfinite(ev[:, n_vehicle:]).any():
        handles.append(Line2D([], [], color=GREEN, marker="o", ls="none", ms=3,
                              label=r"further zeros of $\chi$"))
    handles.append(Line2D([], [], color="0.35", ls=(0, (1, 1.5)), label=r"$v = c_\mathrm{cr}$"))
    handles.append(Patch(facecolor="#e8e8e8", label=r"unstable ($n_\mathrm{unstable} > 0$)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=_legend_columns(handles, 6.8),
               handlelength=2.2, columnspacing=1.4)
    fig.suptitle(
        f"Eigenvalues versus speed at {data.p.text(float(data.kp[0]))}, "
        f"{data.d.text(float(data.kd[0]))}" + "\n" + _parameter_line(data)
    )
    return fig


def _annotate_crossings(ax: Axes, crossings: list[Crossing]) -> None:
    x0, x1 = ax.get_xlim()
    for c in sorted(crossings, key=lambda c: c.v_ratio):
        kind = "Hopf" if abs(c.omega) > 0 else "real root"
        what = "loss of stability" if c.destabilising else "stability regained"
        text = f"{kind}: {what}\n" + rf"$v/c_\mathrm{{cr}}$ = {c.v_ratio:.3g}"
        if abs(c.omega) > 0:
            text += rf", $\omega$ = {abs(c.omega):.3g} rad/s"
        ax.plot([c.v_ratio], [0.0], "o", mfc="white", mec="black", ms=5, mew=1.0, zorder=5)
        left = (c.v_ratio - x0) / max(x1 - x0, 1e-300) > 0.55
        above = c.destabilising
        ax.annotate(
            text, xy=(c.v_ratio, 0.0), xytext=(-14 if left else 14, 18 if above else -18),
            textcoords="offset points", ha="right" if left else "left",
            va="bottom" if above else "top",
            fontsize=7.5,
            arrowprops=dict(arrowstyle="-", color="black", lw=0.7, shrinkA=0, shrinkB=3),
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85), zorder=6,
        )


# =========================================================================== simulation


def current_zero_mask(current: Float, rel: float = 1e-6) -> NDArray[np.bool_]:
    """Samples where the (unidirectional) current sits at zero."""
    ref = float(np.nanmax(np.abs(current))) if current.size else 0.0
    return np.asarray(current <= rel * max(ref, 1e-300))


def current_zero_intervals(sim: SimulationData) -> list[tuple[float, float]]:
    """``[(start, end)]`` (s) of the intervals with the current at zero.

    From the file's ``/current_off`` intervals when present (an open end,
    NaN, runs to the end of the history), else from the samples where the
    current is zero (each run extended to the next sample).
    """
    t = sim.time
    if sim.current_off is not None:
        out = []
        for a, b in sim.current_off:
            if not np.isfinite(a):
                continue
            out.append((float(a), float(b) if np.isfinite(b) else float(t[-1])))
        return out
    zero = current_zero_mask(sim.current)
    return [(float(t[a]), float(t[min(b + 1, t.size - 1)])) for a, b in _runs(zero)]


def _zoom_window(sim: SimulationData) -> tuple[float, float]:
    """The last three periods (or the last tenth of the history without a period)."""
    t0, t1 = float(sim.time[0]), float(sim.time[-1])
    period = sim.attr("period")
    width = 0.1 * (t1 - t0)
    if period is not None and np.isfinite(float(period)) and float(period) > 0:
        width = min(3.0 * float(period), 0.5 * (t1 - t0))
    return max(t0, t1 - width), t1


def simulation_figure(sim: SimulationData) -> Figure:
    """Time histories of gap, force, current, voltage, w0 and u, and a phase portrait.

    With more than ``MAX_DRAWN_CYCLES`` cycles the full histories show the range of
    each cycle as a band (:func:`cycle_ranges`); the zoom shows the cycles themselves.
    Current-zero intervals (no magnet force: free fall) are shaded (a bar at
    the foot of each panel when there are too many to shade); a collision is
    marked where the history ends.  The right column adds the phase portrait
    (gap versus gap rate: the whole history, and its end in bold), a zoom on
    the last periods of force and current, and the outcome stored in the file.
    """
    t = sim.time
    rate = sim.gap_rate if sim.gap_rate is not None else np.gradient(sim.gap, t)
    outcome = str(sim.attr("outcome", default="?"))
    t_coll = sim.attr("collision_time", "t_collision", "collision_t")
    if t_coll is not None and not np.isfinite(float(t_coll)):
        t_coll = None
    if outcome == "collision" and t_coll is None:
        t_coll = float(t[-1])
    off = current_zero_intervals(sim)

    fig = _new_figure(10.5, 7.4)
    left, right = fig.subfigures(1, 2, width_ratios=[2.0, 1.0], wspace=0.0)
    series = [
        (sim.gap * 1e3, r"air gap $\Delta$ (mm)", BLUE),
        (sim.force / 1e3, r"magnet force $F$ (kN)", VERMILION),
        (sim.current, r"current $I$ (A)", GREEN),
        (sim.voltage, r"voltage $U$ (V)", PURPLE),
        (sim.w0 * 1e3, r"beam under vehicle $w_0$ (mm)", SKY),
        (sim.u * 1e3, r"vehicle $u$ (mm)", ORANGE),
    ]
    axes = left.subplots(3, 2, sharex=True)
    rug = len(off) > MAX_SHADED_INTERVALS
    bounds = cycle_bounds(rate)
    dense = bounds.size > MAX_DRAWN_CYCLES
    for ax, (y, label, colour) in zip(axes.flat, series, strict=True):
        _shade_zero_current(ax, off, rug=rug)
        if dense:  # one band per cycle: the cycles are too many to draw one by one
            tm, lo, hi = cycle_ranges(t, y, bounds)
            ax.fill_between(tm, lo, hi, color=colour, lw=0.6, ec=colour, zorder=2)
        else:
            ax.plot(t, y, color=colour, lw=0.9, zorder=2)
        ax.set_ylabel(label)
        if t_coll is not None:
            ax.axvline(float(t_coll), color=VERMILION, lw=1.0, ls=(0, (4, 2)), zorder=3)
    for ax in axes[-1]:
        ax.set_xlabel("time $t$ (s)")
    axes[0, 0].set_xlim(float(t[0]), float(t[-1]))
    if t_coll is not None:
        axes[0, 0].axhline(0.0, color="black", lw=0.7, zorder=1)

    ax_ph, ax_zoom, ax_txt = right.subplots(
        3, 1, gridspec_kw=dict(height_ratios=[1.45, 0.85, 0.55])
    )
    z0, z1 = _zoom_window(sim)
    sel = (t >= z0) & (t <= z1)
    points = np.column_stack([sim.gap * 1e3, rate * 1e3])
    ax_ph.plot(points[:, 0], points[:, 1], color="0.62", lw=0.35 if dense else 0.8, zorder=2,
               label="whole history")
    ax_ph.plot(points[sel, 0], points[sel, 1], color=BLUE, lw=1.5, zorder=3,
               label="end of the history")
    ax_ph.plot(points[0, 0], points[0, 1], "o", color="black", ms=4, zorder=4)
    if t_coll is not None:
        ax_ph.plot(points[-1, 0], points[-1, 1], "X", color=VERMILION, ms=7, zorder=4)
        axes[0, 0].plot([t[-1]], [points[-1, 0]], "X", color=VERMILION, ms=7, zorder=4,
                        clip_on=False)
    ax_ph.set_xlabel(r"air gap $\Delta$ (mm)")
    ax_ph.set_ylabel(r"gap rate $\dot\Delta$ (mm/s)")
    ax_ph.set_title("phase portrait", pad=16)
    ax_ph.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=2, borderaxespad=0.2,
                 handlelength=1.6, columnspacing=1.2)

    _shade_zero_current(ax_zoom, [(a, b) for a, b in off if b >= z0])
    ax_zoom.plot(t[sel], sim.force[sel] / 1e3, color=VERMILION, lw=1.1, zorder=2)
    ax_zoom.set_ylabel(r"$F$ (kN)", color=VERMILION)
    ax_zoom.set_xlabel("time $t$ (s)")
    ax_zoom.set_xlim(z0, z1)
    ax_zoom.tick_params(axis="y", colors=VERMILION, right=False)
    ax_cur = ax_zoom.twinx()
    ax_cur.plot(t[sel], sim.current[sel], color=GREEN, lw=1.1, zorder=2)
    ax_cur.set_ylabel(r"$I$ (A)", color=GREEN)
    ax_cur.tick_params(axis="y", colors=GREEN)
    ax_zoom.set_title("force and current, end of the history", pad=3)

    ax_txt.axis("off")
    lines = _simulation_summary(sim, outcome, t_coll, off)
    ax_txt.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=8.5,
                transform=ax_txt.transAxes, linespacing=1.45)
    handles: list[Any] = [
        Patch(facecolor=CURRENT_ZERO, label="current at zero (no magnet force)"),
    ]
    if rug:
        handles.append(Patch(facecolor=CURRENT_ZERO_BAR, label="the same, in the full histories"))
    if dense:
        handles.append(Patch(facecolor="0.55", label=f"range of each of the {bounds.size} cycles"))
    handles.append(Line2D([], [], color="black", marker="o", ls="none", ms=4, label="start"))
    if t_coll is not None:
        handles.append(Line2D([], [], color=VERMILION, marker="X", ls=(0, (4, 2)), ms=6,
                              label="collision"))
    left.legend(handles=handles, loc="outside lower center", ncols=_legend_columns(handles, 7.0))
    fig.suptitle(_simulation_title(sim))
    return fig


def cycle_bounds(rate: Float) -> NDArray[np.intp]:
    """Sample indices of the gap's minima (the gap rate turning from - to +): the bounds
    of the oscillation's cycles, whatever its mean does."""
    r = np.asarray(rate, dtype=float)
    return np.flatnonzero((r[:-1] < 0) & (r[1:] >= 0)) + 1


def cycle_ranges(t: Float, y: Float, bounds: NDArray[np.intp]) -> tuple[Float, Float, Float]:
    """``(t_mid, y_min, y_max)`` of ``y`` over each cycle between consecutive ``bounds``
    (the stretches before the first and after the last bound included)."""
    edges = np.unique(np.concatenate([[0], bounds, [t.size]]))
    mids, lo, hi = [], [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b - a < 1:
            continue
        seg = y[a:b]
        mids.append(0.5 * (t[a] + t[b - 1]))
        lo.append(float(np.min(seg)))
        hi.append(float(np.max(seg)))
    return np.asarray(mids), np.asarray(lo), np.asarray(hi)


def _shade_zero_current(
    ax: Axes, intervals: Sequence[tuple[float, float]], rug: bool = False
) -> None:
    """Shade ``intervals`` over the full height, or (``rug``) as a bar at the panel's foot."""
    for a, b in intervals:
        if rug:
            ax.axvspan(a, b, ymin=0.0, ymax=0.045, color=CURRENT_ZERO_BAR, lw=0, zorder=4)
        else:
            ax.axvspan(a, b, color=CURRENT_ZERO, lw=0, zorder=0)


def _config_value(sim: SimulationData, section: str, key: str) -> float | None:
    import tomllib

    try:
        cfg = tomllib.loads(str(sim.attrs.get("config", "")))
        return float(cfg[section][key])
    except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
        return None


def _simulation_title(sim: SimulationData) -> str:
    v = sim.attr("v_ratio", default=_config_value(sim, "simulation", "v_ratio"))
    kp = sim.attr("Kp", default=_config_value(sim, "control", "Kp"))
    kd = sim.attr("Kd", default=_config_value(sim, "control", "Kd"))
    R = sim.attr("R", default=_config_value(sim, "magnet", "R"))
    parts = []
    if v is not None:
        parts.append(rf"$v/c_\mathrm{{cr}}$ = {float(v):.3g}")
    if kp is not None:
        parts.append(rf"$K_p$ = {float(kp) / 1e3:.3g} kV/m")
    if kd is not None:
        parts.append(rf"$K_d$ = {float(kd) / 1e3:.3g} kV s/m")
    if R is not None:
        parts.append(rf"$R$ = {float(R):g} $\Omega$")
    return "Nonlinear time history\n" + ",  ".join(parts)


def _simulation_summary(
    sim: SimulationData, outcome: str, t_coll: Any, off: Sequence[tuple[float, float]]
) -> list[str]:
    lines = [f"outcome: {outcome.replace('_', ' ')}"]
    amp = sim.attr("amplitude")
    if amp is not None and np.isfinite(float(amp)):
        lines.append(f"gap amplitude: {float(amp) * 1e3:.3g} mm")
    period = sim.attr("period")
    if period is not None and np.isfinite(float(period)):
        lines.append(f"period: {float(period) * 1e3:.3g} ms")
    mean_gap = sim.attr("mean_gap")
    if mean_gap is not None and np.isfinite(float(mean_gap)):
        lines.append(f"mean gap: {float(mean_gap) * 1e3:.3g} mm")
    if t_coll is not None:
        lines.append(f"collision at t = {float(t_coll):.4g} s")
        impact = sim.attr("impact_speed")
        if impact is not None and np.isfinite(float(impact)):
            lines.append(f"impact speed: {abs(float(impact)):.3g} m/s")
    if str(sim.attr("stop_reason", default="")) == "lost":
        stop = sim.attr("stop_time", default=float(sim.time[-1]))
        lines.append(f"vehicle lost (gap above the limit) at t = {float(stop):.4g} s")
    if off:
        total = sum(b - a for a, b in off)
        lines.append(f"current at zero: {total:.3g} s in {len(off)} intervals")
    lines.append(f"duration: {sim.time[-1] - sim.time[0]:.3g} s")
    return lines


# =========================================================================== entry


def default_output(path: str | Path) -> Path:
    """``RESULTS.h5`` -> ``RESULTS.png`` beside it."""
    return Path(path).with_suffix(".png")


def _check_options(kind: str, speeds: Any, layout: str | None, field: str | None,
                   axes: Any = None, at: Any = None) -> None:
    if layout is not None and layout not in LAYOUTS:
        raise UserError(f"--layout: {layout!r} is not one of {', '.join(LAYOUTS)}")
    if field is not None and field not in FIELDS:
        raise UserError(f"--field: {field!r} is not one of {', '.join(FIELDS)}")
    if kind == "simulation":
        for name, value in (("--speeds", speeds), ("--layout", layout), ("--field", field),
                            ("--axes", axes), ("--at", at)):
            if value:
                what = "sweeps" if name in ("--axes", "--at") else "gain-plane sweeps"
                raise UserError(f"{name} applies to {what}, not to a simulation file")


def _speed_list(speeds: Sequence[float | str] | float | str | None) -> list[float | str] | None:
    if speeds is None:
        return None
    if isinstance(speeds, str | int | float):
        return [speeds]
    return list(speeds)


def _multi_valued(data: SweepData, names: Sequence[str]) -> list[str]:
    return [a for a in names if data.coord(a).size > 1]


def figure_for(
    data: SweepData,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Figure:
    """The chart of a sweep for the options of ``hlstab plot``.

    * ``axes="X,Y"``: :func:`axes_figure`, ``n_unstable`` over any two
      dimensions, the others fixed by ``at`` (``{name: value}`` or
      ``["name=value", ...]``; SI values as in the file, nearest grid value).
    * otherwise ``at`` selects one value of any outer axis (the speed, a
      swept parameter, the guideway model) and the file's kind decides:
      a sweep with a ``guideway_model`` axis: the guideway comparison
      (:func:`guideway_comparison_figure`, default speeds: those above
      ``c_cr``, else all; ``layout="panels"`` gives one chart per model);
      a gain plane: one chart per speed (``layout="panels"``, ``field``
      verdict or abscissa) or the overlay (``layout="overlay"``); a speed sweep
      at one gain pair: eigenvalues versus speed; any other sweep with exactly
      two axes of several values: the map over those two.
    """
    if layout is not None and layout not in LAYOUTS:
        raise UserError(f"--layout: {layout!r} is not one of {', '.join(LAYOUTS)}")
    if field is not None and field not in FIELDS:
        raise UserError(f"--field: {field!r} is not one of {', '.join(FIELDS)}")
    speeds = _speed_list(speeds)
    fixed = parse_at(at)
    path = data.path
    if axes is not None and axes != "":
        if speeds:
            raise UserError("--speeds does not apply with --axes; fix the speed with "
                            "--at v_ratio=VALUE")
        if layout:
            raise UserError("--layout does not apply with --axes (the chart has one axes)")
        x, y = parse_axes(axes, data)
        return axes_figure(data, x, y, resolve_at(data, fixed, (x, y)), field or "verdict")
    if fixed:
        idx = resolve_at(data, fixed)
        gains = [a for a in idx if a in (data.p.name, data.d.name)]
        if gains:
            raise UserError(f"--at {gains[0]}: this chart shows every {gains[0]}; to fix a gain, "
                            "choose the chart's axes with --axes X,Y")
        if "v_ratio" in idx and speeds:
            raise UserError("--speeds and --at v_ratio both choose speeds; give one of them")
        data = data.take({a: [k] for a, k in idx.items()})
    nv, n_p, n_d = data.speeds.size, data.kp.size, data.kd.size
    params = [a for a in data.outer_axes[1:]]
    multi = _multi_valued(data, params)
    if n_p == 1 and n_d == 1 and nv > 1:
        for name, value in (("--speeds", speeds), ("--layout", layout), ("--field", field)):
            if value:
                raise UserError(
                    f"{name} applies to gain-plane sweeps; {path} is a speed sweep at one gain pair"
                )
        if len(multi) == 1:  # the verdicts over speed and that parameter
            return axes_figure(data, "v_ratio", multi[0])
        if multi:
            swept = ", ".join(f"{a} ({data.coord(a).size} values)" for a in multi)
            raise UserError(
                f"{path}: a speed sweep over several parameter values ({swept}); the eigenvalue "
                f"chart takes one: fix them with --at {multi[0]}=VALUE, or chart the verdicts "
                f"with --axes v_ratio,{multi[0]} --at ..."
            )
        return eigenvalue_figure(data)
    if n_p < 2 or n_d < 2:
        several = _multi_valued(data, data.dims)
        if len(several) == 2 and not speeds and not layout:
            x, y = several if several[0] == "v_ratio" else several[::-1]
            return axes_figure(data, x, y, field=field or "verdict")
        raise UserError(
            f"{path}: nothing to chart by default: {nv} speed(s) x {n_p} {data.p.name} x {n_d} "
            f"{data.d.name} values; chart two axes of the file with --axes X,Y (its axes are "
            f"{', '.join(data.dims)})"
        )
    if len(data.models) > 1 and layout != "panels":
        if field == "abscissa":
            raise UserError("--field abscissa: the guideway comparison shows verdicts; use "
                            "--layout panels for one abscissa chart per model")
        others = [a for a in multi if a != "guideway_model"]
        if others:
            raise UserError(
                f"the guideway comparison takes one value of each other swept parameter; {path} "
                f"sweeps {', '.join(others)} ({_grid_text(data, others[0])}): fix it with --at "
                f"{others[0]}=VALUE, or use --layout panels"
            )
        grid = data.speeds
        if speeds:
            chosen = select_speeds(speeds, grid)
        else:
            fast = [k for k, v in enumerate(grid) if v > 1.0 + 1e-9]
            chosen = fast or list(range(grid.size))
        return guideway_comparison_figure(data, chosen)
    chosen_v = {float(data.speeds[i]) for i in select_speeds(speeds, data.speeds)}
    idx_slices = [i for i, v in enumerate(data.v_ratio) if float(v) in chosen_v]
    if (layout or "panels") == "overlay":
        if field == "abscissa":
            raise UserError("--field abscissa needs --layout panels (one colour scale per chart)")
        if multi:
            swept = ", ".join(f"{a} ({data.coord(a).size} values)" for a in multi)
            raise UserError(
                f"--layout overlay needs one value of each swept parameter; {path} sweeps "
                f"{swept}: fix them with --at {multi[0]}=VALUE, or use --layout panels"
            )
        return gain_plane_overlay_figure(data, idx_slices)
    return gain_plane_figure(data, idx_slices, field or "verdict")


def build_figure(
    path: str | Path,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Figure:
    """The chart of the result file at ``path`` for the options of ``hlstab plot``
    (see :func:`figure_for`; a simulation takes no options)."""
    path = Path(path)
    kind = read_kind(path)
    _check_options(kind, speeds, layout, field, axes, at)
    if kind == "simulation":
        return simulation_figure(read_simulation(path))
    return figure_for(read_sweep(path), speeds=speeds, layout=layout, field=field, axes=axes,
                      at=at)


def plot_file(
    path: str | Path,
    out: str | Path | None = None,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Path:
    """Chart the hlstab result file ``path`` into ``out`` (.png, .pdf or .svg).

    The file's kind decides the chart: a gain-plane sweep gives one stability
    chart per speed (``layout="panels"``, the default; ``field="verdict"`` or
    ``"abscissa"``) or the boundaries of many speeds overlaid
    (``layout="overlay"``); a sweep over ``guideway_model`` compares the models;
    a speed sweep at one gain pair gives eigenvalues versus speed; a simulation
    gives time histories and a phase portrait.  ``axes="X,Y"`` charts
    ``n_unstable`` over any two axes of a sweep, the others fixed by ``at``.
    ``speeds`` selects speeds of a gain-plane sweep by ``v/c_cr`` (see
    :func:`select_speeds`).  ``out`` defaults to ``path`` with suffix ``.png``.
    The output is written atomically.  Returns the output path.
    """
    path = Path(path)
    out = default_output(path) if out is None else Path(out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise UserError(f"{out}: unknown chart format {out.suffix or '(none)'!r}; "
                        "use .png, .pdf or .svg")
    if out.exists() and path.exists() and out.resolve() == path.resolve():
        raise UserError(f"{out}: the output would overwrite the result file")
    with style():
        fig = build_figure(path, speeds=speeds, layout=layout, field=field, axes=axes, at=at)
        metadata: dict[str, Any] = {"Creator": f"hlstab {__version__}"}
        if fmt == "png":
            metadata = {"Software": f"hlstab {__version__} (matplotlib {mpl.__version__})"}
        elif fmt == "pdf":
            metadata["CreationDate"] = None
        elif fmt == "svg":
            metadata["Date"] = None
        with atomic_output(out) as tmp:
            fig.savefig(tmp, format=fmt, dpi=SAVE_DPI, metadata=metadata)
    return out
