"""Hopf points with their criticality (docs/model.md section 11): `HopfResult`, the result
of `hlstab.hopf_points` and ``hlstab hopf`` (``kind = "hopf"`` files, on the protocol of
`hlstab.results.protocol`).

Two kinds of query:

* a line of the gain plane at one speed: ``hopf_points(cfg, v_ratio=1.3, Kp="20 kV/m")``
  (every Hopf point on ``Kp = 20 kV/m``) or ``Kd=...`` (on ``Kd = const``);
* one gain pair along speed: ``hopf_points(cfg, Kp="20 kV/m", Kd="40 kV*s/m")``, over
  the range of the config's ``[sweep] v_ratio`` (finely resolved, root-refined in ``v``).

``amplitude_1k`` is the predicted gap amplitude 1 kV/m (a line of fixed Kd) or
1 kV s/m (a line of fixed Kp, and along speed) into the side where the cycle
exists: the unstable side for a super-critical point (a stable cycle), the
stable side for a sub-critical one (the unstable cycle that bounds the basin).
``n_other_unstable`` counts the eigenvalues in ``Re s > 0`` besides the crossing pair
(docs/model.md section 7): where it is positive the equilibrium is unstable on both
sides and the cycle is not stable, whatever ``ell`` says.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.figure import Figure

    from ..linear.hopf import HopfPoints

__all__ = ["BOUNDARY_DATASETS", "POINT_FIELDS", "QUERIES", "HopfResult", "boundary_arrays"]

Float = NDArray[np.float64]

#: the queries: a line of fixed Kp, of fixed Kd, or one gain pair along speed
QUERIES = ("kp", "kd", "speed")
#: (name, units, description) of the per-point quantities, in JSON order
POINT_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("v_ratio", "1", "speed v / c_cr"),
    ("kp", "V/m", "proportional gain Kp at the Hopf point"),
    ("kd", "V*s/m", "derivative gain Kd at the Hopf point"),
    ("omega", "rad/s", "frequency of the crossing pair s = +-i omega"),
    ("ell", "1/(s*m^2)", "cubic coefficient of the gap amplitude equation dA/dt = mu A + ell A^3"),
    ("criticality", "1", "super (ell < 0), sub (ell > 0) or undetermined (null in JSON)"),
    ("n_other_unstable", "1", "eigenvalues in Re s > 0 besides the crossing pair (-1: not "
     "certified); > 0: the equilibrium is unstable on both sides, the cycle is not stable"),
    ("dmu_dkp", "1/s/(V/m)", "d(Re lambda)/dKp of the crossing eigenvalue"),
    ("dmu_dkd", "1/s/(V*s/m)", "d(Re lambda)/dKd of the crossing eigenvalue"),
    ("amplitude_1k", "m", "predicted gap amplitude 1 kV/m or 1 kV s/m into the side of the cycle"),
)
_NAMES = {-1: "super", 1: "sub", 0: None}


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class HopfResult:
    """Every Hopf point of one query (module docstring), SI units.

    ``query`` is ``"kp"`` (a line of fixed Kp at ``v_ratio``), ``"kd"`` (fixed Kd) or
    ``"speed"`` (fixed Kp and Kd along speed over ``speed_range``).  ``points`` holds
    the arrays of `hlstab.linear.hopf.HopfPoints`; ``n_other_unstable`` the count of
    further unstable eigenvalues at each point (-1 not certified); ``amplitude_gain``
    names the gain of the 1 kV/m or 1 kV s/m step of ``amplitude_1k``.  ``overrides``
    are the keyword overrides of the call (name -> value as given, shown in the summary);
    ``provenance`` the root attributes of the file (config, versions, time).
    """

    kind: ClassVar[str] = "hopf"

    query: str
    points: HopfPoints
    v_ratio: Float
    c_cr: float
    R: float
    kp_min: float
    guideway_model: str
    fixed: dict[str, float] = field(default_factory=dict)
    speed_range: tuple[float, float] | None = None
    n_other_unstable: NDArray[np.int8] | None = None
    overrides: dict[str, str] = field(default_factory=dict)
    provenance: dict[str, str] = field(default_factory=dict, repr=False)
    source: str = "hopf_points"
    #: several magnets (docs/model.md section 14): their positions (m) and body, and each
    #: point's gap null vector ``(n, N)`` (largest component 1; ``ell`` is for the largest
    #: gap amplitude); empty / None for one magnet
    magnets: tuple[float, ...] = ()
    body: str = ""
    gap_shape: NDArray[np.complex128] | None = None

    def __post_init__(self) -> None:
        if self.n_other_unstable is None:
            self.n_other_unstable = np.full(len(self.points), -1, dtype=np.int8)
        self.magnets = tuple(float(x) for x in self.magnets)
        if len(self.magnets) > 1:
            shape = (len(self.points), len(self.magnets))
            if self.gap_shape is None or np.shape(self.gap_shape) != shape:
                raise ValueError(f"gap_shape: several magnets need the gap null vectors of "
                                 f"shape {shape}")

    @property
    def n_magnets(self) -> int:
        """The number of magnets (1: the single magnet of section 11)."""
        return max(1, len(self.magnets))

    @property
    def others(self) -> NDArray[np.int8]:
        """``n_other_unstable`` as an array (``-1`` where not certified)."""
        assert self.n_other_unstable is not None
        return self.n_other_unstable

    @property
    def amplitude_gain(self) -> str:
        return "kp" if self.query == "kd" else "kd"

    @property
    def amplitude_1k(self) -> Float:
        """Predicted amplitude (m) 1 kV/m or 1 kV s/m into the side where the cycle exists."""
        return self.points.amplitude_into_cycle(1e3, self.amplitude_gain)

    def __len__(self) -> int:
        return len(self.points)

    def __repr__(self) -> str:
        crit = self.points.criticality
        return (f"HopfResult(query={self.query!r}, {len(self)} point(s): "
                f"{int(np.sum(crit == -1))} super, {int(np.sum(crit == 1))} sub, "
                f"{int(np.sum(crit == 0))} undetermined; {self.guideway_model} guideway, "
                f"R = {self.R:g} ohm)")

    # ---- views
    def records(self) -> list[dict[str, Any]]:
        """One dict per point, the keys of `POINT_FIELDS` (NaN as ``None``); several magnets
        add ``gap_ratio``, each magnet's gap amplitude over the largest."""
        p, amp, others = self.points, self.amplitude_1k, self.others
        out: list[dict[str, Any]] = []
        for k in range(len(p)):
            out.append({
                "v_ratio": _num(self.v_ratio[k]), "kp": _num(p.kp[k]), "kd": _num(p.kd[k]),
                "omega": _num(p.omega[k]), "ell": _num(p.ell[k]),
                "criticality": _NAMES[int(p.criticality[k])],
                "n_other_unstable": None if others[k] < 0 else int(others[k]),
                "dmu_dkp": _num(p.dmu_dkp[k]), "dmu_dkd": _num(p.dmu_dkd[k]),
                "amplitude_1k": _num(amp[k]),
            })
            if self.n_magnets > 1:
                assert self.gap_shape is not None
                out[-1]["gap_ratio"] = [_num(x) for x in np.abs(self.gap_shape[k])]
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
            "overrides": dict(self.overrides),
            "units": {name: unit for name, unit, _ in POINT_FIELDS},
            **({"magnets": list(self.magnets), "body": self.body}
               if self.n_magnets > 1 else {}),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def lines(self) -> list[str]:
        """One readable line per point (kV/m, kV s/m, rad/s and Hz, ell, super/sub, amplitude,
        and the other unstable eigenvalues where there are any)."""
        unit = "kV/m" if self.amplitude_gain == "kp" else "kV s/m"
        out = []
        for r in self.records():
            kind = {"super": "super-critical", "sub": "sub-critical"}.get(str(r["criticality"]),
                                                                         "undetermined")
            others = r["n_other_unstable"]
            amp = r["amplitude_1k"]
            if others is None:
                side = "stability of the cycle not certified"
            elif others > 0:
                side = "unstable cycle"
            else:
                side = "stable cycle" if r["criticality"] == "super" else "unstable cycle"
            amp_txt = f"{1e3 * amp:.3g} mm 1 {unit} past ({side})" if amp is not None else "-"
            ell = "nan" if r["ell"] is None else f"{r['ell']:.4g}"
            line = (
                f"v/c_cr = {r['v_ratio']:.4f}  Kp = {r['kp'] / 1e3:.4f} kV/m  "
                f"Kd = {r['kd'] / 1e3:.4f} kV s/m  omega = {r['omega']:.4g} rad/s "
                f"({r['omega'] / (2 * math.pi):.4g} Hz)  ell = {ell} 1/(s m^2)  {kind}  "
                f"amplitude {amp_txt}"
            )
            if others is not None and others > 0:
                line += (f"  [{others} other unstable eigenvalue(s): the equilibrium is unstable "
                         "on both sides, the cycle is not stable]")
            elif others is None:
                line += "  [other eigenvalues not certified]"
            if "gap_ratio" in r:
                ratio = ", ".join("nan" if x is None else f"{x:.3g}" for x in r["gap_ratio"])
                line += f"  gaps {ratio}"
            out.append(line)
        return out

    def title(self) -> str:
        """The header: the query, the guideway model, R and the overrides used."""
        if self.query == "speed":
            lo, hi = self.speed_range or (math.nan, math.nan)
            head = (f"Hopf crossings of Kp = {self.fixed['kp'] / 1e3:g} kV/m, "
                    f"Kd = {self.fixed['kd'] / 1e3:g} kV s/m along v/c_cr = {lo:g}-{hi:g}")
        else:
            name, unit, scale = ("Kp", "kV/m", 1e3) if self.query == "kp" else ("Kd", "kV s/m", 1e3)
            head = (f"Hopf points on {name} = {self.fixed[self.query] / scale:g} {unit} at "
                    f"v/c_cr = {float(self.fixed['v_ratio']):g}")
        head += f" ({self.guideway_model} guideway, R = {self.R:g} ohm"
        if self.n_magnets > 1:
            where = ", ".join(f"{x:g}" for x in self.magnets)
            head += (f"; {self.n_magnets} magnets ({self.body}) at {where} m, ell for the "
                     "largest gap amplitude")
        shown = {k: v for k, v in self.overrides.items() if k not in ("R", "guideway_model")}
        if shown:
            head += "; " + ", ".join(f"{k} = {v}" for k, v in shown.items())
        return head + ")"

    def summary(self) -> str:
        """The header (`title`), then one line per point."""
        return "\n".join([f"{self.title()}: {len(self)} point(s)", *self.lines()])

    def to_xarray(self) -> xr.Dataset:
        """The points as an `xarray.Dataset` along dim ``point`` (coordinate: the point's
        index 0..n-1; units and descriptions in attrs)."""
        import xarray as xr

        p = self.points
        data = {"v_ratio": self.v_ratio, "kp": p.kp, "kd": p.kd, "omega": p.omega, "ell": p.ell,
                "criticality": p.criticality.astype(np.int8),
                "n_other_unstable": self.others.astype(np.int8), "dmu_dkp": p.dmu_dkp,
                "dmu_dkd": p.dmu_dkd, "amplitude_1k": self.amplitude_1k}
        units = {name: unit for name, unit, _ in POINT_FIELDS}
        desc = {name: d for name, _, d in POINT_FIELDS}
        desc["criticality"] = "-1 super-critical, +1 sub-critical, 0 undetermined"
        ds = xr.Dataset({k: ("point", np.asarray(v)) for k, v in data.items()},
                        coords={"point": np.arange(len(self), dtype=np.int64)})
        ds["point"].attrs.update(units="1", description="index of the Hopf point, in the order "
                                 "of the query (along the free gain or along speed)")
        for k in ds.data_vars:
            ds[k].attrs.update(units=units[str(k)], description=desc[str(k)])
        if self.n_magnets > 1:  # several magnets: each point's gap pattern along dim magnet
            ds = ds.assign_coords(magnet=("magnet", np.arange(self.n_magnets, dtype=np.int64)))
            ds["position"] = ("magnet", np.asarray(self.magnets, dtype=float))
            ds["position"].attrs.update(units="m", description="magnet position along the "
                                        "vehicle (ahead positive)")
            ds["gap_shape"] = (("point", "magnet"), np.asarray(self.gap_shape))
            ds["gap_shape"].attrs.update(units="1", description="gap null vector of each point "
                                         "(largest component 1; ell is for that gap)")
            ds.attrs["body"] = self.body
        ds.attrs.update(query=self.query, R=self.R, c_cr=self.c_cr, kp_min=self.kp_min,
                        guideway_model=self.guideway_model, amplitude_gain=self.amplitude_gain,
                        fixed=json.dumps(self.fixed), overrides=json.dumps(self.overrides),
                        title=self.title())
        return ds

    # ---- the protocol: file, chart
    def to_hdf5(self, path: str | Path) -> Path:
        """Write the ``kind = "hopf"`` file atomically (`hlstab.results.hopffile`)."""
        from .hopffile import write_hopf_file

        return write_hopf_file(self, Path(path))

    @classmethod
    def from_hdf5(cls, path: str | Path) -> HopfResult:
        """Read (and validate) a ``kind = "hopf"`` file; a `hlstab.errors.UserError` naming the
        file and the problem otherwise."""
        from .hopffile import read_hopf_file

        return read_hopf_file(Path(path))

    def plot(self, **options: Any) -> Figure:
        """The criticality along the crossings (`hlstab.plot.hopf.hopf_figure`): ``ell`` of each
        point against the free gain (or the speed), marked by criticality, hollow where the
        equilibrium has other unstable eigenvalues.  No options."""
        from ..plot.hopf import hopf_figure
        from ..plot.options import OptionError, opt
        from ..plot.style import style

        if any(v is not None for v in options.values()):
            name = next(k for k, v in options.items() if v is not None)
            raise OptionError(f"{opt(name)} does not apply to a Hopf file (its chart has no "
                              "options)")
        x_name = {"kp": "kd", "kd": "kp", "speed": "v_ratio"}[self.query]
        x = {"kd": self.points.kd, "kp": self.points.kp, "v_ratio": self.v_ratio}[x_name]
        with style():
            return hopf_figure((x_name, x), self.points.ell, self.points.criticality, self.others,
                               self.title())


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
