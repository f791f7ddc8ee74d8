"""The parts of an atlas of a vehicle of several magnets (`hlstab.runs.atlas`; docs/model.md
sections 12 and 14, docs/magnets-simulation.md "Atlas with several magnets").

The same plan, parts and engine as one magnet; per slice (speed and parameter set):

* the **guideway fit**: one common-pole matrix fit of ``G(x_n - x_m, s)``
  (`hlstab.nonlinear.array_rational.array_guideway`) at the slice's speed, band the largest
  automatic band over the slice's gain pairs (`hlstab.nonlinear.batch_array.array_shared_band`)
  unless ``fit_band`` is given; made once in the driver and kept as a driver part
  (`fit_part` / `fit_model`), shared by every point of the slice;
* the **linear part**: the certified count of ``chi_N`` on the slice's gain plane
  and the ``N`` D-decomposition curves clipped to the chart, as the sweep computes them
  (`hlstab.linear.array_plane.evaluate_array_slice`), and the
  largest ``Kp_min,n``; the spectral abscissa is not located (NaN);
* the **points**: pieces of `hlstab.runs.atlas.ARRAY_PIECE_POINTS`, each run by
  `hlstab.nonlinear.batch_array.simulate_array_batch` (one whole ``N``-magnet fast-solver run
  per point) from the uniform heave of every magnet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ..config.schema import Config
    from ..nonlinear.array_plant import ArrayPlant
    from ..nonlinear.array_rational import MatrixFit, StateSpaceArray

__all__ = ["array_plant", "array_points_part", "array_slice_fit",
           "array_stability_part", "fit_model", "fit_part"]


def _model(config: Config, params: dict[str, float]) -> Any:
    from ..model.bridge import build_model

    return build_model(config.with_parameters(params) if params else config,  # type: ignore[arg-type]
                       several_magnets=True)


def array_plant(config: Config, plan: Any, s: int) -> ArrayPlant:
    """The plant of slice ``s`` (its gains are replaced per point)."""
    from ..nonlinear.array_plant import ArrayPlant

    v_ratio, params = plan.point(s)
    model = _model(config, params)
    return ArrayPlant.from_array(model.magnet_array(), model.array_steady_state(v_ratio), 0.0, 0.0,
                                 plan.voltage_limit)


def array_slice_fit(config: Config, plan: Any, s: int) -> MatrixFit:
    """The matrix fit of slice ``s`` (module docstring)."""
    from ..model.cross import BeamCross, SharedMass
    from ..nonlinear.array_rational import FitRequest, array_guideway
    from ..nonlinear.batch_array import array_shared_band

    v_ratio, params = plan.point(s)
    model = _model(config, params)
    plant = array_plant(config, plan, s)
    grid = plan.inner_grid()
    band = plan.fit_band if plan.fit_band is not None else array_shared_band(
        model.guideway, plant, grid["Kp"], grid["Kd"])
    cross = BeamCross(model.guideway) if model.guideway.has_cuts else SharedMass(model.guideway)
    x = plant.positions
    return array_guideway(cross, x[:, None] - x[None, :], plant.v,
                          FitRequest(band, plan.fit_tolerance), model.guideway)


def fit_part(fit: MatrixFit) -> dict[str, NDArray]:
    """The driver part that keeps a slice's fit (the realisation and its summary)."""
    m = fit.model
    return {"A": m.A, "B": m.B, "C": m.C, "poles": m.poles, "residues": m.residues,
            "n_states": np.array(float(fit.n_states)), "max_rel_error": np.array(fit.max_rel_error),
            "omega_max": np.array(fit.omega_max)}


def fit_model(d: dict[str, NDArray]) -> StateSpaceArray:
    """The state-space guideway of a driver part written by `fit_part`."""
    from ..nonlinear.array_rational import StateSpaceArray

    return StateSpaceArray(A=np.asarray(d["A"], dtype=float), B=np.asarray(d["B"], dtype=float),
                           C=np.asarray(d["C"], dtype=float),
                           poles=np.asarray(d["poles"], dtype=np.complex128),
                           residues=np.asarray(d["residues"], dtype=np.complex128))


def array_stability_part(config: Config, plan: Any, s: int) -> dict[str, NDArray]:
    """The linear part of slice ``s`` (module docstring), in the arrays of one magnet's: the
    slice of `hlstab.linear.array_plane.evaluate_array_slice` (the sweep's own), verdicts
    only, with the Hopf criticality of the boundary (drawn as the single magnet's is)."""
    from ..linear.array_plane import evaluate_array_slice
    from ..linear.counting import GainPlane

    v_ratio, params = plan.point(s)
    model = _model(config, params)
    kp, kd = plan.axis("Kp").values, plan.axis("Kd").values
    arrays, _ = evaluate_array_slice(model, v_ratio, GainPlane(kp, kd),
                                     config.numerics.to_numerics(), verdicts_only=True)
    return {"n_unstable": np.asarray(arrays["n_unstable"], dtype=np.int8),
            "boundary": arrays["boundary"], "kp_min": arrays["kp_min"],
            "boundary_ell": arrays["boundary_ell"],
            "boundary_criticality": arrays["boundary_criticality"],
            "spectral_abscissa": np.full((kd.size, kp.size), np.nan)}


def array_points_part(config: Config, plan: Any, s: int, k: int,
                      ss: StateSpaceArray) -> dict[str, NDArray]:
    """Piece ``k`` (``plan.piece`` points) of slice ``s`` on the slice's fit ``ss``."""
    from ..nonlinear.batch import BatchPoints
    from ..nonlinear.batch_array import simulate_array_batch

    grid = plan.inner_grid()
    piece = plan.piece
    sl = slice(k * piece, min(plan.n_inner, (k + 1) * piece))
    res = simulate_array_batch(array_plant(config, plan, s), ss,
                               BatchPoints(grid["Kp"][sl], grid["Kd"][sl], grid["gap_offset"][sl],
                                           grid["velocity_offset"][sl]),
                               plan.settings, (config.simulation.rtol, config.simulation.atol))
    return {"outcome": res.outcome, **res.figures, "magnet": res.magnet, "failed": res.failed}
