"""Periodic-orbit branches against the atlas (docs/model.md sections 12 and 13, the issue's
"and against the atlas"), at 1.3 c_cr, Kp = 20 kV/m, along Kd:

* the large stable cycle, continued by shooting from the published 20 / 20 kV cycle
  (``hlstab cycles --method shooting --from cycle``) up to where it grazes (Kd 21.95 kV
  s/m): the atlas settles on the same cycle at points of the branch (amplitude and period
  to 2e-3, measured 1e-4), and past the grazing point, where the branch says no such
  cycle exists, the atlas' runs collide;
* the unstable small cycle of the sub-critical Hopf point bounds the equilibrium's basin
  up to the fold at the clamp onset (42.04 kV s/m): inside the bistable band (Kd 38) a
  closing of the gap smaller than the cycle decays and a large one collides; past the
  fold (Kd 44), where no cycle exists, the same large closing decays.

A tiny atlas (8 runs of 10-12 s, batched) keeps this cheap; the full comparison is in
docs/cycles-methods.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from clihelp import cli_invoke

import hlstab

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def large():  # type: ignore[no-untyped-def]
    """The large stable branch from the published cycle up in Kd, by the CLI (JSON)."""
    code, out, err = cli_invoke("cycles", CONFIGS / "limit-cycle.toml", "--v-ratio", "1.3", "--kp",
                                "20 kV/m", "--kd", "20 kV*s/m", "--along", "Kd", "--from", "cycle",
                                "--method", "shooting", "--to", "23 kV*s/m", "--json")
    assert code == 0, err
    doc = json.loads(out)
    return doc, next(b for b in doc["branches"] if len(b["points"]) > 2)


def test_cli_shooting_from_the_cycle_ends_at_grazing(large) -> None:  # type: ignore[no-untyped-def]
    """``--method shooting --from cycle`` at the published 20 / 20 kV case, up in Kd: the
    large stable cycle's minimum gap falls to 0 and the branch ends there with status
    grazing (not failed), its last orbit within 2e-3 of the mean gap of touching; JSON keys
    as the issue says, each point by shooting."""
    doc, up = large
    assert doc["method"] == "shooting"
    assert up["status"] == "grazing", up["message"]
    keys = {"v_ratio", "kp", "kd", "amplitude", "period", "mean_gap", "min_gap", "max_force",
            "min_current", "current_off_fraction", "stable", "multipliers", "method"}
    assert keys <= set(up["points"][0])
    assert all(p["method"] == "shooting" for p in up["points"])
    first, last = up["points"][0], up["points"][-1]
    assert first["amplitude"] == pytest.approx(5.527e-3, rel=1e-3)  # the published cycle
    assert first["period"] == pytest.approx(0.1243, rel=1e-3)
    assert 0 < last["min_gap"] < 2e-3 * last["mean_gap"]
    assert np.all(np.diff([p["min_gap"] for p in up["points"]]) < 0)
    graze = [s for s in up["special"] if s["kind"] == "grazing"]
    assert len(graze) == 1 and graze[0]["kd"] == pytest.approx(last["kd"])
    assert 21.0e3 < graze[0]["kd"] < 23.0e3
    assert all(p["stable"] for p in up["points"])


def test_the_atlas_settles_on_the_stable_branch_and_collides_past_grazing(large) -> None:  # type: ignore[no-untyped-def]
    _, up = large
    kd = np.array([p["kd"] for p in up["points"]])
    amp = np.array([p["amplitude"] for p in up["points"]])
    period = np.array([p["period"] for p in up["points"]])
    graze = float(up["special"][-1]["kd"])
    at = np.array([20.5e3, 21.5e3, graze + 1.0e3])
    res = hlstab.atlas(v_ratio=[1.3], Kp=["20 kV/m"], Kd=[float(k) for k in at],
                       gap_offset=["1 mm"], duration="12 s")
    names = res.outcome_names
    out = [names[int(c)] for c in np.asarray(res.outcome).reshape(-1)]
    a_atlas = np.asarray(res.figures["amplitude"]).reshape(-1)
    t_atlas = np.asarray(res.figures["period"]).reshape(-1)
    assert out[:2] == ["limit_cycle", "limit_cycle"], out
    for i in range(2):
        assert a_atlas[i] == pytest.approx(float(np.interp(at[i], kd, amp)), rel=2e-3)
        assert t_atlas[i] == pytest.approx(float(np.interp(at[i], kd, period)), rel=2e-3)
    assert out[2] == "collision", out  # no cycle past grazing: nothing to settle on


def test_the_unstable_cycle_bounds_the_basin_up_to_the_fold() -> None:
    br = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", harmonics=8, max_points=25,
                       method="harmonic_balance")
    b = br.branches[int(np.argmin([abs(x.hopf["kd"] - 36.41e3) for x in br.branches]))]
    onset = next(s for s in b.special if s["kind"] == "clamp_onset")
    kd_h = b.hopf["kd"]
    c = b.columns
    a38 = float(np.interp(38e3, c["kd"][c["current_off_fraction"] == 0],
                          c["amplitude"][c["current_off_fraction"] == 0]))
    assert kd_h < 38e3 < onset["kd"] < 44e3 and 1e-3 < a38 < 3e-3
    res = hlstab.atlas(v_ratio=[1.3], Kp=["20 kV/m"], Kd=["38 kV*s/m", "44 kV*s/m"],
                       gap_offset=["-6 mm", f"{-0.3 * a38} m"], duration="10 s")
    names = res.outcome_names
    kd_axis = list(np.asarray(res.axes["kd"]))
    g_axis = list(np.asarray(res.axes["gap_offset"]))
    oc = np.asarray(res.outcome)

    def outcome(kd: float, gap: float) -> str:
        idx = [0] * oc.ndim
        idx[res.dims.index("kd")] = kd_axis.index(kd)
        idx[res.dims.index("gap_offset")] = int(np.argmin(np.abs(np.array(g_axis) - gap)))
        return names[int(oc[tuple(idx)])]

    # inside the bistable band: small closings decay, a large one does not
    assert outcome(38e3, -0.3 * a38) == "decays"
    assert outcome(38e3, -6e-3) == "collision"
    # past the fold no cycle bounds the basin: the same large closing decays
    assert outcome(44e3, -6e-3) == "decays"
    assert outcome(44e3, -0.3 * a38) == "decays"
