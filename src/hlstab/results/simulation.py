"""A simulated time history with its verdict, and its HDF5 and CSV files (``kind = "simulation"``).

`SimulationResult` is what `hlstab.runs.simulation.run_simulation`
returns; ``.save`` writes the HDF5 layout (summary attributes with
``attribute_units``, the time series of `SERIES`, ``current_off``),
``.to_csv`` a table.  The physics stays out: the trajectory, the cycle and the
fit are plain data from `hlstab.nonlinear`.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..nonlinear.classify import OUTCOMES

if TYPE_CHECKING:
    import xarray
    from matplotlib.figure import Figure

    from ..config.schema import Config
    from ..nonlinear.array_plant import ArrayTrajectory
    from ..nonlinear.array_rational import MatrixFit
    from ..nonlinear.classify import Cycle
    from ..nonlinear.plant import Trajectory
    from ..nonlinear.rational import RationalFit

__all__ = ["ATTRIBUTE_UNITS", "SERIES", "SimulationResult", "StoredCycle", "StoredFit",
           "StoredTrajectory"]

Float = NDArray[np.float64]


#: (name, units, description) of the time series of a simulation file, all with dims ("time",).
SERIES: tuple[tuple[str, str, str], ...] = (
    ("gap", "m", "air gap Delta = w0 - u"),
    ("gap_rate", "m/s", "dDelta/dt"),
    ("u", "m", "vehicle displacement (up positive)"),
    ("w0", "m", "beam displacement under the vehicle (up positive)"),
    ("current", "A", "magnet current I (>= 0: unidirectional power stage)"),
    ("voltage", "V", "controller voltage U (after the voltage limit)"),
    ("force", "N", "magnet force F = C I^2 / Delta^2 (0 while the current is zero)"),
)

#: units of the summary attributes (also written to the file as ``attribute_units``).
ATTRIBUTE_UNITS: dict[str, str] = {
    "amplitude": "m", "period": "s", "mean_gap": "m", "collision_time": "s",
    "impact_speed": "m/s", "stop_time": "s", "v_ratio": "1", "v": "m/s", "c_cr": "m/s",
    "Kp": "V/m", "Kd": "V*s/m", "R": "ohm", "gap_nominal": "m", "w0_ss": "m", "u_ss": "m",
    "I_ss": "A", "U_ss": "V", "voltage_limit": "V", "fit_max_rel_error": "1",
    "fit_band_min": "rad/s", "fit_band_max": "rad/s", "fit_tolerance": "1", "time_step": "s",
    "settle_change": "1", "settle_tolerance": "1", "wall_time": "s", "rtol": "1", "atol": "m",
}


#: units of the attributes a file of several magnets adds (docs/model.md section 14); a file
#: of one magnet keeps `ATTRIBUTE_UNITS` alone, as before
MAGNET_ATTRIBUTE_UNITS: dict[str, str] = {
    "n_magnets": "1", "magnet_positions": "m", "J": "kg*m^2", "magnet_force": "N",
    "magnet_I_ss": "A", "magnet_w0_ss": "m", "magnet_u_ss": "m", "stop_magnet": "1",
    "verdict_magnet": "1", "fit_offset_worst": "m",
}


#: root attributes written by `SimulationResult.attributes` from the trajectory, cycle
#: and fit (the rest of a file's non-provenance attributes are the run's ``info``)
_DERIVED = {"outcome", "amplitude", "period", "mean_gap", "settle_change", "stop_reason",
            "stop_time", "collision_time", "impact_speed", "current_off_count", "solver",
            "wall_time", "fit_max_rel_error", "fit_band_min", "fit_band_max", "fit_states",
            "fit_exact", "fit_tolerance", "time_step", "attribute_units", "outcomes",
            "stop_magnet", "fit_offset_worst"}


def _is_provenance(name: str) -> bool:
    return name in ("hlstab_version", "kind", "created", "config", "platform",
                    "overrides") or name.endswith("_version")


@dataclass(frozen=True)
class StoredTrajectory:
    """The time series and stop of a simulation read from a file (the fields of
    `hlstab.nonlinear.plant.Trajectory` that a file holds)."""

    time: Float
    gap: Float
    gap_rate: Float
    u: Float
    w0: Float
    current: Float
    voltage: Float
    force: Float
    stop: str | None = None
    stop_time: float = math.nan
    impact_speed: float = math.nan
    current_off: Float | None = None  #: ``None``: a file without ``/current_off``
    stats: dict[str, Any] = field(default_factory=dict)
    positions: Float | None = None
    """Several magnets: their positions (m); the series are then ``time x magnet``."""
    stop_magnet: int | None = None
    current_off_magnet: NDArray[np.int64] | None = None


@dataclass(frozen=True)
class StoredCycle:
    """The verdict of a simulation read from a file (see `hlstab.nonlinear.classify.Cycle`)."""

    outcome: str
    amplitude: float
    period: float
    mean_gap: float
    settle_change: float


@dataclass(frozen=True)
class StoredFit:
    """The rational guideway fit's figures read from a file (no state-space model)."""

    max_rel_error: float
    omega_max: float
    n_states: int
    exact: bool
    tolerance: float


@dataclass
class SimulationResult:
    """A simulated time history with its verdict (SI units throughout): what
    `hlstab.simulate` returns and what a simulation file is read back into.

    ``trajectory`` holds the arrays; ``cycle`` the outcome and the final
    cycle; ``fit`` the rational guideway of the fast solver (``None`` for the
    reference solver); ``info`` the run's parameters (speed, gains, R, ...);
    ``provenance`` the file's provenance attributes (config TOML, versions), set
    when read from a file or computed by `hlstab.simulate`.
    """

    kind: ClassVar[str] = "simulation"

    trajectory: Trajectory | StoredTrajectory | ArrayTrajectory
    cycle: Cycle | StoredCycle
    solver: str
    fit: RationalFit | MatrixFit | StoredFit | None
    info: dict[str, Any]
    provenance: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    # ---- convenient views
    @property
    def outcome(self) -> str:
        return self.cycle.outcome

    @property
    def time(self) -> Float:
        return self.trajectory.time

    @property
    def gap(self) -> Float:
        return self.trajectory.gap

    @property
    def gap_rate(self) -> Float:
        return self.trajectory.gap_rate

    @property
    def force(self) -> Float:
        return self.trajectory.force

    @property
    def current(self) -> Float:
        return self.trajectory.current

    @property
    def voltage(self) -> Float:
        return self.trajectory.voltage

    @property
    def w0(self) -> Float:
        return self.trajectory.w0

    @property
    def u(self) -> Float:
        return self.trajectory.u

    @property
    def positions(self) -> Float | None:
        """The magnets' positions (m, ahead positive) of a vehicle of several magnets (the
        series are then ``time x magnet``); ``None`` for one magnet."""
        pos = getattr(self.trajectory, "positions", None)
        return None if pos is None else np.asarray(pos, dtype=float)

    @property
    def n_magnets(self) -> int:
        pos = self.positions
        return 1 if pos is None else int(pos.size)

    def magnet_name(self, k: int) -> str:
        """``magnet 2 (x = 6 m)`` (counted from 1 in the order of the layout)."""
        pos = self.positions
        return "the magnet" if pos is None else f"magnet {k + 1} (x = {pos[k]:g} m)"

    @property
    def current_off(self) -> Float | None:
        """``(n, 2)`` ``[start, end]`` (s) of the intervals with the current at zero
        (``None`` for a file of an early version without them)."""
        off = self.trajectory.current_off
        return None if off is None else np.asarray(off, dtype=float).reshape(-1, 2)

    @property
    def attrs(self) -> dict[str, Any]:
        """Every root attribute of the file: provenance and `attributes`."""
        return {**self.provenance, **self.attributes()}

    def attr(self, *names: str, default: Any = None) -> Any:
        """The first of ``names`` present among the root attributes (``default`` if none)."""
        attrs = self.attrs
        for name in names:
            if name in attrs:
                return attrs[name]
        return default

    def __repr__(self) -> str:
        """Short: the number of samples, the span, the outcome."""
        tr = self.trajectory
        span = f"{float(tr.time[0]):g}-{float(tr.time[-1]):g} s" if tr.time.size else "empty"
        return (f"SimulationResult({tr.time.size} samples, {span}; "
                f"{self.outcome})")

    def summary(self) -> str:
        """The line ``hlstab simulate`` prints after ``wrote FILE in T s;``: outcome,
        amplitude, period, fit error, R."""
        return self.summary_line()

    def plot(self, **options: Any) -> Figure:
        """The time histories and phase portrait, as ``hlstab plot`` draws them (a
        `matplotlib.figure.Figure`).  The sweep options (``speeds``, ``layout``,
        ``field``, ``axes``, ``at``) do not apply: giving one raises a ``ValueError``."""
        from ..plot.choose import simulation_plot

        return simulation_plot(self, **options)

    def to_xarray(self) -> xarray.Dataset:
        """The time series as an `xarray.Dataset` over ``time`` (every variable
        with ``units``), ``current_off`` over ``(interval, bound)``, the root attributes
        as attributes."""
        import xarray as xr

        tr = self.trajectory
        dims: Any = "time" if self.positions is None else ("time", "magnet")
        data: dict[str, Any] = {name: (dims, np.asarray(getattr(tr, name)),
                                       {"units": units, "description": desc})
                                for name, units, desc in SERIES}
        off = np.zeros((0, 2)) if self.current_off is None else self.current_off
        data["current_off"] = (("interval", "bound"), off,
                               {"units": "s", "description": "[start, end] of each interval "
                                "with the current at zero (end nan: still off at the end)"})
        attrs = {k: int(v) if isinstance(v, bool | np.bool_) else v for k, v in self.attrs.items()
                 if v is not None}
        coords = {
            "time": ("time", np.asarray(tr.time), {"units": "s", "description": "simulated time"}),
            "interval": ("interval", np.arange(off.shape[0]),
                         {"units": "1", "description": "index of the current-zero interval"}),
            "bound": ("bound", np.array(["start", "end"], dtype=object),
                      {"units": "1", "description": "start or end of the interval"}),
        }
        if self.positions is not None:
            coords["magnet"] = ("magnet", np.arange(self.n_magnets),
                                {"units": "1", "description": "index of the magnet (from 0)"})
            coords["magnet_position"] = ("magnet", self.positions,
                                         {"units": "m", "description": "position along the "
                                          "vehicle (ahead positive)"})
            who = getattr(tr, "current_off_magnet", None)
            data["current_off_magnet"] = ("interval", np.zeros(0, np.int64) if who is None
                                          else np.asarray(who), {"units": "1", "description":
                                                                 "the magnet of each interval"})
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def attributes(self) -> dict[str, Any]:
        """The summary attributes of the HDF5 file (SI; units in `ATTRIBUTE_UNITS`)."""
        tr, cy = self.trajectory, self.cycle
        out: dict[str, Any] = {
            "outcome": cy.outcome,
            "amplitude": cy.amplitude,
            "period": cy.period,
            "mean_gap": cy.mean_gap,
            "settle_change": cy.settle_change,
            "stop_reason": tr.stop or "end",
            "stop_time": tr.stop_time if tr.stop else float(tr.time[-1]),
            "collision_time": tr.stop_time if tr.stop == "collision" else math.nan,
            "impact_speed": tr.impact_speed if tr.stop == "collision" else math.nan,
            "current_off_count": int(len(self.current_off if self.current_off is not None
                                         else ())),
            "solver": self.solver,
            "wall_time": float(tr.stats.get("wall_time", math.nan)),
        }
        out.update(self.info)
        if self.fit is not None:
            out.update({
                "fit_max_rel_error": self.fit.max_rel_error,
                "fit_band_min": 0.0,
                "fit_band_max": self.fit.omega_max,
                "fit_states": self.fit.n_states,
                "fit_exact": bool(self.fit.exact),
                "fit_tolerance": self.fit.tolerance,
            })
        if "time_step" in tr.stats:
            out["time_step"] = float(tr.stats["time_step"])
        if self.positions is not None:  # several magnets: which one stopped the run
            stop_magnet = getattr(tr, "stop_magnet", None)
            out["stop_magnet"] = -1 if stop_magnet is None else int(stop_magnet)
            if self.fit is not None and hasattr(self.fit, "offset_worst"):
                out["fit_offset_worst"] = float(self.fit.offset_worst)
        return out

    def attribute_units(self) -> dict[str, str]:
        """`ATTRIBUTE_UNITS`, with `MAGNET_ATTRIBUTE_UNITS` for several magnets."""
        if self.positions is None:
            return ATTRIBUTE_UNITS
        return {**ATTRIBUTE_UNITS, **MAGNET_ATTRIBUTE_UNITS}

    def summary_line(self) -> str:
        """One line for the terminal: outcome, amplitude, period, fit error, R, the guideway
        model and the overrides of `hlstab.simulate` (if any)."""
        cy, tr = self.cycle, self.trajectory
        parts = [f"outcome: {cy.outcome}"]
        stop_magnet = getattr(tr, "stop_magnet", None)
        if cy.outcome == "collision" and stop_magnet is not None:
            parts.append(f"collision at {self.magnet_name(stop_magnet)} at t = {tr.stop_time:.4g} s, "
                         f"impact speed {tr.impact_speed:.3g} m/s")
        elif cy.outcome == "collision":
            parts.append(f"at t = {tr.stop_time:.4g} s, impact speed {tr.impact_speed:.3g} m/s")
        elif tr.stop == "lost" and stop_magnet is not None:
            parts.append(f"lost at {self.magnet_name(stop_magnet)} at t = {tr.stop_time:.4g} s")
        if self.positions is not None:
            body = str(self.info.get("body", "?"))
            parts.append(f"{self.n_magnets} magnets ({body}) at "
                         + ", ".join(f"{x:g}" for x in self.positions) + " m")
            worst = self.info.get("verdict_magnet")
            if worst is not None and cy.outcome != "collision":
                parts.append(f"verdict of {self.magnet_name(int(worst))}")
        if math.isfinite(cy.amplitude):
            parts.append(f"amplitude {cy.amplitude * 1e3:.4g} mm")
            parts.append(f"period {cy.period * 1e3:.4g} ms")
            parts.append(f"mean gap {cy.mean_gap * 1e3:.4g} mm")
        else:
            parts.append("amplitude n/a, period n/a")
        if self.fit is not None:
            if self.fit.exact:
                parts.append("guideway exact state space")
            else:
                parts.append(f"fit error {self.fit.max_rel_error:.2g} (0-{self.fit.omega_max:.4g} rad/s, "
                             f"{self.fit.n_states} states"
                             + (", of |G0hat| over the matrix" if self.positions is not None else "")
                             + ")")
        else:
            parts.append(f"reference solver, step {self.trajectory.stats.get('time_step', math.nan):.3g} s")
        parts.append(f"R = {self.info.get('R', math.nan):g} ohm, "
                     f"{self.info.get('guideway_model', '?')} guideway")
        overrides = self.provenance.get("overrides")
        if overrides:
            shown = json.loads(str(overrides))
            parts.append("overrides " + ", ".join(f"{k} = {v}" for k, v in shown.items()))
        return "; ".join(parts)

    def save(self, path: str | Path, config: Config) -> Path:
        """Write the HDF5 file (``kind = "simulation"``) atomically, with the provenance of
        ``config`` (the config of the run)."""
        from .io import provenance

        self.provenance = provenance(config, "simulation")
        return self.to_hdf5(path)

    @classmethod
    def from_hdf5(cls, path: str | Path) -> SimulationResult:
        """Read the simulation file ``path`` (raises `UserError` for
        anything that is not a complete simulation file)."""
        from .simfile import read_simulation_file

        return read_simulation_file(Path(path))

    @classmethod
    def from_stored(cls, arrays: dict[str, Float], current_off: Float | None, attrs: dict[str, Any],
                    path: Path | None = None) -> SimulationResult:
        """The result of a file's ``arrays`` (time and `SERIES`), ``current_off`` and
        root ``attrs``."""
        stop = str(attrs.get("stop_reason", "end"))
        stats: dict[str, Any] = {k: float(attrs[k]) for k in ("wall_time", "time_step")
                                 if k in attrs}
        arrays = dict(arrays)
        who = arrays.pop("current_off_magnet", None)
        positions = None
        stop_magnet: int | None = None
        if "magnet_positions" in attrs and int(attrs.get("n_magnets", 1)) > 1:
            positions = np.atleast_1d(np.asarray(attrs["magnet_positions"], dtype=float))
            k = int(attrs.get("stop_magnet", -1))
            stop_magnet = None if k < 0 else k
        trajectory = StoredTrajectory(
            **arrays, stop=None if stop == "end" else stop,
            stop_time=float(attrs.get("stop_time", math.nan)),
            impact_speed=float(attrs.get("impact_speed", math.nan)),
            current_off=current_off, stats=stats, positions=positions, stop_magnet=stop_magnet,
            current_off_magnet=None if who is None else np.asarray(who, dtype=np.int64))
        nan = math.nan
        cycle = StoredCycle(str(attrs.get("outcome", "?")), float(attrs.get("amplitude", nan)),
                            float(attrs.get("period", nan)), float(attrs.get("mean_gap", nan)),
                            float(attrs.get("settle_change", nan)))
        fit = None
        if "fit_max_rel_error" in attrs:
            fit = StoredFit(attrs["fit_max_rel_error"], attrs.get("fit_band_max", nan),
                            attrs.get("fit_states", 0), attrs.get("fit_exact", False),
                            attrs.get("fit_tolerance", nan))
        info = {k: v for k, v in attrs.items() if k not in _DERIVED and not _is_provenance(k)}
        prov = {k: v for k, v in attrs.items() if _is_provenance(k)}
        return cls(trajectory=trajectory, cycle=cycle, solver=str(attrs.get("solver", "?")),
                   fit=fit, info=info, provenance=prov, path=path)

    def to_hdf5(self, path: str | Path) -> Path:
        """Write the HDF5 file (``kind = "simulation"``) atomically, with `provenance`
        (set by `hlstab.simulate` and when read from a file)."""
        import h5py

        from .files import hdf5_image, write_safely
        from .io import DatasetMeta, write_dataset

        if not self.provenance:
            raise ValueError("provenance: this result has no provenance (the config of the run); "
                             "write it with save(path, config)")
        tr = self.trajectory

        def fill(target: Any) -> None:
            with h5py.File(target, "w") as f:
                for key, value in self.provenance.items():
                    f.attrs[key] = value
                for key, value in self.attributes().items():
                    if value is None:
                        continue
                    f.attrs[key] = value
                f.attrs["attribute_units"] = json.dumps(self.attribute_units())
                f.attrs["outcomes"] = ", ".join(OUTCOMES)
                write_dataset(f, "time", tr.time, DatasetMeta("s", ("time",), "simulated time"))
                dims: tuple[str, ...] = ("time",) if self.positions is None else ("time", "magnet")
                for name, units, desc in SERIES:
                    write_dataset(f, name, getattr(tr, name), DatasetMeta(units, dims, desc))
                off = self.current_off
                write_dataset(f, "current_off", np.zeros((0, 2)) if off is None else off,
                              DatasetMeta("s", ("interval", "bound"),
                                          "[start, end] of each interval with the current at zero "
                                          "(end nan: still off at the end)"))
                if self.positions is not None:
                    write_dataset(f, "magnet", np.arange(self.n_magnets, dtype=np.int64),
                                  DatasetMeta("1", ("magnet",), "index of the magnet (from 0, in "
                                              "the order of [vehicle] magnets)"))
                    who = getattr(tr, "current_off_magnet", None)
                    write_dataset(f, "current_off_magnet",
                                  np.zeros(0, np.int64) if who is None else np.asarray(who, np.int64),
                                  DatasetMeta("1", ("interval",), "the magnet of each interval "
                                              "of /current_off"))

        return write_safely(path, hdf5_image(fill))  # lock, temporary, rename, full disk

    def to_csv(self, path: str | Path) -> Path:
        """The time series as a CSV table (header row with units), written atomically."""
        from .files import write_safely

        tr = self.trajectory
        cols = [("time", "s", tr.time)]
        if self.positions is None:
            cols += [(n, u, getattr(tr, n)) for n, u, _ in SERIES]
        else:  # one column per magnet: gap[1], gap[2], ...
            cols += [(f"{n}[{k + 1}]", u, np.asarray(getattr(tr, n))[:, k])
                     for n, u, _ in SERIES for k in range(self.n_magnets)]

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                wr = csv.writer(fh)
                wr.writerow([f"{n} ({u})" for n, u, _ in cols])
                data = np.column_stack([c for _, _, c in cols])
                fh.writelines(",".join(f"{x:.10g}" for x in row) + "\n" for row in data)

        return write_safely(path, write)  # lock, temporary, rename, full disk
