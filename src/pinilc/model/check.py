"""Model cross-checks printed by ``pinilc check``: Pinocchio = SymPy = the paper, corrected.

Three independent witnesses of the arm's dynamics are compared at seeded random states:

* :class:`pinilc.model.arm.Arm` -- Pinocchio's CRBA, RNEA, ABA and regressor on the URDF;
* :mod:`pinilc.model.symbolic` -- Lagrange's method in SymPy from the kinematics and inertias;
* :mod:`pinilc.model.paper` -- the paper's hand-derived eqs. (2), (5), (8) with the errata fixed.

All comparisons of the mechanics are made in the "direct" coordinate (q1 = nut travel [m],
force on the nut), where Pinocchio's q1 lives; row 1 is then composed with the
transmission (eq. (3), ``T = r Lambda F``) and compared with the paper's row 1 in the
"screw_angle" and "nut_position" coordinates. Informational rows quantify each erratum
(printed minus corrected) and compare eq. (4)'s Lambdas with the values the paper quotes.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.model import paper, symbolic
from pinilc.model.arm import Arm
from pinilc.model.paper import Errata
from pinilc.model.parameters import ArmParameters
from pinilc.model.regressor import arm_base_parameters, arm_base_parameters_closed_form
from pinilc.model.screw import PAPER_QUOTED_LAMBDAS, ScrewNut

#: Relative tolerance of the model cross-checks (Pinocchio vs SymPy vs paper-corrected).
RTOL_MODEL = 1e-10
#: Relative tolerance of the finite-difference skew-symmetry check of dM/dt - 2C.
RTOL_SKEW_FD = 1e-7
#: Step in q of the central differences along v (largest joint step) [m or rad].
FD_STEP = 1e-6


@dataclass(frozen=True)
class CheckRow:
    """One line of the report.

    Attributes
    ----------
    name : str
        What is checked.
    compared : str
        The two sides compared ("a vs b").
    max_abs : float
        Largest absolute deviation over the states (unit of the quantity).
    max_rel : float
        Largest relative deviation over the states (per state: max |a - b| / max |b|, or
        over a stated scale, e.g. max|M| max|v| for dM/dt - 2C).
    tolerance : float or None
        Bound on ``max_rel`` for a check; None for an informational row.
    passed : bool or None
        ``max_rel <= tolerance`` (and any extra condition in ``note``); None if informational.
    note : str
        Extra information (units, conditions).
    """

    name: str
    compared: str
    max_abs: float
    max_rel: float
    tolerance: float | None
    passed: bool | None
    note: str = ""

    @property
    def informational(self) -> bool:
        """True for rows that do not count towards :attr:`CheckReport.passed`."""
        return self.tolerance is None

    def to_dict(self) -> dict:
        """Plain dictionary of the fields."""
        return dataclasses.asdict(self)


@dataclass
class CheckReport:
    """Result of :func:`run_checks`.

    Attributes
    ----------
    rows : list of CheckRow
        Cross-checks first, then informational rows.
    n_states : int
        Number of random states per comparison.
    seed : int
        Seed of the state generator.
    elapsed : float
        Wall time [s].
    """

    rows: list[CheckRow] = field(default_factory=list)
    n_states: int = 0
    seed: int = 0
    elapsed: float = 0.0

    @property
    def passed(self) -> bool:
        """True if every cross-check (non-informational row) passed."""
        return all(r.passed for r in self.rows if not r.informational)

    @property
    def status(self) -> str:
        """"passed" or "failed"."""
        return "passed" if self.passed else "failed"

    @property
    def failures(self) -> list[CheckRow]:
        """The cross-checks that failed."""
        return [r for r in self.rows if not r.informational and not r.passed]

    def format(self) -> str:
        """Aligned plain-text table (checks, then informational rows), with a summary."""
        header = ("check", "compared", "max abs", "max rel", "tolerance", "result")

        def cells(r: CheckRow) -> tuple[str, ...]:
            tol = "-" if r.tolerance is None else f"{r.tolerance:.0e}"
            res = "info" if r.passed is None else ("ok" if r.passed else "FAIL")
            return (r.name, r.compared, f"{r.max_abs:.3e}", f"{r.max_rel:.3e}", tol, res)

        checks = [cells(r) for r in self.rows if not r.informational]
        infos = [cells(r) for r in self.rows if r.informational]
        table = [header, *checks, *infos]
        widths = [max(len(row[i]) for row in table) for i in range(len(header))]
        right = {2, 3, 4}

        def line(row):
            return "  ".join(c.rjust(w) if i in right else c.ljust(w)
                             for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip()

        rule = "  ".join("-" * w for w in widths)
        out = [f"pinilc check: {self.n_states} random states, seed {self.seed}", "",
               line(header), rule, *[line(c) for c in checks]]
        if infos:
            out += ["", "informational (not part of the verdict):", rule,
                    *[line(c) for c in infos]]
        notes = [(r.name, r.note) for r in self.rows if r.note]
        if notes:
            out += ["", "notes:"] + [f"  {n}: {t}" for n, t in notes]
        n_ok = sum(1 for r in self.rows if not r.informational and r.passed)
        n_checks = sum(1 for r in self.rows if not r.informational)
        out += ["", f"{n_ok}/{n_checks} cross-checks passed ({self.elapsed:.1f} s): "
                    f"{self.status.upper()}"]
        return "\n".join(out)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (rows as dictionaries)."""
        return {"passed": self.passed, "status": self.status, "n_states": self.n_states,
                "seed": self.seed, "elapsed": self.elapsed,
                "rows": [r.to_dict() for r in self.rows]}


class _Accumulator:
    """Running maxima of absolute and relative deviations for one comparison."""

    def __init__(self):
        self.max_abs = 0.0
        self.max_rel = 0.0

    def add(self, value, reference, scale=None) -> None:
        value = np.asarray(value, dtype=float)
        reference = np.asarray(reference, dtype=float)
        dev = float(np.max(np.abs(value - reference)))
        den = float(np.max(np.abs(reference))) if scale is None else float(scale)
        rel = dev / den if den > 0.0 else (0.0 if dev == 0.0 else math.inf)
        if not math.isfinite(dev):
            dev = rel = math.inf
        self.max_abs = max(self.max_abs, dev)
        self.max_rel = max(self.max_rel, rel)

    def row(self, name, compared, tolerance, note="", extra_ok=True) -> CheckRow:
        passed = None if tolerance is None else bool(self.max_rel <= tolerance and extra_ok)
        return CheckRow(name, compared, self.max_abs, self.max_rel, tolerance, passed, note)


def _states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.concatenate([rng.uniform(-1.0, 1.0, 1), rng.uniform(-math.pi, math.pi, 2)])
        v = rng.normal(0.0, 2.0, 3)
        a = rng.normal(0.0, 5.0, 3)
        qd_dot = rng.normal(0.0, 5.0, 3)
        out.append((q, v, a, qd_dot))
    return out


#: the most random states a check runs (about 4 ms each, measured: 7 min at the bound)
MAX_STATES = 100_000


def run_checks(n_states: int = 200, seed: int = 0, params: ArmParameters | None = None,
               screw: ScrewNut | None = None) -> CheckReport:
    """Cross-check Pinocchio, the SymPy derivation and the paper's corrected equations.

    Parameters
    ----------
    n_states : int
        Number of seeded random states (q1 in [-1, 1] m, q2, q3 in [-pi, pi] rad,
        v ~ N(0, 2^2), a ~ N(0, 5^2)); >= 1.
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    params : ArmParameters, optional
        Default :meth:`ArmParameters.paper`.
    screw : ScrewNut, optional
        Default :meth:`ScrewNut.paper`.

    Returns
    -------
    CheckReport
        ``.passed`` is True if every cross-check is within its tolerance.
    """
    if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) \
            or not 1 <= n_states <= MAX_STATES:
        raise InvalidParameterError("n_states", n_states, f"an integer in 1..{MAX_STATES} "
                                    "(about 4 ms per state: the largest runs some minutes)",
                                    "run_checks")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterError("seed", seed, "an integer", "run_checks")
    params = ArmParameters.paper() if params is None else params
    screw = ScrewNut.paper() if screw is None else screw
    if not isinstance(params, ArmParameters):
        raise InvalidParameterError("params", params, "an ArmParameters instance", "run_checks")
    if not isinstance(screw, ScrewNut):
        raise InvalidParameterError("screw", screw, "a ScrewNut instance", "run_checks")

    start = time.perf_counter()
    arm = Arm.from_parameters(params)
    sym = symbolic.derive().lambdify(params)
    states = _states(int(n_states), int(seed))
    direct = dict(coordinate="direct")
    rows: list[CheckRow] = []

    acc = {k: _Accumulator() for k in (
        "M_sym", "M_pap", "C_sym", "C_pap", "G_sym", "G_pap", "Cv_sym", "Cv_pap",
        "tau_sym", "tau_pap8", "tau_pap5", "aba", "Ypi", "spd", "skew", "skew_pap")}
    acc_psi = {c: _Accumulator() for c in paper.COORDINATES}
    acc_row1 = {c: _Accumulator() for c in ("screw_angle", "nut_position", "direct")}
    acc_rows23 = _Accumulator()
    min_eig = math.inf
    pi = arm.inertial_parameters()

    for q, v, a, qd_dot in states:
        m_pin = arm.mass_matrix(q)
        c_pin = arm.coriolis_matrix(q, v)
        g_pin = arm.gravity(q)
        tau_pin = arm.inverse_dynamics(q, v, a)
        cv_pin = arm.nonlinear_effects(q, v) - g_pin

        m_sym, c_sym, g_sym = sym.mass_matrix(q), sym.coriolis_matrix(q, v), sym.gravity(q)
        m_pap = paper.mass_matrix(q, params, **direct)
        c_pap = paper.coriolis_matrix(q, v, params, **direct)
        g_pap = paper.gravity(q, params, **direct)

        acc["M_sym"].add(m_sym, m_pin)
        acc["M_pap"].add(m_pap, m_pin)
        acc["C_sym"].add(c_sym, c_pin)
        acc["C_pap"].add(c_pap, c_pin)
        acc["G_sym"].add(g_sym, g_pin)
        acc["G_pap"].add(g_pap, g_pin)
        acc["Cv_sym"].add(c_sym @ v, cv_pin)
        acc["Cv_pap"].add(c_pap @ v, cv_pin)
        acc["tau_sym"].add(sym.inverse_dynamics(q, v, a), tau_pin)
        acc["tau_pap8"].add(paper.eq8_torques(q, v, a, params, **direct), tau_pin)
        acc["tau_pap5"].add(paper.eq5_torques(q, v, a, params, **direct), tau_pin)
        acc["aba"].add(arm.forward_dynamics(q, v, tau_pin), a)
        acc["Ypi"].add(arm.regressor(q, v, a) @ pi, tau_pin)

        acc["spd"].add(m_pin, m_pin.T)
        min_eig = min(min_eig, float(np.linalg.eigvalsh(m_pin).min()))
        # Central differences along v with a step of FD_STEP in q; deviations relative to
        # max|M| max|v|, the natural scale of dM/dt.
        h = FD_STEP / max(float(np.max(np.abs(v))), 1e-300)
        scale = float(np.max(np.abs(m_pin)) * np.max(np.abs(v)))
        mdot = (arm.mass_matrix(q + h * v) - arm.mass_matrix(q - h * v)) / (2 * h)
        n = mdot - 2 * c_pin
        acc["skew"].add(n + n.T, 0.0, scale=scale)
        mdot_p = (paper.mass_matrix(q + h * v, params, **direct)
                  - paper.mass_matrix(q - h * v, params, **direct)) / (2 * h)
        n_p = mdot_p - 2 * c_pap
        acc["skew_pap"].add(n_p + n_p.T, 0.0, scale=scale)

        for coordinate in paper.COORDINATES:
            g_c = paper.gravity(q, params, screw, coordinate=coordinate, v1=v[0])
            c_c = paper.coriolis_matrix(q, v, params, screw, coordinate=coordinate)
            lhs = g_c + c_c @ qd_dot
            rhs = paper.psi(q, v, params, screw, coordinate) @ paper.zeta(params, qd_dot)
            acc_psi[coordinate].add(rhs, lhs, scale=np.max(np.abs(g_c) + np.abs(c_c) @ np.abs(
                qd_dot)))

        # Row 1 through the transmission: T = r Lambda RNEA_1(x, x', x'').
        lam = screw.lambda_for(float(v[0]))
        k = screw.radius * screw.tan_lead  # nut travel per screw angle [m/rad]
        tau_nut = tau_pin  # RNEA at the nut motion (q1, v1, a1) [m, m/s, m/s^2]
        for coordinate, scale in (("screw_angle", k), ("nut_position", 1.0), ("direct", 1.0)):
            # q, v, a in the coordinate; the nut's motion is (scale * q1, scale * v1, ...).
            qc, vc, ac = q.copy(), v.copy(), a.copy()
            qc[0], vc[0], ac[0] = q[0] / scale, v[0] / scale, a[0] / scale
            gain = 1.0 if coordinate == "direct" else screw.radius * lam
            t8 = paper.eq8_torques(qc, vc, ac, params, screw, coordinate=coordinate)
            t5 = paper.eq5_torques(qc, vc, ac, params, screw, coordinate=coordinate)
            acc_row1[coordinate].add(t8[0], gain * tau_nut[0])
            acc_row1[coordinate].add(t5[0], gain * tau_nut[0])
            acc_rows23.add(t8[1:], tau_nut[1:])

    R = RTOL_MODEL
    pin_ = "Pinocchio"
    rows += [
        acc["M_sym"].row("M (CRBA)", f"SymPy vs {pin_}", R),
        acc["M_pap"].row("M (CRBA)", f"paper eq.(8) vs {pin_}", R),
        acc["C_sym"].row("C", f"SymPy vs {pin_}", R),
        acc["C_pap"].row("C", f"paper eq.(8) vs {pin_}", R),
        acc["G_sym"].row("G", f"SymPy vs {pin_}", R),
        acc["G_pap"].row("G", f"paper eq.(8) vs {pin_}", R),
        acc["Cv_sym"].row("C q'", f"SymPy vs {pin_} nle - G", R),
        acc["Cv_pap"].row("C q'", f"paper eq.(8) vs {pin_} nle - G", R),
        acc["tau_sym"].row("RNEA", "SymPy M a + C v + G vs RNEA", R),
        acc["tau_pap8"].row("RNEA", "paper eq.(8) vs RNEA", R),
        acc["tau_pap5"].row("RNEA", "paper eq.(5) corrected vs RNEA", R),
        acc["aba"].row("ABA(RNEA(a))", "round trip vs a", R),
        acc["Ypi"].row("Y pi", "regressor x parameters vs RNEA", R),
        acc["spd"].row("M symmetric p.d.", f"M vs M^T ({pin_})", R,
                       note=f"min eigenvalue of M over the states {min_eig:.6g} (must be > 0)",
                       extra_ok=min_eig > 0.0),
        acc["skew"].row("dM/dt - 2C skew", f"N + N^T, {pin_} (central FD along v)",
                        RTOL_SKEW_FD),
        acc["skew_pap"].row("dM/dt - 2C skew", "N + N^T, paper eq.(8) (central FD)",
                            RTOL_SKEW_FD),
    ]
    for coordinate in paper.COORDINATES:
        rows.append(acc_psi[coordinate].row(f"eq.(2) psi zeta [{coordinate}]",
                                            "psi zeta vs G + C qd'", R))
    rows += _zeta_rows(arm, params)
    for coordinate in ("screw_angle", "nut_position", "direct"):
        rows.append(acc_row1[coordinate].row(
            f"row 1 [{coordinate}]", "paper eq.(5)/(8) vs r Lambda RNEA_1", R))
    rows.append(acc_rows23.row("rows 2-3, all coordinates", "paper eq.(8) vs RNEA", R))

    rows += _errata_rows(states, params, screw)
    rows += _lambda_rows(screw)
    return CheckReport(rows=rows, n_states=int(n_states), seed=int(seed),
                       elapsed=time.perf_counter() - start)


def _zeta_rows(arm: Arm, params: ArmParameters) -> list[CheckRow]:
    """zeta of eq. (2) vs the base parameters of Pinocchio's regressor (and closed form)."""
    base = arm_base_parameters(arm, n_samples=60, rng=0)
    values = base.as_dict(arm.inertial_parameters())
    by_lead = {}
    for name, value in values.items():
        by_lead[name.split(" ")[0]] = value
    closed = arm_base_parameters_closed_form(params)
    z = paper.zeta(params, [0.0, 1.0, 1.0])
    rows = []
    acc = _Accumulator()
    acc.add(z[2], by_lead.get("nut.m", math.nan))
    acc.add(z[2], closed["M"])
    rows.append(acc.row("zeta3 = M", "eq.(2) vs base parameter (numeric, closed form)",
                        RTOL_MODEL))
    acc = _Accumulator()
    mx3 = by_lead.get("forearm.mx", math.nan)
    acc.add(-z[0], params.l1 * mx3)
    acc.add(-z[1], params.l1 * closed["MX3"])
    rows.append(acc.row("zeta1,2 / -qd'", "(1/2) l1 l2 m3 vs l1 * MX3 (numeric, closed)",
                        RTOL_MODEL, note=f"rank of the regressor {base.rank} base parameters"))
    return rows


def _errata_rows(states, params: ArmParameters, screw: ScrewNut) -> list[CheckRow]:
    """Printed minus corrected eq. (5), one erratum at a time (informational)."""
    rows = []
    cases = [(name, Errata.corrected().without(name)) for name in Errata.names()]
    cases.append(("all errata", Errata.printed()))
    for label, errata in cases:
        acc = _Accumulator()
        changed = set()
        for q, v, a, _ in states:
            ref = paper.eq5_torques(q, v, a, params, screw)
            val = paper.eq5_torques(q, v, a, params, screw, errata=errata)
            acc.add(val, ref)
            changed |= {i + 1 for i in np.flatnonzero(val != ref)}
        rows_text = ", ".join(f"row {i}" for i in sorted(changed)) or "nothing"
        note = f"changes {rows_text} of eq. (5) [screw_angle]"
        if label == "m33_uses_l2":
            note += "; zero because l3 (undefined in the paper) is taken = l2"
        rows.append(acc.row(f"erratum {label}", "printed vs corrected eq.(5)", None, note=note))
    return rows


def _lambda_rows(screw: ScrewNut) -> list[CheckRow]:
    """Eq. (4)'s Lambda_u, Lambda_d vs the values the paper quotes (informational).

    Evaluated on the paper's screw (the quotes refer to it) in ``screw``'s lead-angle mode.
    """
    rows = []
    for f, (lu_q, ld_q) in sorted(PAPER_QUOTED_LAMBDAS.items()):
        s = dataclasses.replace(ScrewNut.paper(screw.lead_angle_mode), friction=f)
        for label, computed, quoted in (("Lambda_u", s.lambda_up, lu_q),
                                        ("Lambda_d", s.lambda_down, ld_q)):
            acc = _Accumulator()
            acc.add(quoted, computed)
            rows.append(acc.row(f"{label}, f = {f}", "quoted vs eq.(4)", None,
                                note=f"eq.(4) {computed:.5f}, quoted {quoted}"))
    printed = ScrewNut.paper("paper").lead_angle
    exact = ScrewNut.paper("exact").lead_angle
    acc = _Accumulator()
    acc.add(printed, exact)
    rows.append(acc.row("lead angle delta", "p/(2 pi r) vs atan(p/(2 pi r))", None,
                        note=f"{printed:.7f} vs {exact:.7f} rad (paper's screw)"))
    return rows
