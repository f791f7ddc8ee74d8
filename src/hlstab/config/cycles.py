"""The ``[cycles]`` section: what `hlstab cycles` continues and its numerics
(docs/model.md section 13).

The fixed gains come from ``[control]`` and the speed from here or ``[simulation]``
unless the command line gives them (``--kp``, ``--kd``, ``--v-ratio``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from .parameters import SWEEPABLE
from .schema import Section

__all__ = ["CyclesConfig"]


class CyclesConfig(Section):
    """Periodic-orbit branches (`hlstab cycles`): along which parameter, from where, and
    the harmonic balance's and the continuation's numerics."""

    section_name = "cycles"
    along: str = Field(
        default="Kd", description="the continued parameter: 'Kd', 'Kp', 'v_ratio', or a physical "
        "[sweep] axis ('R', 'M', 'gap', 'EI', ...; harmonic balance only)")
    start: Literal["hopf", "cycle"] = Field(
        default="hopf", description="'hopf': a branch from every Hopf point of the line; 'cycle': "
        "from the cycle hlstab simulate settles on at the point, both ways")
    v_ratio: float | None = Field(default=None, ge=0, le=5, description="speed v / c_cr of a "
                                  "line of fixed speed (none: [simulation] v_ratio)",
                                  json_schema_extra={"unit": "1"})
    to: float | None = Field(default=None, description="end the branches where the parameter "
                             "passes this value (SI; v / c_cr along v_ratio; none: no bound); "
                             "along a physical axis from 'hopf' needed: the Hopf points are "
                             "looked for between the axis's value and this")
    method: Literal["auto", "harmonic_balance", "shooting"] = Field(
        default="auto", description="periodic-orbit method: 'auto' (harmonic balance while the "
        "cycle is smooth, shooting from the clamp onset on), 'harmonic_balance' (the exact "
        "receptance) or 'shooting' (the fast solver's fit; Kp and Kd only)")
    harmonics: int = Field(default=12, ge=2, le=80, description="harmonics of the balance")
    max_points: int = Field(default=200, ge=2, le=5000, description="points per branch at most")
    step: float = Field(default=0.05, gt=0, le=1, description="first continuation step (scaled "
                        "arclength)")
    max_step: float = Field(default=0.2, gt=0, le=1, description="largest continuation step "
                            "(scaled arclength)")
    amplitude: float = Field(default=1e-4, gt=0, lt=0.01, description="gap amplitude (m, a "
                             "number) of the first cycle next to a Hopf point")

    @field_validator("along")
    @classmethod
    def _known_axis(cls, value: str) -> str:
        if value not in ("Kd", "Kp", "v_ratio") and value not in SWEEPABLE:
            raise ValueError(f"must be 'Kd', 'Kp', 'v_ratio' or a [sweep] axis "
                             f"({', '.join(SWEEPABLE)}), got {value!r}")
        return value
