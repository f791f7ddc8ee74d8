"""Branches of periodic orbits (docs/model.md section 13): `CyclesResult`, the file of
``kind = "cycles"`` that ``hlstab cycles`` writes, and its JSON.

File layout: root attributes (provenance, ``parameter``, ``c_cr``, ``R``, ``Kp_min``,
``method``, ``harmonics``, ``attribute_units``); one group ``branch_<i>`` per branch
(attributes ``status``, ``message`` and the Hopf point it starts from) holding, over
``point``: the continued parameter and the per-point quantities of `POINT_FIELDS`,
``stability`` (1 stable, 0 unstable, -1 marginal), ``n_unstable``, ``residual``;
over ``(point, multiplier)``: ``multipliers_re``/``_im`` (NaN padded); over
``(point, phase)``: one period of ``orbit_gap``, ``orbit_current``, ``orbit_force``;
over ``special``: the special points (``special_kind`` and the quantities of
`SPECIAL_FIELDS`, ``special_index`` the branch point before it). With ``hlstab cycles
--fold-curve``, one group ``fold_curve_<i>`` per fold curve in ``(Kp, Kd)`` (root attribute
``n_fold_curves``; layout and validation in `hlstab.results.fold_curves`).

One safe write (`hlstab.results.files.write_safely`: lock, input check, temporary file
and rename) is enough: a branch is one
continuation, in memory, of at most ``max_points`` points (200 by default, seconds to
compute), and nothing is written until it is complete; an interrupted run leaves no
file and is rerun whole.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..config.parameters import find
from ..errors import UserError
from .fold_curves import FOLD_FIELDS, FoldCurveData, read_fold_curve, write_fold_curve

if TYPE_CHECKING:  # pragma: no cover - typing only
    import xarray
    from matplotlib.figure import Figure

__all__ = ["POINT_FIELDS", "SPECIAL_FIELDS", "BranchData", "CyclesResult"]

Float = NDArray[np.float64]

#: (name, units, description) of the per-point quantities, in JSON order
POINT_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("v_ratio", "1", "speed v / c_cr"),
    ("kp", "V/m", "proportional gain Kp"),
    ("kd", "V*s/m", "derivative gain Kd"),
    ("amplitude", "m", "half the gap's peak-to-peak"),
    ("period", "s", "period of the orbit"),
    ("mean_gap", "m", "time mean of the gap"),
    ("min_gap", "m", "smallest gap over the period"),
    ("max_force", "N", "largest magnet force over the period"),
    ("min_current", "A", "smallest current over the period (0: the cycle clips)"),
    ("current_off_fraction", "1", "share of the period with the current at zero"),
)
#: the special points' quantities besides ``kind``
SPECIAL_FIELDS: tuple[tuple[str, str], ...] = (
    ("v_ratio", "1"), ("kp", "V/m"), ("kd", "V*s/m"), ("amplitude", "m"), ("period", "s"))
STABILITY_NAMES = {1: "stable", 0: "unstable", -1: "marginal"}
PARAMETER_DIMS = {"kp": "kp", "kd": "kd", "v": "v_ratio"}
_METHOD_TAGS = {"harmonic_balance": "HB", "shooting": "shoot"}


def axis_unit(name: str) -> tuple[str, str]:
    """SI unit and description of a physical continuation axis (the parameter table)."""
    row = find(name)
    return (row.unit, row.description) if row is not None else ("1", name)


def _shown(dim: str) -> tuple[str, float]:
    """The unit a summary shows the continued parameter in, and the factor from SI."""
    fixed = {"kp": ("kV/m", 1e-3), "kd": ("kV s/m", 1e-3), "v_ratio": ("v/c_cr", 1.0)}
    if dim in fixed:
        return fixed[dim]
    row = find(dim)
    if row is None:
        return "", 1.0
    return (row.user_unit or row.unit).replace("*", " "), row.user_factor


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class BranchData:
    """One branch as arrays (SI); ``columns`` holds `POINT_FIELDS` over the points."""

    columns: dict[str, Float]
    stability: NDArray[np.int8]
    n_unstable: NDArray[np.int16]
    residual: Float
    multipliers: NDArray[np.complex128]  # (n, K), NaN padded
    orbit_gap: Float  # (n, n_phase)
    orbit_current: Float
    orbit_force: Float
    special: list[dict[str, Any]] = field(default_factory=list)
    status: str = ""
    message: str = ""
    hopf: dict[str, float] = field(default_factory=dict)
    origin: str = "hopf"  # "hopf" (the Hopf point of ``hopf``) or "cycle" (a simulated cycle there)
    #: per point the method that made it ("harmonic_balance" or "shooting"; empty: unknown)
    methods: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.stability.size)

    @property
    def axes(self) -> list[str]:
        """The columns besides `POINT_FIELDS` (a physical continuation axis, SI)."""
        names = {n for n, _, _ in POINT_FIELDS}
        return [k for k in self.columns if k not in names]

    def records(self) -> list[dict[str, Any]]:
        out = []
        for k in range(len(self)):
            rec: dict[str, Any] = {name: _num(float(self.columns[name][k])) for name in self.axes}
            rec.update({name: _num(float(self.columns[name][k])) for name, _, _ in POINT_FIELDS})
            st = int(self.stability[k])
            rec["stable"] = None if st < 0 else bool(st)
            rec["stability"] = STABILITY_NAMES[st]
            mu = self.multipliers[k]
            rec["multipliers"] = [[float(z.real), float(z.imag)] for z in mu if np.isfinite(z)]
            if self.methods:
                rec["method"] = self.methods[k]
            out.append(rec)
        return out


@dataclass
class CyclesResult:
    """Branches of periodic orbits along one parameter (module docstring)."""

    kind: ClassVar[str] = "cycles"
    parameter: str  # "kp", "kd" or "v" (the file's dims say "v_ratio")
    branches: list[BranchData]
    c_cr: float
    R: float
    kp_min: float
    method: str = "harmonic_balance"
    harmonics: int = 0
    fixed: dict[str, float] = field(default_factory=dict)
    provenance: dict[str, str] = field(default_factory=dict)
    path: Path | None = None
    fold_curves: list[FoldCurveData] = field(default_factory=list)

    @property
    def dim(self) -> str:
        """The file's name of the continued parameter (``kp``, ``kd`` or ``v_ratio``)."""
        return PARAMETER_DIMS.get(self.parameter, self.parameter)

    def __repr__(self) -> str:
        n = sum(len(b) for b in self.branches)
        folds = f", fold_curves={len(self.fold_curves)}" if self.fold_curves else ""
        return (f"CyclesResult(along={self.dim}, branches={len(self.branches)}, points={n}, "
                f"method={self.method!r}{folds})")

    # ---- views
    def fold_points(self) -> NDArray[np.float64]:
        """The folds of cycles of every branch as ``(n, 3)`` rows ``(v_ratio, kp, kd)`` (SI),
        sorted by speed, then ``kp``: the points where the bistable band ends
        (docs/model.md section 13), e.g. to draw on a basin map."""
        rows = [(s["v_ratio"], s["kp"], s["kd"]) for b in self.branches for s in b.special
                if s["kind"] == "fold"]
        out = np.array(rows, dtype=float).reshape(-1, 3)
        return out[np.lexsort((out[:, 1], out[:, 0]))]

    def fold_lines(self) -> list[tuple[float, Float, Float, Float]]:
        """The fold curves as ``(v_ratio, kp, kd, kd_hopf)`` (SI arrays, ordered by ``Kp``;
        ``kd_hopf`` the Hopf boundary under each fold): the two directions from one branch
        fold joined into one line."""
        by_start: dict[tuple[int, float], list[FoldCurveData]] = {}
        for c in self.fold_curves:
            if len(c):
                by_start.setdefault((c.branch, float(c.columns["kp"][0])), []).append(c)
        out = []
        for parts in by_start.values():
            cols = [np.concatenate([c.columns[k] for c in parts]) for k in ("kp", "kd", "kd_hopf")]
            kp, unique = np.unique(cols[0], return_index=True)  # the shared start once
            out.append((float(parts[0].columns["v_ratio"][0]), kp, cols[1][unique], cols[2][unique]))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``hlstab cycles --json`` (SI)."""
        doc = self._branches_dict()
        if self.fold_curves:
            doc["fold_curves"] = [c.to_dict() for c in self.fold_curves]
        return doc

    def _branches_dict(self) -> dict[str, Any]:
        return {
            "along": self.dim,
            "fixed": {k: float(v) for k, v in self.fixed.items()},
            "method": self.method,
            "harmonics": self.harmonics,
            "branches": [{
                "status": b.status, "message": b.message, "origin": b.origin,
                "hopf": {k: _num(v) for k, v in b.hopf.items()},
                "points": b.records(),
                "special": [{k: (v if k == "kind" else _num(float(v)))
                             for k, v in s.items() if k != "index"} for s in b.special],
            } for b in self.branches],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    def summary(self) -> str:
        """The text ``hlstab cycles`` prints: per branch its points and special points."""
        unit, scale = _shown(self.dim)
        lines = [f"periodic orbits along {self.dim} ({self.method}, {self.harmonics} harmonics); "
                 f"R = {self.R:g} ohm, c_cr = {self.c_cr:.2f} m/s"]
        for i, b in enumerate(self.branches):
            h = b.hopf
            where = "the Hopf point" if b.origin == "hopf" else "the simulated cycle at"
            lines.append(f"branch {i}: from {where} {self.dim} = "
                         f"{h.get(self.dim, math.nan) * scale:.4g} {unit}, omega = "
                         f"{h.get('omega', math.nan):.4g} rad/s, ell = {h.get('ell', math.nan):.4g} "
                         f"1/(s m^2); {len(b)} points; end: {b.status} ({b.message})")
            lines.append(f"  {self.dim + ' [' + unit + ']':>16} {'A [mm]':>8} {'T [ms]':>8} "
                         f"{'min gap':>8} {'I off':>6}  {'stability':<9} {'by':<5} largest "
                         "multipliers")
            c = b.columns
            step = max(1, len(b) // 25)
            for k in list(range(0, len(b), step)) + ([len(b) - 1] if (len(b) - 1) % step else []):
                mu = b.multipliers[k][np.isfinite(b.multipliers[k])][:3]
                mus = ", ".join(f"{z.real:.4f}{z.imag:+.4f}i" for z in mu)
                lines.append(f"  {c[self.dim][k] * scale:16.5g} {c['amplitude'][k] * 1e3:8.4f} "
                             f"{c['period'][k] * 1e3:8.3f} {c['min_gap'][k] * 1e3:8.3f} "
                             f"{c['current_off_fraction'][k]:6.3f}  "
                             f"{STABILITY_NAMES[int(b.stability[k])]:<9} "
                             f"{_METHOD_TAGS.get(b.methods[k], '') if b.methods else '':<5} {mus}")
            for s in b.special:
                lines.append(f"  special: {s['kind']:<16} {self.dim} = {s[self.dim] * scale:.6g} "
                             f"{unit}, A = {s['amplitude'] * 1e3:.4f} mm, T = {s['period'] * 1e3:.3f} ms")
        lines += self._fold_summary()
        return "\n".join(lines)

    def _fold_summary(self) -> list[str]:
        lines = []
        for i, fc in enumerate(self.fold_curves):
            c = fc.columns
            methods = "/".join(sorted(set(fc.method)))
            lines.append(f"fold curve {i} (from the fold of branch {fc.branch}, Kp "
                         f"{'up' if fc.direction > 0 else 'down'}; {methods}): {len(fc)} points, "
                         f"{int(np.count_nonzero(fc.turns))} checked turns; end: {fc.status} "
                         f"({fc.message})")
            lines.append(f"  {'Kp [kV/m]':>10} {'Kd [kV s/m]':>12} {'Hopf Kd':>8} {'A [mm]':>8} "
                         f"{'T [ms]':>8} {'min gap':>8} {'clipped':>7}")
            step = max(1, len(fc) // 12)
            for k in list(range(0, len(fc), step)) + ([len(fc) - 1] if (len(fc) - 1) % step else []):
                lines.append(f"  {c['kp'][k] * 1e-3:10.4f} {c['kd'][k] * 1e-3:12.4f} "
                             f"{c['kd_hopf'][k] * 1e-3:8.3f} {c['amplitude'][k] * 1e3:8.4f} "
                             f"{c['period'][k] * 1e3:8.3f} "
                             f"{c['min_gap'][k] * 1e3:8.3f} {int(c['clipped'][k]):7d}")
        return lines

    def to_xarray(self) -> xarray.Dataset:
        """All branches' points along one ``point`` dimension (``branch`` names each point's
        branch), multipliers over ``(point, multiplier)``, orbits over ``(point, phase)``."""
        import xarray as xr

        n_b = [len(b) for b in self.branches]

        def cat(name: str) -> Float:
            return (np.concatenate([b.columns[name] for b in self.branches]) if self.branches
                    else np.zeros(0))

        data: dict[str, Any] = {name: ("point", cat(name), {"units": u, "description": d})
                                for name, u, d in POINT_FIELDS}
        if self.branches:
            for name in self.branches[0].axes:
                u, d = axis_unit(name)
                data[name] = ("point", cat(name), {"units": u, "description": d})
        data["branch"] = ("point", np.repeat(np.arange(len(n_b)), n_b), {"units": "1"})
        if self.branches:
            data["stability"] = ("point", np.concatenate([b.stability for b in self.branches]),
                                 {"units": "1", "description": "1 stable, 0 unstable, -1 marginal"})
            k = max(b.multipliers.shape[1] for b in self.branches)
            mu = np.concatenate([np.pad(b.multipliers, ((0, 0), (0, k - b.multipliers.shape[1])),
                                        constant_values=np.nan) for b in self.branches])
            data["multipliers"] = (("point", "multiplier"), mu, {"units": "1"})
            for name, u in (("orbit_gap", "m"), ("orbit_current", "A"), ("orbit_force", "N")):
                data[name] = (("point", "phase"), np.concatenate([getattr(b, name) for b in self.branches]),
                              {"units": u})
            if all(b.methods for b in self.branches):
                data["method"] = ("point", np.array([m for b in self.branches for m in b.methods]),
                                  {"units": "1", "description": "the method that made the point"})
        if self.fold_curves:  # over ``fold_point``: every curve's points, ``fold_curve`` names it
            for name, u, d in FOLD_FIELDS:
                data[f"fold_{name}"] = ("fold_point", np.concatenate(
                    [c.columns[name] for c in self.fold_curves]), {"units": u, "description": d})
            data["fold_curve"] = ("fold_point", np.repeat(
                np.arange(len(self.fold_curves)), [len(c) for c in self.fold_curves]), {"units": "1"})
        return xr.Dataset(data, attrs={"parameter": self.dim, "method": self.method,
                                       "c_cr": self.c_cr, "R": self.R})

    def plot(self, **options: Any) -> Figure:
        """The bifurcation diagram (`hlstab.plot.cycles.cycles_figure`)."""
        from ..plot.cycles import cycles_figure

        return cycles_figure(self, **options)

    # ---- files
    def to_hdf5(self, path: str | Path) -> Path:
        """Write the file (``kind = "cycles"``) atomically (module docstring)."""
        import h5py

        from .files import hdf5_image, write_safely
        from .io import DatasetMeta, write_dataset

        if not self.provenance:
            raise ValueError("provenance: this result has no provenance (the config of the run)")

        def fill(target: Any) -> None:
            with h5py.File(target, "w") as f:
                f.attrs.update(self.provenance)
                f.attrs.update({"parameter": self.parameter, "c_cr": self.c_cr, "R": self.R,
                                "Kp_min": self.kp_min, "method": self.method,
                                "harmonics": self.harmonics, "fixed": json.dumps(self.fixed),
                                "n_branches": len(self.branches),
                                "n_fold_curves": len(self.fold_curves),
                                "attribute_units": json.dumps({"c_cr": "m/s", "R": "ohm",
                                                               "Kp_min": "V/m"})})
                for i, b in enumerate(self.branches):
                    g = f.create_group(f"branch_{i}")
                    g.attrs.update({"status": b.status, "message": b.message, "hopf": json.dumps(b.hopf),
                                    "origin": b.origin})
                    for name, u, d in POINT_FIELDS:
                        write_dataset(g, name, b.columns[name], DatasetMeta(u, ("point",), d))
                    for name in b.axes:
                        u, d = axis_unit(name)
                        write_dataset(g, name, b.columns[name], DatasetMeta(u, ("point",), d))
                        write_dataset(g, f"special_{name}", np.array([s[name] for s in b.special],
                                                                     dtype=float),
                                      DatasetMeta(u, ("special",), f"special point: {name}"))
                    write_dataset(g, "stability", b.stability,
                                  DatasetMeta("1", ("point",), "1 stable, 0 unstable, -1 marginal"))
                    write_dataset(g, "n_unstable", b.n_unstable, DatasetMeta(
                        "1", ("point",), "multipliers outside the unit circle (the trivial one excluded)"))
                    write_dataset(g, "residual", b.residual,
                                  DatasetMeta("1", ("point",), "final relative residual of the corrector"))
                    for part in ("re", "im"):
                        values = b.multipliers.real if part == "re" else b.multipliers.imag
                        write_dataset(g, f"multipliers_{part}", values, DatasetMeta(
                            "1", ("point", "multiplier"),
                            f"Floquet multipliers ({part}), by decreasing modulus, NaN padded"))
                    for name, u in (("orbit_gap", "m"), ("orbit_current", "A"), ("orbit_force", "N")):
                        write_dataset(g, name, getattr(b, name), DatasetMeta(
                            u, ("point", "phase"), f"one period of the {name[6:]}, uniform in phase"))
                    if b.methods:
                        write_dataset(g, "method", np.array(b.methods, dtype=h5py.string_dtype()),
                                      DatasetMeta("1", ("point",), "the method that made the point"))
                    kinds = np.array([s["kind"] for s in b.special], dtype=h5py.string_dtype())
                    write_dataset(g, "special_kind", kinds, DatasetMeta("1", ("special",), "kind"))
                    index = np.array([s["index"] for s in b.special], dtype=np.int64)
                    write_dataset(g, "special_index", index,
                                  DatasetMeta("1", ("special",), "the branch point before it"))
                    for name, u in SPECIAL_FIELDS:
                        column = np.array([s[name] for s in b.special], dtype=float)
                        write_dataset(g, f"special_{name}", column,
                                      DatasetMeta(u, ("special",), f"special point: {name}"))
                for i, c in enumerate(self.fold_curves):
                    write_fold_curve(f.create_group(f"fold_curve_{i}"), c)

        return write_safely(path, hdf5_image(fill))

    @classmethod
    def from_hdf5(cls, path: str | Path) -> CyclesResult:
        """Read a file of ``kind = "cycles"``; a `UserError` names what is wrong."""
        import h5py

        from .io import read_kind

        path = Path(path)
        if read_kind(path) != cls.kind:
            raise UserError(f"{path}: not a cycles file (kind {read_kind(path)!r})")
        try:
            with h5py.File(path, "r") as f:
                a = f.attrs
                prov = {k: str(a[k]) for k in ("hlstab_version", "kind", "created", "config") if k in a}
                axes = [] if str(a["parameter"]) in PARAMETER_DIMS else [str(a["parameter"])]
                branches = [_read_branch(f[f"branch_{i}"], axes) for i in range(int(a["n_branches"]))]
                folds = [read_fold_curve(f[f"fold_curve_{i}"])
                         for i in range(int(a.get("n_fold_curves", 0)))]
                return cls(parameter=str(a["parameter"]), branches=branches, c_cr=float(a["c_cr"]),
                           R=float(a["R"]), kp_min=float(a["Kp_min"]), method=str(a["method"]),
                           harmonics=int(a["harmonics"]), fixed=json.loads(str(a["fixed"])),
                           provenance=prov, path=path, fold_curves=folds)
        except (KeyError, ValueError) as exc:
            raise UserError(f"{path}: damaged cycles file ({exc})") from None


def _read_branch(g: Any, axes: list[str]) -> BranchData:
    cols = {name: np.asarray(g[name][()], dtype=float) for name in axes}
    cols.update({name: np.asarray(g[name][()], dtype=float) for name, _, _ in POINT_FIELDS})
    kinds = [k.decode() if isinstance(k, bytes) else str(k) for k in g["special_kind"][()]]
    special = []
    for j, kind in enumerate(kinds):
        rec: dict[str, Any] = {"kind": kind, "index": int(g["special_index"][j])}
        rec.update({name: float(g[f"special_{name}"][j]) for name in axes})
        rec.update({name: float(g[f"special_{name}"][j]) for name, _ in SPECIAL_FIELDS})
        special.append(rec)
    return BranchData(
        columns=cols, stability=np.asarray(g["stability"][()], dtype=np.int8),
        n_unstable=np.asarray(g["n_unstable"][()], dtype=np.int16),
        residual=np.asarray(g["residual"][()], dtype=float),
        multipliers=np.asarray(g["multipliers_re"][()]) + 1j * np.asarray(g["multipliers_im"][()]),
        orbit_gap=np.asarray(g["orbit_gap"][()]), orbit_current=np.asarray(g["orbit_current"][()]),
        orbit_force=np.asarray(g["orbit_force"][()]), special=special,
        status=str(g.attrs["status"]), message=str(g.attrs["message"]),
        hopf=json.loads(str(g.attrs["hopf"])), origin=str(g.attrs.get("origin", "hopf")),
        methods=[m.decode() if isinstance(m, bytes) else str(m) for m in g["method"][()]]
        if "method" in g else [],
    )
