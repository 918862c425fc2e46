"""Tests of the screw-nut transmission (paper eqs. (3), (4), §III.B, §III.C)."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pinilc.errors import InvalidParameterError
from pinilc.model.transmission import (
    LEAD_ANGLE_MODES,
    PAPER_QUOTED_LAMBDAS,
    PAPER_SCREW,
    ScrewNut,
    friction_for_lambda,
    lead_angle,
    quoted_vs_eq4,
    textbook_torque_ratios,
)

# Tolerances, one per quantity.
RTOL_QUOTED = 2e-3  # paper's 4-digit quotes of Lambda_u, Lambda_d (§III.B) vs eq. (4)
RTOL_EQ4_VALUE = 1e-12  # pinned eq. (4) values (regression of closed-form arithmetic)
RTOL_TEXTBOOK = 1e-12  # eq. (4) vs Shigley's exact power-screw formulas
ATOL_TEXTBOOK = 1e-15
RTOL_ROUND_TRIP = 1e-13  # T -> F -> T and phi -> x -> phi
ATOL_BOUNDARY = 1e-15  # Lambda_d printed at the self-locking friction f*
RTOL_PITCH = 1e-14  # one screw turn = one pitch in "exact" mode

MODES = pytest.mark.parametrize("mode", LEAD_ANGLE_MODES, ids=list(LEAD_ANGLE_MODES))


def _grid():
    """Geometries and frictions covering fine to coarse threads."""
    for pitch in (0.001, 0.005, 0.02):
        for radius in (0.004, 0.016, 0.05):
            for psi in (1.0, 7.5, 15.0, 30.0, 60.0, 89.0):
                for f in (0.0, 0.02, 0.15, 0.19, 0.5):
                    yield pitch, radius, psi, f


# ---------------------------------------------------------------- paper's values
@MODES
def test_paper_lambdas_within_quote(mode):
    screw = ScrewNut.paper(lead_angle_mode=mode)
    up, down = PAPER_QUOTED_LAMBDAS[0.15]
    assert_allclose(screw.lambda_up, up, rtol=RTOL_QUOTED,
                    err_msg=f"Lambda_u of eq. (4), mode {mode}, vs the paper's 0.2064")
    assert_allclose(screw.lambda_down, down, rtol=RTOL_QUOTED,
                    err_msg=f"Lambda_d (positive convention), mode {mode}, vs the paper's 0.1046")
    assert screw.lambda_down_printed < 0, "eq. (4) as printed must give a negative Lambda_d"
    assert screw.lambda_down == -screw.lambda_down_printed


# eq. (4) on the paper's geometry, pinned (computed once with this module and cross-checked
# against textbook_torque_ratios): (mode, f) -> (Lambda_u, Lambda_d positive).
EQ4_VALUES = {
    ("paper", 0.15): (0.2066528222172944, 0.1046924020056006),
    ("exact", 0.15): (0.20661014616838552, 0.1047338210669827),
    ("paper", 0.19): (0.24890000131662865, 0.14548485841144063),
    ("exact", 0.19): (0.2488565431032049, 0.1455267009034774),
}


@pytest.mark.parametrize("key", list(EQ4_VALUES), ids=[f"{m}-f{f}" for m, f in EQ4_VALUES])
def test_eq4_values_pinned(key):
    mode, f = key
    screw = ScrewNut(**{**PAPER_SCREW, "friction": f}, lead_angle_mode=mode)
    assert_allclose([screw.lambda_up, screw.lambda_down], EQ4_VALUES[key], rtol=RTOL_EQ4_VALUE,
                    err_msg=f"eq. (4) Lambda_u, Lambda_d for mode {mode}, f = {f}")


@MODES
def test_section_iiic_quote_not_reproduced(mode):
    """§III.C quotes Lambda_u = 0.3064, Lambda_d = 0.1428 for f = 0.19; eq. (4) gives
    0.2489 / 0.1455, so the Lambda_u quote is off by -18.8 % and Lambda_d by +1.9 %."""
    cmp = quoted_vs_eq4(0.19, lead_angle_mode=mode)
    assert cmp["quoted_up"] == 0.3064 and cmp["quoted_down"] == 0.1428
    assert_allclose(cmp["lambda_up"], EQ4_VALUES[(mode, 0.19)][0], rtol=RTOL_EQ4_VALUE,
                    err_msg="quoted_vs_eq4 Lambda_u disagrees with ScrewNut")
    assert cmp["rel_diff_up"] < -0.18, f"0.3064 unexpectedly close to eq. (4): {cmp}"
    assert not math.isclose(cmp["lambda_up"], 0.3064, rel_tol=0.1)
    assert 0.015 < cmp["rel_diff_down"] < 0.025, f"Lambda_d discrepancy changed: {cmp}"
    # The f that would reproduce each quote differs: the quoted pair fits no single friction.
    assert cmp["friction_for_quoted_up"] > 0.24
    assert abs(cmp["friction_for_quoted_down"] - 0.1873) < 1e-3


def test_section_iiib_quote_fits_friction():
    cmp = quoted_vs_eq4(0.15)
    for key in ("friction_for_quoted_up", "friction_for_quoted_down"):
        assert abs(cmp[key] - 0.15) < 5e-4, f"{key} = {cmp[key]} far from f = 0.15"


def test_radius_not_diameter():
    """With r = 16 mm read as a diameter (radius 8 mm) the quoted values are missed by far."""
    screw = dataclasses.replace(ScrewNut.paper(), radius=0.008)
    assert abs(screw.lambda_up / 0.2064 - 1) > 0.2
    assert abs(screw.lambda_down / 0.1046 - 1) > 0.4


def test_quoted_vs_eq4_unknown_friction():
    with pytest.raises(InvalidParameterError, match="friction"):
        quoted_vs_eq4(0.17)


# ------------------------------------------------------------- lead angle modes
def test_lead_angle_modes():
    ratio = 0.005 / (2 * math.pi * 0.016)
    paper, exact = ScrewNut.paper("paper"), ScrewNut.paper("exact")
    assert paper.lead_angle == ratio
    assert exact.lead_angle == math.atan(ratio)
    assert_allclose(exact.tan_lead, ratio, rtol=1e-15, err_msg="exact mode: tan(delta) != p/2pi r")
    # paper mode overshoots: delta - atan = 4.09e-5 rad (0.082 %)
    assert_allclose(paper.lead_angle - exact.lead_angle, 4.0949e-5, rtol=1e-4,
                    err_msg="paper vs exact lead angle difference [rad]")
    assert lead_angle(0.005, 0.016, "exact") == exact.lead_angle


@MODES
def test_one_turn_travel(mode):
    screw = ScrewNut.paper(mode)
    travel = screw.nut_travel(2 * math.pi)
    if mode == "exact":
        assert_allclose(travel, screw.pitch, rtol=RTOL_PITCH, err_msg="one turn != one pitch")
    else:
        assert_allclose(travel / screw.pitch - 1, 8.2537e-4, rtol=1e-3,
                        err_msg="paper mode: excess travel per turn")


# --------------------------------------------------------- textbook agreement
@pytest.mark.parametrize("mode", LEAD_ANGLE_MODES)
def test_eq4_equals_exact_textbook(mode):
    worst = 0.0
    for pitch, radius, psi, f in _grid():
        try:
            screw = ScrewNut(pitch, radius, psi, f, mode)
        except InvalidParameterError:
            continue
        t_r, t_l = textbook_torque_ratios(pitch, radius, psi, f, exact=True, lead_angle_mode=mode)
        assert_allclose([screw.lambda_up, screw.lambda_down], [t_r, t_l], rtol=RTOL_TEXTBOOK,
                        atol=ATOL_TEXTBOOK,
                        err_msg=f"eq. (4) vs Shigley exact at p={pitch}, r={radius}, "
                                f"psi={psi}, f={f}, mode={mode}")
        worst = max(worst, abs(screw.lambda_up - t_r))
    assert worst < 1e-12


def test_simplified_textbook_deviation():
    """Shigley's sec(alpha) form (axial flank angle) vs the exact sec(alpha_n) form, paper screw:
    Lambda_u +6.3e-5 relative, Lambda_d +1.2e-4 relative."""
    exact = textbook_torque_ratios(0.005, 0.016, 15.0, 0.15, exact=True)
    simple = textbook_torque_ratios(0.005, 0.016, 15.0, 0.15, exact=False)
    rel = np.array(simple) / np.array(exact) - 1
    assert_allclose(rel, [6.325e-5, 1.2098e-4], rtol=1e-3,
                    err_msg="relative deviation of the simplified textbook form")
    assert np.all(rel > 0), "sec(alpha) >= sec(alpha_n), so the simplified form over-estimates"


def test_frictionless_is_ideal():
    screw = dataclasses.replace(ScrewNut.paper(), friction=0.0)
    assert_allclose([screw.lambda_up, screw.lambda_down_printed], [screw.tan_lead] * 2,
                    rtol=1e-15, err_msg="f = 0: both Lambdas must be tan(delta)")
    assert_allclose([screw.efficiency_up, screw.efficiency_down], [1.0, 1.0], rtol=1e-15,
                    err_msg="f = 0: both efficiencies must be 1")
    assert not screw.self_locking


def test_efficiency_by_virtual_work():
    screw = ScrewNut.paper()
    force, angle = 137.0, 0.3
    work_load = force * screw.nut_travel(angle)
    work_motor = screw.motor_torque(force, 1.0) * angle
    assert_allclose(work_load / work_motor, screw.efficiency_up, rtol=1e-14,
                    err_msg="efficiency_up vs load work / motor work")
    assert 0 < screw.efficiency_up < 0.5
    assert_allclose(screw.efficiency_up, 0.24087244368324362, rtol=1e-12,
                    err_msg="paper screw raising efficiency")
    assert_allclose(screw.efficiency_down, -2.103229694645984, rtol=1e-12,
                    err_msg="paper screw back-driving efficiency")


# ---------------------------------------------------------------- eq. (3)
@pytest.mark.parametrize("signed", [False, True], ids=["paper-sign", "signed"])
@MODES
def test_round_trip(mode, signed):
    rng = np.random.default_rng(1234)
    screw = ScrewNut.paper(mode)
    force = rng.normal(0.0, 200.0, size=500)
    velocity = rng.normal(0.0, 1.0, size=500)
    velocity[:3] = [0.0, -1e-300, 1e-300]
    assert np.any(velocity < 0) and np.any(velocity > 0)
    torque = screw.motor_torque(force, velocity, signed=signed)
    lam = np.where(velocity >= 0, screw.lambda_up,
                   screw.lambda_down_printed if signed else screw.lambda_down)
    assert_allclose(torque, force * screw.radius * lam, rtol=1e-15,
                    err_msg="T = F r Lambda, eq. (3)")
    back = screw.nut_force(torque, velocity, signed=signed)
    assert_allclose(back, force, rtol=RTOL_ROUND_TRIP, err_msg="F -> T -> F round trip")
    again = screw.motor_torque(back, velocity, signed=signed)
    assert_allclose(again, torque, rtol=RTOL_ROUND_TRIP, err_msg="T -> F -> T round trip")
    # the scalar fast path gives the same numbers, as floats
    for i in range(20):
        t = screw.motor_torque(float(force[i]), float(velocity[i]), signed)
        assert type(t) is float
        assert_allclose(t, torque[i], rtol=1e-15, err_msg=f"scalar motor_torque, sample {i}")
        f = screw.nut_force(t, float(velocity[i]), signed)
        assert type(f) is float
        assert_allclose(f, force[i], rtol=RTOL_ROUND_TRIP, err_msg=f"scalar nut_force, sample {i}")


def test_lambda_for_cases():
    screw = ScrewNut.paper()
    assert screw.lambda_for(0.0) == screw.lambda_up
    assert screw.lambda_for(0) == screw.lambda_up
    assert screw.lambda_for(-2) == screw.lambda_down
    assert screw.lambda_for(-2.0, signed=True) == screw.lambda_down_printed
    assert math.isnan(screw.lambda_for(math.nan))
    out = screw.lambda_for([[1.0, -1.0], [0.0, math.nan]])
    assert out.shape == (2, 2)
    assert_allclose(out, [[screw.lambda_up, screw.lambda_down], [screw.lambda_up, math.nan]],
                    err_msg="vectorised lambda_for")
    zero_d = screw.lambda_for(np.float32(-1.0))
    assert type(zero_d) is float and zero_d == screw.lambda_down


def test_motor_torque_broadcast():
    screw = ScrewNut.paper()
    torque = screw.motor_torque(np.array([[10.0], [20.0]]), np.array([1.0, -1.0]))
    assert torque.shape == (2, 2)
    assert_allclose(torque[1, 1], 20.0 * screw.radius * screw.lambda_down, rtol=1e-15,
                    err_msg="broadcast of force and velocity")


def test_nut_force_at_boundary():
    """At f = f* Lambda_d = 0: the downward force is +-inf (NaN for zero torque), no exception."""
    base = ScrewNut.paper("exact")
    screw = dataclasses.replace(base, friction=base.self_locking_friction)
    assert screw.lambda_down == 0.0, "this geometry rounds Lambda_d to exactly zero at f*"
    assert not screw.self_locking, "self-locking needs f > f* strictly (Shigley: pi f d_m > l)"
    assert screw.efficiency_down == 0.0
    for signed in (False, True):
        scalar = screw.nut_force(-1.0, -1.0, signed)
        array = screw.nut_force(np.array([-1.0]), np.array([-1.0]), signed)
        assert math.isinf(scalar) and scalar == array[0], (signed, scalar, array)
        assert math.isnan(screw.nut_force(0.0, -1.0, signed))
    assert screw.nut_force(1.0, 1.0) == 1.0 / (screw.radius * screw.lambda_up)


@MODES
def test_travel_angle_round_trip(mode):
    rng = np.random.default_rng(7)
    screw = ScrewNut.paper(mode)
    phi = rng.uniform(-100.0, 100.0, size=100)
    x = screw.nut_travel(phi)
    assert_allclose(x, phi * screw.radius * screw.tan_lead, rtol=1e-15,
                    err_msg="x = phi r tan(delta)")
    assert_allclose(screw.screw_angle(x), phi, rtol=RTOL_ROUND_TRIP, err_msg="phi -> x -> phi")
    assert type(screw.nut_travel(1.0)) is float
    assert_allclose(screw.screw_angle(screw.nut_travel(2.5)), 2.5, rtol=RTOL_ROUND_TRIP,
                    err_msg="scalar phi -> x -> phi")


# ---------------------------------------------------------------- self-locking
def test_self_locking_flag_matches_efficiency():
    count = {True: 0, False: 0}
    for f in np.linspace(0.0, 0.3, 31):
        for psi in (1.0, 15.0, 30.0, 45.0, 80.0):
            for mode in LEAD_ANGLE_MODES:
                screw = ScrewNut(0.005, 0.016, psi, float(f), mode)
                locking = screw.self_locking
                count[locking] += 1
                assert locking == (screw.efficiency_down < 0), (f, psi, mode)
                assert locking == (screw.lambda_down > 0), (f, psi, mode)
                if screw.friction != screw.self_locking_friction:
                    assert locking == (screw.friction > screw.self_locking_friction), (f, psi)
    assert count[True] > 0 and count[False] > 0, "grid must contain both cases"


@MODES
@pytest.mark.parametrize("psi", [1.0, 15.0, 30.0, 60.0])
def test_self_locking_boundary(mode, psi):
    base = ScrewNut(0.005, 0.016, psi, 0.1, mode)
    f_star = base.self_locking_friction
    # derived from eq. (4) directly: S_x + f cos(delta) = 0  <=>  f* = -S_x / cos(delta)
    assert_allclose(f_star, -base.s_x / math.cos(base.lead_angle), rtol=1e-14,
                    err_msg="f* = tan(delta) cos(alpha_n) vs -S_x / cos(delta)")
    at = dataclasses.replace(base, friction=f_star)
    assert abs(at.lambda_down_printed) < ATOL_BOUNDARY, "Lambda_d must vanish at f*"
    assert dataclasses.replace(base, friction=f_star * (1 + 1e-9)).self_locking
    assert not dataclasses.replace(base, friction=f_star * (1 - 1e-9)).self_locking


def test_paper_screw_self_locking_friction():
    assert_allclose(ScrewNut.paper().self_locking_friction, 0.04808484195351281, rtol=1e-12,
                    err_msg="f* of the paper's screw")
    assert ScrewNut.paper().self_locking


def test_friction_for_lambda_inverts_eq4():
    for mode in LEAD_ANGLE_MODES:
        for f in (0.0, 0.05, 0.15, 0.3):
            screw = dataclasses.replace(ScrewNut.paper(mode), friction=f)
            for direction, value in (("up", screw.lambda_up), ("down", screw.lambda_down)):
                assert_allclose(friction_for_lambda(value, direction, screw), f, atol=1e-14,
                                err_msg=f"friction_for_lambda {direction}, f={f}, {mode}")
    with pytest.raises(InvalidParameterError, match="direction"):
        friction_for_lambda(0.2, "sideways")


# ---------------------------------------------------------------- dataclass
def test_replace_revalidates_and_recomputes():
    screw = ScrewNut.paper()
    other = dataclasses.replace(screw, friction=0.19)
    assert other.friction == 0.19 and other.pitch == screw.pitch
    assert other.lambda_up == EQ4_VALUES[("paper", 0.19)][0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        screw.friction = 0.2  # type: ignore[misc]


def test_fields_normalised_to_float():
    screw = ScrewNut(np.float32(0.005), 1, 15, np.float64(0.15))
    assert all(type(getattr(screw, n)) is float
               for n in ("pitch", "radius", "thread_angle", "friction"))
    assert screw.to_dict() == {"pitch": float(np.float32(0.005)), "radius": 1.0,
                               "thread_angle": 15.0, "friction": 0.15,
                               "lead_angle_mode": "paper"}


def test_pickle_and_copy():
    screw = ScrewNut.paper("exact")
    for clone in (pickle.loads(pickle.dumps(screw)), copy.deepcopy(screw)):
        assert clone == screw and hash(clone) == hash(screw)
        assert clone.lambda_up == screw.lambda_up
        assert clone.nut_travel(1.0) == screw.nut_travel(1.0)
    assert ScrewNut.paper("paper") != screw
    assert_allclose(ScrewNut.paper().thread_angle_rad, math.pi / 12, rtol=1e-15,
                    err_msg="thread_angle_rad")


BAD = [
    ("pitch", 0.0), ("pitch", -0.005), ("pitch", math.nan), ("pitch", math.inf),
    ("pitch", "5 mm"), ("pitch", None), ("pitch", True),
    ("radius", 0.0), ("radius", -0.016), ("radius", math.nan), ("radius", -math.inf),
    ("friction", -0.01), ("friction", math.nan), ("friction", math.inf),
    ("thread_angle", 0.0), ("thread_angle", 90.0), ("thread_angle", -5.0),
    ("thread_angle", math.nan), ("thread_angle", math.inf), ("thread_angle", 120.0),
    ("lead_angle_mode", "atan"), ("lead_angle_mode", "Paper"), ("lead_angle_mode", None),
    ("lead_angle_mode", math.nan), ("lead_angle_mode", ["paper"]),
]


@pytest.mark.parametrize(("name", "value"), BAD, ids=[f"{n}={v!r}" for n, v in BAD])
def test_bad_input(name, value):
    kwargs = {**PAPER_SCREW, "lead_angle_mode": "paper", name: value}
    with pytest.raises(InvalidParameterError, match=f"`{name}`") as info:
        ScrewNut(**kwargs)
    assert info.value.name == name
    assert "allowed" in str(info.value)
    with pytest.raises(InvalidParameterError, match=f"`{name}`"):
        dataclasses.replace(ScrewNut.paper(), **{name: value})


def test_bad_input_messages_give_range():
    with pytest.raises(InvalidParameterError, match=r"open interval \(0.0, 90.0\) deg"):
        ScrewNut(0.005, 0.016, 90.0, 0.15)
    with pytest.raises(InvalidParameterError, match=r"radius.*-0\.016.*> 0 m"):
        ScrewNut(0.005, -0.016, 15.0, 0.15)
    with pytest.raises(InvalidParameterError, match=r"friction.*>= 0"):
        ScrewNut(0.005, 0.016, 15.0, -1.0)
    with pytest.raises(InvalidParameterError, match=r"lead_angle_mode.*'paper', 'exact'"):
        ScrewNut(0.005, 0.016, 15.0, 0.15, "atan")


def test_jamming_friction_rejected():
    screw = ScrewNut.paper()
    jam = math.cos(screw.normal_flank_angle) / screw.tan_lead
    assert 19 < jam < 20
    assert dataclasses.replace(screw, friction=jam * 0.999).lambda_up > 0
    with pytest.raises(InvalidParameterError, match="`friction`.*jams"):
        dataclasses.replace(screw, friction=jam)


def test_paper_mode_pitch_limit():
    with pytest.raises(InvalidParameterError, match="`pitch`.*90 deg"):
        ScrewNut(math.pi ** 2 * 0.016 * 1.01, 0.016, 15.0, 0.1, "paper")
    assert ScrewNut(math.pi ** 2 * 0.016 * 1.01, 0.016, 15.0, 0.1, "exact").lead_angle < 1.5


def test_textbook_bad_mode():
    with pytest.raises(InvalidParameterError, match="lead_angle_mode"):
        textbook_torque_ratios(0.005, 0.016, 15.0, 0.15, lead_angle_mode="approx")


@pytest.mark.parametrize("value", ["5", b"5", True, np.bool_(False)])
def test_numbers_given_as_text_or_bool_are_refused(value):
    from pinilc.errors import InvalidParameterError
    from pinilc.model.transmission import ScrewNut

    with pytest.raises(InvalidParameterError, match="pitch"):
        ScrewNut(pitch=value, radius=0.01, thread_angle=15.0, friction=0.15)


def test_transmission_module_re_exports_the_screw_and_the_gear():
    """The screw lives in pinilc.model.screw and the gear in pinilc.model.gear;
    pinilc.model.transmission names each of their public names as the same object."""
    import pinilc.model.gear as gear
    import pinilc.model.screw as screw
    import pinilc.model.transmission as transmission

    for module in (screw, gear):
        public = [n for n, v in vars(module).items() if not n.startswith("_")
                  and getattr(v, "__module__", module.__name__) == module.__name__
                  and not isinstance(v, type(math))]
        assert public
        for name in public:
            assert getattr(transmission, name) is getattr(module, name), name
            assert name in transmission.__all__
    assert gear.Gear.__module__ == "pinilc.model.gear"
    assert screw.ScrewNut.__module__ == "pinilc.model.screw"
