"""Sweep files: `SweepResult` to and from HDF5 (the layout
of `hlstab.results.sweep`, unchanged: a file written from what was read is
bit-identical in every dataset and attribute)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from .hdf5 import coordinate, decoded, dims_of, read_array, required_attr, text_attr
from .io import DatasetMeta, read_kind, write_dataset
from .sweep_magnets import boundaries_note, check_magnets

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .sweep import SweepResult

__all__ = ["read_sweep_file", "write_sweep_file"]

_BOUNDARY_CURVE = ("kp", "kd", "omega")
#: the groups at the root of a sweep file
ROOT_GROUPS = ("stability", "grid", "boundaries")
#: dtype kinds of the known datasets of /stability (i integer, f float, c complex)
DTYPES = {"n_unstable": "iu", "n_located_unstable": "iu", "eigenvalues": "c",
          "branch_points": "c", "kp_min": "f", "spectral_abscissa": "f"}


def _fail(path: Path, problem: str) -> UserError:
    return UserError(f"{path}: {problem}")


def check_layout(f: h5py.File, path: Path) -> None:
    """The groups of a sweep file: /stability a group, nothing at the root but `ROOT_GROUPS`
    and the finite physics attributes ``c_cr``, ``R``, ``Kp_min``."""
    extra = sorted(set(f.keys()) - set(ROOT_GROUPS))
    if extra:
        raise _fail(path, f"unexpected /{extra[0]} in a sweep file")
    for name in ROOT_GROUPS:
        if name in f and not isinstance(f[name], h5py.Group):
            raise _fail(path, f"/{name} is not a group")
    if "stability" not in f:
        raise _fail(path, "incomplete hlstab result: group /stability missing")
    for name in ("c_cr", "R", "Kp_min"):
        value = required_attr(f, name, path)
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise _fail(path, f"attribute {name!r} is not a number") from None
        if not np.isfinite(number):
            raise _fail(path, f"attribute {name!r} is not finite ({number})")


def check_array(path: Path, name: str, a: NDArray[Any]) -> None:
    """dtype and codes of a known dataset of /stability (`DTYPES`)."""
    kinds = DTYPES.get(name)
    if kinds is not None and a.dtype.kind not in kinds:
        raise _fail(path, f"/stability/{name} has dtype {a.dtype}, expected "
                          f"{ {'iu': 'integer', 'c': 'complex', 'f': 'float'}[kinds]}")
    if name in ("n_unstable", "n_located_unstable") and a.size and (a.min() < -1 or a.max() > 127):
        raise _fail(path, f"/stability/{name} has counts outside -1..127")


def _variable(ds: h5py.Dataset) -> Any:
    from .sweep import Variable

    return Variable(np.asarray(ds[()]), text_attr(ds, "units", "1"), tuple(dims_of(ds) or ()),
                    text_attr(ds, "description", ""))


def _read_axes(f: h5py.File, path: Path) -> tuple[list[Any], Any, Any]:
    from .sweep import Axis, sweep_axes

    outer, d_name, p_name = sweep_axes(f)
    axes = {}
    for name in (*outer, d_name, p_name):
        values = coordinate(read_array(f, f"stability/{name}", [name], path), name, path)
        ds = f[f"stability/{name}"]
        axes[name] = Axis(name, values, text_attr(ds, "units", ""),
                          text_attr(ds, "description", ""))
    for name in (d_name, p_name, "v_ratio"):
        if axes[name].is_text:
            raise UserError(f"{path}: /stability/{name} must be numeric")
    for name, ax in axes.items():
        if not ax.is_text and not np.all(np.isfinite(ax.values)):
            raise UserError(f"{path}: /stability/{name} has values that are not finite")
        if ax.values.size == 0:
            raise UserError(f"{path}: /stability/{name} is empty")
    return [axes[a] for a in outer], axes[p_name], axes[d_name]


def _read_boundaries(f: h5py.File, wanted: Sequence[int], v: NDArray[Any],
                     n_magnets: int = 1) -> dict[int, Any]:
    from .sweep import Boundary

    out: dict[int, Any] = {}
    if "boundaries" not in f:
        return out
    path = Path(f.filename)
    for key in f["boundaries"]:
        if not (key.isdigit() and int(key) < v.size and isinstance(f["boundaries"][key], h5py.Group)):
            raise _fail(path, f"unexpected /boundaries/{key} (a sweep of {v.size} slice(s))")
    for i in wanted:
        key = f"boundaries/{i}"
        if key not in f:
            continue
        g = f[key]
        sizes = set()
        for name in _BOUNDARY_CURVE:
            if name not in g or not isinstance(g[name], h5py.Dataset) or g[name].ndim != 1:
                raise _fail(path, f"/{key}/{name} missing or not a 1-d dataset")
            sizes.add(g[name].shape[0])
        if len(sizes) != 1:
            raise _fail(path, f"/{key}: kp, kd and omega have different lengths")
        size = sizes.pop()
        if "criticality" in g:
            crit = np.asarray(g["criticality"][()])
            if crit.shape != (size,) or not np.isin(crit, (-1, 0, 1)).all():
                raise _fail(path, f"/{key}/criticality: one code -1, 0 or 1 per sample expected")
        if "curve" in g or n_magnets > 1:
            curve = np.asarray(g["curve"][()]) if "curve" in g else None
            if (curve is None or curve.shape != (size,) or curve.dtype.kind not in "iu"
                    or (size and (curve.min() < -1 or curve.max() >= n_magnets))):
                raise _fail(path, f"/{key}/curve: one curve index -1..{n_magnets - 1} per sample "
                            "expected")
        attrs = {k: decoded(val) for k, val in g.attrs.items()}
        extra = {name: _variable(ds) for name, ds in g.items()
                 if name not in _BOUNDARY_CURVE and isinstance(ds, h5py.Dataset)}
        out[int(i)] = Boundary(
            v_ratio=float(attrs.get("v_ratio", v[i])),
            kp_min=float(attrs.get("kp_min", np.nan)),
            kp=np.asarray(g["kp"][()], dtype=float),
            kd=np.asarray(g["kd"][()], dtype=float),
            omega=np.asarray(g["omega"][()], dtype=float),
            attrs=attrs, extra=extra,
        )
    return out


def read_sweep_file(cls: type[SweepResult], path: Path, eigenvalues: bool | None,
                    boundaries: Sequence[int] | None) -> SweepResult:
    """Read the sweep file ``path`` into ``cls`` (see `SweepResult.from_hdf5`)."""
    kind = read_kind(path)
    if kind != "sweep":
        raise UserError(f"{path}: a {kind} file, not a sweep")
    with h5py.File(path, "r") as f:
        check_layout(f, path)
        outer, p, d = _read_axes(f, path)
        outer_shape = tuple(ax.size for ax in outer)
        n_slices = int(np.prod(outer_shape))
        grid = [*(ax.name for ax in outer), d.name, p.name]
        st = f["stability"]

        def sliced(name: str, extra: Sequence[str] = ()) -> NDArray[Any] | None:
            if name not in st:
                return None
            a = read_array(f, f"stability/{name}", [*grid, *extra], path)
            want = (*outer_shape, d.size, p.size)
            if a.shape[: len(want)] != want:
                raise UserError(f"{path}: /stability/{name} has shape {a.shape}, expected {want}")
            check_array(path, name, a)
            return a.reshape((n_slices, d.size, p.size, *a.shape[len(want):]))

        def per_slice(name: str, extra: Sequence[str] = ()) -> NDArray[Any] | None:
            if name not in st:
                return None
            a = read_array(f, f"stability/{name}", [*grid[:-2], *extra], path)
            if a.shape[: len(outer_shape)] != outer_shape:
                raise UserError(f"{path}: /stability/{name} has shape {a.shape}, expected "
                                f"{outer_shape} first")
            check_array(path, name, a)
            return a.reshape((n_slices, *a.shape[len(outer_shape):]))

        n = sliced("n_unstable")
        if n is None:
            raise UserError(f"{path}: incomplete hlstab result: dataset /stability/n_unstable "
                            "missing")
        if eigenvalues is None:
            eigenvalues = d.size == 1 and p.size == 1 and outer[0].size > 1
        ev = sliced("eigenvalues", ["mode"]) if eigenvalues else None
        absc, loc = sliced("spectral_abscissa"), sliced("n_located_unstable")
        kp_min, bp = per_slice("kp_min"), per_slice("branch_points", ["branch"])
        axis_names = {*grid}
        extra = {name: _variable(ds) for name, ds in st.items()
                 if isinstance(ds, h5py.Dataset) and name not in axis_names
                 and name not in _known()}
        attrs = {k: decoded(val) for k, val in f.attrs.items()}
        for name in ("c_cr", "R", "Kp_min"):
            required_attr(f, name, path)
        v = np.asarray(outer[0].values, dtype=float)[
            np.unravel_index(np.arange(n_slices), outer_shape)[0]]
        wanted = range(n_slices) if boundaries is None else boundaries
        bounds = _read_boundaries(f, wanted, v, check_magnets(f, path, outer_shape))
        stored = len(f["boundaries"]) if "boundaries" in f else 0
        complete = len(bounds) == stored and (ev is not None or "eigenvalues" not in st)
    return cls(
        outer=tuple(outer), p=p, d=d, n_unstable=n.astype(np.int8), attrs=attrs,
        kp_min=None if kp_min is None else kp_min.astype(float),
        branch_points=bp,
        eigenvalues=None if ev is None else ev.astype(np.complex128),
        spectral_abscissa=None if absc is None else absc.astype(float),
        n_located_unstable=loc, boundaries=bounds, extra=extra, path=path, complete=complete,
    )


def _known() -> set[str]:
    from .sweep import KNOWN_DATASETS

    return KNOWN_DATASETS


def _axis_values(values: NDArray[Any]) -> NDArray[Any]:
    if values.dtype == object:
        return np.array(values.tolist(), dtype=h5py.string_dtype())
    return values


def write_sweep_file(res: SweepResult, path: Path) -> None:
    """Write ``res`` to ``path`` (a new file; the caller makes it atomic)."""
    from . import sweep as S

    outer_shape = res.outer_shape
    outer_dims = res.outer_axes
    nkd, nkp = res.d.size, res.p.size
    dims3 = res.dims
    one = (1,) * len(outer_shape)
    with h5py.File(path, "w") as f:
        for key, value in res.attrs.items():
            f.attrs[key] = value
        st = f.create_group("stability")
        grid = f.create_group("grid")
        scales = {}
        for ax in (*res.outer, res.d, res.p):
            ds = write_dataset(st, ax.name, _axis_values(ax.values),
                               DatasetMeta(ax.units, (ax.name,), ax.description))
            ds.make_scale(ax.name)
            grid[ax.name] = ds  # hard link: /grid/<name> is the same dataset
            scales[ax.name] = ds
        if res.branch_points is None:
            from ..model.guideway import MAX_BRANCH_POINTS as n_branch
        else:
            n_branch = res.branch_points.shape[-1]
        bp_scale = write_dataset(st, "branch", np.arange(n_branch),
                                 DatasetMeta("1", ("branch",), "branch point index"))
        bp_scale.make_scale("branch")
        scales["branch"] = bp_scale
        n_magnet = [var.data.shape[-1] for var in res.extra.values() if "magnet" in var.dims]
        if n_magnet:  # several magnets: the magnet index as a dimension scale
            m_scale = write_dataset(st, "magnet", np.arange(n_magnet[0]),
                                    DatasetMeta("1", ("magnet",), "magnet index (the order of "
                                                "the magnet_positions attribute)"))
            m_scale.make_scale("magnet")
            scales["magnet"] = m_scale
        n_ds = write_dataset(st, "n_unstable", res.grid(res.n_unstable).astype(np.int8),
                             DatasetMeta("1", dims3, S.N_DESCRIPTION), chunks=one + (nkd, nkp))
        n_ds.attrs["marginal_value"] = -1
        bp = res.branch_points
        if bp is None:
            bp = np.full((res.n_slices, n_branch), np.nan + 0j)
        bp_ds = write_dataset(st, "branch_points", res.grid(bp.astype(np.complex128)),
                              DatasetMeta("1/s", outer_dims + ("branch",), S.BP_DESCRIPTION))
        kpm = res.kp_min if res.kp_min is not None else np.zeros(res.n_slices)
        kpm_ds = write_dataset(st, "kp_min", res.grid(np.asarray(kpm, dtype=float)),
                               DatasetMeta(res.p.units, outer_dims, S.KPMIN_DESCRIPTION))
        datasets = [(n_ds, dims3), (bp_ds, outer_dims + ("branch",)), (kpm_ds, outer_dims)]
        if res.eigenvalues is not None:
            datasets += _write_eigenvalues(st, res, scales, one)
        for name, var in res.extra.items():
            datasets.append((write_dataset(st, name, var.data,
                                           DatasetMeta(var.units, var.dims, var.description)), var.dims))
        for ds, dims in datasets:
            for k, name in enumerate(dims):
                if name in scales:
                    ds.dims[k].attach_scale(scales[name])
        _write_boundaries(f, res)


def _write_eigenvalues(st: h5py.Group, res: SweepResult, scales: dict[str, h5py.Dataset],
                       one: tuple[int, ...]) -> list[tuple[h5py.Dataset, tuple[str, ...]]]:
    from . import sweep as S

    ev = res.eigenvalues
    assert ev is not None
    n_modes = ev.shape[-1]
    nkd, nkp = res.d.size, res.p.size
    dims3 = res.dims
    mode = write_dataset(st, "mode", np.arange(n_modes), DatasetMeta("1", ("mode",), "eigenvalue slot"))
    mode.make_scale("mode")
    scales["mode"] = mode
    eig_ds = write_dataset(st, "eigenvalues", res.grid(np.asarray(ev, dtype=np.complex128)),
                           DatasetMeta("1/s", dims3 + ("mode",), S.EIG_DESCRIPTION),
                           chunks=one + (nkd, nkp, n_modes))
    sa = res.spectral_abscissa if res.spectral_abscissa is not None else S.spectral_abscissa_of(ev)
    sa_ds = write_dataset(st, "spectral_abscissa", res.grid(np.asarray(sa, dtype=float)),
                          DatasetMeta("1/s", dims3, S.SA_DESCRIPTION), chunks=one + (nkd, nkp))
    loc = res.n_located_unstable
    if loc is None:
        loc = np.sum(np.isfinite(ev) & (ev.real > 0), axis=-1)
    loc_ds = write_dataset(st, "n_located_unstable", res.grid(loc.astype(np.int8)),
                           DatasetMeta("1", dims3, S.LOC_DESCRIPTION))
    return [(eig_ds, dims3 + ("mode",)), (sa_ds, dims3), (loc_ds, dims3)]


def _write_boundaries(f: h5py.File, res: SweepResult) -> None:
    from . import sweep as S

    bgroup = f.create_group("boundaries")
    bgroup.attrs["description"] = S.BOUNDARIES_DESCRIPTION + boundaries_note(res)
    units = {"kp": res.p.units, "kd": res.d.units, "omega": "rad/s"}
    for i in range(res.n_slices):
        b = res.boundaries.get(i)
        if b is None:
            continue
        g = bgroup.create_group(str(i))
        for key, value in b.attrs.items():
            g.attrs[key] = value
        for name in _BOUNDARY_CURVE:
            write_dataset(g, name, np.asarray(getattr(b, name), dtype=float),
                          DatasetMeta(units[name], ("sample",)))
        for name, var in b.extra.items():
            write_dataset(g, name, var.data, DatasetMeta(var.units, var.dims, var.description))
