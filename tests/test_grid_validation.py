"""The grid air against published and exact results (taichi_snow.bench.validation):
- the lid-driven cavity at Re = 100 within 0.03 of the lid speed of Ghia, Ghia & Shin (1982) on both
  centrelines, and the same comparison failing for a wrong viscosity (the check can fail); at Re = 1000
  within 0.08 on 64 x 64 cells with MacCormack (slow);
- a uniform wind in a periodic box stays uniform to 1e-5 relative, with either advection;
- after a projection the largest |div u| of any cell, recomputed here from the faces, is at most the
  tolerance, and a discretely divergence-free field goes through the projection unchanged.
"""
import numpy as np
import pytest

from taichi_snow.bench import validation
from taichi_snow.data import ghia

# The cheapest setting that passes Re = 100 (docs/results/validation.md has the others).
CAVITY_N = 32
CAVITY_SCHEME = "semi-lagrangian"


WRONG_T_MAX = 8.0   # s: the over-viscous cavity is steady well before this


@pytest.mark.slow
def test_cavity_re100_within_003_of_ghia_and_a_wrong_viscosity_is_not():
    r = validation.cavity(100, CAVITY_N, CAVITY_SCHEME)
    assert r["steady"], f"not steady by t = {r['t']} s (rate {r['rate']:.2e})"
    assert r["error_u"] <= validation.TARGETS[100], r["error_u"]
    assert r["error_v"] <= validation.TARGETS[100], r["error_v"]
    # the profiles are the cavity's: the primary vortex turns u negative below the centre, v changes sign
    (y, u), (x, v) = r["u_line"], r["v_line"]
    assert min(u) < -0.15 and max(v) > 0.1 and min(v) < -0.15
    # the same comparison at three times the viscosity (Re = 33) must fail the bound
    wrong = validation.cavity(100, CAVITY_N, CAVITY_SCHEME, t_max=WRONG_T_MAX,
                            viscosity=3.0 * validation.LID * validation.SIDE / 100)
    assert wrong["error"] > validation.TARGETS[100], wrong["error"]


# Re = 1000 needs 64 x 64 with MacCormack (0.048 of the lid speed; 32 x 32 gives 0.17, docs/results/validation.md).
RE1000_N = 64
RE1000_SCHEME = "maccormack"


@pytest.mark.slow
def test_cavity_re1000_within_008_of_ghia_at_64_maccormack():
    r = validation.cavity(1000, RE1000_N, RE1000_SCHEME)
    assert r["steady"], f"not steady by t = {r['t']} s (rate {r['rate']:.2e})"
    assert r["error"] <= validation.TARGETS[1000], (r["error_u"], r["error_v"])
    # the Re = 1000 vortex: the u minimum is near the floor (y < 0.25 L), below Re = 100's (near 0.45 L)
    (y, u), _ = r["u_line"], r["v_line"]
    assert y[int(np.argmin(u))] < 0.25 and min(u) < -0.3


def _fake_cavity(error, steady):
    line = [[0.0, 1.0], [0.0, 1.0]]
    return {"re": 1000, "n": 8, "advection": "maccormack", "error": error, "error_u": error, "error_v": 0.0,
            "target": validation.TARGETS[1000], "steady": steady, "t": 120.0, "rate": 3e-3, "steps": 1,
            "seconds": 1.0, "u_line": line, "v_line": line}


def test_table_says_missed_targets_and_unsteady_runs():
    out = {"machine": "m", "threads": 1, "precision": "f32", "quick": True, "free_stream": [], "cube": [],
           "divergence": None, "cavity": [_fake_cavity(0.05, True), _fake_cavity(0.2, False)]}
    lines = validation.table(out).splitlines()[-2:]
    assert "missed" not in lines[0] and "NOT steady" not in lines[0] and "steady at t = 120 s" in lines[0]
    assert "missed" in lines[1] and "NOT steady at t = 120 s" in lines[1] and "3.0e-03" in lines[1]


def test_ghia_errors_of_the_table_itself_are_zero():
    """The comparison reads a profile at Ghia's points: Ghia's own profile scores 0, a shifted one its shift."""
    u_line, v_line = (ghia.Y, ghia.U[100]), (ghia.X, ghia.V[100])
    assert validation.ghia_errors(100, u_line, v_line) == (0.0, 0.0)
    eu, ev = validation.ghia_errors(100, (ghia.Y, ghia.U[100] + 0.05), v_line)
    assert eu == pytest.approx(0.05) and ev == 0.0


@pytest.mark.parametrize("scheme", validation.SCHEMES)
def test_free_stream_stays_uniform(scheme):
    r = validation.free_stream(scheme)
    assert r["relative_deviation"] <= validation.FREE_RELATIVE, r


def test_divergence_after_projection_below_tolerance():
    r = validation.divergence()
    assert r["before"] > 1000 * r["tolerance"], r             # the field really was divergent
    assert r["after"] <= r["tolerance"] * (1 + 1e-3), r        # recomputed from the faces here
    assert r["reported"] == pytest.approx(r["after"], rel=1e-2, abs=1e-6), r
    # a field that is already divergence-free is (to the solve's tolerance) left alone
    assert r["solenoidal_change"] <= 1e-3 * r["solenoidal_max"], r


def test_reattachment_reads_the_zero_crossing():
    h = 0.25
    mean_u = np.array([1.0, 1.0, 0.0, -0.3, -0.2, -0.1, 0.1, 0.5])   # lee face at index 2
    # crossing halfway between faces 5 and 6: 3.5 faces behind the lee face
    assert validation.reattachment(mean_u, 2, h) == pytest.approx(3.5 * h / validation.H)
    assert validation.reattachment(np.array([0.0, 0.2, 0.3]), 0, h) == 0.0
    # a corner vortex's forward flow right behind the lee face is skipped: the primary bubble counts
    corner = np.array([1.0, 0.0, 0.05, -0.2, -0.1, 0.2, 0.4])     # lee face at index 1
    assert validation.reattachment(corner, 1, h) == pytest.approx((3 + 0.1 / 0.3) * h / validation.H)
    assert validation.reattachment(np.array([0.0, -0.1, -0.2]), 0, h) == float("inf")


def test_settled_needs_the_last_windows_to_agree():
    n, spread = validation.SETTLED_WINDOWS, validation.SETTLED_SPREAD
    assert validation.settled([1.0, 3.0] + [5.0] * n)
    assert not validation.settled([5.0] * (n - 1))                       # too few windows
    assert not validation.settled([5.0] * (n - 1) + [5.0 * (1 + 2 * spread)])
    assert not validation.settled([5.0] * (n - 1) + [float("inf")])
