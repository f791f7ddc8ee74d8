"""PeriodicOrbit's derived quantities against closed forms of a sampled sine."""

import numpy as np

from hlstab.nonlinear.cycles import PeriodicOrbit


def _orbit(multipliers: list[complex], trivial: int, clip: bool = False) -> PeriodicOrbit:
    n = 400
    t = np.arange(n) / n * 0.1
    gap = 0.015 + 0.002 * np.cos(2 * np.pi * t / 0.1)
    cur = 50.0 + (60.0 if clip else 40.0) * np.sin(2 * np.pi * t / 0.1)
    cur = np.maximum(cur, 0.0)
    force = 0.05 * cur**2 / gap**2
    return PeriodicOrbit(
        period=0.1, time=t, gap=gap, current=cur, force=force,
        multipliers=np.array(multipliers, dtype=complex), trivial=trivial,
        method="harmonic_balance", residual=1e-12,
    )


def test_derived_quantities() -> None:
    o = _orbit([1.0, 0.5], 0, clip=True)
    assert abs(o.amplitude - 0.002) < 1e-12
    assert abs(o.mean_gap - 0.015) < 1e-12
    assert abs(o.min_gap - 0.013) < 1e-12
    assert o.min_current == 0.0
    # sin < -5/6 on a share arccos(5/6)/pi of the period
    expect = np.arccos(5 / 6) / np.pi
    assert abs(o.current_off_fraction - expect) < 2 / 400
    assert _orbit([1.0, 0.5], 0).current_off_fraction == 0.0


def test_stability_counts_exclude_trivial() -> None:
    assert _orbit([1.0, 0.5], 0).stable
    u = _orbit([1.3, 1.0, 0.2], 1)
    assert u.n_unstable == 1 and not u.stable and u.stability == "unstable"
    m = _orbit([1.0, 1.0 + 1e-9, 0.2], 0)
    assert m.marginal and not m.stable and m.stability == "marginal"
    assert "harmonic_balance" in repr(u)
