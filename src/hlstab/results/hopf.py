"""Hopf points with their criticality (docs/model.md section 11): `HopfResult` and
`hopf_points`, the config-level entry (``hlstab.hopf_points``, ``hlstab hopf``).

Two kinds of query:

* a line of the gain plane at one speed: ``hopf_points(cfg, v_ratio=1.3, Kp="20 kV/m")``
  (every Hopf point on ``Kp = 20 kV/m``) or ``Kd=...`` (on ``Kd = const``);
* one gain pair along speed: ``hopf_points(cfg, Kp="20 kV/m", Kd="40 kV*s/m")``, over
  the range of the config's ``[sweep] v_ratio`` (finely resolved, root-refined in ``v``).

``amplitude_1k`` is the predicted gap amplitude 1 kV/m (a line of fixed Kd) or
1 kV s/m (a line of fixed Kp, and along speed) into the side where the cycle
exists: the unstable side for a super-critical point (a stable cycle), the
stable side for a sub-critical one (the unstable cycle that bounds the basin).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from collections.abc import Mapping

    import xarray as xr

    from ..config.schema import Config
    from ..linear.hopf import HopfPoints

__all__ = ["BOUNDARY_DATASETS", "HopfResult", "boundary_arrays", "crossing_criticality",
           "hopf_points"]

Float = NDArray[np.float64]

#: speed step (v/c_cr) of the along-speed scan before root refinement in v (161 samples
#: over the published 0.1-2.0)
SPEED_STEP = 1.9 / 160
#: (name, units, description) of the per-point quantities, in JSON order
POINT_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("v_ratio", "1", "speed v / c_cr"),
    ("kp", "V/m", "proportional gain Kp at the Hopf point"),
    ("kd", "V*s/m", "derivative gain Kd at the Hopf point"),
    ("omega", "rad/s", "frequency of the crossing pair s = +-i omega"),
    ("ell", "1/(s*m^2)", "cubic coefficient of the gap amplitude equation dA/dt = mu A + ell A^3"),
    ("criticality", "", "super (ell < 0), sub (ell > 0) or undetermined (null in JSON)"),
    ("dmu_dkp", "1/s/(V/m)", "d(Re lambda)/dKp of the crossing eigenvalue"),
    ("dmu_dkd", "1/s/(V*s/m)", "d(Re lambda)/dKd of the crossing eigenvalue"),
    ("amplitude_1k", "m", "predicted gap amplitude 1 kV/m or 1 kV s/m into the side of the cycle"),
)
_NAMES = {-1: "super", 1: "sub", 0: None}
#: where a keyword override is looked for (scalar parameters first; [sweep] last, for v_ratio)
_SECTIONS = ("magnet", "vehicle", "guideway", "suspension", "control", "numerics", "sweep")


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class HopfResult:
    """Every Hopf point of one query (module docstring), SI units.

    ``query`` is ``"kp"`` (a line of fixed Kp at ``v_ratio``), ``"kd"`` (fixed Kd) or
    ``"speed"`` (fixed Kp and Kd along speed over ``speed_range``).  ``points`` holds
    the arrays of `hlstab.linear.hopf.HopfPoints`; ``amplitude_gain`` names the
    gain of the 1 kV/m or 1 kV s/m step of ``amplitude_1k``.
    """

    query: str
    points: HopfPoints
    v_ratio: Float
    c_cr: float
    R: float
    kp_min: float
    guideway_model: str
    fixed: dict[str, float] = field(default_factory=dict)
    speed_range: tuple[float, float] | None = None

    @property
    def amplitude_gain(self) -> str:
        return "kp" if self.query == "kd" else "kd"

    @property
    def amplitude_1k(self) -> Float:
        """Predicted amplitude (m) 1 kV/m or 1 kV s/m into the side where the cycle exists."""
        return self.points.amplitude_into_cycle(1e3, self.amplitude_gain)

    def __len__(self) -> int:
        return len(self.points)

    # ---- views
    def records(self) -> list[dict[str, Any]]:
        """One dict per point, the keys of `POINT_FIELDS` (NaN as ``None``)."""
        p, amp = self.points, self.amplitude_1k
        out = []
        for k in range(len(p)):
            out.append({
                "v_ratio": _num(self.v_ratio[k]), "kp": _num(p.kp[k]), "kd": _num(p.kd[k]),
                "omega": _num(p.omega[k]), "ell": _num(p.ell[k]),
                "criticality": _NAMES[int(p.criticality[k])],
                "dmu_dkp": _num(p.dmu_dkp[k]), "dmu_dkd": _num(p.dmu_dkd[k]),
                "amplitude_1k": _num(amp[k]),
            })
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``hlstab hopf --json`` (strict JSON: ``None`` where undefined)."""
        step_units = "V/m" if self.amplitude_gain == "kp" else "V*s/m"
        return {
            "points": self.records(),
            "query": self.query,
            "fixed": {k: float(v) for k, v in self.fixed.items()},
            "v_ratio_range": list(self.speed_range) if self.speed_range else None,
            "amplitude_step": {"gain": self.amplitude_gain, "value": 1000.0, "units": step_units},
            "R": self.R, "c_cr": self.c_cr, "kp_min": self.kp_min,
            "guideway_model": self.guideway_model,
            "units": {name: unit for name, unit, _ in POINT_FIELDS},
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def lines(self) -> list[str]:
        """One readable line per point (kV/m, kV s/m, rad/s and Hz, ell, super/sub, amplitude)."""
        unit = "kV/m" if self.amplitude_gain == "kp" else "kV s/m"
        out = []
        for r in self.records():
            kind = {"super": "super-critical", "sub": "sub-critical"}.get(str(r["criticality"]),
                                                                         "undetermined")
            amp = r["amplitude_1k"]
            side = "stable cycle" if r["criticality"] == "super" else "unstable cycle"
            amp_txt = f"{1e3 * amp:.3g} mm 1 {unit} past ({side})" if amp is not None else "-"
            ell = "nan" if r["ell"] is None else f"{r['ell']:.4g}"
            out.append(
                f"v/c_cr = {r['v_ratio']:.4f}  Kp = {r['kp'] / 1e3:.4f} kV/m  "
                f"Kd = {r['kd'] / 1e3:.4f} kV s/m  omega = {r['omega']:.4g} rad/s "
                f"({r['omega'] / (2 * math.pi):.4g} Hz)  ell = {ell} 1/(s m^2)  {kind}  "
                f"amplitude {amp_txt}"
            )
        return out

    def summary(self) -> str:
        """A header naming the query and R, then one line per point."""
        if self.query == "speed":
            lo, hi = self.speed_range or (math.nan, math.nan)
            head = (f"Hopf crossings of Kp = {self.fixed['kp'] / 1e3:g} kV/m, "
                    f"Kd = {self.fixed['kd'] / 1e3:g} kV s/m along v/c_cr = {lo:g}-{hi:g}")
        else:
            name, unit, scale = ("Kp", "kV/m", 1e3) if self.query == "kp" else ("Kd", "kV s/m", 1e3)
            head = (f"Hopf points on {name} = {self.fixed[self.query] / scale:g} {unit} at "
                    f"v/c_cr = {float(self.fixed['v_ratio']):g}")
        head += f" ({self.guideway_model} guideway, R = {self.R:g} ohm): {len(self)} point(s)"
        return "\n".join([head, *self.lines()])

    def to_xarray(self) -> xr.Dataset:
        """The points as an `xarray.Dataset` along dim ``point`` (units in attrs)."""
        import xarray as xr

        p = self.points
        data = {"v_ratio": self.v_ratio, "kp": p.kp, "kd": p.kd, "omega": p.omega, "ell": p.ell,
                "criticality": p.criticality.astype(np.int8), "dmu_dkp": p.dmu_dkp,
                "dmu_dkd": p.dmu_dkd, "amplitude_1k": self.amplitude_1k}
        units = {name: unit for name, unit, _ in POINT_FIELDS}
        desc = {name: d for name, _, d in POINT_FIELDS}
        desc["criticality"] = "-1 super-critical, +1 sub-critical, 0 undetermined"
        ds = xr.Dataset({k: ("point", np.asarray(v)) for k, v in data.items()})
        for k in ds.data_vars:
            ds[k].attrs.update(units=units[str(k)], description=desc[str(k)])
        ds.attrs.update(query=self.query, R=self.R, c_cr=self.c_cr, kp_min=self.kp_min,
                        guideway_model=self.guideway_model, amplitude_gain=self.amplitude_gain)
        return ds


# --------------------------------------------------------------------------- computing


def _gain(name: str, value: Any, unit: str) -> float:
    from ..api import ParameterError
    from ..config.units import UnitError, to_si

    try:
        return to_si(value, unit)
    except UnitError as exc:
        raise ParameterError(f"{name}: {exc}") from None


def hopf_points(config: Config | str | Path | Mapping[str, Any] | None = None, *,
                v_ratio: float | None = None, Kp: Any = None, Kd: Any = None,
                v_range: tuple[float, float] | None = None, **overrides: Any) -> HopfResult:
    """Every Hopf point of a line of the gain plane, or of one gain pair along speed.

    ``v_ratio`` with one of ``Kp`` (V/m or a string with units) or ``Kd``: the line at that
    speed.  ``Kp`` and ``Kd`` without ``v_ratio``: along speed over the range of
    ``[sweep] v_ratio``.  Other keyword overrides as in `hlstab.stability_map`
    (``R=8``, ``EI="30e6 kN*m^2"``, ``guideway_model="lumped"`` ...).  ``v_range=(lo, hi)``
    replaces the range of the scan along speed.  Raises `hlstab.ParameterError`.
    """
    from ..api import ParameterError, with_overrides
    from ..linear.hopf import MagnetOnGuideway, NotApplicableError
    from ..model.bridge import build_model

    cfg = with_overrides(config, overrides, _SECTIONS)
    kp = None if Kp is None else _gain("Kp", Kp, "V/m")
    kd = None if Kd is None else _gain("Kd", Kd, "V*s/m")
    model = build_model(cfg)
    try:
        m = MagnetOnGuideway.from_model(model, 0.0)
    except NotApplicableError as exc:
        raise ParameterError(f"[suspension] kind: {exc}") from None
    common = {"c_cr": model.critical_speed, "R": model.suspension.R,
              "kp_min": model.suspension.Kp_min, "guideway_model": cfg.guideway.model}
    if v_ratio is not None:
        if isinstance(v_ratio, bool) or not isinstance(v_ratio, int | float) or not v_ratio >= 0:
            raise ParameterError(f"v_ratio: must be a number >= 0, got {v_ratio!r}")
        if (kp is None) == (kd is None):
            raise ParameterError("Kp, Kd: with v_ratio give exactly one of them (the line of "
                                 "fixed Kp or of fixed Kd)")
        return _line(m.at_speed(model.speed(v_ratio)), float(v_ratio), kp, kd, common)
    if kp is None or kd is None:
        raise ParameterError("v_ratio: give v_ratio with Kp or Kd (a line of the gain plane), "
                             "or both Kp and Kd without v_ratio (along speed)")
    speeds = cfg.sweep.v_ratio.array if v_range is None else np.asarray(v_range, dtype=float)
    lo, hi = float(speeds.min()), float(speeds.max())
    if lo < 0:
        raise ParameterError(f"v_range: speeds must be >= 0, got {lo:g}")
    if not hi > lo:
        raise ParameterError(f"v_ratio: [sweep] v_ratio (or v_range) is the single speed {lo:g}; "
                             "the scan along speed needs a range")
    return _along_speed(m, model.critical_speed, (lo, hi), (kp, kd), common)


def _line(m: Any, v_ratio: float, kp: float | None, kd: float | None,
          common: dict[str, Any]) -> HopfResult:
    from ..linear.hopf import hopf_on_line

    pts = hopf_on_line(m, kp=kp, kd=kd)
    query = "kp" if kp is not None else "kd"
    fixed = {"v_ratio": v_ratio, query: float(kp if kp is not None else kd)}  # type: ignore[arg-type]
    return HopfResult(query=query, points=pts, v_ratio=np.full(len(pts), v_ratio), fixed=fixed,
                      **common)


def _along_speed(m: Any, c_cr: float, span: tuple[float, float], gains: tuple[float, float],
                 common: dict[str, Any]) -> HopfResult:
    from ..linear.hopf import speed_crossings

    n = max(11, int(np.ceil((span[1] - span[0]) / SPEED_STEP)) + 1)
    grid = np.linspace(span[0], span[1], n) * c_cr
    pts = speed_crossings(m, grid, gains[0], gains[1])
    order = np.argsort(pts.v)
    pts = pts.take(order)
    return HopfResult(query="speed", points=pts, v_ratio=pts.v / c_cr,
                      fixed={"kp": gains[0], "kd": gains[1]}, speed_range=span, **common)


# --------------------------------------------------------------------------- sweep files

#: (name, units, dims, description) of the Hopf datasets of /boundaries/<i>
BOUNDARY_DATASETS: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    ("ell", "1/(s*m^2)", ("sample",),
     "Hopf cubic coefficient ell = Re(c1)/4 of dA/dt = mu A + ell A^3 at each boundary sample "
     "(docs/model.md section 11); NaN where omega = 0 or undefined"),
    ("criticality", "1", ("sample",),
     "Hopf criticality: -1 super-critical (ell < 0), +1 sub-critical (ell > 0), 0 undetermined "
     "(separator rows, near a zero-Hopf point, ell not finite)"),
    ("bautin_kp", "V/m", ("bautin",), "Kp of the Bautin points (ell = 0 along the curve)"),
    ("bautin_kd", "V*s/m", ("bautin",), "Kd of the Bautin points (ell = 0 along the curve)"),
    ("bautin_omega", "rad/s", ("bautin",), "omega of the Bautin points (ell = 0 along the curve)"),
)


def boundary_arrays(
    ell: Any, criticality: Any, bautin: Any
) -> dict[str, tuple[Any, str, tuple[str, ...], str]]:
    """``name -> (data, units, dims, description)`` of the Hopf datasets of one slice's
    boundary group (from `hlstab.linear.plane.SliceResult`'s ``boundary_ell``,
    ``boundary_criticality`` and ``bautin``)."""
    b = np.asarray(bautin, dtype=float).reshape(-1, 3)
    data = {"ell": np.asarray(ell, dtype=float), "criticality": np.asarray(criticality, np.int8),
            "bautin_kp": b[:, 0], "bautin_kd": b[:, 1], "bautin_omega": b[:, 2]}
    return {name: (data[name], units, dims, desc) for name, units, dims, desc in BOUNDARY_DATASETS}


def crossing_criticality(data: Any, v_ratio: float) -> str | None:
    """``"super"``/``"sub"`` of a Hopf crossing at ``v_ratio`` of a speed sweep at one gain pair,
    read from the file: the criticality of the boundary sample nearest to the gain pair
    (relative gain distance) in the two slices around ``v_ratio``; ``None`` if the file has
    no criticality there, it is undetermined, or the two slices disagree (a Bautin point
    nearby).  Reading only: the criticality was computed by the sweep."""
    v = np.asarray(data.v_ratio, dtype=float)
    kp0, kd0 = float(data.kp[0]), float(data.kd[0])
    sp, sd = max(abs(kp0), 1.0), max(abs(kd0), 1.0)
    hi = int(np.searchsorted(v, v_ratio))
    found = set()
    for i in (hi - 1, hi):
        b = data.boundaries.get(i) if 0 <= i < v.size else None
        if b is None or "criticality" not in b.extra:
            continue
        crit = np.asarray(b.extra["criticality"].data, dtype=int)
        dist = np.hypot((b.kp - kp0) / sp, (b.kd - kd0) / sd)
        dist = np.where(np.isfinite(dist) & (b.omega > 0), dist, np.inf)
        if np.isfinite(dist).any():
            found.add(int(crit[int(np.argmin(dist))]))
    if len(found) != 1:
        return None
    return _NAMES[found.pop()]
