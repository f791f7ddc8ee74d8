"""The ``[vehicle]`` section: the vehicle's mass and the magnets that carry it
(docs/model.md section 14).

``magnets`` are the positions along the vehicle (the default, one magnet at 0, is the
single magnet of sections 2-13), ``body`` is ``"modules"`` or ``"rigid"``, ``J`` the rigid
body's pitch inertia.  The checks that need no physics are here; a layout that needs a
magnet to push is refused where the model is built (`hlstab.model.bridge`).
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator

from .grids import convert
from .parameters import MAX_MAGNETS
from .schema import Section, quantity

__all__ = ["VehicleConfig"]


class VehicleConfig(Section):
    """The vehicle: its mass and the magnets that carry it (docs/model.md section 14).

    ``magnets`` are the positions of the magnets along the vehicle (m, ahead positive, from
    the centre of mass); the default is one magnet at 0, the single magnet of sections 2-13.
    ``body = "modules"``: ``N`` independent masses ``M/N`` coupled only through the guideway;
    ``"rigid"``: one body of mass ``M`` and pitch inertia ``J`` (heave and pitch).  Every
    magnet has the [magnet] coil and the [control] gains.  Refused: more than
    ``MAX_MAGNETS`` magnets, a rigid body with one magnet or two at one position, ``J``
    missing (or ``<= 0``) for a rigid body, ``J`` for modules.  A layout whose steady state
    needs a magnet to push is known only with the guideway: `hlstab.model.bridge` refuses it.
    """

    section_name = "vehicle"
    M: float = quantity("vehicle", "M")
    body: Literal["modules", "rigid"] = Field(
        default="modules", description="'modules' (N independent masses M/N) or 'rigid' (one body "
        "of mass M and pitch inertia J)")
    magnets: tuple[float, ...] = Field(
        default=(0.0,), description="positions of the magnets along the vehicle (ahead positive, "
        "from the centre of mass), e.g. ['-6 m', '6 m']", json_schema_extra={"unit": "m"})
    J: float | None = quantity("vehicle", "J")

    @field_validator("magnets", mode="before")
    @classmethod
    def _positions(cls, value: Any, info: ValidationInfo) -> Any:
        items = [value] if isinstance(value, str | int | float) else value
        if not isinstance(items, list | tuple) or not items:
            raise ValueError("give a list of positions along the vehicle, e.g. ['-6 m', '6 m']")
        if len(items) > MAX_MAGNETS:
            raise ValueError(f"at most {MAX_MAGNETS} magnets, got {len(items)}")
        positions = tuple(convert(item, "m") for item in items)
        if not all(math.isfinite(x) for x in positions):
            raise ValueError("positions must be finite numbers")
        if info.data.get("body") == "rigid":
            if len(positions) < 2:
                raise ValueError("a rigid body needs at least two magnets (one magnet cannot "
                                 "hold its pitch)")
            repeated = [x for i, x in enumerate(positions) if x in positions[:i]]
            if repeated:
                raise ValueError(f"two magnets of a rigid body at one position ({repeated[0]:g} m)")
        return positions

    @field_validator("J", mode="after")
    @classmethod
    def _inertia(cls, J: float | None, info: ValidationInfo) -> float | None:
        body = info.data.get("body")
        if body == "modules" and J is not None:
            raise ValueError("only a rigid body has a pitch inertia (body = 'modules': drop J)")
        if body == "rigid" and J is None:
            raise ValueError("a rigid body (body = 'rigid') needs its pitch inertia J, "
                             "e.g. J = '1e5 kg*m^2'")
        return J

    def table(self) -> dict[str, Any]:
        """As `Section.table`, without the layout when it is the default (one magnet at 0 on
        modules), so that the resolved config of a single magnet reads as before."""
        out = super().table()
        if self.magnets == (0.0,) and self.body == "modules":
            del out["magnets"], out["body"]
        else:
            out["magnets"] = list(self.magnets)
        return out

    @property
    def n_magnets(self) -> int:
        return len(self.magnets)
