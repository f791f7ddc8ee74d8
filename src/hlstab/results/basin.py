"""Critical-disturbance files (``kind = "basin"``) and `BasinResult` (docs/model.md section 13).

Layout (every dataset with ``units``, ``dims``, ``description`` and dimension scales, so
``xarray.open_dataset(path, group="basin", engine="h5netcdf")`` reads it):

* ``/basin/critical_closing``, ``critical_opening`` (m, positive magnitudes) over
  ``(v_ratio, [parameters], kd, kp)``: the smallest gap offset from which the run does not
  return; 0 where the point is linearly unstable, ``+inf`` where ``max_offset`` still
  returns, NaN where it was not searched (marginal, or outside a design's selection);
  ``returns_closing`` / ``returns_opening`` (m): the largest offset seen to return below it;
  ``outcome_closing`` / ``outcome_opening`` (int8, CF flags: -1 not computed, then the atlas
  codes 0-4 ``decays limit_cycle collision lost unsettled``): what the run from the
  critical offset ends in (``decays`` with ``+inf``: the run from ``max_offset``);
  ``runs_closing`` / ``runs_opening``: simulations spent per point; the guideway fit of
  every slice (``fit_states``, ``fit_max_rel_error``, ``fit_band``);
* ``/stability/n_unstable``, ``spectral_abscissa``, ``kp_min`` on ``(outer, kd, kp)`` and
  ``/boundaries/<slice>/kp, kd, omega, ell, criticality`` as in atlas files;
* root attributes: provenance (`hlstab.results.io.provenance`), ``c_cr``, ``R``,
  ``Kp_min``, the search (``tolerance``, ``max_offset``, ``scan_steps``) and run settings.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from ..nonlinear.basin import DIRECTIONS, NOT_COMPUTED
from ..nonlinear.batch import OUTCOMES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..config.schema import Config

__all__ = ["BASIN_ARRAYS", "BasinResult", "write_basin_file"]

#: the per-point arrays of ``/basin``: name -> (units, description)
BASIN_ARRAYS: dict[str, tuple[str, str]] = {}
for _d in DIRECTIONS:
    BASIN_ARRAYS[f"critical_{_d}"] = ("m", f"critical {_d} offset: the smallest initial gap {_d} "
                                      "from which the run does not return to the equilibrium (0: "
                                      "linearly unstable; inf: returns from max_offset; nan: not "
                                      "searched)")
    BASIN_ARRAYS[f"returns_{_d}"] = ("m", f"largest gap {_d} seen to return below the critical one")
    BASIN_ARRAYS[f"outcome_{_d}"] = ("1", f"end state of the run from the critical {_d} offset "
                                     "(from max_offset where it is inf)")
    BASIN_ARRAYS[f"runs_{_d}"] = ("1", f"simulations of the point in the {_d} search")
FLAG_MEANINGS = "not_computed " + " ".join(OUTCOMES)
FIT_ARRAYS = (("fit_states", "1", "states of the guideway fit", "n_states"),
              ("fit_max_rel_error", "1", "largest relative error of the guideway fit over its band",
               "max_rel_error"),
              ("fit_band", "rad/s", "band of the guideway fit", "omega_max"))
REQUIRED = ("stability/n_unstable", "stability/spectral_abscissa", "stability/kp_min", "boundaries")


@dataclass
class BasinResult:
    """A critical-disturbance map: ``arrays`` (`BASIN_ARRAYS`, SI) over ``dims`` (outer axes,
    then ``kd``, ``kp``), the ``axes``, the linear verdicts and boundaries (with criticality)
    of every slice, the fits, and the file's attributes (provenance included)."""

    kind: ClassVar[str] = "basin"
    axes: dict[str, NDArray]
    dims: tuple[str, ...]
    arrays: dict[str, NDArray]
    n_unstable: NDArray[np.int8]
    spectral_abscissa: NDArray[np.float64]
    kp_min: NDArray[np.float64]
    boundaries: list[NDArray[np.float64]]
    criticality: list[NDArray[np.int8] | None]
    ell: list[NDArray[np.float64] | None]
    fits: dict[str, NDArray[np.float64]]
    attrs: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    axis_meta: dict[str, tuple[str, str]] = field(default_factory=dict)

    # ------------------------------------------------------------------ derived
    @property
    def outer_dims(self) -> tuple[str, ...]:
        return self.dims[:-2]

    @property
    def critical(self) -> NDArray[np.float64]:
        """The smaller of the two critical offsets (m) per point."""
        return np.fmin(self.arrays["critical_closing"], self.arrays["critical_opening"])

    def __getattr__(self, name: str) -> NDArray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def __repr__(self) -> str:
        shape = " x ".join(f"{self.axes[d].size} {d}" for d in self.dims)
        return f"<BasinResult {shape}{f' {self.path.name}' if self.path else ''}>"

    def summary(self) -> str:
        """One line: the grid, the stable share and the range of the smaller critical offset."""
        shape = " x ".join(f"{self.axes[d].size} {d}" for d in self.dims)
        crit = self.critical
        stable = np.isfinite(crit) & (crit > 0) | np.isposinf(crit)
        finite = crit[np.isfinite(crit) & (crit > 0)]
        rng = (f"{finite.min() * 1e3:.2f}-{finite.max() * 1e3:.2f} mm" if finite.size else "none")
        return (f"basin {shape}: {stable.mean():.1%} searched (linearly stable), smaller critical "
                f"offset {rng}, {int(np.isposinf(crit).sum())} points beyond max_offset; "
                f"tolerance {float(self.attrs.get('tolerance', math.nan)) * 1e3:g} mm")

    # ------------------------------------------------------------------ files
    @classmethod
    def from_hdf5(cls, path: str | Path) -> BasinResult:
        """Read a basin file; a file that is not one, or is incomplete, raises `UserError`."""
        import h5py

        from .io import read_kind

        path = Path(path)
        kind = read_kind(path)
        if kind != "basin":
            raise UserError(f"{path}: a {kind} file, not a basin file")
        with h5py.File(path, "r") as f:
            missing = [k for k in (*(f"basin/{n}" for n in BASIN_ARRAYS), *REQUIRED) if k not in f]
            if missing:
                raise UserError(f"{path}: incomplete basin file (missing {', '.join(missing)})")
            g = f["basin"]
            dims = tuple(str(g["critical_closing"].attrs["dims"]).split(","))
            if dims[-2:] != ("kd", "kp") or any(d not in g for d in dims):
                raise UserError(f"{path}: basin arrays over {dims}, expected (..., kd, kp) with scales")
            axes = {d: g[d][...] for d in dims}
            meta = {d: (str(g[d].attrs.get("units", "")), str(g[d].attrs.get("description", "")))
                    for d in dims}
            shape = tuple(axes[d].size for d in dims)
            arrays = {n: g[n][...] for n in BASIN_ARRAYS}
            bad = [n for n, a in arrays.items() if a.shape != shape]
            n_unstable = f["stability/n_unstable"][...]
            if bad or n_unstable.shape != shape:
                raise UserError(f"{path}: basin arrays {', '.join(bad) or 'n_unstable'} do not have "
                                f"the grid's shape {shape}")
            nb = len(f["boundaries"])
            bounds = [np.column_stack([f[f"boundaries/{i}/{c}"][...] for c in ("kp", "kd", "omega")])
                      for i in range(nb)]
            crit = [f[f"boundaries/{i}/criticality"][...] if f"boundaries/{i}/criticality" in f
                    else None for i in range(nb)]
            ell = [f[f"boundaries/{i}/ell"][...] if f"boundaries/{i}/ell" in f else None
                   for i in range(nb)]
            fits = {name: g[name][...] for name, *_ in FIT_ARRAYS if name in g}
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            return cls(axes=axes, dims=dims, arrays=arrays, n_unstable=n_unstable,
                       spectral_abscissa=f["stability/spectral_abscissa"][...],
                       kp_min=f["stability/kp_min"][...], boundaries=bounds, criticality=crit,
                       ell=ell, fits=fits, attrs=attrs, path=path, axis_meta=meta)

    def to_hdf5(self, path: str | Path) -> Path:
        """Write the file (``kind = "basin"``) atomically (`hlstab.results.files`)."""
        from .files import atomic_output, sigterm_as_interrupt

        path = Path(path)
        with sigterm_as_interrupt(), atomic_output(path) as tmp:
            write_result(self, tmp)
        return path

    def to_xarray(self) -> Any:
        """The ``/basin`` arrays and the linear verdicts as an ``xarray.Dataset``."""
        import xarray as xr

        coords = {d: self.axes[d] for d in self.dims}
        data: dict[str, Any] = {n: (self.dims, a) for n, a in self.arrays.items()}
        data["n_unstable"] = (self.dims, self.n_unstable)
        data["spectral_abscissa"] = (self.dims, self.spectral_abscissa)
        ds = xr.Dataset(data, coords=coords)
        for n, (units, desc) in BASIN_ARRAYS.items():
            ds[n].attrs.update({"units": units, "description": desc})
        for d in DIRECTIONS:
            ds[f"outcome_{d}"].attrs.update({"flag_values": list(range(NOT_COMPUTED, len(OUTCOMES))),
                                             "flag_meanings": FLAG_MEANINGS})
        ds["spectral_abscissa"].attrs["units"] = "1/s"
        return ds

    def plot(self, output: str | Path | None = None, **options: Any) -> Figure:
        """The critical-disturbance maps (`hlstab.plot.basin.basin_figure`)."""
        from ..plot.basin import basin_figure

        fig = basin_figure(self, **options)
        if output is not None:
            from .charts import save_chart

            save_chart(fig, output, self.path)
        return fig


# --------------------------------------------------------------------------- writing


def write_basin_file(path: Path, config: Config, plan: Any, preps: list[Any],
                     data: dict[str, NDArray]) -> None:
    """The basin result of a run (`hlstab.runs.basin`) written to ``path`` (the engine's
    temporary file). ``plan`` and ``preps`` are that module's ``BasinPlan`` and
    ``SlicePrep`` (typed ``Any`` here: `results` sits below `runs`)."""
    write_result(basin_result(config, plan, preps, data), path)


def basin_result(config: Config, plan: Any, preps: list[Any],
                 data: dict[str, NDArray]) -> BasinResult:
    """The `BasinResult` of a run from its plan, the slices' preparations and ``data``."""
    from ..model.bridge import build_model
    from .io import provenance

    outer = plan.outer
    axes = {ax.name: ax.values for ax in outer}
    meta = {ax.name: (ax.units, ax.description) for ax in outer}
    axes["kd"], axes["kp"] = plan.atlas.axis("Kd").values, plan.atlas.axis("Kp").values
    meta["kd"], meta["kp"] = ("V*s/m", "derivative gain Kd"), ("V/m", "proportional gain Kp")
    dims = (*(ax.name for ax in outer), "kd", "kp")
    oshape, pshape = plan.outer_shape, plan.plane_shape

    def stack(key: str, dtype: Any) -> NDArray:
        return np.stack([np.asarray(p.linear[key], dtype) for p in preps]).reshape(oshape + pshape)

    model = build_model(config)
    s0 = plan.atlas.settings
    attrs: dict[str, Any] = dict(provenance(config, "basin"))
    attrs.update({
        "c_cr": model.critical_speed, "R": model.suspension.R,
        "Kp_min": model.suspension.R * model.suspension.b, "axes": ",".join(dims),
        "tolerance": plan.tolerance,
        "max_offset": plan.max_offset if plan.max_offset is not None else 0.9 * config.magnet.gap,
        "max_offset_rule": "given" if plan.max_offset is not None else "0.9 of each slice's nominal gap",
        "scan_steps": plan.scan_steps,
        "screen": plan.screen if plan.screen is not None else math.nan,
        "duration": s0.duration, "output_step": s0.output_step,
        "settle_tolerance": s0.settle_tolerance,
        "voltage_limit": plan.atlas.voltage_limit if plan.atlas.voltage_limit is not None else math.nan,
        "max_gap": s0.max_gap if s0.max_gap is not None else 20.0 * config.magnet.gap,
        "solver": "batched ETDRK4 on the state-space guideway (hlstab.nonlinear.batch); "
                  "bracketing scan and bisection (hlstab.nonlinear.basin)",
        "attribute_units": json.dumps({"c_cr": "m/s", "R": "ohm", "Kp_min": "V/m", "tolerance": "m",
                                       "max_offset": "m", "duration": "s", "output_step": "s",
                                       "voltage_limit": "V", "max_gap": "m"}),
    })
    fits = {name: np.array([p.fit[key] for p in preps]).reshape(oshape)
            for name, _, _, key in FIT_ARRAYS}
    return BasinResult(
        axes=axes, dims=dims, arrays=data, n_unstable=stack("n_unstable", np.int8),
        spectral_abscissa=stack("spectral_abscissa", float),
        kp_min=np.array([float(p.linear["kp_min"]) for p in preps]).reshape(oshape),
        boundaries=[np.asarray(p.linear["boundary"]) for p in preps],
        criticality=[np.asarray(p.linear["boundary_criticality"], np.int8)
                     if "boundary_criticality" in p.linear else None for p in preps],
        ell=[np.asarray(p.linear["boundary_ell"]) if "boundary_ell" in p.linear else None
             for p in preps],
        fits=fits, attrs=attrs, axis_meta=meta)


def write_result(res: BasinResult, path: Path) -> None:
    """Write ``res`` into the HDF5 file ``path`` (see the module docstring)."""
    import h5py

    from .io import DatasetMeta, write_dataset

    dims, outer = res.dims, res.outer_dims
    with h5py.File(path, "w") as f:
        for key, value in res.attrs.items():
            f.attrs[key] = value
        g, st = f.create_group("basin"), f.create_group("stability")
        scales: dict[str, dict[str, Any]] = {"basin": {}, "stability": {}}
        for group, key in ((g, "basin"), (st, "stability")):
            for d in dims:
                units, desc = res.axis_meta.get(d, ("", ""))
                ds = write_dataset(group, d, res.axes[d], DatasetMeta(units, (d,), desc))
                ds.make_scale(d)
                scales[key][d] = ds
        written: list[tuple[Any, tuple[str, ...], str]] = []
        for name, (units, desc) in BASIN_ARRAYS.items():
            ds = write_dataset(g, name, res.arrays[name], DatasetMeta(units, dims, desc))
            if name.startswith("outcome_"):
                ds.attrs["flag_values"] = np.arange(NOT_COMPUTED, len(OUTCOMES), dtype=np.int8)
                ds.attrs["flag_meanings"] = FLAG_MEANINGS
            written.append((ds, dims, "basin"))
        for name, units, desc, _ in FIT_ARRAYS:
            if name in res.fits:
                written.append((write_dataset(g, name, res.fits[name], DatasetMeta(units, outer, desc)),
                                outer, "basin"))
        n_ds = write_dataset(st, "n_unstable", res.n_unstable, DatasetMeta(
            "1", dims, "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal"))
        n_ds.attrs["marginal_value"] = -1
        sa = write_dataset(st, "spectral_abscissa", res.spectral_abscissa, DatasetMeta(
            "1/s", dims, "largest real part of the located eigenvalues"))
        kp = write_dataset(st, "kp_min", res.kp_min, DatasetMeta(
            "V/m", outer, "the omega = 0 boundary: Kp_min = R I_ss / gap"))
        written += [(n_ds, dims, "stability"), (sa, dims, "stability"), (kp, outer, "stability")]
        for ds, ddims, key in written:
            for k, name in enumerate(ddims):
                ds.dims[k].attach_scale(scales[key][name])
        _write_boundaries(f.create_group("boundaries"), res)


def _write_boundaries(bg: Any, res: BasinResult) -> None:
    from .io import DatasetMeta, write_dataset

    bg.attrs["description"] = (
        "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
        "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included")
    oshape = tuple(res.axes[d].size for d in res.outer_dims)
    for s, bnd in enumerate(res.boundaries):
        g = bg.create_group(str(s))
        idx = np.unravel_index(s, oshape) if oshape else ()
        for d, k in zip(res.outer_dims, idx, strict=True):
            g.attrs[d] = float(res.axes[d][k])
        g.attrs["kp_min"] = float(res.kp_min.ravel()[s])
        for col, (name, units) in enumerate((("kp", "V/m"), ("kd", "V*s/m"), ("omega", "rad/s"))):
            write_dataset(g, name, bnd[:, col], DatasetMeta(units, ("sample",)))
        ell, crit = res.ell[s], res.criticality[s]
        if ell is not None and crit is not None:
            write_dataset(g, "ell", ell, DatasetMeta("1/(s*m^2)", ("sample",), "first Lyapunov "
                          "coefficient of the gap amplitude, dA/dt = mu A + ell A^3"))
            write_dataset(g, "criticality", crit.astype(np.int8), DatasetMeta("1", ("sample",),
                          "Hopf criticality: -1 super-critical (ell < 0), +1 sub-critical "
                          "(ell > 0), 0 undetermined"))
