"""The time-domain solvers behind one interface (docs/model.md section 8).

As ``scipy.integrate.solve_ivp`` dispatches its methods, `solve` runs
one nonlinear time history with the solver named by ``method``:

    from hlstab.nonlinear.solvers import solve
    traj = solve(plant, guideway, initial, duration=10.0, method="fast", output_step=1e-3)

Each method lives in its own module, registered in `METHODS` with the
dataclass of its options and its entry point ``solve(plant, guideway,
initial, duration, options) -> Trajectory``:

* ``"fast"`` (`.fast`): a stable rational fit of the guideway as a state
  space, the whole model one stiff ODE (LSODA, analytic Jacobian, events);
* ``"reference"`` (`.reference`): the published discretised convolution
  with the exact kernel, second order in the step.

``guideway`` is any model guideway (`hlstab.model.guideway`), evaluated
at the plant's speed ``plant.v``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields
from typing import TYPE_CHECKING, Any, NamedTuple

from . import fast, reference

if TYPE_CHECKING:
    from ...model.guideway import Guideway
    from ..plant import InitialState, Plant, Trajectory

__all__ = ["METHODS", "Method", "SolverOptionError", "options_for", "solve"]


class SolverOptionError(ValueError):
    """An unknown solver method or option (names it)."""


class Method(NamedTuple):
    """A registered solver: the dataclass of its options and its entry point."""

    options: type
    solve: Callable[..., Trajectory]


#: the solvers by name, as ``solve_ivp``'s ``method``
METHODS: dict[str, Method] = {
    "fast": Method(fast.FastOptions, fast.solve),
    "reference": Method(reference.ReferenceOptions, reference.solve),
}


def options_for(method: str, **options: Any) -> Any:
    """The options dataclass of ``method`` built from keywords (unknown names refused)."""
    if method not in METHODS:
        raise SolverOptionError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    cls = METHODS[method].options
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise SolverOptionError(f"option {unknown[0]!r} is not an option of the {method!r} solver "
                                f"(options: {', '.join(sorted(known))})")
    return cls(**options)


def solve(plant: Plant, guideway: Guideway, initial: InitialState, duration: float,
          method: str = "fast", **options: Any) -> Trajectory:
    """One nonlinear time history of ``plant`` on ``guideway`` from ``initial`` over ``duration`` (s).

    ``method`` names a solver of `METHODS`; ``options`` are the fields
    of its options dataclass (`.fast.FastOptions`,
    `.reference.ReferenceOptions`).
    """
    opts = options_for(method, **options)
    return METHODS[method].solve(plant, guideway, initial, duration, opts)
