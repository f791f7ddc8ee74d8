"""The HDF5 layout of atlas files (``kind = "atlas"``): the validating reader and the writer
of `hlstab.results.atlas.AtlasResult` (docs/model.md section 12).

Layout (every dataset with ``units``, ``dims``, ``description`` and dimension scales, so
``xarray.open_dataset(path, group="atlas", engine="h5netcdf")`` reads it):

* ``/atlas/outcome`` (int8; CF ``flag_values`` / ``flag_meanings``) and the figures
  (`hlstab.nonlinear.outcomes.FIGURES`) over ``(v_ratio, [parameters], [direction],
  gap_offset, velocity_offset, kd, kp)``, one axis dataset per dim; the fit of every slice
  (``fit_states``, ``fit_max_rel_error``, ``fit_band``) over the outer dims;
* ``/stability/n_unstable``, ``spectral_abscissa`` on ``(outer, kd, kp)``, ``kp_min`` on
  the outer dims; ``/boundaries/<slice>/kp, kd, omega`` (and ``ell``, ``criticality``)
  per slice (flat C-order index over the outer dims), as in sweep files;
* root attributes: the provenance, ``c_cr``, ``R``, ``Kp_min``, ``continuation`` and the
  run settings.

Files written before the gains were spelled ``kp``, ``kd`` (dims ``Kp``, ``Kd``) read the
same.  The reader checks what it reads (groups, datasets, shapes, dims, dtypes, codes in
range, finite distinct axes, the attributes it uses) and reports any problem in one line
naming the file (`hlstab.errors.UserError`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from ..nonlinear.outcomes import FIGURES, OUTCOMES

__all__ = ["FAILED_TEXT", "FIT_DATASETS", "GAIN_DIMS", "LEGACY_DIMS", "MAGNET_TEXT", "read_atlas",
           "write_atlas"]

#: the gain dims of the file (the sweep's spelling) and the spelling of older atlas files
GAIN_DIMS = ("kd", "kp")
LEGACY_DIMS = {"Kp": "kp", "Kd": "kd"}
#: the fit summaries per slice: (dataset, units, description)
FIT_DATASETS = (("fit_states", "1", "states of the guideway fit"),
                ("fit_max_rel_error", "1", "largest relative error of the guideway fit over its band"),
                ("fit_band", "rad/s", "band of the guideway fit"))
#: root attributes the reader needs (numbers), besides the provenance
NUMBER_ATTRS = ("c_cr", "R", "Kp_min")
PROVENANCE_ATTRS = ("hlstab_version", "kind", "config")
INNER = ("gap_offset", "velocity_offset", "kd", "kp")
#: several magnets: the per-point datasets and the layout's root attributes
MAGNET_TEXT = "index (from 0) of the magnet that collided or was lost; -1 where none"
FAILED_TEXT = "1 where the point's integration failed (outcome unsettled, figures NaN)"
BODIES = ("modules", "rigid")
DIRECTIONS = ("up", "down")


class AtlasFileError(UserError):
    """An atlas file that is not what hlstab writes; the message names the file and the problem."""


class _Check:
    """Reading ``f`` with every problem raised as one `AtlasFileError` naming ``path``."""

    def __init__(self, f: Any, path: Path) -> None:
        self.f, self.path = f, path

    def fail(self, problem: str) -> AtlasFileError:
        return AtlasFileError(f"{self.path}: not a valid atlas file: {problem}")

    def group(self, name: str) -> Any:
        import h5py

        g = self.f.get(name)
        if not isinstance(g, h5py.Group):
            raise self.fail(f"no group /{name}" if g is None else f"/{name} is not a group")
        return g

    def dataset(self, name: str, shape: tuple[int, ...] | None = None, kind: str = "f",
                ndim: int | None = None) -> NDArray[Any]:
        import h5py

        ds = self.f.get(name)
        if not isinstance(ds, h5py.Dataset):
            raise self.fail(f"no dataset /{name}" if ds is None else f"/{name} is not a dataset")
        if shape is not None and ds.shape != shape:
            raise self.fail(f"/{name} has shape {ds.shape}, expected {shape}")
        if ndim is not None and ds.ndim != ndim:
            raise self.fail(f"/{name} has {ds.ndim} dimensions, expected {ndim}")
        if ds.dtype.kind not in kind:
            raise self.fail(f"/{name} has dtype {ds.dtype}, expected "
                            f"{'integers' if kind in ('i', 'iu') else 'numbers'}")
        try:
            return np.asarray(ds[...])
        except (OSError, ValueError, TypeError) as exc:
            raise self.fail(f"/{name} cannot be read ({exc})") from None

    def attr(self, obj: Any, name: str, where: str = "/") -> Any:
        if name not in obj.attrs:
            raise self.fail(f"attribute {name!r} missing on {where}")
        value = obj.attrs[name]
        return value.decode() if isinstance(value, bytes) else value

    def number(self, obj: Any, name: str, where: str = "/") -> float:
        value = self.attr(obj, name, where)
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise self.fail(f"attribute {name!r} of {where} is not a number: {value!r}") from None
        if not math.isfinite(x):
            raise self.fail(f"attribute {name!r} of {where} is not finite: {x}")
        return x

    def members(self, g: Any, allowed: set[str], where: str) -> None:
        extra = sorted(set(g.keys()) - allowed)
        if extra:
            raise self.fail(f"unexpected member{'s' if len(extra) > 1 else ''} "
                            f"{', '.join(extra)} in {where}")


def read_atlas(path: str | Path) -> dict[str, Any]:
    """The fields of an `AtlasResult` from the atlas file ``path``, validated (module
    docstring); `AtlasFileError` (a `UserError`) names the file and the problem."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: result file does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise UserError(f"{path}: not an HDF5 file (not an hlstab result)") from None
    with f:
        try:
            return _read(_Check(f, path))
        except AtlasFileError:
            raise
        except (KeyError, OSError, ValueError, TypeError, IndexError) as exc:  # anything h5py says
            raise AtlasFileError(f"{path}: not a valid atlas file: {exc}") from None


def _read(c: _Check) -> dict[str, Any]:
    f = c.f
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    for name in PROVENANCE_ATTRS:
        c.attr(f, name)
    if attrs["kind"] != "atlas":
        raise c.fail(f"kind is {attrs['kind']!r}, not 'atlas'")
    for name in NUMBER_ATTRS:
        c.number(f, name)
    continuation = str(attrs.get("continuation", "") or "")
    if continuation not in ("", "Kp", "Kd"):
        raise c.fail(f"attribute 'continuation' is {continuation!r}: not '', 'Kp' or 'Kd'")
    c.members(f, {"atlas", "stability", "boundaries"}, "/")
    at, st, bd = c.group("atlas"), c.group("stability"), c.group("boundaries")
    outcome = c.dataset("atlas/outcome", kind="iu")
    raw_dims = str(c.attr(at["outcome"], "dims", "/atlas/outcome"))
    file_dims = tuple(raw_dims.split(",")) if raw_dims else ()
    dims = tuple(LEGACY_DIMS.get(d, d) for d in file_dims)
    _check_dims(c, dims, outcome.shape, continuation)
    meanings = str(c.attr(at["outcome"], "flag_meanings", "/atlas/outcome")).split()
    if tuple(meanings) != OUTCOMES:
        raise c.fail(f"/atlas/outcome flag_meanings {' '.join(meanings)!r} are not "
                     f"{' '.join(OUTCOMES)!r}")
    bad = (outcome < 0) | (outcome >= len(OUTCOMES))
    if bad.any():
        raise c.fail(f"/atlas/outcome holds code {int(outcome[bad].flat[0])}, outside "
                     f"0..{len(OUTCOMES) - 1} ({', '.join(OUTCOMES)})")
    axes, meta = {}, {}
    for fd, d in zip(file_dims, dims, strict=True):
        axes[d] = _axis(c, f"atlas/{fd}", outcome.shape[dims.index(d)], d == "direction")
        ds = at[fd]
        meta[d] = (str(ds.attrs.get("units", "1")), str(ds.attrs.get("description", "")))
    figures = {name: c.dataset(f"atlas/{name}", outcome.shape).astype(np.float64)
               for name, _, _ in FIGURES}
    outer = tuple(d for d in dims if d not in INNER and d != "direction")
    outer_shape = tuple(axes[d].size for d in outer)
    fits = {name: c.dataset(f"atlas/{name}", outer_shape).astype(np.float64)
            for name, _, _ in FIT_DATASETS if name in at}
    magnet, failed = _read_magnets(c, attrs, outcome)
    c.members(at, set(file_dims) | {"outcome"} | {n for n, _, _ in FIGURES}
              | {n for n, _, _ in FIT_DATASETS} | ({"magnet", "failed"} if magnet is not None else set()),
              "/atlas")
    gains = outer_shape + (axes["kd"].size, axes["kp"].size)
    n_unstable = c.dataset("stability/n_unstable", gains, kind="iu")
    if np.any((n_unstable < -1) | (n_unstable > 127)):
        raise c.fail("/stability/n_unstable holds counts outside -1..127")
    sa = c.dataset("stability/spectral_abscissa", gains)
    kp_min = c.dataset("stability/kp_min", outer_shape).astype(np.float64)
    stab_dims = {LEGACY_DIMS.get(k, k): k for k in st}
    c.members(st, {"n_unstable", "spectral_abscissa", "kp_min"}
              | {stab_dims.get(d, d) for d in (*outer, "kd", "kp")}, "/stability")
    boundaries, crit, ell = _read_boundaries(c, bd, int(np.prod(outer_shape)))
    attrs["axes"] = ",".join(dims)
    return {"axes": axes, "dims": dims, "outcome": outcome.astype(np.int8), "figures": figures,
            "n_unstable": n_unstable.astype(np.int8), "spectral_abscissa": sa.astype(np.float64),
            "kp_min": kp_min, "boundaries": boundaries, "attrs": attrs, "criticality": crit,
            "ell": ell, "fits": fits, "axis_meta": meta, "magnet": magnet, "failed": failed}


def _read_magnets(c: _Check, attrs: dict[str, Any], outcome: NDArray[Any]) -> tuple[Any, Any]:
    """The layout of several magnets (root attributes) and the per-point ``magnet`` and
    ``failed`` datasets, checked against each other and the outcomes; ``(None, None)`` for
    one magnet."""
    if "n_magnets" not in attrs:
        for name in ("magnet", "failed"):
            if f"atlas/{name}" in c.f:
                raise c.fail(f"/atlas/{name} without the attribute 'n_magnets'")
        return None, None
    n = c.number(c.f, "n_magnets")
    if n != int(n) or n < 2:
        raise c.fail(f"attribute 'n_magnets' is {n:g}: not an integer >= 2")
    n = int(n)
    pos = np.atleast_1d(np.asarray(c.attr(c.f, "magnet_positions"), dtype=float))
    if pos.shape != (n,) or not np.all(np.isfinite(pos)):
        raise c.fail(f"attribute 'magnet_positions' holds {pos.size} values, not {n} finite ones")
    body = str(c.attr(c.f, "body"))
    if body not in BODIES:
        raise c.fail(f"attribute 'body' is {body!r}: not 'modules' or 'rigid'")
    c.attr(c.f, "J")
    magnet = c.dataset("atlas/magnet", outcome.shape, kind="iu").astype(np.int8)
    failed = c.dataset("atlas/failed", outcome.shape, kind="iu").astype(np.int8)
    if np.any((magnet < -1) | (magnet >= n)):
        raise c.fail(f"/atlas/magnet holds indices outside -1..{n - 1}")
    if np.any((failed != 0) & (failed != 1)):
        raise c.fail("/atlas/failed holds values other than 0 and 1")
    event = (outcome == OUTCOMES.index("collision")) | (outcome == OUTCOMES.index("lost"))
    if np.any(event != (magnet >= 0)):
        raise c.fail("/atlas/magnet does not name a magnet exactly where a run collided or was lost")
    if np.any((failed == 1) & (outcome != OUTCOMES.index("unsettled"))):
        raise c.fail("/atlas/failed marks a run whose outcome is not 'unsettled'")
    return magnet, failed


def _read_boundaries(c: _Check, bd: Any, n_slices: int) -> tuple[list[Any], list[Any], list[Any]]:
    """The boundary, criticality and ``ell`` of every slice (``None`` where not computed)."""
    f = c.f
    c.members(bd, {str(i) for i in range(n_slices)}, "/boundaries")
    boundaries: list[Any] = []
    crit: list[Any] = []
    ell: list[Any] = []
    for i in range(n_slices):
        c.group(f"boundaries/{i}")
        cols = [c.dataset(f"boundaries/{i}/{name}", ndim=1) for name in ("kp", "kd", "omega")]
        if len({col.size for col in cols}) != 1:
            raise c.fail(f"/boundaries/{i}: kp, kd and omega differ in length")
        boundaries.append(np.column_stack(cols).astype(np.float64))
        n = cols[0].size
        crit.append(c.dataset(f"boundaries/{i}/criticality", (n,), kind="iu").astype(np.int8)
                    if f"boundaries/{i}/criticality" in f else None)
        ell.append(c.dataset(f"boundaries/{i}/ell", (n,)).astype(np.float64)
                   if f"boundaries/{i}/ell" in f else None)
        c.members(bd[str(i)], {"kp", "kd", "omega", "criticality", "ell"}, f"/boundaries/{i}")
    return boundaries, crit, ell


def _check_dims(c: _Check, dims: tuple[str, ...], shape: tuple[int, ...], continuation: str) -> None:
    if len(dims) != len(shape):
        raise c.fail(f"/atlas/outcome has {len(shape)} dimensions but dims names {len(dims)}")
    if len(set(dims)) != len(dims):
        raise c.fail(f"/atlas/outcome dims repeat a name: {','.join(dims)}")
    if len(dims) < 5 or dims[0] != "v_ratio" or dims[-4:] != INNER:
        raise c.fail(f"/atlas/outcome dims {','.join(dims)} are not (v_ratio, [parameters], "
                     "[direction], gap_offset, velocity_offset, kd, kp)")
    if continuation and dims[-5] != "direction":
        raise c.fail(f"a continuation along {continuation} without a 'direction' dim")
    if not continuation and "direction" in dims:
        raise c.fail("a 'direction' dim but no continuation attribute")


def _axis(c: _Check, name: str, size: int, text: bool) -> NDArray[Any]:
    if text:
        v = c.dataset(name, (size,), kind="OSU")
        values = np.array([x.decode() if isinstance(x, bytes) else str(x) for x in v])
        if tuple(values) != DIRECTIONS:
            raise c.fail(f"/{name} is {list(values)}, not {list(DIRECTIONS)}")
        return values
    v = c.dataset(name, (size,)).astype(np.float64)
    if not np.all(np.isfinite(v)):
        raise c.fail(f"axis /{name} holds values that are not finite")
    if np.unique(v).size != v.size:
        raise c.fail(f"axis /{name} repeats a value")
    return v


# --------------------------------------------------------------------------- writing


def write_atlas(res: Any, path: Any) -> None:
    """Write the `AtlasResult` ``res`` into the HDF5 file ``path`` (a path or a binary file
    object, as ``h5py.File`` takes; the layout above; plain writing: the caller provides
    the temporary file, `hlstab.results.files`)."""
    import h5py

    from .io import DatasetMeta, write_dataset

    dims = tuple(res.dims)
    outer = tuple(res.outer_dims)
    with h5py.File(path, "w") as f:
        for key, value in res.attrs.items():
            f.attrs[key] = value
        f.attrs["kind"] = "atlas"
        f.attrs["axes"] = ",".join(dims)
        at, st = f.create_group("atlas"), f.create_group("stability")
        scales: dict[str, dict[str, Any]] = {"atlas": {}, "stability": {}}
        for group, key in ((at, "atlas"), (st, "stability")):
            for d in dims:
                if key == "stability" and d not in (*outer, "kd", "kp"):
                    continue
                units, desc = res.axis_meta.get(d, ("1", ""))
                values = res.axes[d]
                if d == "direction":
                    values = np.array(list(values), dtype=h5py.string_dtype())
                ds = write_dataset(group, d, values, DatasetMeta(units, (d,), desc))
                ds.make_scale(d)
                scales[key][d] = ds
        shape = res.outcome.shape
        chunks = (1,) * (len(shape) - 2) + shape[-2:]
        ds = write_dataset(at, "outcome", res.outcome.astype(np.int8), DatasetMeta("1", dims,
                           "end state of the run from the perturbation (docs/model.md section 12)"),
                           chunks=chunks)
        ds.attrs["flag_values"] = np.arange(len(OUTCOMES), dtype=np.int8)
        ds.attrs["flag_meanings"] = " ".join(OUTCOMES)
        written = [(ds, dims, "atlas")]
        for name, units, desc in FIGURES:
            written.append((write_dataset(at, name, res.figures[name], DatasetMeta(units, dims, desc),
                                          chunks=chunks), dims, "atlas"))
        for name, text in (("magnet", MAGNET_TEXT), ("failed", FAILED_TEXT)):
            values = getattr(res, name, None)
            if values is not None:
                written.append((write_dataset(at, name, np.asarray(values, dtype=np.int8),
                                              DatasetMeta("1", dims, text), chunks=chunks), dims, "atlas"))
        for name, units, desc in FIT_DATASETS:
            if name in res.fits:
                written.append((write_dataset(at, name, res.fits[name],
                                              DatasetMeta(units, outer, desc)), outer, "atlas"))
        sdims = outer + ("kd", "kp")
        n_ds = write_dataset(st, "n_unstable", res.n_unstable.astype(np.int8), DatasetMeta(
            "1", sdims, "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal"))
        n_ds.attrs["marginal_value"] = -1
        written.append((n_ds, sdims, "stability"))
        written.append((write_dataset(st, "spectral_abscissa", res.spectral_abscissa, DatasetMeta(
            "1/s", sdims, "largest real part of the located eigenvalues")), sdims, "stability"))
        written.append((write_dataset(st, "kp_min", res.kp_min, DatasetMeta(
            "V/m", outer, "the omega = 0 boundary: Kp_min = R I_ss / gap")), outer, "stability"))
        for ds, ds_dims, key in written:
            for k, name in enumerate(ds_dims):
                ds.dims[k].attach_scale(scales[key][name])
        _write_boundaries(f.create_group("boundaries"), res)


def _write_boundaries(bg: Any, res: Any) -> None:
    from .io import DatasetMeta, write_dataset

    bg.attrs["description"] = (
        "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
        "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included")
    outer = tuple(res.outer_dims)
    shape = tuple(res.axes[d].size for d in outer)
    for s, b in enumerate(res.boundaries):
        g = bg.create_group(str(s))
        idx = np.unravel_index(s, shape)
        for d, k in zip(outer, idx, strict=True):
            g.attrs[d] = float(res.axes[d][k])
        g.attrs["kp_min"] = float(res.kp_min[idx])
        for col, (name, units) in enumerate((("kp", "V/m"), ("kd", "V*s/m"), ("omega", "rad/s"))):
            write_dataset(g, name, b[:, col], DatasetMeta(units, ("sample",)))
        ell = res.ell[s] if s < len(res.ell) else None
        crit = res.criticality[s] if s < len(res.criticality) else None
        if ell is not None:
            write_dataset(g, "ell", ell, DatasetMeta("1/(s*m^2)", ("sample",),
                          "first Lyapunov coefficient of the gap amplitude, dA/dt = mu A + ell A^3"))
        if crit is not None:
            write_dataset(g, "criticality", crit.astype(np.int8), DatasetMeta("1", ("sample",),
                          "Hopf criticality: -1 super-critical (ell < 0), +1 sub-critical (ell > 0), "
                          "0 undetermined"))
