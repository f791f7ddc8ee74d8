"""Results as `xarray.Dataset` objects (coordinates and ``units`` attributes)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # pragma: no cover - typing only
    import xarray

    from .sweep import SweepResult

__all__ = ["sweep_dataset"]


def _plain(value: Any) -> Any:
    """An attribute value netCDF can store (bool as int)."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    return value


def sweep_dataset(res: SweepResult) -> xarray.Dataset:
    """The arrays of ``res`` with its axes as coordinates (see `SweepResult.to_xarray`)."""
    import xarray as xr

    from . import sweep as S

    dims = res.dims
    outer = res.outer_axes
    coords: dict[str, Any] = {}
    for ax in (*res.outer, res.d, res.p):
        values = ax.values.astype(str) if ax.is_text else ax.values
        coords[ax.name] = (ax.name, values, {"units": ax.units, "description": ax.description})
    data: dict[str, Any] = {
        "n_unstable": (dims, res.grid(res.n_unstable), {"units": "1", "description":
                                                         S.N_DESCRIPTION}),
    }
    per_point = (("spectral_abscissa", "1/s", S.SA_DESCRIPTION),
                 ("n_located_unstable", "1", S.LOC_DESCRIPTION))
    for name, units, desc in per_point:
        a = getattr(res, name)
        if a is not None:
            data[name] = (dims, res.grid(a), {"units": units, "description": desc})
    if res.eigenvalues is not None:
        coords["mode"] = ("mode", np.arange(res.eigenvalues.shape[-1]), {"units": "1"})
        data["eigenvalues"] = ((*dims, "mode"), res.grid(res.eigenvalues),
                               {"units": "1/s", "description": S.EIG_DESCRIPTION})
    if res.kp_min is not None:
        data["kp_min"] = (outer, res.grid(res.kp_min), {"units": res.p.units,
                                                         "description": S.KPMIN_DESCRIPTION})
    if res.branch_points is not None:
        coords["branch"] = ("branch", np.arange(res.branch_points.shape[-1]), {"units": "1"})
        data["branch_points"] = ((*outer, "branch"), res.grid(res.branch_points),
                                 {"units": "1/s", "description": S.BP_DESCRIPTION})
    for name, var in res.extra.items():
        data[name] = (var.dims, var.data, {"units": var.units, "description": var.description})
    if res.n_magnets > 1:  # several magnets: the magnet index and where each one sits
        coords["magnet"] = ("magnet", np.arange(res.n_magnets), {"units": "1", "description":
                                                                 "magnet index"})
        coords["magnet_position"] = ("magnet", res.magnet_positions, {
            "units": "m", "description": "position along the vehicle (ahead positive)"})
    attrs = {k: _plain(v) for k, v in res.attrs.items()}
    if "R" in outer:  # the resistance actually used: the axis's, not the config's base value
        values = np.unique(res.coord("R").astype(float))
        if values.size == 1:
            attrs["R"] = float(values[0])
        else:
            del attrs["R"]
    attrs["title"] = res.summary()
    curves = boundary_variables(res)
    data.update(curves)
    for dim, what in (("boundary_sample", "sample index along each slice's boundary curve"),
                      ("bautin", "index of the Bautin point of each slice")):
        sizes = [v[1].shape[-1] for v in curves.values() if v[0][-1] == dim]
        if sizes:
            coords[dim] = (dim, np.arange(sizes[0]), {"units": "1", "description": what})
    return xr.Dataset(data, coords=coords, attrs=attrs)


#: (name in the dataset, name in /boundaries/<i>, units, description) of the boundary curves
BOUNDARY_VARIABLES: tuple[tuple[str, str, str, str], ...] = (
    ("boundary_kp", "kp", "V/m", "Kp along the D-decomposition curve (NaN: a break, or past "
     "the end of this slice's curve)"),
    ("boundary_kd", "kd", "V*s/m", "Kd along the D-decomposition curve"),
    ("boundary_omega", "omega", "rad/s", "frequency of the curve's crossing s = i omega"),
    ("boundary_ell", "ell", "1/(s*m^2)", "Hopf cubic coefficient ell = Re(c1)/4 of dA/dt = mu A "
     "+ ell A^3 at each boundary sample (docs/model.md section 11)"),
    ("boundary_criticality", "criticality", "1", "Hopf criticality along the curve: -1 "
     "super-critical, +1 sub-critical, 0 undetermined (also past the curve's end)"),
    ("boundary_curve", "curve", "1", "several magnets: which of the N curves the sample is on "
     "(-1: a break, or past the end of this slice's curve)"),
)
#: the integer codes along the curves and their fill past a curve's end
CODES = {"criticality": 0, "curve": -1}
#: the Bautin points (ell = 0 along a curve): dataset name, group name, units, description
BAUTIN_VARIABLES: tuple[tuple[str, str, str, str], ...] = (
    ("bautin_kp", "bautin_kp", "V/m", "Kp of the Bautin points (ell = 0 along the curve; NaN: "
     "no further point)"),
    ("bautin_kd", "bautin_kd", "V*s/m", "Kd of the Bautin points"),
    ("bautin_omega", "bautin_omega", "rad/s", "omega of the Bautin points"),
)


def _padded(curves: list[NDArray[Any] | None], n_slices: int, dtype: Any, fill: Any) -> Any:
    width = max([0, *(c.size for c in curves if c is not None)])
    out = np.full((n_slices, width), fill, dtype=dtype)
    for i, c in enumerate(curves):
        if c is not None:
            out[i, : c.size] = c
    return out


def boundary_variables(res: SweepResult) -> dict[str, Any]:
    """The boundary curves of every slice with their Hopf criticality, ``ell`` and Bautin
    points, padded along ``boundary_sample`` and ``bautin`` (the curves differ in length):
    ``boundary_length`` gives each slice's number of samples.  Empty without boundaries."""
    if not res.boundaries:
        return {}
    outer = res.outer_axes
    n = res.n_slices
    found = [res.boundaries.get(i) for i in range(n)]
    out: dict[str, Any] = {}
    lengths = np.array([0 if b is None else b.kp.size for b in found], dtype=np.int64)
    out["boundary_length"] = (outer, res.grid(lengths), {
        "units": "1", "description": "number of samples of each slice's boundary curve"})
    for name, key, units, desc in BOUNDARY_VARIABLES:
        curves: list[NDArray[Any] | None] = []
        for b in found:
            if b is None:
                curves.append(None)
            elif key in ("kp", "kd", "omega"):
                curves.append(np.asarray(getattr(b, key)))
            else:
                curves.append(np.asarray(b.extra[key].data) if key in b.extra else None)
        if all(c is None for c in curves):
            continue
        if key in CODES:
            arr = _padded(curves, n, np.int8, CODES[key])
        else:
            arr = _padded(curves, n, float, np.nan)
        out[name] = ((*outer, "boundary_sample"), res.grid(arr), {"units": units,
                                                                   "description": desc})
    for name, key, units, desc in BAUTIN_VARIABLES:
        curves = [None if b is None or key not in b.extra else np.asarray(b.extra[key].data)
                  for b in found]
        if all(c is None for c in curves):
            continue
        out[name] = ((*outer, "bautin"), res.grid(_padded(curves, n, float, np.nan)),
                     {"units": units, "description": desc})
    return out
