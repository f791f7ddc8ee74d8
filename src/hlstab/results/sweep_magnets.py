"""What a sweep of several magnets adds to a sweep file (docs/model.md section 14; the
layout is in `hlstab.results.sweep`'s docstring): the per-magnet datasets, the curve index
along the boundaries, the root attributes of the layout, their validation on reading, and
the layout's accessors of `hlstab.results.sweep.SweepResult` (`MagnetLayout`).  A sweep of
one magnet has none of it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from .hdf5 import decoded, required_attr

if TYPE_CHECKING:  # pragma: no cover - typing only
    import h5py

    from ..config.schema import Config

__all__ = ["CURVE_DESCRIPTION", "MAGNET_DATASETS", "MagnetLayout", "boundaries_note", "check_magnets",
           "curve_variables", "layout_attributes"]

Float = NDArray[np.float64]

#: the per-magnet datasets of a sweep of several magnets: (name, units, description)
MAGNET_DATASETS: tuple[tuple[str, str, str], ...] = (
    ("magnet_kp_min", "V/m", "Kp_min,n = R I_ss,n / gap of each magnet (kp_min: the largest)"),
    ("magnet_force", "N", "steady force of each magnet"),
    ("magnet_current", "A", "steady current I_ss,n of each magnet"),
)
CURVE_DESCRIPTION = ("which of the N D-decomposition curves (roots of chi(i omega) in zeta = "
                     "Kp + i omega Kd) the row is on; -1 on the NaN rows")


def curve_variables(s: Any, variable: Any) -> dict[str, Any]:
    """``{"curve": variable(...)}``: the curve index along the slice ``s``'s boundary (several
    magnets), ``{}`` if it has none; ``variable`` is `hlstab.results.sweep.Variable`."""
    curve = getattr(s, "boundary_curve", None)
    if curve is None:
        return {}
    return {"curve": variable(np.asarray(curve, dtype=np.int8), "1", ("sample",), CURVE_DESCRIPTION)}


def layout_attributes(config: Config) -> dict[str, Any]:
    """The root attributes of the layout (``{}`` for one magnet: its file is unchanged)."""
    vehicle = config.vehicle
    if vehicle.n_magnets == 1:
        return {}
    return {
        "n_magnets": int(vehicle.n_magnets),
        "magnet_positions": np.asarray(vehicle.magnets, dtype=float),
        "body": vehicle.body,
        "J": float("nan") if vehicle.J is None else float(vehicle.J),
    }


def boundaries_note(res: Any) -> str:
    """What the /boundaries description adds for several magnets (``""`` for one): the curve
    index, and that the Hopf criticality is absent where no curve carries it."""
    if res.n_magnets == 1:
        return ""
    note = f"; {res.n_magnets} magnets: the curve index of each row in curve"
    if not any("criticality" in b.extra for b in res.boundaries.values()):
        note += "; no Hopf criticality along the curves (not computed for several magnets yet)"
    return note


def _fail(path: Path, problem: str) -> UserError:
    return UserError(f"{path}: {problem}")


def check_magnets(f: h5py.File, path: Path, outer_shape: tuple[int, ...]) -> int:
    """The layout of a sweep of several magnets: the root attributes ``n_magnets``
    (2..MAX_MAGNETS), ``magnet_positions``, ``body``, ``J`` and the per-magnet datasets of
    shape ``outer_shape + (N,)``; returns ``N`` (1 for a file without them, which must have
    no per-magnet dataset)."""
    import h5py

    from ..config.parameters import MAX_MAGNETS

    st = f["stability"]
    names = [name for name, _, _ in MAGNET_DATASETS]
    if "n_magnets" not in f.attrs:
        stray = [n for n in (*names, "magnet") if n in st]
        if stray:
            raise _fail(path, f"/stability/{stray[0]} in a sweep without n_magnets")
        return 1
    try:
        n = int(f.attrs["n_magnets"])
    except (TypeError, ValueError):
        raise _fail(path, "attribute 'n_magnets' is not a whole number") from None
    if not 2 <= n <= MAX_MAGNETS:
        raise _fail(path, f"attribute 'n_magnets' = {n}: expected 2 to {MAX_MAGNETS}")
    x = np.atleast_1d(np.asarray(required_attr(f, "magnet_positions", path)))
    if x.dtype.kind not in "fiu" or x.shape != (n,) or not np.all(np.isfinite(x)):
        raise _fail(path, f"attribute 'magnet_positions': {n} finite positions expected")
    body = decoded(required_attr(f, "body", path))
    if body not in ("modules", "rigid"):
        raise _fail(path, f"attribute 'body' = {body!r}: expected 'modules' or 'rigid'")
    J = float(required_attr(f, "J", path))
    if body == "rigid" and not (np.isfinite(J) and J > 0):
        raise _fail(path, f"attribute 'J' = {J!r}: a rigid body needs a positive pitch inertia")
    for name in names:
        if name not in st:
            raise _fail(path, f"/stability/{name} missing (a sweep of {n} magnets)")
        a = st[name]
        if not isinstance(a, h5py.Dataset) or a.shape != (*outer_shape, n) or a.dtype.kind != "f":
            raise _fail(path, f"/stability/{name}: floats of shape {(*outer_shape, n)} expected")
    return n


class MagnetLayout:
    """The layout's accessors of a sweep result (a mixin of
    `hlstab.results.sweep.SweepResult`, which provides ``attrs``, ``extra``, ``n_slices``
    and ``slice_kp_min``)."""

    attrs: dict[str, Any]
    extra: dict[str, Any]

    @property
    def n_slices(self) -> int:  # pragma: no cover - SweepResult's
        raise NotImplementedError

    def slice_kp_min(self, i: int) -> float:  # pragma: no cover - SweepResult's
        raise NotImplementedError

    @property
    def n_magnets(self) -> int:
        """How many magnets carry the vehicle (1 for a file without the attribute)."""
        return int(self.attrs.get("n_magnets", 1))

    @property
    def magnet_positions(self) -> Float:
        """The magnets' positions along the vehicle (m, ahead positive; ``[0]`` for one)."""
        return np.atleast_1d(np.asarray(self.attrs.get("magnet_positions", [0.0]), dtype=float))

    @property
    def body(self) -> str:
        """``"modules"`` or ``"rigid"`` (docs/model.md section 14)."""
        return str(self.attrs.get("body", "modules"))

    def magnet_kp_mins(self, i: int) -> Float:
        """``Kp_min,n`` of every magnet at slice ``i`` (V/m; one magnet: ``[slice_kp_min]``)."""
        var = self.extra.get("magnet_kp_min")
        if var is None:
            return np.array([self.slice_kp_min(i)])
        return np.asarray(var.data, dtype=float).reshape(self.n_slices, -1)[i]

    def layout_text(self) -> str:
        """``"magnets: 2 modules at -6.25 m, 6.25 m"`` (``"magnets: rigid body, J = 9.18e+04
        kg m^2, at -6 m, 6 m"``); ``""`` for one magnet."""
        if self.n_magnets == 1:
            return ""
        at = ", ".join(f"{x:g} m" for x in self.magnet_positions)
        if self.body == "rigid":
            return f"magnets: rigid body, J = {float(self.attrs.get('J', np.nan)):.3g} kg m^2, at {at}"
        return f"magnets: {self.n_magnets} modules at {at}"
