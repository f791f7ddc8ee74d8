"""The vectorised Illinois root finder (hlstab.linear.numerics.illinois_log) that refines the
count's row crossings, the Bautin points and the Hopf points on a line."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hlstab.linear.numerics import illinois_log


class Counted:
    """``f(x) = g(x) - level[which]``, counting calls and evaluated points."""

    def __init__(self, g, levels):  # type: ignore[no-untyped-def]
        self.g, self.levels, self.calls, self.points = g, np.asarray(levels, float), 0, 0

    def __call__(self, x, which):  # type: ignore[no-untyped-def]
        self.calls += 1
        self.points += x.size
        return self.g(x) - self.levels[which]


def _solve(g, levels, lo, hi):  # type: ignore[no-untyped-def]
    f = Counted(g, levels)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    values = (g(lo) - f.levels, g(hi) - f.levels)
    return illinois_log(f, (lo, hi), values), f


def test_nearly_linear_stops_once_the_step_is_below_tolerance() -> None:
    """``f`` nearly linear in ``log x``: after two secant steps the newest point is the root
    to the last bits. The former loop then bisected towards it until the bracket was 1e-14
    wide (25 calls in all) and returned points up to 5e-15 away; now the next step is below
    tolerance and the root is exact to a few ulp."""
    roots = np.array([2.0, 30.0, 555.0])

    def g(x):  # type: ignore[no-untyped-def]
        return 3 * np.log(x) + 1e-3 * np.sin(np.log(x))

    root, f = _solve(g, g(roots), roots / 3, roots * 5)
    np.testing.assert_allclose(root, roots, rtol=2e-15)
    assert f.calls <= 5


def test_smooth_roots_to_round_off_in_few_calls() -> None:
    """A nonlinear function of ``log x`` with many brackets: every root to round-off
    (against the closed form) within 12 calls (the former loop: 32 calls, errors to
    4e-14), and later calls see only the open brackets."""
    rng = np.random.default_rng(1)
    roots = np.exp(rng.uniform(-3, 9, 500))
    levels = np.arctan(np.log(roots)) + np.log(roots) ** 3 / 50

    def g(x):  # type: ignore[no-untyped-def]
        return np.arctan(np.log(x)) + np.log(x) ** 3 / 50

    root, f = _solve(g, levels, roots * 0.9, roots * 1.2)
    np.testing.assert_allclose(root, roots, rtol=2e-14)
    assert f.calls <= 12
    assert f.points < f.calls * roots.size


def test_zero_at_an_end_is_the_root() -> None:
    root, f = _solve(lambda x: x - 4.0, np.zeros(2), np.array([4.0, 1.0]), np.array([9.0, 4.0]))
    np.testing.assert_array_equal(root, [4.0, 4.0])
    assert f.calls == 0


@settings(max_examples=60, deadline=None)
@given(st.floats(-5, 5), st.floats(0.01, 3.0), st.floats(0.01, 3.0), st.floats(-3, 3))
def test_root_of_any_monotone_cubic(log_root: float, below: float, above: float, c: float) -> None:
    """Any bracket of ``t + c t^3 / 10 (t = log x - log r)``, in either order: the root to
    within 1e-13 in ``log x``, inside the bracket."""
    r = np.exp(log_root)

    def g(x):  # type: ignore[no-untyped-def]
        t = np.log(x) - log_root
        return t + abs(c) * t**3 / 10

    lo, hi = np.array([r * np.exp(-below)]), np.array([r * np.exp(above)])
    for a, b in ((lo, hi), (hi, lo)):
        root, _ = _solve(g, [0.0], a, b)
        assert abs(np.log(root[0]) - log_root) <= 1e-13 * max(1.0, abs(log_root))


@pytest.mark.parametrize("maxiter", [1, 3])
def test_iteration_limit_returns_the_newest_point(maxiter: int) -> None:
    """Out of iterations, each bracket's newest point (inside its bracket) is returned."""
    f = Counted(np.log, [np.log(7.0)])
    lo, hi = np.array([0.5]), np.array([1e6])

    def slow(x, which):  # type: ignore[no-untyped-def]
        fx = f(x, which)
        return np.sign(fx) * np.abs(fx) ** 3  # flat at the root: slow

    root = illinois_log(slow, (lo, hi), (slow(lo, [0]), slow(hi, [0])), maxiter=maxiter)
    assert 0.5 < root[0] < 1e6
