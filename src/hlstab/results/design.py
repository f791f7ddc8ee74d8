"""Gain-design files (``kind = "design"``) and `DesignResult` (docs/model.md section 13).

Layout (every dataset with ``units``, ``dims``, ``description`` and dimension scales, so
``xarray.open_dataset(path, group="design", engine="h5netcdf")`` reads it):

* ``/design/v_ratio``, ``kd`` (V s/m), ``kp`` (V/m): the axes (the ``[sweep]`` speeds and
  gain grid);
* over ``(v_ratio, kd, kp)``: ``critical_closing``, ``critical_opening`` (m; NaN where not
  searched: the pair failed the linear test or an earlier speed; a value equal to the
  disturbance is the screen's rung, from which the run failed), ``outcome_closing``,
  ``outcome_opening`` (int8, the basin's codes: -1 not computed, 0-4 ``decays limit_cycle
  collision lost unsettled``), ``decay_rate`` (1/s, minus the spectral abscissa) and
  ``n_unstable`` (int8, -1 marginal);
* over ``(kd, kp)``: ``linear_ok`` and ``region`` (int8 0/1: the linear test at every
  speed; every requirement), ``worst_decay_rate`` (1/s) and ``worst_critical`` (m; NaN
  where not computed, ``+inf`` beyond ``max_offset``);
* root attributes: provenance (`hlstab.results.io.provenance`: the resolved config,
  overrides, versions, time), ``disturbance`` (m), ``decay_margin`` (1/s), ``tolerance``
  (m), ``recommended_kp``, ``recommended_kd`` (SI, NaN without one), ``recommended_index``
  (``[Kd index, Kp index]``, ``[-1, -1]`` without one), ``failure`` (JSON: ``null`` or the
  first requirement that fails, its speed and message) and ``attribute_units``.

The reader refuses anything else (a missing or extra dataset, a shape, dtype or code out
of place, a recommendation outside the region) in one line naming the file and the field.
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

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

__all__ = ["AXES", "PLANE_ARRAYS", "SPEED_ARRAYS", "DesignResult", "read_design_file"]

Float = NDArray[np.float64]
#: the axes: name -> (units, description)
AXES: dict[str, tuple[str, str]] = {
    "v_ratio": ("1", "speed v / c_cr (the [sweep] speeds)"),
    "kd": ("V*s/m", "derivative gain Kd"),
    "kp": ("V/m", "proportional gain Kp"),
}
SPEED_DIMS = ("v_ratio", "kd", "kp")
PLANE_DIMS = ("kd", "kp")
#: arrays over (v_ratio, kd, kp): name -> (units, dtype kind, description)
SPEED_ARRAYS: dict[str, tuple[str, str, str]] = {
    "critical_closing": ("m", "f", "critical gap closing offset at this speed (nan: not searched; "
                         "equal to the disturbance: failed from it; inf: returns from max_offset)"),
    "critical_opening": ("m", "f", "critical gap opening offset at this speed (as critical_closing)"),
    "outcome_closing": ("1", "i", "end state of the run from the critical closing offset"),
    "outcome_opening": ("1", "i", "end state of the run from the critical opening offset"),
    "decay_rate": ("1/s", "f", "linear decay rate: minus the spectral abscissa"),
    "n_unstable": ("1", "i", "number of eigenvalues with Re s > 0 (argument principle); -1 = "
                   "marginal"),
}
#: arrays over (kd, kp)
PLANE_ARRAYS: dict[str, tuple[str, str, str]] = {
    "linear_ok": ("1", "b", "1 where the pair is linearly stable with a decay rate above "
                  "decay_margin at every speed"),
    "region": ("1", "b", "1 where the pair meets every requirement at every speed"),
    "worst_decay_rate": ("1/s", "f", "smallest decay rate over the speeds (nan: fails the linear "
                         "test)"),
    "worst_critical": ("m", "f", "smallest critical offset (closing, opening) over the speeds "
                       "(nan: not computed; inf: beyond max_offset)"),
}
ATTRIBUTE_UNITS = {"disturbance": "m", "decay_margin": "1/s", "tolerance": "m",
                   "recommended_kp": "V/m", "recommended_kd": "V*s/m"}
ROOT_ATTRIBUTES = ("disturbance", "decay_margin", "tolerance", "recommended_kp", "recommended_kd",
                   "recommended_index", "failure", "config", "hlstab_version", "created")


@dataclass
class DesignResult:
    """The gain design over ``v_ratio``: per pair (``Kd x Kp``) whether it passes the linear
    test at every speed (``linear_ok``) and all requirements (``region``), its worst-case
    decay rate (1/s) and critical offset (m; NaN where not computed, an upper bound where it
    failed), per speed its critical offsets, their outcomes, decay rates and counts, the
    recommended pair (``(Kd index, Kp index)``) or the first requirement that fails
    (``failure``); ``attrs``: the file's root attributes (provenance included)."""

    kind: ClassVar[str] = "design"
    v_ratio: Float
    kp: Float
    kd: Float
    disturbance: float
    decay_margin: float
    linear_ok: NDArray[np.bool_]
    region: NDArray[np.bool_]
    worst_decay_rate: Float
    worst_critical: Float
    critical: dict[str, Float] = field(default_factory=dict)  # (speed, Kd, Kp) per direction
    decay_rate: Float | None = None  # (speed, Kd, Kp)
    recommended: tuple[int, int] | None = None  # (Kd index, Kp index)
    failure: dict[str, Any] | None = None
    tolerance: float = math.nan
    outcome: dict[str, NDArray[np.int8]] = field(default_factory=dict)  # (speed, Kd, Kp)
    n_unstable: NDArray[np.int8] | None = None  # (speed, Kd, Kp)
    attrs: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def pair(self) -> tuple[float, float] | None:
        """The recommended ``(Kp, Kd)`` (SI), or ``None``."""
        if self.recommended is None:
            return None
        j, i = self.recommended
        return float(self.kp[i]), float(self.kd[j])

    def __repr__(self) -> str:
        rec = self.pair()
        what = (f"recommended Kp={rec[0]:g} Kd={rec[1]:g}" if rec is not None
                else "no pair qualifies")
        return (f"<DesignResult {self.v_ratio.size} v_ratio x {self.kd.size} kd x {self.kp.size} kp, "
                f"{what}{f' {self.path.name}' if self.path else ''}>")

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``hlstab design --json`` (SI; ``null`` for +inf offsets, with
        ``"beyond_max_offset": true``)."""
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        out: dict[str, Any] = {
            "disturbance": self.disturbance, "decay_margin": self.decay_margin,
            "v_ratio": [round(float(v), 12) for v in self.v_ratio],
            "n_pairs": int(self.linear_ok.size), "n_linear_pass": int(self.linear_ok.sum()),
            "n_qualifying": int(self.region.sum()), "tolerance": self.tolerance,
            "recommended": None, "failure": self.failure,
        }
        pair = self.pair()
        if pair is not None and self.recommended is not None:
            j, i = self.recommended
            crit = np.fmin(self.critical["closing"][:, j, i], self.critical["opening"][:, j, i])
            s = int(np.argmin(np.where(np.isnan(crit), np.inf, crit)))
            worst = float(self.worst_critical[j, i])
            side = ("closing" if self.critical["closing"][s, j, i] <= self.critical["opening"][s, j, i]
                    else "opening")
            out.update({
                "recommended": {"kp": pair[0], "kd": pair[1]},
                "worst_critical_offset": num(worst), "beyond_max_offset": bool(np.isposinf(worst)),
                "binding_v_ratio": round(float(self.v_ratio[s]), 12), "binding_direction": side,
                "worst_decay_rate": float(self.worst_decay_rate[j, i]),
                "critical_closing": [num(float(x)) for x in self.critical["closing"][:, j, i]],
                "critical_opening": [num(float(x)) for x in self.critical["opening"][:, j, i]],
                "decay_rate": ([float(x) for x in self.decay_rate[:, j, i]]
                               if self.decay_rate is not None else None),
            })
        return out

    def summary(self) -> str:
        """A few lines: the recommended pair and its worst case, or the failing requirement."""
        head = (f"design over {self.v_ratio.size} speeds ({self.v_ratio.min():g}-{self.v_ratio.max():g} "
                f"c_cr), {self.linear_ok.size} gain pairs: {int(self.linear_ok.sum())} pass the "
                f"linear test (decay rate > {self.decay_margin:g} 1/s at every speed), "
                f"{int(self.region.sum())} also keep the critical offset above "
                f"{self.disturbance * 1e3:g} mm")
        if self.failure is not None:
            return f"{head}\nno pair qualifies: {self.failure['message']}"
        d = self.to_dict()
        rec = d["recommended"]
        worst = ("beyond max_offset" if d["beyond_max_offset"]
                 else f"{d['worst_critical_offset'] * 1e3:.2f} mm")
        return (f"{head}\nrecommended Kp = {rec['kp'] / 1e3:.4g} kV/m, Kd = {rec['kd'] / 1e3:.4g} "
                f"kV s/m: worst-case critical offset {worst} ({d['binding_direction']} at "
                f"v = {d['binding_v_ratio']:g} c_cr), worst-case decay rate "
                f"{d['worst_decay_rate']:.3g} 1/s")

    def plot(self, output: str | Path | None = None, **options: Any) -> Figure:
        """The region (hatched) over the worst-case critical offset, the recommended pair
        marked (`hlstab.plot.basin.design_figure`); written to ``output`` (png, pdf, svg:
        `hlstab.results.charts.save_chart`) when given.  No options."""
        from ..plot.basin import design_figure

        if options:
            raise UserError(f"{next(iter(options))}: a design chart takes no options")
        fig = design_figure((self.kp, self.kd), self.region, self.worst_critical, self.pair(),
                            f"{self.v_ratio.min():g}-{self.v_ratio.max():g} c_cr "
                            f"({self.v_ratio.size} speeds): decay rate > {self.decay_margin:g} 1/s, "
                            f"critical offset > {self.disturbance * 1e3:g} mm (hatched)")
        if output is not None:
            from .charts import save_chart

            save_chart(fig, output, self.path)
        return fig

    # ------------------------------------------------------------------ arrays and files
    def arrays(self) -> dict[str, NDArray]:
        """Every array of the file by its dataset name (see the module docstring)."""
        n = (self.v_ratio.size, self.kd.size, self.kp.size)
        nan = np.full(n, np.nan)
        return {
            "critical_closing": self.critical.get("closing", nan),
            "critical_opening": self.critical.get("opening", nan),
            "outcome_closing": self.outcome.get("closing", np.full(n, -1, np.int8)).astype(np.int8),
            "outcome_opening": self.outcome.get("opening", np.full(n, -1, np.int8)).astype(np.int8),
            "decay_rate": self.decay_rate if self.decay_rate is not None else nan,
            "n_unstable": (self.n_unstable if self.n_unstable is not None
                           else np.full(n, -1, np.int8)).astype(np.int8),
            "linear_ok": self.linear_ok.astype(np.int8), "region": self.region.astype(np.int8),
            "worst_decay_rate": self.worst_decay_rate, "worst_critical": self.worst_critical,
        }

    def to_hdf5(self, path: str | Path) -> Path:
        """Write the file (``kind = "design"``) atomically and locked
        (`hlstab.results.files.write_safely`)."""
        from .files import hdf5_image, write_safely

        if not self.attrs.get("config"):
            raise ValueError("attrs: this result has no provenance (compute it with hlstab.design)")
        path = write_safely(Path(path), hdf5_image(self.fill))
        return path

    def fill(self, target: Any) -> None:
        """Write the HDF5 layout of the module docstring into ``target`` (a path or buffer)."""
        import h5py

        from ..nonlinear.basin import NOT_COMPUTED
        from ..nonlinear.batch import OUTCOMES
        from .io import DatasetMeta, write_dataset

        with h5py.File(target, "w") as f:
            for key, value in self.attrs.items():
                if key not in ROOT_ATTRIBUTES and key not in ("attribute_units",):
                    f.attrs[key] = value
            f.attrs["kind"] = "design"
            for key in ("config", "hlstab_version", "created"):
                f.attrs[key] = self.attrs[key]
            f.attrs["disturbance"] = float(self.disturbance)
            f.attrs["decay_margin"] = float(self.decay_margin)
            f.attrs["tolerance"] = float(self.tolerance)
            pair = self.pair()
            f.attrs["recommended_kp"] = pair[0] if pair is not None else math.nan
            f.attrs["recommended_kd"] = pair[1] if pair is not None else math.nan
            f.attrs["recommended_index"] = np.array(self.recommended if self.recommended is not None
                                                    else (-1, -1), np.int64)
            f.attrs["failure"] = json.dumps(self.failure)
            f.attrs["attribute_units"] = json.dumps(ATTRIBUTE_UNITS)
            g = f.create_group("design")
            axes = {"v_ratio": self.v_ratio, "kd": self.kd, "kp": self.kp}
            scales = {}
            for name, (units, desc) in AXES.items():
                ds = write_dataset(g, name, np.asarray(axes[name], float), DatasetMeta(units, (name,), desc))
                ds.make_scale(name)
                scales[name] = ds
            arrays = self.arrays()
            for table, dims in ((SPEED_ARRAYS, SPEED_DIMS), (PLANE_ARRAYS, PLANE_DIMS)):
                for name, (units, kind, desc) in table.items():
                    ds = write_dataset(g, name, arrays[name], DatasetMeta(units, dims, desc))
                    if name.startswith("outcome_"):
                        ds.attrs["flag_values"] = np.arange(NOT_COMPUTED, len(OUTCOMES), dtype=np.int8)
                        ds.attrs["flag_meanings"] = "not_computed " + " ".join(OUTCOMES)
                    elif kind == "b":
                        ds.attrs["flag_values"] = np.array([0, 1], np.int8)
                        ds.attrs["flag_meanings"] = "no yes"
                    for k, d in enumerate(dims):
                        ds.dims[k].attach_scale(scales[d])

    @classmethod
    def from_hdf5(cls, path: str | Path) -> DesignResult:
        """Read and validate a design file (`read_design_file`)."""
        return read_design_file(Path(path))

    def to_xarray(self) -> Any:
        """Every array of the file as an ``xarray.Dataset`` over ``v_ratio``, ``kd``, ``kp``
        (units and descriptions in attrs; the settings and the recommendation as dataset
        attributes)."""
        import xarray as xr

        arrays = self.arrays()
        data: dict[str, Any] = {}
        for table, dims in ((SPEED_ARRAYS, SPEED_DIMS), (PLANE_ARRAYS, PLANE_DIMS)):
            for name in table:
                data[name] = (dims, arrays[name])
        ds = xr.Dataset(data, coords={"v_ratio": self.v_ratio, "kd": self.kd, "kp": self.kp})
        for name, (units, desc) in AXES.items():
            ds[name].attrs.update(units=units, description=desc)
        for table in (SPEED_ARRAYS, PLANE_ARRAYS):
            for name, (units, _, desc) in table.items():
                ds[name].attrs.update(units=units, description=desc)
        pair = self.pair()
        ds.attrs.update(disturbance=self.disturbance, decay_margin=self.decay_margin,
                        tolerance=self.tolerance,
                        recommended_kp=pair[0] if pair is not None else math.nan,
                        recommended_kd=pair[1] if pair is not None else math.nan,
                        failure=json.dumps(self.failure), attribute_units=json.dumps(ATTRIBUTE_UNITS))
        return ds


# --------------------------------------------------------------------------- reading


def _fail(path: Path, problem: str) -> UserError:
    return UserError(f"{path}: {problem}")


def _number(path: Path, attrs: dict[str, Any], name: str, finite: bool = True) -> float:
    try:
        value = float(attrs[name])
    except (TypeError, ValueError):
        raise _fail(path, f"attribute {name!r} is not a number") from None
    if finite and not math.isfinite(value):
        raise _fail(path, f"attribute {name!r} is not finite ({value})")
    return value


def _dataset(path: Path, g: Any, name: str, meta: tuple[str, str],
             dims: tuple[str, ...]) -> NDArray:
    """``/design/name`` over ``dims``, checked: a dataset, its dtype (``meta[1]``: f, i or b)
    and its units (``meta[0]``)."""
    import h5py

    from .hdf5 import decoded, read_array

    if name in g and not isinstance(g[name], h5py.Dataset):
        raise _fail(path, f"/design/{name} is not a dataset")
    if name not in g:
        raise _fail(path, f"incomplete hlstab result: dataset /design/{name} missing")
    a = read_array(g, name, dims, path)
    units, kind = meta
    if a.dtype.kind not in {"f": "f", "i": "iu", "b": "iub"}[kind]:
        raise _fail(path, f"/design/{name} has dtype {a.dtype}, expected "
                          f"{ {'f': 'float', 'i': 'integer', 'b': 'integer 0/1'}[kind]}")
    stored = decoded(g[name].attrs.get("units"))
    if stored != units:
        raise _fail(path, f"/design/{name} has units {stored!r}, expected {units!r}")
    return a


def _datasets(path: Path, g: Any) -> dict[str, NDArray]:
    """The axes and arrays of ``/design``, checked (names, dims, dtypes, units, shapes,
    codes)."""
    expected = {*AXES, *SPEED_ARRAYS, *PLANE_ARRAYS}
    extra = sorted(set(g.keys()) - expected)
    if extra:
        raise _fail(path, f"unexpected /design/{extra[0]} in a design file")
    out: dict[str, NDArray] = {}
    tables: list[tuple[dict[str, Any], tuple[str, ...] | None]] = [
        (AXES, None), (SPEED_ARRAYS, SPEED_DIMS), (PLANE_ARRAYS, PLANE_DIMS)]
    for table, dims in tables:
        for name, meta in table.items():
            out[name] = _dataset(path, g, name, (meta[0], "f" if dims is None else meta[1]),
                                 dims or (name,))
    for name in AXES:
        a = out[name]
        if a.size == 0 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
            raise _fail(path, f"/design/{name} must be finite and increasing")
    shape3 = tuple(out[d].size for d in SPEED_DIMS)
    for table, shape in ((SPEED_ARRAYS, shape3), (PLANE_ARRAYS, shape3[1:])):
        for name in table:
            if out[name].shape != shape:
                raise _fail(path, f"/design/{name} has shape {out[name].shape}, expected {shape} "
                                  "(the axes' lengths)")
    _check_codes(path, out)
    return out


def _check_codes(path: Path, out: dict[str, NDArray]) -> None:
    """The codes, flags and offsets of a design file's arrays are in range."""
    from ..nonlinear.basin import NOT_COMPUTED
    from ..nonlinear.batch import OUTCOMES

    for name in ("outcome_closing", "outcome_opening"):
        if ((out[name] < NOT_COMPUTED) | (out[name] >= len(OUTCOMES))).any():
            raise _fail(path, f"/design/{name} has codes outside {NOT_COMPUTED}..{len(OUTCOMES) - 1}")
    if ((out["n_unstable"] < -1) | (out["n_unstable"] > 127)).any():
        raise _fail(path, "/design/n_unstable has counts outside -1..127")
    for name in ("linear_ok", "region"):
        if not np.isin(out[name], (0, 1)).all():
            raise _fail(path, f"/design/{name} has values other than 0 and 1")
    if (out["region"] > out["linear_ok"]).any():
        raise _fail(path, "/design/region holds pairs that fail the linear test (linear_ok = 0)")
    for d in ("closing", "opening"):
        c = out[f"critical_{d}"]
        if (c < 0).any():
            raise _fail(path, f"/design/critical_{d} has negative offsets")


def read_design_file(path: Path) -> DesignResult:
    """Read and validate the design file ``path`` (see the module docstring): a file of
    another kind, incomplete or tampered raises `UserError` (one line naming the file and
    the field)."""
    import h5py

    from .hdf5 import root_attributes
    from .io import read_kind

    path = Path(path)
    kind = read_kind(path)
    if kind != "design":
        raise _fail(path, f"a {kind} file, not a design file")
    with h5py.File(path, "r") as f:
        attrs = root_attributes(f, ROOT_ATTRIBUTES, path)
        extra = sorted(set(f.keys()) - {"design"})
        if extra:
            raise _fail(path, f"unexpected /{extra[0]} in a design file")
        if "design" not in f or not isinstance(f["design"], h5py.Group):
            raise _fail(path, "incomplete hlstab result: group /design missing")
        arrays = _datasets(path, f["design"])
    disturbance = _number(path, attrs, "disturbance")
    margin = _number(path, attrs, "decay_margin")
    if disturbance <= 0 or margin < 0:
        raise _fail(path, "attributes 'disturbance' (> 0) and 'decay_margin' (>= 0) out of range")
    tolerance = _number(path, attrs, "tolerance", finite=False)
    try:
        failure = json.loads(str(attrs["failure"]))
    except ValueError:
        raise _fail(path, "attribute 'failure' is not JSON") from None
    if failure is not None and not (isinstance(failure, dict) and isinstance(failure.get("message"), str)
                                    and failure.get("requirement") in ("linear", "disturbance")):
        raise _fail(path, "attribute 'failure' must be null or {requirement, v_ratio, message}")
    index = np.asarray(attrs["recommended_index"]).ravel()
    region = arrays["region"].astype(bool)
    recommended: tuple[int, int] | None = None
    if index.size != 2 or index.dtype.kind not in "iu":
        raise _fail(path, "attribute 'recommended_index' must be two integers")
    if tuple(int(x) for x in index) != (-1, -1):
        j, i = int(index[0]), int(index[1])
        if not (0 <= j < region.shape[0] and 0 <= i < region.shape[1]) or not region[j, i]:
            raise _fail(path, f"attribute 'recommended_index' ({j}, {i}) is not a pair of the region")
        rec_kp, rec_kd = _number(path, attrs, "recommended_kp"), _number(path, attrs, "recommended_kd")
        if (rec_kp, rec_kd) != (float(arrays["kp"][i]), float(arrays["kd"][j])):
            raise _fail(path, "attributes 'recommended_kp', 'recommended_kd' are not the gains of "
                              "'recommended_index'")
        recommended = (j, i)
    if region.any() and (recommended is None or failure is not None):
        raise _fail(path, "attribute 'recommended_index' must name a pair (and 'failure' be null) "
                          "when the region is not empty")
    if not region.any() and failure is None:
        raise _fail(path, "attribute 'failure' must say which requirement fails when the region "
                          "is empty")
    return DesignResult(
        v_ratio=arrays["v_ratio"].astype(float), kp=arrays["kp"].astype(float),
        kd=arrays["kd"].astype(float), disturbance=disturbance, decay_margin=margin,
        linear_ok=arrays["linear_ok"].astype(bool), region=region,
        worst_decay_rate=arrays["worst_decay_rate"].astype(float),
        worst_critical=arrays["worst_critical"].astype(float),
        critical={"closing": arrays["critical_closing"].astype(float),
                  "opening": arrays["critical_opening"].astype(float)},
        decay_rate=arrays["decay_rate"].astype(float), recommended=recommended, failure=failure,
        tolerance=tolerance,
        outcome={"closing": arrays["outcome_closing"].astype(np.int8),
                 "opening": arrays["outcome_opening"].astype(np.int8)},
        n_unstable=arrays["n_unstable"].astype(np.int8), attrs=attrs, path=path)
