"""The plan of a sweep: its axes, its slices, and the fixed chains of slices.

A sweep is a set of *slices* (one gain plane ``(Kd, Kp)`` at one point of the
outer axes: ``v_ratio`` first, then the swept parameters), numbered ``0 ..
n_slices - 1`` in C order over the outer axes.  Slice ``i`` is a pure function
of the config and ``i`` -- plus, where eigenvalues are continued in speed, the
eigenvalues of the slice before it in its *chain*.

Chains are defined by the plan alone (never by the number of workers, the
backend or what an interrupted run had finished): consecutive speeds at fixed
other parameters, cut into blocks of `CHAIN_LENGTH`; a chain's first slice
starts from no previous eigenvalues.  Continuation is used only on planes of at
most ``CONTINUATION_MAX_POINTS`` points (as `evaluate_slice`
does); otherwise every slice is its own chain.  So a slice's bits depend on the
config only, and a file is bit-identical whatever the chunking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.schema import Config
from ..linear.counting import GainPlane
from ..linear.plane import CONTINUATION_MAX_POINTS
from ..model.bridge import GAIN_AXES
from ..results.sweep import Axis  # one Axis for the plan and the result

__all__ = ["CHAIN_LENGTH", "Axis", "SweepPlan", "plan_sweep"]

#: speeds per continuation chain (eigenvalues of a speed seed the next speed's)
CHAIN_LENGTH = 8


@dataclass(frozen=True)
class SweepPlan:
    """The grids of a sweep: outer axes (``v_ratio`` first, then swept parameters) and the
    gain plane of the configured interface (``Kp``/``Kd``, or ``k_c``/``c_c``)."""

    outer: tuple[Axis, ...]
    gain_p: Axis  # first gain (columns): kp or k_c
    gain_d: Axis  # second gain (rows): kd or c_c
    plane: GainPlane  # the values the engine evaluates

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return tuple(ax.values.size for ax in self.outer)

    @property
    def n_slices(self) -> int:
        return int(np.prod(self.outer_shape))

    @property
    def plane_points(self) -> int:
        """Grid points of one gain plane."""
        return int(self.plane.kp.size) * int(self.plane.kd.size)

    def point(self, i: int) -> tuple[float, dict[str, float | str]]:
        """``(v_ratio, {parameter: value})`` of slice ``i`` (C order over the outer axes)."""
        idx = np.unravel_index(i, self.outer_shape)
        values = {ax.name: ax.values[k] if ax.values.dtype == object else float(ax.values[k])
                  for ax, k in zip(self.outer, idx, strict=True)}
        return float(values.pop("v_ratio")), values

    def order(self) -> list[int]:
        """Slice indices with ``v_ratio`` varying fastest (for continuation in speed)."""
        grid = np.arange(self.n_slices).reshape(self.outer_shape)
        return [int(i) for i in np.moveaxis(grid, 0, -1).ravel()]

    def continues(self, eigenvalues: bool) -> bool:
        """Whether eigenvalues are continued in speed along the chains."""
        return eigenvalues and self.plane_points <= CONTINUATION_MAX_POINTS

    def chains(self, eigenvalues: bool = True) -> list[list[int]]:
        """The fixed chains: runs of at most `CHAIN_LENGTH` consecutive speeds at
        fixed other parameters (single slices when nothing is continued)."""
        order = self.order()
        if not self.continues(eigenvalues):
            return [[i] for i in order]
        n_v = self.outer_shape[0]
        out = []
        for start in range(0, len(order), n_v):
            run = order[start : start + n_v]
            out += [run[k : k + CHAIN_LENGTH] for k in range(0, n_v, CHAIN_LENGTH)]
        return out


def plan_sweep(config: Config) -> SweepPlan:
    """The axes of ``config``'s sweep."""
    sw = config.sweep
    outer = [Axis("v_ratio", sw.v_ratio.array, "1", "vehicle speed v / c_cr")]
    if sw.guideway_model is not None:
        outer.append(Axis("guideway_model", np.array(sw.guideway_model, dtype=object), "1",
                          "guideway model (beam: docs/model.md; rigid: G0hat = 0; lumped: 1 DOF)"))
    for name, grid in sw.parameter_axes():
        unit = str(type(sw).model_fields[name].json_schema_extra["unit"])  # type: ignore[index]
        outer.append(Axis(name, grid.array, unit, f"swept parameter {name}"))
    kind = config.suspension.kind
    (p_name, p_unit), (d_name, d_unit) = GAIN_AXES[kind]
    if kind == "ems":
        gp, gd = sw.Kp.array, sw.Kd.array
        plane = GainPlane(gp, gd)
        desc = ("proportional gain Kp", "derivative gain Kd")
    elif kind == "spring":
        gp, gd = sw.k_c.array, sw.c_c.array
        plane = GainPlane(gp, gd)
        desc = ("contact stiffness k_c", "contact damping c_c")
    else:  # rigid contact: one point, k_c = infinity (the engine evaluates chi = den_G H)
        gp, gd = np.array([np.inf]), np.array([0.0])
        plane = GainPlane(np.array([1.0]), np.array([0.0]))
        desc = ("contact stiffness k_c (rigid contact)", "contact damping c_c")
    return SweepPlan(
        outer=tuple(outer),
        gain_p=Axis(p_name, gp, p_unit, desc[0]),
        gain_d=Axis(d_name, gd, d_unit, desc[1]),
        plane=plane,
    )
