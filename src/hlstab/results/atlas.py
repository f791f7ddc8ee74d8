"""Atlas results (``kind = "atlas"``): `AtlasResult` on the result protocol
(`hlstab.results.protocol`) and its assembly from the parts of a run (docs/model.md
section 12).

The file layout, its validating reader and its writer are in `hlstab.results.atlas_file`.
Dims are spelled as in sweep files: ``v_ratio``, parameter axes by config key,
``direction`` (continuation), ``gap_offset``, ``velocity_offset``, ``kd``, ``kp``; files
written with ``Kd``, ``Kp`` read the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from ..nonlinear.outcomes import FIGURES, OUTCOMES
from .atlas_file import FAILED_TEXT, FIT_DATASETS, LEGACY_DIMS, MAGNET_TEXT, read_atlas, write_atlas

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..config.schema import Config

#: the plan of a run (`hlstab.runs.atlas.AtlasPlan`: results do not import runs, so it is
#: read through its attributes ``outer``, ``inner``, ``continuation``, ``settings``, ...)
AtlasPlan = Any

__all__ = ["AtlasResult", "assemble_atlas", "write_atlas_file", "write_output"]

#: a plan's axis name -> the file's dim (the gains in the sweep's spelling)
FILE_DIMS = {"Kp": "kp", "Kd": "kd"}
#: the continued config axis -> its dim
CONTINUED_DIM = LEGACY_DIMS
FIT_KEYS = {"fit_states": "n_states", "fit_max_rel_error": "max_rel_error", "fit_band": "omega_max"}
DIRECTIONS = ("up", "down")


def _dim(name: str) -> str:
    return FILE_DIMS.get(name, name)


def write_atlas_file(target: Any, config: Config, plan: AtlasPlan,
                     load: Callable[[int], dict[str, NDArray]], fits: list[dict[str, float]]) -> None:
    """Assemble the parts (``load(part)``) into the HDF5 file ``target`` (a path or a binary
    file object, as ``h5py.File`` takes; plain writing: the run engine gives a temporary)."""
    write_atlas(assemble_atlas(config, plan, load, fits), target)


def assemble_atlas(config: Config, plan: AtlasPlan, load: Callable[[int], dict[str, NDArray]],
                   fits: list[dict[str, float]]) -> AtlasResult:
    """The `AtlasResult` of a run from its parts: part ``s x parts_per_slice`` holds the
    linear verdicts of slice ``s``, the next ones its points (pieces of ``PIECE_POINTS``, or
    one continuation part); ``fits`` the guideway fit summary of every slice."""
    from ..model.bridge import build_model
    from .io import provenance

    model = build_model(config, several_magnets=True)  # the atlas of several magnets too
    outer_shape = plan.outer_shape
    cont = ("direction",) if plan.continuation else ()
    dims = tuple(_dim(ax.name) for ax in plan.outer) + cont + tuple(_dim(ax.name) for ax in plan.inner)
    shape = outer_shape + ((2,) if plan.continuation else ()) + plan.inner_shape
    data: dict[str, NDArray] = {"outcome": np.zeros(shape, np.int8)}
    data.update({name: np.full(shape, np.nan) for name, _, _ in FIGURES})
    several = getattr(plan, "n_magnets", 1) > 1
    if several:  # the magnet of each event and the failed runs (docs/magnets-simulation.md)
        data["magnet"] = np.full(shape, -1, np.int8)
        data["failed"] = np.zeros(shape, np.int8)
    gd = (plan.axis("Kd").values.size, plan.axis("Kp").values.size)
    stab: dict[str, NDArray] = {"n_unstable": np.zeros(outer_shape + gd, np.int8),
                                "spectral_abscissa": np.full(outer_shape + gd, np.nan),
                                "kp_min": np.zeros(outer_shape)}
    boundaries: list[NDArray[np.float64]] = []
    crit: list[NDArray[np.int8] | None] = []
    ell: list[NDArray[np.float64] | None] = []
    for s in range(plan.n_slices):
        idx = np.unravel_index(s, outer_shape)
        base = int(s) * plan.parts_per_slice
        lin = load(base)
        for name, arr in stab.items():
            arr[idx] = lin[name]
        boundaries.append(np.asarray(lin["boundary"], dtype=np.float64))
        crit.append(lin["boundary_criticality"].astype(np.int8) if "boundary_criticality" in lin
                    else None)
        ell.append(np.asarray(lin["boundary_ell"], dtype=np.float64) if "boundary_criticality" in lin
                   else None)
        _fill_slice(data, plan, load, base, idx)
    axes = {_dim(ax.name): np.asarray(ax.values, dtype=np.float64) for ax in (*plan.outer, *plan.inner)}
    meta = {_dim(ax.name): (ax.units, ax.description) for ax in (*plan.outer, *plan.inner)}
    if plan.continuation:
        axes["direction"] = np.array(DIRECTIONS)
        meta["direction"] = ("1", f"continuation along {plan.continuation}: up (increasing) or "
                             "down, each run from the previous run's end state")
    fit_arrays = {name: np.array([fit[key] for fit in fits], dtype=np.float64).reshape(outer_shape)
                  for name, key in FIT_KEYS.items()}
    attrs = {**provenance(config, "atlas"), **_root_attributes(config, plan, model, dims)}
    magnets = {name: data.pop(name) for name in ("magnet", "failed") if name in data}
    if several:
        attrs.update(_layout_attributes(model))
    return AtlasResult(axes=axes, dims=dims, outcome=data.pop("outcome"), figures=data,
                       magnet=magnets.get("magnet"), failed=magnets.get("failed"),
                       n_unstable=stab["n_unstable"], spectral_abscissa=stab["spectral_abscissa"],
                       kp_min=stab["kp_min"], boundaries=boundaries, attrs=attrs,
                       criticality=crit, ell=ell, fits=fit_arrays, axis_meta=meta)


def _root_attributes(config: Config, plan: AtlasPlan, model: Any, dims: tuple[str, ...]) -> dict[str, Any]:
    """The file's root attributes besides the provenance: constants and run settings."""
    import json

    s0 = plan.settings
    several = getattr(plan, "n_magnets", 1) > 1
    kp_min = (float(np.max(model.array_steady_state(0.0).Kp_min)) if several
              else model.suspension.R * model.suspension.b)
    solver = ("the N-magnet fast solver (LSODA on the common-pole matrix fit, "
              "hlstab.nonlinear.batch_array), one run per point" if several
              else "batched ETDRK4 on the state-space guideway (hlstab.nonlinear.batch)")
    # several magnets: the fast solver's tolerances instead of a fixed step, no early stop
    extra = ({"time_step": math.nan, "early_stop": False, "rtol": config.simulation.rtol,
              "atol": config.simulation.atol} if several else {})
    return {
        "c_cr": model.critical_speed, "R": model.suspension.R,
        "Kp_min": kp_min, "axes": ",".join(dims),
        "continuation": plan.continuation or "", "duration": s0.duration,
        "output_step": s0.output_step, "settle_tolerance": s0.settle_tolerance,
        "voltage_limit": plan.voltage_limit if plan.voltage_limit is not None else math.nan,
        "max_gap": s0.max_gap if s0.max_gap is not None else 20.0 * config.magnet.gap,
        "early_stop": bool(s0.early_stop), "time_step": s0.output_step / s0.steps_per_output,
        "solver": solver,
        "attribute_units": json.dumps({"c_cr": "m/s", "R": "ohm", "Kp_min": "V/m", "duration": "s",
                                       "output_step": "s", "voltage_limit": "V", "max_gap": "m",
                                       "time_step": "s", "settle_tolerance": "1",
                                       **({"atol": "m"} if several else {})}),
        **extra,
    }


def _layout_attributes(model: Any) -> dict[str, Any]:
    """The layout of several magnets as root attributes (as in simulation files)."""
    layout = model.layout
    return {"n_magnets": int(layout.n), "magnet_positions": np.asarray(layout.positions, dtype=float),
            "body": str(layout.body),
            "J": float(layout.J) if getattr(layout, "J", None) is not None else math.nan}


def _fill_slice(data: dict[str, NDArray], plan: AtlasPlan, load: Callable[[int], dict[str, NDArray]],
                base: int, idx: tuple[Any, ...]) -> None:
    """Copy the point parts of the slice whose first part is ``base`` into ``data[..][idx]``
    (the pieces in order, each as long as it is)."""
    inner_shape = plan.inner_shape
    if plan.continuation:
        part = load(base + 1)
        for name in data:
            data[name][idx] = part[name].reshape((2,) + inner_shape)
        return
    flat = {name: np.empty(plan.n_inner, data[name].dtype) for name in data}
    start = 0
    for k in range(plan.n_pieces):
        part = load(base + 1 + k)
        n = int(np.asarray(part["outcome"]).size)
        for name in data:
            flat[name][start : start + n] = part[name]
        start += n
    if start != plan.n_inner:
        raise ValueError(f"the parts of slice {base // plan.parts_per_slice} hold {start} points, "
                         f"not {plan.n_inner}")
    for name in data:
        data[name][idx] = flat[name].reshape(inner_shape)


@dataclass(repr=False)
class AtlasResult:
    """An outcome map: the ``/atlas`` arrays (``outcome`` codes of `outcome_names` and the
    figures, SI) over `dims` with coordinates `axes`, the linear verdicts and boundaries of
    every slice (one per point of the outer dims), and the file's attributes."""

    kind: ClassVar[str] = "atlas"

    axes: dict[str, NDArray]
    dims: tuple[str, ...]
    outcome: NDArray[np.int8]
    figures: dict[str, NDArray[np.float64]]
    n_unstable: NDArray[np.int8]
    spectral_abscissa: NDArray[np.float64]
    kp_min: NDArray[np.float64]
    boundaries: list[NDArray[np.float64]]
    attrs: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    #: Hopf criticality per boundary sample (-1 super, +1 sub, 0 undetermined), when computed
    criticality: list[NDArray[np.int8] | None] = field(default_factory=list)
    #: first Lyapunov coefficient ``ell`` (1/(s m^2)) per boundary sample, when computed
    ell: list[NDArray[np.float64] | None] = field(default_factory=list)
    #: the guideway fit of every slice (``fit_states``, ``fit_max_rel_error``, ``fit_band``)
    fits: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    #: ``(units, description)`` of every dim
    axis_meta: dict[str, tuple[str, str]] = field(default_factory=dict)
    #: the outcome names, by code (``outcome == k`` is ``outcome_names[k]``)
    outcome_names: tuple[str, ...] = OUTCOMES
    #: several magnets: the index of the magnet that collided or was lost (-1 where none)
    magnet: NDArray[np.int8] | None = None
    #: several magnets: 1 where the point's integration failed (outcome ``unsettled``)
    failed: NDArray[np.int8] | None = None

    @property
    def n_magnets(self) -> int:
        """The number of magnets of the vehicle (1 for a file of one magnet)."""
        return int(self.attrs.get("n_magnets", 1))

    @property
    def magnet_positions(self) -> NDArray[np.float64]:
        """The magnets' positions along the vehicle (m, ahead positive)."""
        return np.atleast_1d(np.asarray(self.attrs.get("magnet_positions", [0.0]), dtype=float))

    @classmethod
    def from_hdf5(cls, path: str | Path) -> AtlasResult:
        """Read and validate the atlas file ``path`` (`hlstab.results.atlas_file`); any
        problem is a `UserError` naming the file."""
        if not isinstance(path, str | Path):
            raise UserError(f"path: a file name, got {type(path).__name__} {path!r}")
        return cls(**read_atlas(path), path=Path(path))

    def to_hdf5(self, path: str | Path) -> Path:
        """Write the atlas file ``path`` (the layout of `hlstab.results.atlas_file`) the safe
        way: locked, built in memory and written to a temporary file renamed when complete."""
        import io

        if not isinstance(path, str | Path):
            raise UserError(f"path: a file name, got {type(path).__name__} {path!r}")

        def write(tmp: Path) -> None:
            buf = io.BytesIO()  # in memory first: a full disk is then a plain OSError
            write_atlas(self, buf)
            tmp.write_bytes(buf.getbuffer())

        return write_output(Path(path), write, {})

    @property
    def outer_dims(self) -> tuple[str, ...]:
        """The dims of the slices: ``v_ratio`` and the parameter axes."""
        return tuple(d for d in self.dims[: self.dims.index("gap_offset")] if d != "direction")

    @property
    def continuation(self) -> str | None:
        """The continued config axis (``"Kp"`` or ``"Kd"``) or ``None``."""
        return str(self.attrs.get("continuation") or "") or None

    @property
    def continued_dim(self) -> str | None:
        """The dim of the continued axis (``"kp"`` or ``"kd"``) or ``None``."""
        return CONTINUED_DIM[self.continuation] if self.continuation else None

    def counts(self) -> dict[str, int]:
        """How many points ended in each outcome."""
        return {name: int(np.sum(self.outcome == k)) for k, name in enumerate(self.outcome_names)}

    def _used(self, name: str) -> str:
        unit = self.axis_meta.get(name, ("1", ""))[0]
        unit = "" if unit in ("", "1") else f" {unit}"
        return f"{name} = {', '.join(f'{v:g}' for v in self.axes[name])}{unit}"

    def summary(self) -> str:
        """One line: the grid, the share of each outcome, R and every parameter axis (the
        values used)."""
        shape = " x ".join(f"{self.outcome.shape[k]} {d}" for k, d in enumerate(self.dims))
        total = max(1, self.outcome.size)
        shares = ", ".join(f"{name} {n / total:.1%}" for name, n in self.counts().items())
        cont = f"; continuation along {self.continuation}" if self.continuation else ""
        used = [self._used(d) for d in self.outer_dims if d != "v_ratio"]
        if "R" not in self.axes:
            used.insert(0, f"R = {float(self.attrs.get('R', math.nan)):g} ohm")
        if self.n_magnets > 1:
            at = ", ".join(f"{x:g}" for x in self.magnet_positions)
            failed = int(np.sum(self.failed)) if self.failed is not None else 0
            used.insert(0, f"{self.n_magnets} magnets ({self.attrs.get('body', '')}) at {at} m"
                        + (f"; {failed} run{'s' if failed > 1 else ''} failed (unsettled)" if failed
                           else ""))
        return f"atlas {shape}: {shares}{cont}; {'; '.join(used)}"

    def __repr__(self) -> str:
        shape = " x ".join(f"{self.outcome.shape[k]} {d}" for k, d in enumerate(self.dims))
        where = f", path={str(self.path)!r}" if self.path is not None else ""
        return f"AtlasResult({shape}{where})"

    def to_xarray(self) -> Any:
        """The outcome map as an ``xarray.Dataset``: ``outcome`` (CF flags), the figures and the
        linear verdicts (``n_unstable``, ``spectral_abscissa``, ``kp_min``), with coordinates
        and units."""
        import xarray as xr

        coords = {d: (d, self.axes[d], {"units": self.axis_meta.get(d, ("1", ""))[0],
                                        "description": self.axis_meta.get(d, ("1", ""))[1]})
                  for d in self.dims}
        sdims = (*self.outer_dims, "kd", "kp")
        data: dict[str, Any] = {"outcome": (self.dims, self.outcome, {
            "flag_values": list(range(len(self.outcome_names))),
            "flag_meanings": " ".join(self.outcome_names), "units": "1"})}
        data.update({name: (self.dims, self.figures[name], {"units": units, "description": desc})
                     for name, units, desc in FIGURES})
        if self.magnet is not None:
            data["magnet"] = (self.dims, self.magnet, {"units": "1", "description": MAGNET_TEXT})
        if self.failed is not None:
            data["failed"] = (self.dims, self.failed, {"units": "1", "description": FAILED_TEXT})
        data["n_unstable"] = (sdims, self.n_unstable, {"units": "1", "marginal_value": -1})
        data["spectral_abscissa"] = (sdims, self.spectral_abscissa, {"units": "1/s"})
        data["kp_min"] = (self.outer_dims, self.kp_min, {"units": "V/m"})
        for name, units, desc in FIT_DATASETS:
            if name in self.fits:
                data[name] = (self.outer_dims, self.fits[name], {"units": units, "description": desc})
        keep = ["c_cr", "continuation", "hlstab_version", "created", "n_magnets",
                "magnet_positions", "body", "J"]
        if "R" not in self.axes:  # else R and Kp_min are those of each slice (kp_min)
            keep += ["R", "Kp_min"]
        return xr.Dataset(data, coords=coords, attrs={k: self.attrs[k] for k in keep if k in self.attrs})

    def plot(self, output: str | Path | None = None, **options: Any) -> Figure:
        """The chart (`hlstab.plot.atlas.atlas_figure`: outcome maps per speed, or the
        bifurcation diagram of a continuation) as a matplotlib ``Figure``; ``options``:
        ``speeds`` (v/c_cr, nearest), ``at`` (``{dim: value}`` for the other axes, SI).
        Saved to ``output`` too if given (written atomically; never over this result's file)."""
        from ..plot.atlas import atlas_figure
        from ..plot.style import style

        with style():
            fig = atlas_figure(self, **options)
        if output is not None:
            from .charts import save_chart

            save_chart(fig, output, self.path)
        return fig


def write_output(path: Path, write: Callable[[Path], None], inputs: dict[str, Path | None],
                 what: str = "output") -> Path:
    """``write(tmp)`` into ``path`` through `hlstab.results.files.write_safely` (the path
    checked, not one of ``inputs``, the lock held, temporary and rename, a full disk as one
    line)."""
    from .files import write_safely

    return write_safely(path, write, inputs=inputs, what=what)


