"""Tests of pinilc.model.paper: eqs. (2), (5), (8) as printed and corrected, psi and zeta."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pinilc.errors import InvalidParameterError, ShapeError
from pinilc.model import paper
from pinilc.model.findings import FINDINGS
from pinilc.model.paper import COORDINATES, Errata
from pinilc.model.parameters import ArmParameters
from pinilc.model.transmission import ScrewNut

N_STATES = 120
RTOL_IDENTITY = 1e-12  # eq. (2) identity, relative to the size of its terms
RTOL_SAME_FORMULA = 1e-13  # two arrangements of the same formula (eq. (5) vs eq. (8))
ATOL_ZERO = 0.0  # entries that must be untouched by a switch are bitwise equal

PARAMS = ArmParameters.paper()
SCREW = ScrewNut.paper()


def random_states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-1.0, 1.0, 1), rng.uniform(-math.pi, math.pi, 2)])
        v = rng.normal(0.0, 3.0, 3)
        a = rng.normal(0.0, 5.0, 3)
        yield q, v, a


# ------------------------------------------------------------------------- Errata

def test_errata_printed_and_corrected():
    assert all(not x for x in Errata.printed().to_dict().values())
    assert all(Errata.corrected().to_dict().values())
    assert Errata() == Errata.corrected()
    assert Errata.names() == ("m33_uses_l2", "tau3_coriolis_q2dot", "t_row_has_q1ddot")


def test_errata_only_and_without():
    e = Errata.only("tau3_coriolis_q2dot")
    assert e.to_dict() == {"m33_uses_l2": False, "tau3_coriolis_q2dot": True,
                           "t_row_has_q1ddot": False}
    e = Errata.corrected().without("m33_uses_l2")
    assert e.to_dict() == {"m33_uses_l2": False, "tau3_coriolis_q2dot": True,
                           "t_row_has_q1ddot": True}
    with pytest.raises(InvalidParameterError, match="erratum"):
        Errata.only("no_such_fix")
    with pytest.raises(InvalidParameterError, match="erratum"):
        Errata.corrected().without("m33")


def test_errata_rejects_non_bool():
    with pytest.raises(InvalidParameterError, match="m33_uses_l2"):
        Errata(m33_uses_l2=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        Errata().m33_uses_l2 = False


def test_findings_are_consistent_with_switches():
    ids = [f.id for f in FINDINGS]
    assert len(ids) == len(set(ids)), "duplicate finding ids"
    switches = [f.switch for f in FINDINGS if f.switch is not None]
    assert sorted(switches) == sorted(Errata.names()), \
        "every Errata switch needs exactly one finding and vice versa"
    for f in FINDINGS:
        assert f.location and f.printed and f.correction and f.verification, f.id


# --------------------------------------------------------------- eq. (8) entries

@pytest.mark.parametrize("coordinate", COORDINATES)
def test_row1_entries_per_coordinate(coordinate):
    q = np.array([0.1, 0.2, 0.3])
    mt = PARAMS.total_mass
    r, t = SCREW.radius, SCREW.tan_lead
    for v1, lam in ((0.5, SCREW.lambda_up), (-0.5, SCREW.lambda_down)):
        m = paper.mass_matrix(q, PARAMS, SCREW, coordinate=coordinate, v1=v1)
        g = paper.gravity(q, PARAMS, SCREW, coordinate=coordinate, v1=v1)
        expected_m11 = {"screw_angle": mt * r**2 * lam * t, "nut_position": mt * r * lam,
                        "direct": mt}[coordinate]
        expected_g1 = mt * PARAMS.g * (1.0 if coordinate == "direct" else r * lam)
        np.testing.assert_allclose(m[0, 0], expected_m11, rtol=1e-15,
                                   err_msg=f"m11 in {coordinate}, v1={v1}")
        np.testing.assert_allclose(g[0], expected_g1, rtol=1e-15,
                                   err_msg=f"G1 in {coordinate}, v1={v1}")
        assert np.all(g[1:] == 0.0)


def test_explicit_lambda_overrides_velocity_sign():
    q = np.zeros(3)
    m = paper.mass_matrix(q, PARAMS, SCREW, lam=0.3, v1=-1.0)
    np.testing.assert_allclose(m[0, 0], PARAMS.total_mass * SCREW.radius**2 * 0.3
                               * SCREW.tan_lead, rtol=1e-15, err_msg="m11 with lam=0.3")


def test_revolute_block_matches_the_printed_entries():
    q = np.array([0.0, 0.4, 1.1])
    m2, m3, l1, l2 = PARAMS.m2, PARAMS.m3, PARAMS.l1, PARAMS.l2
    c3 = math.cos(1.1)
    m = paper.mass_matrix(q, PARAMS, coordinate="direct")
    np.testing.assert_allclose(m[1:, 1:], [
        [m2 * l1**2 / 3 + m3 * l2**2 / 3 + m3 * l1**2 + l1 * l2 * m3 * c3,
         m3 * l2**2 / 3 + l1 * l2 * c3 * m3 / 2],
        [m3 * l2**2 / 3 + l1 * l2 * c3 * m3 / 2, m3 * l2**2 / 3]], rtol=1e-15,
        err_msg="m22, m23, m33 of eq. (8)")
    assert np.all(m[0, 1:] == 0.0) and np.all(m[1:, 0] == 0.0)


def test_coriolis_entries():
    q = np.array([0.0, 0.0, 0.7])
    v = np.array([1.0, 2.0, -3.0])
    h = PARAMS.m3 * PARAMS.l1 * PARAMS.l2 * math.sin(0.7) / 2
    c = paper.coriolis_matrix(q, v, PARAMS)
    np.testing.assert_allclose(c, [[0, 0, 0], [0, -h * -3.0, -h * (-3.0 + 2.0)],
                                   [0, h * 2.0, 0]], rtol=1e-15, err_msg="c_ij of eq. (8)")


# ------------------------------------------------------------------ eq. (5) vs (8)

@pytest.mark.parametrize("coordinate", COORDINATES)
def test_eq5_corrected_equals_eq8(coordinate):
    for q, v, a in random_states(N_STATES, seed=11):
        t5 = paper.eq5_torques(q, v, a, PARAMS, SCREW, coordinate=coordinate)
        t8 = paper.eq8_torques(q, v, a, PARAMS, SCREW, coordinate=coordinate)
        np.testing.assert_allclose(t5, t8, rtol=RTOL_SAME_FORMULA, atol=1e-13,
                                   err_msg=f"corrected eq. (5) vs eq. (8) in {coordinate}")


def test_printed_eq5_differs_by_the_three_errata():
    l3 = 0.31
    for q, v, a in random_states(N_STATES, seed=12):
        printed = paper.eq5_torques(q, v, a, PARAMS, SCREW, errata=Errata.printed(), l3=l3)
        corrected = paper.eq5_torques(q, v, a, PARAMS, SCREW)
        m11 = paper.mass_matrix(q, PARAMS, SCREW, v1=v[0])[0, 0]
        s3 = math.sin(q[2])
        expected = np.array([
            m11 * (1.0 - a[0]),                                            # E3
            0.0,
            PARAMS.m3 * (l3**2 - PARAMS.l2**2) / 3 * a[2]                  # E1
            + 0.5 * PARAMS.m3 * PARAMS.l1 * PARAMS.l2 * s3 * (v[2] ** 2 - v[1] ** 2),  # E2
        ])
        np.testing.assert_allclose(printed - corrected, expected, rtol=1e-9, atol=1e-13,
                                   err_msg="printed minus corrected eq. (5)")


@pytest.mark.parametrize("switch, rows", [("m33_uses_l2", [2]), ("tau3_coriolis_q2dot", [2]),
                                          ("t_row_has_q1ddot", [0])])
def test_each_switch_changes_only_its_entries(switch, rows):
    errata = Errata.corrected().without(switch)
    l3 = 1.3 * PARAMS.l2  # so that E1 is visible; with l3 = l2 it vanishes
    seen = np.zeros(3, dtype=bool)
    for q, v, a in random_states(N_STATES, seed=13):
        t_off = paper.eq5_torques(q, v, a, PARAMS, SCREW, errata=errata, l3=l3)
        t_on = paper.eq5_torques(q, v, a, PARAMS, SCREW, l3=l3)
        diff = t_off != t_on
        assert not np.any(np.delete(diff, rows)), \
            f"{switch} off changed eq. (5) rows {np.flatnonzero(diff)}, allowed {rows}"
        seen |= diff
        m_off = paper.mass_matrix(q, PARAMS, SCREW, errata=errata, v1=v[0], l3=l3)
        m_on = paper.mass_matrix(q, PARAMS, SCREW, v1=v[0], l3=l3)
        changed = np.argwhere(m_off != m_on).tolist()
        assert changed == ([[2, 2]] if switch == "m33_uses_l2" else []), \
            f"{switch} off changed M entries {changed}"
    assert seen[rows].all(), f"{switch} off never changed rows {rows}"


def test_printed_m33_with_default_l3_equals_corrected():
    q = np.array([0.0, 0.1, 0.2])
    m_printed = paper.mass_matrix(q, PARAMS, SCREW, errata=Errata.printed(), v1=1.0)
    m_fixed = paper.mass_matrix(q, PARAMS, SCREW, v1=1.0)
    np.testing.assert_array_equal(m_printed, m_fixed, err_msg="printed M with l3 = l2")
    m_l3 = paper.mass_matrix(q, PARAMS, SCREW, errata=Errata.printed(), v1=1.0, l3=0.5)
    np.testing.assert_allclose(m_l3[2, 2], PARAMS.m3 * 0.25 / 3, rtol=1e-15,
                               err_msg="printed m33 = m3 l3^2 / 3")


# --------------------------------------------------------------------- eq. (2)

def test_zeta_as_printed():
    z = paper.zeta(PARAMS, [7.0, 2.0, -3.0])
    k = PARAMS.l1 * PARAMS.l2 * PARAMS.m3 / 2
    np.testing.assert_allclose(z, [-k * 2.0, k * 3.0, PARAMS.total_mass, 0.0], rtol=1e-15,
                               err_msg="zeta of eq. (2)")


@pytest.mark.parametrize("coordinate", COORDINATES)
def test_psi_zeta_identity(coordinate):
    rng = np.random.default_rng(21)
    worst = 0.0
    for q, v, _ in random_states(N_STATES, seed=22):
        qd_dot = rng.normal(0.0, 5.0, 3)
        g = paper.gravity(q, PARAMS, SCREW, coordinate=coordinate, v1=v[0])
        c = paper.coriolis_matrix(q, v, PARAMS, SCREW, coordinate=coordinate)
        lhs = g + c @ qd_dot
        rhs = paper.psi(q, v, PARAMS, SCREW, coordinate) @ paper.zeta(PARAMS, qd_dot)
        scale = np.abs(g) + np.abs(c) @ np.abs(qd_dot)
        rel = np.abs(lhs - rhs) / np.where(scale > 0, scale, 1.0)
        worst = max(worst, rel.max())
        assert np.all(rel <= RTOL_IDENTITY), \
            f"G + C qd' != psi zeta in {coordinate} at q={q}, v={v}: rel {rel}"
    assert worst < RTOL_IDENTITY


def test_psi_with_explicit_lambda_and_shape():
    q, v = np.array([0.0, 0.3, 0.9]), np.array([-1.0, 0.5, 2.0])
    p = paper.psi(q, v, PARAMS, SCREW, "nut_position", lam=SCREW.lambda_down_printed)
    assert p.shape == (3, 4)
    np.testing.assert_array_equal(p[:, 3], 0.0, err_msg="psi column 4 (times zeta4 = 0)")
    np.testing.assert_allclose(p[0, 2], PARAMS.g * SCREW.radius * SCREW.lambda_down_printed,
                               rtol=1e-15, err_msg="psi13 = g r Lambda")
    p_dir = paper.psi(q, v, PARAMS, None, "direct")
    np.testing.assert_allclose(p_dir[0, 2], PARAMS.g, rtol=1e-15, err_msg="psi13 = g")
    s3 = math.sin(0.9)
    np.testing.assert_allclose(p_dir[1:, :2], [[s3 * 2.0, s3 * 2.5], [-s3 * 0.5, 0.0]],
                               rtol=1e-15, err_msg="psi rows 2-3")


def test_psi_into_writes_only_its_entries_and_psi13_is_g_r_lambda():
    """psi_into writes the four nonzero entries (the closed form, typed here) and leaves the
    other eight as they were; psi13 is g r Lambda of the direction of q'1 (to rounding)."""
    for q, v, _ in random_states(20, seed=23):
        p13 = paper.psi13(PARAMS, SCREW, "screw_angle", v1=v[0])
        lam = SCREW.lambda_up if v[0] >= 0 else SCREW.lambda_down
        np.testing.assert_allclose(p13, PARAMS.g * SCREW.radius * lam, rtol=1e-15,
                                   err_msg="psi13 = g r Lambda")
        out = np.full((3, 4), 7.0)  # a sentinel in the entries psi_into must not touch
        paper.psi_into(out, q[2], v[1], v[2], p13)
        s3 = math.sin(q[2])
        expected = np.full((3, 4), 7.0)
        expected[0, 2] = p13
        expected[1, 0], expected[1, 1], expected[2, 0] = s3 * v[2], s3 * (v[1] + v[2]), -s3 * v[1]
        np.testing.assert_allclose(out, expected, rtol=1e-15, atol=0,
                                   err_msg="psi_into vs the closed form (sentinel 7 kept)")


def test_psi_into_compiles_with_numba():
    """Compiled, psi_into writes the closed form typed here (not psi, which calls it)."""
    numba = pytest.importorskip("numba")
    fast = numba.njit(paper.psi_into)
    out = np.zeros((3, 4))
    q3, v2, v3, p13 = 0.7, 1.5, -2.0, 0.5
    fast(out, q3, v2, v3, p13)
    s3 = math.sin(q3)
    expected = [[0.0, 0.0, p13, 0.0], [s3 * v3, s3 * (v2 + v3), 0.0, 0.0],
                [-s3 * v2, 0.0, 0.0, 0.0]]
    np.testing.assert_allclose(out, expected, rtol=1e-15, atol=0, err_msg="numba psi_into")


# ------------------------------------------------------------------- validation

def test_invalid_inputs():
    q = np.zeros(3)
    with pytest.raises(InvalidParameterError, match="coordinate"):
        paper.mass_matrix(q, PARAMS, SCREW, coordinate="angle", v1=1.0)
    with pytest.raises(InvalidParameterError, match="screw"):
        paper.mass_matrix(q, PARAMS, None, v1=1.0)
    with pytest.raises(InvalidParameterError, match="lam"):
        paper.gravity(q, PARAMS, SCREW)
    with pytest.raises(InvalidParameterError, match="lam"):
        paper.gravity(q, PARAMS, SCREW, lam=0.0)
    with pytest.raises(InvalidParameterError, match="errata"):
        paper.mass_matrix(q, PARAMS, SCREW, errata="printed", v1=1.0)
    with pytest.raises(InvalidParameterError, match="params"):
        paper.mass_matrix(q, {"m1": 1.0}, SCREW, v1=1.0)
    with pytest.raises(ShapeError, match="`q`"):
        paper.mass_matrix(np.zeros(2), PARAMS, SCREW, v1=1.0)
    with pytest.raises(ShapeError, match="`v`"):
        paper.eq5_torques(q, [0.0, math.nan, 0.0], q, PARAMS, SCREW)
    with pytest.raises(InvalidParameterError, match="l3"):
        paper.mass_matrix(q, PARAMS, SCREW, errata=Errata.printed(), v1=1.0, l3=-0.1)
    with pytest.raises(ShapeError, match="qd_dot"):
        paper.zeta(PARAMS, [1.0, 2.0])


# ------------------------------------------- numbers quoted in FINDINGS (F7, F9, F14)

def test_quoted_lambdas_vs_eq4():
    s19 = dataclasses.replace(SCREW, friction=0.19)
    np.testing.assert_allclose([SCREW.lambda_up, SCREW.lambda_down], [0.20665, 0.10469],
                               atol=5e-6, err_msg="eq. (4) at f = 0.15 (finding F9)")
    np.testing.assert_allclose([s19.lambda_up, s19.lambda_down], [0.24890, 0.14548],
                               atol=5e-6, err_msg="eq. (4) at f = 0.19 (finding F9)")
    assert abs(0.3064 / s19.lambda_up - 1) > 0.2, "the quoted 0.3064 is 23 % off"


def test_lambda_down_sign_and_friction_power():
    # Friction power T phi' - F x' = F r phi' (Lambda - tan delta) while lowering (phi' < 0).
    f_nut, phi_dot = 100.0, -1.0
    power = {lam: f_nut * SCREW.radius * phi_dot * (lam - SCREW.tan_lead)
             for lam in (SCREW.lambda_down_printed, SCREW.lambda_down)}
    assert SCREW.lambda_down_printed < 0 < SCREW.lambda_down
    assert power[SCREW.lambda_down_printed] > 0, "signed eq. (4) Lambda_d dissipates"
    assert power[SCREW.lambda_down] < 0, "positive Lambda_d would create energy (F7)"


def test_initial_state_is_interleaved_desired_state():
    t = 0.0
    qd = [math.sin(math.pi * t / 4), math.sin(2 * math.pi * t), math.cos(2 * math.pi * t)]
    qd_dot = [math.pi / 4 * math.cos(math.pi * t / 4), 2 * math.pi * math.cos(2 * math.pi * t),
              -2 * math.pi * math.sin(2 * math.pi * t)]
    interleaved = [x for pair in zip(qd, qd_dot, strict=True) for x in pair]
    np.testing.assert_allclose(interleaved, [0.0, math.pi / 4, 0.0, 2 * math.pi, 1.0, 0.0],
                               atol=1e-15, err_msg="finding F14")
