"""The accuracy figures of docs/magnets-simulation.md: the common-pole fit of G(x_n - x_m, s)
against the exact cross receptance and the modal kernel, the reference solver's pair
kernels, and the two solvers against each other as the step shrinks.

    python scripts/check_magnets_sim.py            # about a minute on an idle 2-core machine

Prints one line per figure; timings are wall-clock on whatever the machine is doing.
"""

from __future__ import annotations

import time

import numpy as np

from hlstab.model.cross import BeamCross, cross_receptance
from hlstab.model.guideway import Beam
from hlstab.model.magnets import MagnetArray
from hlstab.nonlinear.array_plant import ArrayInitialState, ArrayPlant
from hlstab.nonlinear.array_rational import FitRequest, array_guideway
from hlstab.nonlinear.kernel import modal_cross_response
from hlstab.nonlinear.solvers.array_fast import array_band, simulate_array_fast
from hlstab.nonlinear.solvers.array_reference import solve_array_reference
from hlstab.nonlinear.solvers.fast import FastOptions
from hlstab.nonlinear.solvers.reference import ReferenceOptions

BEAM = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)


def layout(positions: tuple[float, ...], body: str = "modules") -> MagnetArray:
    J = 7650.0 * 36.0 / 3.0 if body == "rigid" else None
    return MagnetArray(guideway=BeamCross(BEAM), positions=positions, body=body, M=7650.0,
                       C=0.05, R=5.0, gap=0.015, J=J)


def fits() -> None:
    print("fit of G(x_n - x_m, i omega), error of |G0hat| over 0-band (validated), off-grid, "
          "impulse responses vs the modal kernel (of max |G0(t)|), states, time")
    t = np.array([0.005, 0.02, 0.05, 0.1, 0.3])
    for vr, pos in ((0.5, (-6.0, 6.0)), (0.5, (-2.5, 2.5)), (1.3, (-6.25, 6.25)),
                    (1.3, (-12.5, 12.5)), (0.8, (-6.0, 0.0, 6.0))):
        v = vr * BEAM.critical_speed
        arr = layout(pos)
        plant = ArrayPlant.from_array(arr, arr.steady_state(v), 20e3, 40e3)
        band = array_band(BEAM, v, plant)
        t0 = time.perf_counter()
        fit = array_guideway(arr.guideway, arr.offsets, v, FitRequest(band, 1e-4), BEAM)
        wall = time.perf_counter() - t0
        w = np.random.default_rng(0).uniform(1.0, band, 500)
        exact = cross_receptance(BEAM, arr.offsets, 1j * w, v)
        g0 = np.abs(cross_receptance(BEAM, np.array(0.0), 1j * w, v))
        off = np.max(np.abs(fit.model.receptance(1j * w) - exact) / g0[:, None, None])
        scale = np.abs(modal_cross_response(BEAM, v, 0.0, np.linspace(0.002, 0.1, 50))).max()
        got = fit.model.impulse_response(t)
        imp = max(np.abs(got[:, i, j] - modal_cross_response(BEAM, v, float(arr.offsets[i, j]), t)).max()
                  for i in range(arr.n) for j in range(arr.n)) / scale
        print(f"  {vr:.1f} c_cr, magnets at {pos} m: band {band:.0f} rad/s, "
              f"validated {fit.max_rel_error:.1e}, off-grid {off:.1e}, impulse {imp:.1e}, "
              f"{fit.n_states} states, {wall:.1f} s")


def solvers() -> None:
    print("fast vs reference (exact pair kernels): max gap difference / max excursion, 0.2 s")
    v = 0.5 * BEAM.critical_speed
    init = ArrayInitialState(gap_offsets=(1e-3, -5e-4))
    for body in ("modules", "rigid"):
        arr = layout((-6.0, 6.0), body)
        plant = ArrayPlant.from_array(arr, arr.steady_state(v), 20e3, 40e3)
        fit = array_guideway(arr.guideway, arr.offsets, v, FitRequest(3000.0, 1e-5), BEAM)
        fast = simulate_array_fast(plant, fit.model, init, 0.2, FastOptions(rtol=1e-10, atol=1e-13))
        exc = np.abs(fast.gap - 0.015).max()
        for h in (2e-4, 1e-4, 5e-5):
            t0 = time.perf_counter()
            ref = solve_array_reference(plant, BEAM, init, 0.2, ReferenceOptions(time_step=h))
            wall = time.perf_counter() - t0
            print(f"  {body}, h = {h:g} s: {np.abs(fast.gap - ref.gap).max() / exc:.2e} "
                  f"({wall:.1f} s)")


if __name__ == "__main__":
    fits()
    solvers()
