"""Atlas result files (``kind = "atlas"``) and `AtlasResult` (docs/model.md section 12).

Layout (every dataset with ``units``, ``dims``, ``description`` and dimension scales, so
``xarray.open_dataset(path, group="atlas", engine="h5netcdf")`` reads it):

* ``/atlas/outcome`` (int8; CF ``flag_values`` / ``flag_meanings``: decays, limit_cycle,
  collision, lost, unsettled) and the figures ``amplitude``, ``period``, ``mean_gap``,
  ``min_gap``, ``max_force``, ``current_off_fraction``, ``collision_time``, ``impact_speed``,
  ``stop_time``, ``settle_change`` over ``(v_ratio, [parameters], [direction], gap_offset,
  velocity_offset, Kd, Kp)``; the fit of every slice (``fit_states``, ``fit_max_rel_error``,
  ``fit_band``);
* ``/stability/n_unstable``, ``spectral_abscissa``, ``kp_min`` on ``(outer, Kd, Kp)`` and
  ``/boundaries/<slice>/kp, kd, omega`` as in sweep files;
* root attributes: provenance (`hlstab.results.io.write_provenance`), ``c_cr``,
  ``R``, ``Kp_min``, ``continuation``, the run settings.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..nonlinear.batch import FIGURES, OUTCOMES

if TYPE_CHECKING:
    from ..config.schema import Config
    from ..runs.atlas import AtlasPlan

__all__ = ["AtlasResult", "write_atlas_file"]


def _dims(plan: AtlasPlan) -> tuple[str, ...]:
    outer = tuple(ax.name for ax in plan.outer)
    return outer + (("direction",) if plan.continuation else ()) + tuple(ax.name for ax in plan.inner)


def write_atlas_file(path: Path, config: Config, plan: AtlasPlan,
                     load: Callable[[int], dict[str, NDArray]], fits: list[dict[str, float]]) -> None:
    """Assemble the parts (``load(part)``) into the HDF5 file ``path``."""
    import h5py

    from ..model.bridge import build_model
    from .io import write_provenance

    model = build_model(config)
    with h5py.File(path, "w") as f:
        write_provenance(f, config, "atlas")
        f.attrs.update(_root_attributes(config, plan, model))
        at = f.create_group("atlas")
        st = f.create_group("stability")
        scales = _write_scales(at, st, plan)
        data, stab = _gather(f.create_group("boundaries"), plan, load)
        _attach(_write_atlas_arrays(at, plan, data, fits), scales["atlas"])
        _attach(_write_stability(st, plan, stab), scales["stability"])


def _root_attributes(config: Config, plan: AtlasPlan, model: Any) -> dict[str, Any]:
    """The file's root attributes besides the provenance: constants and run settings."""
    s0 = plan.settings
    return {
        "c_cr": model.critical_speed, "R": model.suspension.R,
        "Kp_min": model.suspension.R * model.suspension.b, "axes": ",".join(_dims(plan)),
        "continuation": plan.continuation or "", "duration": s0.duration,
        "output_step": s0.output_step, "settle_tolerance": s0.settle_tolerance,
        "voltage_limit": plan.voltage_limit if plan.voltage_limit is not None else math.nan,
        "max_gap": s0.max_gap if s0.max_gap is not None else 20.0 * config.magnet.gap,
        "early_stop": bool(s0.early_stop), "time_step": s0.output_step / s0.steps_per_output,
        "solver": "batched ETDRK4 on the state-space guideway (hlstab.nonlinear.batch)",
        "attribute_units": json.dumps({"c_cr": "m/s", "R": "ohm", "Kp_min": "V/m", "duration": "s",
                                       "output_step": "s", "voltage_limit": "V", "max_gap": "m",
                                       "time_step": "s", "settle_tolerance": "1"}),
    }


def _write_scales(at: Any, st: Any, plan: AtlasPlan) -> dict[str, dict[str, Any]]:
    """The axis datasets (dimension scales) of the ``atlas`` and ``stability`` groups."""
    import h5py

    from ..runs.atlas import DIRECTIONS
    from .io import DatasetMeta, write_dataset

    scales: dict[str, dict[str, Any]] = {"atlas": {}, "stability": {}}
    axes = list(plan.outer) + list(plan.inner)
    for group, key in ((at, "atlas"), (st, "stability")):
        for ax in axes:
            if key == "stability" and ax.name in ("gap_offset", "velocity_offset"):
                continue
            ds = write_dataset(group, ax.name, ax.values,
                               DatasetMeta(ax.units, (ax.name,), ax.description))
            ds.make_scale(ax.name)
            scales[key][ax.name] = ds
    if plan.continuation:
        ds = write_dataset(at, "direction", np.array(DIRECTIONS, dtype=h5py.string_dtype()),
                           DatasetMeta("1", ("direction",), f"continuation along {plan.continuation}: up "
                           "(increasing) or down, each run from the previous run's end state"))
        ds.make_scale("direction")
        scales["atlas"]["direction"] = ds
    return scales


def _gather(bgroup: Any, plan: AtlasPlan, load: Callable[[int], dict[str, NDArray]]
            ) -> tuple[dict[str, NDArray], dict[str, NDArray]]:
    """The atlas arrays (outcome and figures) and the linear verdicts of every slice from
    the parts; the boundaries written into ``bgroup`` on the way."""
    outer_shape = plan.outer_shape
    shape = outer_shape + ((2,) if plan.continuation else ()) + plan.inner_shape
    data: dict[str, NDArray] = {"outcome": np.zeros(shape, np.int8)}
    data.update({name: np.full(shape, np.nan) for name, _, _ in FIGURES})
    gd = (plan.axis("Kd").values.size, plan.axis("Kp").values.size)
    stab: dict[str, NDArray] = {"n_unstable": np.zeros(outer_shape + gd, np.int8),
                                "spectral_abscissa": np.full(outer_shape + gd, np.nan),
                                "kp_min": np.zeros(outer_shape)}
    bgroup.attrs["description"] = (
        "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
        "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included")
    for s in range(plan.n_slices):
        idx = np.unravel_index(s, outer_shape)
        base = int(s) * plan.parts_per_slice
        lin = load(base)
        for name, arr in stab.items():
            arr[idx] = lin[name]
        _write_boundaries(bgroup.create_group(str(s)), plan, idx, lin)
        _fill_slice(data, plan, load, base, idx)
    return data, stab


def _write_boundaries(g: Any, plan: AtlasPlan, idx: tuple[Any, ...], lin: dict[str, NDArray]) -> None:
    """One slice's boundary group (as in sweep files) from its linear part ``lin``."""
    from .io import DatasetMeta, write_dataset

    for ax, kk in zip(plan.outer, idx, strict=True):
        g.attrs[ax.name] = float(ax.values[kk])
    g.attrs["kp_min"] = float(lin["kp_min"])
    for col, (name, units) in enumerate((("kp", "V/m"), ("kd", "V*s/m"), ("omega", "rad/s"))):
        write_dataset(g, name, lin["boundary"][:, col], DatasetMeta(units, ("sample",)))
    if "boundary_criticality" in lin:  # Hopf criticality (docs/model.md section 11)
        write_dataset(g, "ell", lin["boundary_ell"], DatasetMeta("1/(s*m^2)", ("sample",),
                      "first Lyapunov coefficient of the gap amplitude, dA/dt = mu A + ell A^3"))
        write_dataset(g, "criticality", lin["boundary_criticality"].astype(np.int8), DatasetMeta("1",
                      ("sample",), "Hopf criticality: -1 super-critical (ell < 0), "
                      "+1 sub-critical (ell > 0), 0 undetermined"))


def _fill_slice(data: dict[str, NDArray], plan: AtlasPlan, load: Callable[[int], dict[str, NDArray]],
                base: int, idx: tuple[Any, ...]) -> None:
    """Copy the point parts of the slice whose first part is ``base`` into ``data[..][idx]``."""
    from ..runs.atlas import PIECE_POINTS

    inner_shape = plan.inner_shape
    if plan.continuation:
        part = load(base + 1)
        for name in data:
            data[name][idx] = part[name].reshape((2,) + inner_shape)
        return
    flat = {name: np.empty(plan.n_inner, data[name].dtype) for name in data}
    for k in range(plan.n_pieces):
        part = load(base + 1 + k)
        sl = slice(k * PIECE_POINTS, min(plan.n_inner, (k + 1) * PIECE_POINTS))
        for name in data:
            flat[name][sl] = part[name]
    for name in data:
        data[name][idx] = flat[name].reshape(inner_shape)


Written = list[tuple[Any, tuple[str, ...]]]


def _write_atlas_arrays(at: Any, plan: AtlasPlan, data: dict[str, NDArray],
                        fits: list[dict[str, float]]) -> Written:
    """``/atlas/outcome``, the figures and the fit summaries; returns ``(dataset, dims)``."""
    from .io import DatasetMeta, write_dataset

    dims = _dims(plan)
    outer_dims = tuple(ax.name for ax in plan.outer)
    shape = data["outcome"].shape
    chunks = (1,) * (len(shape) - 2) + shape[-2:]
    ds = write_dataset(at, "outcome", data["outcome"], DatasetMeta("1", dims,
                       "end state of the run from the perturbation (docs/model.md section 12)"),
                       chunks=chunks)
    ds.attrs["flag_values"] = np.arange(len(OUTCOMES), dtype=np.int8)
    ds.attrs["flag_meanings"] = " ".join(OUTCOMES)
    written = [(ds, dims)]
    for name, units, desc in FIGURES:
        written.append((write_dataset(at, name, data[name], DatasetMeta(units, dims, desc),
                                      chunks=chunks), dims))
    for name, units, desc, key in (("fit_states", "1", "states of the guideway fit", "n_states"),
                                   ("fit_max_rel_error", "1", "largest relative error of the "
                                    "guideway fit over its band", "max_rel_error"),
                                   ("fit_band", "rad/s", "band of the guideway fit", "omega_max")):
        vals = np.array([fit[key] for fit in fits]).reshape(plan.outer_shape)
        written.append((write_dataset(at, name, vals, DatasetMeta(units, outer_dims, desc)), outer_dims))
    return written


def _write_stability(st: Any, plan: AtlasPlan, stab: dict[str, NDArray]) -> Written:
    """``/stability/n_unstable``, ``spectral_abscissa``, ``kp_min``; returns ``(dataset, dims)``."""
    from .io import DatasetMeta, write_dataset

    outer_dims = tuple(ax.name for ax in plan.outer)
    sdims = outer_dims + ("Kd", "Kp")
    n_ds = write_dataset(st, "n_unstable", stab["n_unstable"], DatasetMeta("1", sdims,
                         "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal"))
    n_ds.attrs["marginal_value"] = -1
    sa = write_dataset(st, "spectral_abscissa", stab["spectral_abscissa"], DatasetMeta("1/s", sdims,
                       "largest real part of the located eigenvalues"))
    kp = write_dataset(st, "kp_min", stab["kp_min"], DatasetMeta("V/m", outer_dims,
                       "the omega = 0 boundary: Kp_min = R I_ss / gap"))
    return [(n_ds, sdims), (sa, sdims), (kp, outer_dims)]


def _attach(written: Written, scales: dict[str, Any]) -> None:
    """Attach the dimension scales ``scales`` to every written dataset."""
    for ds, dims in written:
        for k, name in enumerate(dims):
            ds.dims[k].attach_scale(scales[name])


@dataclass
class AtlasResult:
    """An outcome map: the ``/atlas`` arrays (``outcome`` codes and figures, SI), the axes,
    the linear verdicts and boundaries of every slice, and the file's attributes."""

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

    @classmethod
    def from_hdf5(cls, path: str | Path) -> AtlasResult:
        import h5py

        path = Path(path)
        with h5py.File(path, "r") as f:
            at = f["atlas"]
            dims = tuple(str(at["outcome"].attrs["dims"]).split(","))
            axes: dict[str, NDArray] = {}
            for d in dims:
                v = at[d][...]
                axes[d] = v.astype(str) if v.dtype.kind in "OS" else v
            figures = {name: at[name][...] for name, _, _ in FIGURES}
            n = f["stability/n_unstable"][...]
            bounds = [np.column_stack([f[f"boundaries/{i}/{c}"][...] for c in ("kp", "kd", "omega")])
                      for i in range(len(f["boundaries"]))]
            crit = [f[f"boundaries/{i}/criticality"][...] if f"boundaries/{i}/criticality" in f
                    else None for i in range(len(f["boundaries"]))]
            ell = [f[f"boundaries/{i}/ell"][...] if f"boundaries/{i}/ell" in f
                   else None for i in range(len(f["boundaries"]))]
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            return cls(axes=axes, dims=dims, outcome=at["outcome"][...], figures=figures,
                       n_unstable=n, spectral_abscissa=f["stability/spectral_abscissa"][...],
                       kp_min=f["stability/kp_min"][...], boundaries=bounds, attrs=attrs, path=path,
                       criticality=crit, ell=ell)

    @property
    def continuation(self) -> str | None:
        return str(self.attrs.get("continuation") or "") or None

    def counts(self) -> dict[str, int]:
        """How many points ended in each outcome."""
        return {name: int(np.sum(self.outcome == k)) for k, name in enumerate(OUTCOMES)}

    def summary(self) -> str:
        """One line: the grid, the share of each outcome, R."""
        shape = " x ".join(f"{self.outcome.shape[k]} {d}" for k, d in enumerate(self.dims))
        total = max(1, self.outcome.size)
        shares = ", ".join(f"{name} {n / total:.1%}" for name, n in self.counts().items())
        cont = f"; continuation along {self.continuation}" if self.continuation else ""
        return f"atlas {shape}: {shares}{cont}; R = {float(self.attrs.get('R', math.nan)):g} ohm"

    def to_xarray(self) -> Any:
        """The ``/atlas`` group as an ``xarray.Dataset`` (outcome, figures, coordinates)."""
        import xarray as xr

        coords = {d: self.axes[d] for d in self.dims}
        data: dict[str, tuple[tuple[str, ...], NDArray[Any]]] = {"outcome": (self.dims, self.outcome)}
        data.update({name: (self.dims, v) for name, v in self.figures.items()})
        ds = xr.Dataset(data, coords=coords)
        ds["outcome"].attrs.update({"flag_values": list(range(len(OUTCOMES))),
                                    "flag_meanings": " ".join(OUTCOMES)})
        for name, units, desc in FIGURES:
            ds[name].attrs.update({"units": units, "description": desc})
        return ds

    def plot(self, output: str | Path | None = None, **kwargs: Any) -> Any:
        """Draw the outcome maps (or the bifurcation diagram); see `hlstab.plot.atlas`."""
        from ..plot.atlas import plot_atlas

        return plot_atlas(self, output, **kwargs)


def atlas(config: Config | str | Path | None = None, output: str | Path | None = None,
          jobs: int = 1, **overrides: Any) -> AtlasResult:
    """Compute an outcome map from Python (``hlstab.atlas``): ``config`` (a `Config`,
    a file or ``None`` for the defaults) with ``[atlas]`` keys replaced by ``overrides``
    (e.g. ``Kp={"start": 1e4, "stop": 5e4, "num": 21}``, ``duration=10``); written to
    ``output`` (HDF5, ``kind = "atlas"``) or to a temporary file, and read back."""
    import tempfile

    from ..config.schema import Config, load_config
    from ..runs.atlas import run_atlas

    cfg = config if isinstance(config, Config) else load_config(config)
    if overrides:
        table = {**cfg.atlas.table(), **overrides}
        cfg = cfg.model_copy(update={"atlas": type(cfg.atlas).model_validate(table)})
    if output is not None:
        inputs = {"the config file": None if isinstance(config, Config) else config}
        return AtlasResult.from_hdf5(run_atlas(cfg, output, jobs=jobs, inputs=inputs))
    with tempfile.TemporaryDirectory() as tmp:
        res = AtlasResult.from_hdf5(run_atlas(cfg, Path(tmp) / "atlas.h5", jobs=jobs))
        res.path = None
        return res
