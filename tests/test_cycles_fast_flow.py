"""Shooting's compiled grid flow (`hlstab.nonlinear.cycles.etd_flow`, docs/model.md section 13)
against independent references.

References: LSODA through ``solve_ivp`` at ``rtol`` 1e-12 (the orbit after one period, the
switch times of a clipping flow), central differences of that LSODA flow (the monodromy, the
fastest mode's column included: the initial layer), central differences of the grid map itself
(its derivative is the exact one of the map the residual evaluates), and the orbits and
multipliers that shooting with LSODA and Magnus steps converges to.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hlstab.config.schema import config_from_dict
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.nonlinear.cycles import etd_flow
from hlstab.nonlinear.cycles.etd_flow import ModalForm
from hlstab.nonlinear.cycles.shooting import ShootingOptions, ShootingProblem, ShootingSystem
from hlstab.nonlinear.cycles.shooting_start import correct, guess_from_hopf
from hlstab.nonlinear.plant import Plant
from hlstab.nonlinear.rational import StateSpaceGuideway, state_space_guideway
from hlstab.nonlinear.solvers.fast import automatic_band

V_RATIO, KP = 1.3, 2e4
TIGHT = ShootingOptions(method="LSODA", rtol=1e-12, atol=1e-15)


@pytest.fixture(scope="module")
def smooth():  # type: ignore[no-untyped-def]
    """The unstable smooth cycle 300 V s/m past the sub-critical Hopf point (Kd_H = 36.41 kV
    s/m), converged by shooting with the grid flow (the default)."""
    model = build_model(config_from_dict({}))
    hopf = hopf_on_line(MagnetOnGuideway.from_model(model, V_RATIO), kp=KP)
    kd = float(hopf.kd[0]) + 300.0
    plant = Plant.from_model(model, KP, kd, V_RATIO)
    fit = state_space_guideway(model.guideway, plant.v, automatic_band(model.guideway, plant.v, plant))
    problem = ShootingProblem(plant, fit.model, "Kd")
    y0 = guess_from_hopf(problem, kd, float(hopf.omega[0]), float(hopf.amplitude(dkd=300.0)[0]))
    y, _ = correct(problem, y0, kd)
    return {"problem": problem, "y": y, "kd": kd, "plant": problem.system(kd).plant,
            "guideway": fit.model}


def scaled_error(system: ShootingSystem, a: np.ndarray, b: np.ndarray) -> float:
    from hlstab.nonlinear.cycles.shooting import state_scale

    return float(np.max(np.abs(a - b) / state_scale(system)))


def test_the_flow_converges_to_lsoda(smooth) -> None:  # type: ignore[no-untyped-def]
    """One period of the smooth orbit: the grid flow's state against LSODA at rtol 1e-12, in the
    scaled units (mm, 0.1 m/s, ...): below 1e-8 at 1024 steps (measured 1.9e-9; LSODA at
    shooting's rtol 1e-10 is 1.5e-8 off), and the error falls with the grid (256 steps:
    2.8e-8)."""
    x0, T = smooth["problem"].split(smooth["y"])
    ref = ShootingSystem(smooth["plant"], smooth["guideway"], TIGHT).flow(x0, T, True, False).state
    errors = {}
    for grid in (256, 1024):
        sysm = ShootingSystem(smooth["plant"], smooth["guideway"], ShootingOptions(grid=grid))
        fl = sysm.flow(x0, T, True, False)
        assert fl.start is not None  # the grid flow, not LSODA
        errors[grid] = scaled_error(sysm, fl.state, ref)
    assert errors[1024] < 1e-8, errors
    assert errors[256] > 4 * errors[1024], errors


def test_a_clipping_flow_switches_where_lsoda_does(smooth) -> None:  # type: ignore[no-untyped-def]
    """From 4 times the smooth orbit's state the current switches off and on again within the
    period: the switch times agree with LSODA's (rtol 1e-12) to 1e-9 s (measured 4e-11 s) and
    the end state to 1e-7 (scaled; measured 4e-8); the dense output between the steps to 1e-7
    as well (measured 4e-8)."""
    x0, T = smooth["problem"].split(smooth["y"])
    x1 = 4.0 * x0
    ref = ShootingSystem(smooth["plant"], smooth["guideway"], TIGHT).flow(x1, T, True, False)
    sysm = ShootingSystem(smooth["plant"], smooth["guideway"])
    fl = sysm.flow(x1, T, True, False)
    kinds = [k for _, k in fl.switches]
    assert kinds == [k for _, k in ref.switches] and "off" in kinds and "on" in kinds
    assert np.abs(np.array([t for t, _ in fl.switches]) - [t for t, _ in ref.switches]).max() < 1e-9
    assert scaled_error(sysm, fl.state, ref.state) < 1e-7
    times = np.linspace(0.0, T, 97)[1:-1]
    X, on = fl.sample(times)
    Xr, on_r = ref.sample(times)
    assert np.array_equal(on, on_r)
    from hlstab.nonlinear.cycles.shooting import state_scale

    assert float(np.max(np.abs(X - Xr) / state_scale(sysm)[:, None])) < 1e-7


def central(system: ShootingSystem, x0: np.ndarray, T: float, j: int) -> np.ndarray:
    """d phi_T / d x0_j by central differences (step 1e-4 of the state's scale)."""
    from hlstab.nonlinear.cycles.shooting import state_scale

    d = np.zeros(system.size)
    d[j] = 1e-4 * state_scale(system)[j]
    return (system.flow(x0 + d, T, True, False).state - system.flow(x0 - d, T, True, False).state) / (2 * d[j])


def test_the_derivative_is_that_of_the_map_and_of_the_flow(smooth, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The monodromy the grid flow carries equals central differences of its own map (to 1e-7
    of its norm, measured 1.3e-10: forward mode through the stages) and of LSODA's flow at rtol
    1e-12 (to 1e-5, measured 6.4e-7), the column of the fastest mode (-1.2e5 1/s) included;
    without the substeps at the start that resolve a perturbed fast mode's initial layer that
    column is off by more than 1e-2 (measured 0.59)."""
    from hlstab.nonlinear.cycles.shooting import state_scale

    x0, T = smooth["problem"].split(smooth["y"])
    sysm = ShootingSystem(smooth["plant"], smooth["guideway"])
    lso = ShootingSystem(smooth["plant"], smooth["guideway"], TIGHT)
    assert sysm.modal is not None
    fastest = int(sysm.modal.first[np.argmax(np.abs(sysm.modal.p))])
    fs = sysm.fast
    cols = [fastest, fs.n // 2, fs.iz, fs.iq]
    s = state_scale(sysm)
    M = sysm.flow(x0, T, True, True).monodromy
    assert M is not None
    Ms = M * (s[None, :] / s[:, None])
    norm = float(np.abs(Ms).max())
    for j in cols:
        own = central(sysm, x0, T, j) * s[j] / s
        flow = central(lso, x0, T, j) * s[j] / s
        assert np.abs(Ms[:, j] - own).max() < 1e-7 * norm, j
        assert np.abs(Ms[:, j] - flow).max() < 1e-5 * norm, j
    monkeypatch.setattr(etd_flow, "SUB_START", math.inf)  # no substeps
    M0 = sysm.flow(x0, T, True, True).monodromy
    assert M0 is not None
    flow = central(lso, x0, T, fastest) * s[fastest] / s
    assert np.abs(M0[:, fastest] * s[fastest] / s - flow).max() > 1e-2 * norm


def test_parameter_sensitivity_matches_differences_of_the_map(smooth) -> None:  # type: ignore[no-untyped-def]
    """``d phi_T / dKd`` and ``/ dKp`` from the grid flow against central differences in the
    gains (1 V/m, 1 V s/m) of the same map, to 1e-6 of their size (measured 1e-8)."""
    from dataclasses import replace

    x0, T = smooth["problem"].split(smooth["y"])
    plant, gw = smooth["plant"], smooth["guideway"]
    fl = ShootingSystem(plant, gw).flow(x0, T, True, True)
    assert fl.sensitivity is not None
    for col, name in enumerate(("Kp", "Kd")):
        hi = ShootingSystem(replace(plant, **{name: getattr(plant, name) + 1.0}), gw)
        lo = ShootingSystem(replace(plant, **{name: getattr(plant, name) - 1.0}), gw)
        fd = (hi.flow(x0, T, True, False).state - lo.flow(x0, T, True, False).state) / 2.0
        assert np.abs(fl.sensitivity[:, col] - fd).max() < 1e-6 * np.abs(fd).max(), name


def test_orbit_and_multipliers_as_with_lsoda(smooth) -> None:  # type: ignore[no-untyped-def]
    """The orbit Newton converges to with the grid flow and the one with LSODA and Magnus steps
    (shooting's previous method): amplitude to 1e-6, period to 1e-7 (measured 4.8e-7, 4.8e-9:
    the amplitude from LSODA's dense output), the multipliers to 1e-5 (measured 1.1e-6: LSODA's
    Magnus steps set it), the trivial one 1 to 1e-6 (measured 4e-8)."""
    problem, y, kd = smooth["problem"], smooth["y"], smooth["kd"]
    grid = problem.orbit(y, kd)
    old = ShootingProblem(smooth["plant"], smooth["guideway"], "Kd", ShootingOptions(method="LSODA"))
    y_old, _ = correct(old, y, kd)
    ref = old.orbit(y_old, kd)
    assert grid.amplitude == pytest.approx(ref.amplitude, rel=1e-6)
    assert grid.period == pytest.approx(ref.period, rel=1e-7)
    assert np.abs(grid.multipliers[:8] - ref.multipliers[:8]).max() < 1e-5
    assert abs(grid.multipliers[grid.trivial] - 1) < 1e-6
    assert grid.n_unstable == ref.n_unstable == 1


def test_modal_form_and_where_the_grid_flow_applies(smooth) -> None:  # type: ignore[no-untyped-def]
    """The modes of the fit's block-diagonal A map back to its states exactly; a non-block A or a
    voltage limit keeps LSODA (the compiled flow has neither)."""
    gw: StateSpaceGuideway = smooth["guideway"]
    modal = ModalForm.of(gw)
    assert modal is not None
    rng = np.random.default_rng(1)
    X = rng.normal(size=(gw.A.shape[0], 3))
    assert np.array_equal(modal.from_modes(modal.to_modes(X), X.shape[0]), X)
    # the modes' dynamics are those of A: C exp(A t) B = Re sum c e^{p t} b
    t = 1e-3
    import scipy.linalg

    direct = float(gw.C @ scipy.linalg.expm(gw.A * t) @ gw.B)
    assert direct == pytest.approx(float(np.real(np.sum(modal.c * np.exp(modal.p * t) * modal.bz))),
                                   rel=1e-10, abs=1e-12 * abs(direct))
    A = gw.A.copy()
    A[0, -1] = 1.0
    mixed = StateSpaceGuideway(A=A, B=gw.B, C=gw.C, poles=gw.poles, residues=gw.residues)
    assert ModalForm.of(mixed) is None
    from dataclasses import replace

    limited = ShootingSystem(replace(smooth["plant"], U_max=300.0), gw)
    x0, T = smooth["problem"].split(smooth["y"])
    assert limited.flow(x0, T, True, False).start is None  # LSODA's flight
    from hlstab.nonlinear.cycles.shooting import ShootingError

    with pytest.raises(ShootingError, match="steps") as err:  # refused before any work
        ShootingSystem(smooth["plant"], gw).flow(x0, 1e3, True, False)
    assert isinstance(err.value, ValueError) and err.value.parameter == "T"
