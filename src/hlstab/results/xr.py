"""Results as `xarray.Dataset` objects (coordinates and ``units`` attributes)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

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
    attrs = {k: _plain(v) for k, v in res.attrs.items()}
    return xr.Dataset(data, coords=coords, attrs=attrs)
