"""A simulated time history with its verdict, and its HDF5 and CSV files (``kind = "simulation"``).

:class:`SimulationResult` is what :func:`hlstab.runs.simulation.run_simulation`
returns; ``.save`` writes the HDF5 layout (summary attributes with
``attribute_units``, the time series of :data:`SERIES`, ``current_off``),
``.to_csv`` a table.  The physics stays out: the trajectory, the cycle and the
fit are plain data from :mod:`hlstab.nonlinear`.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..nonlinear.classify import OUTCOMES

if TYPE_CHECKING:
    from ..config.schema import Config
    from ..nonlinear.classify import Cycle
    from ..nonlinear.plant import Trajectory
    from ..nonlinear.rational import RationalFit

__all__ = ["ATTRIBUTE_UNITS", "SERIES", "SimulationResult"]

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


@dataclass
class SimulationResult:
    """A simulated time history with its verdict (SI units throughout).

    ``trajectory`` holds the arrays; ``cycle`` the outcome and the final
    cycle; ``fit`` the rational guideway of the fast solver (``None`` for the
    reference solver); ``info`` the run's parameters (speed, gains, R, ...).
    """

    trajectory: Trajectory
    cycle: Cycle
    solver: str
    fit: RationalFit | None
    info: dict[str, Any]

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

    def summary(self) -> dict[str, Any]:
        """The summary attributes of the HDF5 file (SI; units in :data:`ATTRIBUTE_UNITS`)."""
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
            "current_off_count": int(len(tr.current_off)),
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
        return out

    def summary_line(self) -> str:
        """One line for the terminal: outcome, amplitude, period, fit error, R."""
        cy, tr = self.cycle, self.trajectory
        parts = [f"outcome: {cy.outcome}"]
        if cy.outcome == "collision":
            parts.append(f"at t = {tr.stop_time:.4g} s, impact speed {tr.impact_speed:.3g} m/s")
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
                             f"{self.fit.n_states} states)")
        else:
            parts.append(f"reference solver, step {self.trajectory.stats.get('time_step', math.nan):.3g} s")
        parts.append(f"R = {self.info.get('R', math.nan):g} ohm")
        return "; ".join(parts)

    def save(self, path: str | Path, config: Config) -> Path:
        """Write the HDF5 file (``kind = "simulation"``) atomically, with provenance."""
        import h5py

        from .io import atomic_output, write_dataset, write_provenance

        path = Path(path)
        tr = self.trajectory
        with atomic_output(path) as tmp:
            with h5py.File(tmp, "w") as f:
                write_provenance(f, config, "simulation")
                for key, value in self.summary().items():
                    if value is None:
                        continue
                    f.attrs[key] = value
                f.attrs["attribute_units"] = json.dumps(ATTRIBUTE_UNITS)
                f.attrs["outcomes"] = ", ".join(OUTCOMES)
                write_dataset(f, "time", tr.time, "s", ("time",), "simulated time")
                for name, units, desc in SERIES:
                    write_dataset(f, name, getattr(tr, name), units, ("time",), desc)
                write_dataset(f, "current_off", tr.current_off.reshape(-1, 2), "s",
                              ("interval", "bound"),
                              "[start, end] of each interval with the current at zero "
                              "(end nan: still off at the end)")
        return path

    def to_csv(self, path: str | Path) -> Path:
        """The time series as a CSV table (header row with units), written atomically."""
        from .io import atomic_output

        path = Path(path)
        tr = self.trajectory
        cols = [("time", "s", tr.time)] + [(n, u, getattr(tr, n)) for n, u, _ in SERIES]
        with atomic_output(path) as tmp:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                wr = csv.writer(fh)
                wr.writerow([f"{n} ({u})" for n, u, _ in cols])
                data = np.column_stack([c for _, _, c in cols])
                fh.writelines(",".join(f"{x:.10g}" for x in row) + "\n" for row in data)
        return path
