"""The result of a stability sweep (``kind = "sweep"``): what the engine computes and what
a sweep file is read back into.

A sweep is a set of *slices*: one gain plane ``(d, p)`` (rows ``Kd``, columns ``Kp``,
or ``c_c``/``k_c`` for a contact spring) at each point of the outer axes (``v_ratio``
first, then any swept parameter or ``guideway_model``).  `SweepResult` holds the
per-point arrays with the slices flattened in C order over the outer axes (the order
of ``/boundaries/<i>``): ``n_unstable`` has shape ``(slices, n_d, n_p)``.

The file layout written by `SweepResult.to_hdf5` (unchanged since the first
release; every dataset has ``units``, ``dims`` and ``description``):

* root attributes: provenance (``hlstab_version``, ``kind``, ``created``, ``config``,
  library versions), ``c_cr``, ``R``, ``Kp_min``, ``verdicts_only``, ``v_ratio_count``,
  ``guideway_model``, ``interface``, ``axes``;
* ``/stability/<axis>`` (dimension scales, hard-linked as ``/grid/<axis>``),
  ``branch``, ``n_unstable``, ``branch_points``, ``kp_min`` and, with eigenvalues,
  ``mode``, ``eigenvalues``, ``spectral_abscissa``, ``n_located_unstable``; further
  datasets (`SweepResult.extra`) are kept as they are;
* ``/boundaries/<i>/{kp,kd,omega}``: the D-decomposition curve of slice ``i`` (NaN
  rows separate pieces), with further per-sample arrays (`Boundary.extra`).

Several magnets (docs/model.md section 14; nothing of this in a file of one magnet, which
is unchanged): the root attributes ``n_magnets``, ``magnet_positions`` (m), ``body`` and
``J`` (kg m^2, NaN for modules); ``/stability/magnet`` (the magnet index, a dimension
scale) and per slice and magnet ``magnet_kp_min`` (V/m; ``kp_min`` is their largest),
``magnet_force`` (N), ``magnet_current`` (A); ``/boundaries/<i>/curve``: which of the
``N`` curves each row is on (-1 on the NaN rows).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from .hdf5 import text_attr
from .sweep_magnets import MAGNET_DATASETS, MagnetLayout, curve_variables, layout_attributes

if TYPE_CHECKING:  # pragma: no cover - typing only
    import h5py
    import xarray
    from matplotlib.figure import Figure

    from ..config.schema import Config

__all__ = ["Axis", "Boundary", "SliceLike", "SliceStack", "SweepResult", "Variable",
           "sweep_attributes", "sweep_axes"]

Float = NDArray[np.float64]

#: datasets of /stability that `SweepResult` holds in named fields
KNOWN_DATASETS = {"n_unstable", "branch_points", "kp_min", "eigenvalues", "spectral_abscissa",
          "n_located_unstable", "branch", "mode", "magnet"}
N_DESCRIPTION = "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal"
BP_DESCRIPTION = "s where the dispersion quartic has a double root (not eigenvalues; NaN: none)"
KPMIN_DESCRIPTION = "the omega = 0 boundary: Kp_min = R I_ss / gap (0 for a contact spring)"
EIG_DESCRIPTION = ("zeros of chi on the physical sheet: vehicle modes sorted by Im s, then "
                    "further zeros; NaN-padded")
SA_DESCRIPTION = "largest real part of the located eigenvalues"
LOC_DESCRIPTION = "located eigenvalues with Re s > 0 (equals n_unstable where not marginal)"
BOUNDARIES_DESCRIPTION = (
    "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
    "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included"
)



@dataclass(frozen=True)
class Axis:
    """One axis of a sweep: its name (the HDF5 dimension), SI values, SI unit, description.
    A text axis (``guideway_model``) has an object array of ``str`` as values."""

    name: str
    values: NDArray[Any]
    units: str
    description: str = ""

    @property
    def size(self) -> int:
        return int(self.values.size)

    @property
    def is_text(self) -> bool:
        return self.values.dtype == object


@dataclass(frozen=True)
class Variable:
    """A further array of a result (an addition to the layout): data, unit, dims."""

    data: NDArray[Any]
    units: str
    dims: tuple[str, ...]
    description: str = ""


@dataclass(frozen=True)
class Boundary:
    """The D-decomposition curve of one slice (SI gains, rad/s); NaN rows split pieces.

    ``attrs`` are the group's attributes (the slice's outer-axis values and ``kp_min``);
    ``extra`` further arrays along the curve (one value per sample, e.g. the first
    Lyapunov coefficient)."""

    v_ratio: float
    kp_min: float
    kp: Float
    kd: Float
    omega: Float
    attrs: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Variable] = field(default_factory=dict)


class SliceLike(Protocol):
    """What the engine computes for one slice (`hlstab.linear.plane.SliceResult`)."""

    n_unstable: NDArray[np.int8]
    boundary: NDArray[np.float64]
    branch_points: NDArray[np.complex128]
    kp_min: float
    eigenvalues: NDArray[np.complex128] | None
    n_located: NDArray[np.int8] | None


def _hopf_variables(s: Any) -> dict[str, Variable]:
    """The slice's Hopf datasets along its boundary (results/hopf.py), if it has them."""
    if getattr(s, "boundary_ell", None) is None:
        return {}
    from .hopf import boundary_arrays

    return {name: Variable(*arr) for name, arr in
            boundary_arrays(s.boundary_ell, s.boundary_criticality, s.bautin).items()}


def spectral_abscissa_of(e: NDArray[np.complex128]) -> Float:
    """Largest real part over the last axis (NaN where no eigenvalue is located)."""
    with np.errstate(invalid="ignore"):
        re = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1)
    return np.where(np.isfinite(re), re, np.nan)


class SliceStack:
    """The per-point arrays of a sweep, filled one slice at a time, in any order: a run
    adds each slice as it arrives (while the workers compute the others), so that its
    result is ready when the last slice is, instead of being stacked at the end (the
    chart set's eigenvalues are 65 MB).  `result` is the `SweepResult`,
    the same bits as `SweepResult.from_slices` of the same slices.

    ``axes = (outer axes, p, d)``.  The eigenvalue array takes the slot count of the first
    slice with eigenvalues and grows (NaN-padded) if a later slice has more."""

    def __init__(self, axes: tuple[Sequence[Axis], Axis, Axis], verdicts_only: bool = False):
        self.outer, self.p, self.d = tuple(axes[0]), axes[1], axes[2]
        self.verdicts_only = verdicts_only
        self.n_slices = int(np.prod([ax.size for ax in self.outer]))
        plane = (self.n_slices, self.d.size, self.p.size)
        self.n_unstable = np.empty(plane, np.int8)
        self.kp_min = np.empty(self.n_slices)
        self.branch_points: NDArray[np.complex128] | None = None
        self.eigenvalues: NDArray[np.complex128] | None = None
        self.spectral_abscissa = None if verdicts_only else np.empty(plane)
        self.n_located = None if verdicts_only else np.empty(plane, np.int8)
        self.boundaries: dict[int, Boundary] = {}
        self.magnets: dict[str, Float] = {}  # several magnets: (slices, N) per dataset

    def __contains__(self, i: int) -> bool:
        return i in self.boundaries

    def _slots(self, modes: int) -> NDArray[np.complex128]:
        """The eigenvalue array, with room for at least ``modes`` slots."""
        eig = self.eigenvalues
        if eig is None:  # no page is touched before its slice arrives
            eig = np.empty((self.n_slices, self.d.size, self.p.size, max(1, modes)), np.complex128)
            eig[[i for i in range(self.n_slices) if i in self]] = np.nan
        elif eig.shape[-1] < modes:
            grown = np.full(eig.shape[:-1] + (modes,), np.nan + 0j)
            grown[..., : eig.shape[-1]] = eig
            eig = grown
        self.eigenvalues = eig
        return eig

    def add(self, i: int, s: SliceLike) -> None:
        """Slice ``i`` (flat C order over the outer axes)."""
        self.n_unstable[i] = s.n_unstable
        self.kp_min[i] = float(s.kp_min)
        bp = np.asarray(s.branch_points, np.complex128)
        if self.branch_points is None:
            self.branch_points = np.empty((self.n_slices, bp.size), np.complex128)
        self.branch_points[i] = bp
        if not self.verdicts_only:
            assert self.spectral_abscissa is not None and self.n_located is not None
            e = s.eigenvalues
            modes = 0 if e is None else e.shape[-1]
            eig = self._slots(modes)
            if e is not None:
                eig[i, ..., :modes] = e
            eig[i, ..., modes:] = np.nan
            self.n_located[i] = s.n_located if e is not None else 0  # type: ignore[assignment]
            self.spectral_abscissa[i] = spectral_abscissa_of(eig[i]) if e is not None else np.nan
        idx = np.unravel_index(i, tuple(ax.size for ax in self.outer))
        gattrs: dict[str, Any] = {
            ax.name: ax.values[k] if ax.is_text else float(ax.values[k])
            for ax, k in zip(self.outer, idx, strict=True)}
        gattrs["kp_min"] = s.kp_min
        b = np.asarray(s.boundary, dtype=float)
        self.boundaries[i] = Boundary(float(gattrs["v_ratio"]), float(s.kp_min), b[:, 0],
                                      b[:, 1], b[:, 2], gattrs,
                                      extra={**_hopf_variables(s), **curve_variables(s, Variable)})
        for name, _, _ in MAGNET_DATASETS:
            value = getattr(s, name, None)
            if value is not None:
                per = self.magnets.setdefault(name, np.full((self.n_slices, np.size(value)), np.nan))
                per[i] = value

    def result(self, attrs: Mapping[str, Any]) -> SweepResult:
        """The `SweepResult` of every slice (``attrs``: the root attributes)."""
        missing = [i for i in range(self.n_slices) if i not in self]
        if missing:
            raise ValueError(f"slices {missing[:5]} not added")
        eig = self.eigenvalues
        if not self.verdicts_only and eig is None:
            eig = self._slots(1)
        shape = tuple(ax.size for ax in self.outer)
        dims = (*(ax.name for ax in self.outer), "magnet")
        extra = {name: Variable(self.magnets[name].reshape(shape + (-1,)), units, dims, desc)
                 for name, units, desc in MAGNET_DATASETS if name in self.magnets}
        return SweepResult(
            outer=self.outer, p=self.p, d=self.d, n_unstable=self.n_unstable, attrs=dict(attrs),
            kp_min=self.kp_min, branch_points=self.branch_points, eigenvalues=eig,
            spectral_abscissa=self.spectral_abscissa, n_located_unstable=self.n_located,
            boundaries=dict(sorted(self.boundaries.items())), extra=extra,
        )


@dataclass(frozen=True)
class SweepResult(MagnetLayout):
    """A stability sweep in SI units (see the module docstring for the layout).

    ``outer`` are the outer axes (``v_ratio`` first), ``p`` the gain-plane columns
    (``kp``) and ``d`` its rows (``kd``).  Per-point arrays have the slices first:
    ``n_unstable`` ``(slices, n_d, n_p)`` (``-1``: marginal), ``eigenvalues``
    ``(slices, n_d, n_p, modes)``; per-slice arrays ``kp_min`` ``(slices,)``,
    ``branch_points`` ``(slices, MAX_BRANCH_POINTS)``.  ``attrs`` are the file's root attributes
    (provenance, ``c_cr``, ``R``, ...).  A result read with some arrays left out
    (``from_hdf5(..., eigenvalues=False)``) is not `complete` and cannot be
    written.
    """

    kind: ClassVar[str] = "sweep"

    outer: tuple[Axis, ...]
    p: Axis
    d: Axis
    n_unstable: NDArray[np.int8]
    attrs: dict[str, Any] = field(default_factory=dict)
    kp_min: Float | None = None
    branch_points: NDArray[np.complex128] | None = None
    eigenvalues: NDArray[np.complex128] | None = None
    spectral_abscissa: Float | None = None
    n_located_unstable: NDArray[np.int8] | None = None
    boundaries: dict[int, Boundary] = field(default_factory=dict)
    extra: dict[str, Variable] = field(default_factory=dict)
    path: Path | None = None
    complete: bool = True

    # ------------------------------------------------------------------ building

    @classmethod
    def from_slices(
        cls, axes: tuple[Sequence[Axis], Axis, Axis], slices: Sequence[SliceLike],
        attrs: Mapping[str, Any], verdicts_only: bool = False,
    ) -> SweepResult:
        """The result of the computed ``slices`` (flat C order over the outer axes).

        ``axes`` is ``(outer axes, p, d)``; ``attrs`` the root attributes in the order
        of the file (provenance first: `hlstab.results.io.provenance`).  The same
        as adding the slices to a `SliceStack` one by one."""
        stack = SliceStack(axes, verdicts_only)
        if len(slices) != stack.n_slices:
            raise ValueError(f"slices: {len(slices)} given, the axes have {stack.n_slices}")
        for i, s in enumerate(slices):
            stack.add(i, s)
        return stack.result(attrs)

    # ------------------------------------------------------------------ the file's grid

    @property
    def source(self) -> str:
        """Where the sweep came from, for messages: its file, or "the sweep" in memory."""
        return str(self.path) if self.path is not None else "the sweep"

    @property
    def outer_axes(self) -> tuple[str, ...]:
        return tuple(ax.name for ax in self.outer)

    @property
    def outer_coords(self) -> dict[str, NDArray[Any]]:
        return {ax.name: ax.values for ax in self.outer}

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return tuple(ax.size for ax in self.outer)

    @property
    def n_slices(self) -> int:
        return int(self.n_unstable.shape[0])

    @property
    def dims(self) -> tuple[str, ...]:
        """Every dimension of the per-point arrays (outer axes, then rows and columns)."""
        return (*self.outer_axes, self.d.name, self.p.name)

    def axis(self, name: str) -> Axis:
        """The axis ``name`` (an outer axis, ``p`` or ``d``)."""
        for ax in (*self.outer, self.d, self.p):
            if ax.name == name:
                return ax
        raise KeyError(name)

    def coord(self, name: str) -> NDArray[Any]:
        """The coordinate values of dimension ``name`` (SI; ``str`` for a text axis)."""
        return self.axis(name).values

    def units_of(self, name: str) -> str:
        try:
            return self.axis(name).units
        except KeyError:
            return "1"

    def grid(self, per_slice: NDArray[Any]) -> NDArray[Any]:
        """``per_slice`` (slices first) with the outer axes unflattened: `dims` order."""
        return per_slice.reshape(self.outer_shape + per_slice.shape[1:])

    def slice_index(self, **index: int) -> int:
        """The flat slice number of the outer-axis indices ``index`` (missing ones: 0)."""
        unknown = set(index) - set(self.outer_axes)
        if unknown:
            raise KeyError(", ".join(sorted(unknown)))
        at = tuple(index.get(a, 0) for a in self.outer_axes)
        return int(np.ravel_multi_index(at, self.outer_shape))

    def _slice_points(self) -> tuple[NDArray[np.intp], ...]:
        return np.unravel_index(np.arange(self.n_slices), self.outer_shape)

    @cached_property
    def v_ratio(self) -> Float:
        """The speed ``v/c_cr`` of each slice."""
        return np.asarray(self.outer[0].values, dtype=float)[self._slice_points()[0]]

    @cached_property
    def params(self) -> tuple[dict[str, float | str], ...]:
        """The swept parameters of each slice (``()`` when only the speed is swept)."""
        if len(self.outer) < 2:
            return ()
        idx = self._slice_points()
        return tuple(
            {ax.name: (ax.values[idx[k][i]] if ax.is_text else float(ax.values[idx[k][i]]))
             for k, ax in enumerate(self.outer) if k > 0}
            for i in range(self.n_slices))

    @property
    def param_units(self) -> dict[str, str]:
        return {ax.name: ax.units for ax in self.outer[1:]}

    @property
    def models(self) -> list[str]:
        """The guideway models of a ``guideway_model`` axis ([] without one)."""
        if "guideway_model" not in self.outer_axes:
            return []
        return [str(m) for m in self.coord("guideway_model")]

    @property
    def kp(self) -> Float:
        return np.asarray(self.p.values, dtype=float)

    @property
    def kd(self) -> Float:
        return np.asarray(self.d.values, dtype=float)

    @property
    def speeds(self) -> Float:
        """The distinct speeds ``v/c_cr`` of the sweep, increasing."""
        return np.unique(self.outer[0].values.astype(float))

    @property
    def c_cr(self) -> float:
        return float(self.attrs["c_cr"])

    @property
    def R(self) -> float:
        """The coil resistance (ohm) of the whole sweep: the value of an ``R`` axis with one
        value, else the file's ``R``; a `ValueError` if ``R`` is an axis of several values
        (each slice has its own: ``coord("R")``)."""
        if "R" in self.outer_axes:
            values = np.unique(self.coord("R").astype(float))
            if values.size > 1:
                raise ValueError(f"R: an axis of this sweep ({values.size} values, "
                                 f"{values.min():g}-{values.max():g} ohm); see coord('R')")
            return float(values[0])
        return float(self.attrs["R"])

    def resistance_text(self) -> str:
        """``"R = 8 ohm"``, or ``"R = 5-8 ohm (axis)"`` for an ``R`` axis of several values."""
        if "R" in self.outer_axes:
            values = np.unique(self.coord("R").astype(float))
            if values.size > 1:
                return f"R = {values.min():g}-{values.max():g} ohm ({values.size} values, axis)"
        return f"R = {self.R:g} ohm"

    @property
    def guideway_text(self) -> str:
        """``"beam guideway"`` (``"beam, lumped guideways (axis)"`` for a model axis)."""
        models = self.models or [m for m in str(self.attrs.get("guideway_model", "")).split(",")
                                 if m]
        if len(models) > 1:
            return f"{', '.join(models)} guideways (axis)"
        return f"{models[0]} guideway" if models else "guideway"

    @property
    def overrides(self) -> dict[str, str]:
        """The keyword overrides of the `hlstab.stability_map` call (the ``overrides``
        attribute, JSON; ``{}`` without one)."""
        import json

        text = self.attrs.get("overrides")
        return dict(json.loads(str(text))) if text else {}

    @property
    def Kp_min(self) -> float:
        return float(self.attrs["Kp_min"])


    @property
    def interface(self) -> str:
        return str(self.attrs.get("interface", "ems"))

    @property
    def verdicts_only(self) -> bool:
        return bool(self.attrs.get("verdicts_only", self.eigenvalues is None))

    @property
    def config_text(self) -> str:
        """The fully resolved config of the run, as TOML text."""
        return str(self.attrs.get("config", ""))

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

    def take(self, keep: Mapping[str, Sequence[int]]) -> SweepResult:
        """The sweep restricted to the outer-axis indices ``keep`` (``{axis: [indices]}``;
        axes not named are kept whole), with the slices renumbered.  The result is not
        `complete` (its attributes describe the whole sweep)."""
        flat = np.arange(self.n_slices).reshape(self.outer_shape)
        sel = tuple(np.asarray(keep.get(a, range(flat.shape[k])), dtype=int)
                    for k, a in enumerate(self.outer_axes))
        old = flat[np.ix_(*sel)].ravel() if sel else flat.ravel()

        def pick(a: NDArray[Any] | None) -> Any:
            return None if a is None else a[old]

        return replace(
            self,
            outer=tuple(replace(ax, values=ax.values[s]) for ax, s in zip(self.outer, sel,
                                                                          strict=True)),
            n_unstable=self.n_unstable[old], kp_min=pick(self.kp_min),
            branch_points=pick(self.branch_points), eigenvalues=pick(self.eigenvalues),
            spectral_abscissa=pick(self.spectral_abscissa),
            n_located_unstable=pick(self.n_located_unstable),
            boundaries={k: self.boundaries[int(i)] for k, i in enumerate(old)
                        if int(i) in self.boundaries},
            extra={}, complete=False,
        )

    # ------------------------------------------------------------------ reports

    def __repr__(self) -> str:
        """Short: the axes and their sizes, what was computed, where it came from."""
        shape = ", ".join(f"{name}={size}" for name, size in
                          zip(self.dims, self.outer_shape + self.n_unstable.shape[1:],
                              strict=True))
        kind = "verdicts only" if self.verdicts_only else "verdicts and eigenvalues"
        where = f", {self.path}" if self.path is not None else ""
        part = "" if self.complete else ", read in part"
        return f"SweepResult({shape}; {kind}{part}{where})"

    def summary(self, seconds: float | None = None) -> str:
        """The line ``hlstab sweep`` prints after ``wrote PATH:`` (``seconds``: the run time):

            20 v_ratio x 201 kd x 201 kp (verdicts and eigenvalues) in 61.2 s; unstable
            41.3%, marginal 0.01% of points; R = 4 ohm, beam guideway

        (an ``R`` axis as its range, and the overrides of `hlstab.stability_map` that are
        not axes appended: ``; overrides EI = '30e6 kN*m^2'``).
        """
        shape = " x ".join(f"{size} {name}" for name, size in
                           zip(self.dims, self.outer_shape + self.n_unstable.shape[1:],
                               strict=True))
        kind = "verdicts only" if self.verdicts_only else "verdicts and eigenvalues"
        took = "" if seconds is None else f" in {seconds:.1f} s"
        n = self.n_unstable
        text = (f"{shape} ({kind}){took}; unstable {np.mean(n > 0):.1%}, marginal "
                f"{np.mean(n < 0):.2%} of points; {self.resistance_text()}, {self.guideway_text}")
        dims = {d.lower() for d in self.dims}
        shown = {k: v for k, v in self.overrides.items() if k.lower() not in dims}
        if shown:
            text += "; overrides " + ", ".join(f"{k} = {v}" for k, v in shown.items())
        if self.n_magnets > 1:
            text += f"; {self.layout_text()}"
        return text

    def plot(self, **options: Any) -> Figure:
        """The chart ``hlstab plot`` draws for this sweep, with the same options
        (``speeds``, ``layout``, ``field``, ``axes``, ``at``: see
        `hlstab.plot.choose.figure_for`), as a `matplotlib.figure.Figure`."""
        from ..plot.choose import sweep_figure

        return sweep_figure(self, **options)

    def to_xarray(self) -> xarray.Dataset:
        """The per-point and per-slice arrays as an `xarray.Dataset` (coordinates:
        the axes, ``mode``, ``branch``; every variable with ``units`` and ``description``;
        the root attributes as attributes).  The boundary curves (of varying length per
        slice) are not included: see `boundaries`."""
        from .xr import sweep_dataset

        return sweep_dataset(self)

    # ------------------------------------------------------------------ HDF5

    @classmethod
    def from_hdf5(cls, path: str | Path, eigenvalues: bool | None = True,
                  boundaries: Sequence[int] | None = None) -> SweepResult:
        """Read the sweep file ``path``.  ``eigenvalues=False`` skips the eigenvalue array
        (large for gain planes; ``None``: read it for a speed sweep at one gain pair only),
        ``boundaries`` lists the slices whose curves to load
        (``None``: all); either makes the result not `complete`.  Raises
        `UserError` for anything that is not a complete sweep file."""
        from .sweepfile import read_sweep_file

        return read_sweep_file(cls, Path(path), eigenvalues, boundaries)

    def to_hdf5(self, path: str | Path) -> Path:
        """Write the sweep file ``path`` (the layout above), atomically."""
        if not self.complete:
            raise ValueError("path: this result was read in part (some arrays or slices left "
                             "out, or taken from a larger sweep); read it whole to write it")
        from .files import hdf5_image, write_safely
        from .sweepfile import write_sweep_file

        return write_safely(path, hdf5_image(lambda target: write_sweep_file(self, target)))


def sweep_attributes(config: Config, dims: Sequence[str], physics: Mapping[str, float],
                     verdicts_only: bool) -> dict[str, Any]:
    """The root attributes of a sweep file, in the file's order: provenance, then
    ``physics`` (``c_cr``, ``R``, ``Kp_min``: SI), the run's settings and ``axes``."""
    from .io import provenance

    sw = config.sweep
    models = sw.guideway_model or (config.guideway.model,)
    return {
        **provenance(config, "sweep"),
        "c_cr": float(physics["c_cr"]),
        "R": float(physics["R"]),
        "Kp_min": float(physics["Kp_min"]),
        "verdicts_only": bool(verdicts_only),
        "v_ratio_count": int(sw.v_ratio.array.size),
        # the model of every slice: the swept list when guideway_model is an axis
        "guideway_model": ",".join(models),
        "interface": config.suspension.kind,
        "axes": ",".join(dims),
        **layout_attributes(config),  # several magnets only: a file of one magnet is unchanged
    }


def sweep_axes(f: h5py.File) -> tuple[list[str], str, str]:
    """``(outer axes, gain row axis, gain column axis)`` of an open sweep file."""
    axes = [a.strip() for a in text_attr(f, "axes", "v_ratio,kd,kp").split(",") if a.strip()]
    if len(axes) < 3 or axes[0] != "v_ratio":
        raise UserError(f"{f.filename}: unreadable sweep axes {','.join(axes)!r}")
    return axes[:-2], axes[-2], axes[-1]

