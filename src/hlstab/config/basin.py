"""The ``[basin]`` section: grids and run settings of a critical-disturbance map (`hlstab basin`).

The grids are the atlas's (``v_ratio``, ``Kp``, ``Kd``, any parameter axis of ``[sweep]``;
the sweep grammar); the run settings default to ``[simulation]``'s.  Instead of the
atlas's fixed perturbation the map searches, per linearly stable point, the smallest gap
offset from which the run does not return (docs/model.md section 13): ``tolerance`` is
the bisection's bracket width, ``max_offset`` the largest offset tried (none: 0.9 of the
nominal gap), ``scan_steps`` the rungs of the bracketing scan (``max_offset / 2**k``).
"""

from __future__ import annotations

from typing import Any, Self

from pydantic import Field, field_validator, model_validator

from .atlas import AtlasConfig
from .grids import convert

__all__ = ["BASIN_ONLY", "BasinConfig"]

#: keys of [basin] that [atlas] does not have
BASIN_ONLY = ("tolerance", "max_offset", "scan_steps")
#: keys of [atlas] that make no sense for a basin (the offset is what it searches)
_NOT_BASIN = ("gap_offset", "velocity_offset", "continuation")


class BasinConfig(AtlasConfig):
    """Grids and run settings of `hlstab basin` (docs/model.md section 13).

    Default: 1.3 c_cr, 41 x 41 gains over the published window, 30 s runs, the critical
    offsets to 0.05 mm, up to 0.9 of the nominal gap.  ``gap_offset``,
    ``velocity_offset`` and ``continuation`` of ``[atlas]`` are not basin keys.
    """

    section_name = "basin"
    tolerance: float = Field(default=5e-5, gt=0, description="width of the bisection's final "
                             "bracket: the critical offsets are found to this (m)",
                             json_schema_extra={"unit": "m"})
    max_offset: float | None = Field(default=None, gt=0, description="largest gap offset tried "
                                     "(m; none: 0.9 of the nominal gap); +inf where it returns",
                                     json_schema_extra={"unit": "m"})
    scan_steps: int = Field(default=4, ge=1, le=30, description="rungs of the bracketing scan: "
                            "max_offset / 2**k, k = scan_steps-1 .. 0")

    @field_validator("tolerance", "max_offset", mode="before")
    @classmethod
    def _length(cls, value: Any) -> Any:
        return None if value is None else convert(value, "m")

    @model_validator(mode="after")
    def _no_offsets(self) -> Self:
        for name in _NOT_BASIN:
            if getattr(self, name) is not None:
                raise ValueError(f"{name}: not a [basin] key (the basin searches the gap offset "
                                 "itself; give tolerance, max_offset or scan_steps)")
        if self.max_offset is not None and self.tolerance >= self.max_offset:
            raise ValueError(f"tolerance: must be below max_offset ({self.tolerance:g} m >= "
                             f"{self.max_offset:g} m)")
        return self

    def atlas_table(self) -> dict[str, Any]:
        """The keys this section shares with ``[atlas]`` (the grids and run settings)."""
        return {k: v for k, v in self.table().items() if k not in BASIN_ONLY}
