"""The beam stays in `hlstab.model`: the linear engine dispatches on the `Guideway` protocol's
capabilities (``has_cuts``, ``kernel_parameters``, ``wave_model``, ``branch_points``,
`MAX_BRANCH_POINTS`), never on the class, so a guideway that is not a `Beam` but has the
same capabilities gets the same treatment, to the last bit."""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hlstab.config.schema import Config
from hlstab.linear.counting import GainPlane
from hlstab.linear.numerics import Numerics
from hlstab.linear.plane import evaluate_slice
from hlstab.model.bridge import build_model
from hlstab.model.guideway import MAX_BRANCH_POINTS, Beam, LumpedGuideway, RigidGuideway

SRC = Path(__file__).resolve().parents[1] / "src" / "hlstab"
#: class checks of the beam outside model/ in files other helpers own -> owner
PENDING: dict[str, str] = {}  # file -> why it still checks the class (none left)


def beam_class_checks() -> dict[str, int]:
    """``file -> count`` of ``isinstance(..., Beam)`` outside ``model/``."""
    found: dict[str, int] = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).as_posix()
        if rel.startswith("model/"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id == "isinstance" and len(node.args) == 2
                    and "Beam" in ast.unparse(node.args[1])):
                found[rel] = found.get(rel, 0) + 1
    return found


def test_no_class_checks_of_the_beam_outside_model() -> None:
    found = beam_class_checks()
    assert set(found) == set(PENDING), found


class WrappedBeam:
    """Not a `Beam`: every attribute delegated to one (the capabilities included)."""

    def __init__(self, beam: Beam) -> None:
        self._beam = beam

    def __getattr__(self, name: str) -> Any:
        return getattr(self._beam, name)

    def wave_model(self) -> Any:
        return self._beam


def test_capabilities_of_the_three_models() -> None:
    beam = build_model(Config()).beam
    v = 1.3 * beam.critical_speed
    prm = beam.kernel_parameters(v)
    lam = beam.wavenumber_scale
    np.testing.assert_array_equal(prm, [beam.EI, beam.rho, beam.k_d, beam.c_d, v, lam,
                                        beam.EI * lam**4])
    assert beam.wave_model() is beam and beam.has_cuts
    assert beam.branch_points(v).size <= MAX_BRANCH_POINTS == 6
    for other in (RigidGuideway(), LumpedGuideway(m_g=1e3, k_g=1e7, c_g=1e3)):
        assert other.kernel_parameters(v) is None and other.wave_model() is None
        assert not other.has_cuts and other.branch_points(v).size == 0


def test_a_guideway_with_the_beams_capabilities_gets_the_beams_results() -> None:
    """Counts, boundary, branch points and eigenvalues of one gain plane: bit-identical for
    the beam and for a non-Beam object with its capabilities (same machine, same run)."""
    model = build_model(Config())
    wrapped = replace(model, guideway=WrappedBeam(model.guideway))
    plane = GainPlane(kp=np.linspace(0.0, 6e4, 13), kd=np.linspace(0.0, 1e5, 13))
    a = evaluate_slice(model, 1.3, plane, Numerics())
    b = evaluate_slice(wrapped, 1.3, plane, Numerics())
    np.testing.assert_array_equal(a.n_unstable, b.n_unstable)
    np.testing.assert_array_equal(a.boundary, b.boundary)
    np.testing.assert_array_equal(a.branch_points, b.branch_points)
    assert a.branch_points.shape == (MAX_BRANCH_POINTS,)
    assert a.eigenvalues is not None and b.eigenvalues is not None
    np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
