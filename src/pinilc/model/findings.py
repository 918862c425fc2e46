"""The findings about the paper: its numerical errata and its text errata, with the evidence.

Each numerical erratum (an ``E`` id) has a switch of :class:`pinilc.model.paper.Errata` that
applies the fix; the textual ones (``F`` ids) concern equation numbers, dimensions and words.
``REPORT.md`` lists them (:mod:`pinilc.output.report`), and ``tests/test_paper.py`` checks that
every switch has exactly one finding.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FINDINGS", "Finding"]


@dataclass(frozen=True)
class Finding:
    """One finding about the paper's text or equations.

    Attributes
    ----------
    id : str
        Short identifier ("E1", "F4", ...). E-findings have an
        :class:`~pinilc.model.paper.Errata` switch.
    location : str
        Where in the paper.
    printed : str
        What the paper prints.
    correction : str
        What it should say.
    verification : str
        How the correction was verified (numbers at the paper's values).
    switch : str or None
        The :class:`~pinilc.model.paper.Errata` field that applies the fix, if it is numerical.
    """

    id: str
    location: str
    printed: str
    correction: str
    verification: str
    switch: str | None = None


FINDINGS: tuple[Finding, ...] = (
    Finding(
        "E1", "eq. (5) row tau3 and eq. (8) m33",
        "m33 = (1/3) m3 l3^2 (l3 is defined nowhere; the arm has l1 and l2 only)",
        "m33 = (1/3) m3 l2^2",
        "Lagrange derivation (pinilc.model.symbolic) and Pinocchio CRBA both give m33 = m3 l2^2/3; "
        "it is also the constant part of m23 = (1/3) m3 l2^2 + (1/2) m3 l1 l2 c3 printed next "
        "to it (tests/test_crosscheck.py).",
        "m33_uses_l2",
    ),
    Finding(
        "E2", "eq. (5) row tau3, last term",
        "+ (1/2) l1 l2 s3 m3 q'3^2",
        "+ (1/2) l1 l2 s3 m3 q'2^2",
        "eq. (8)'s own c32 = (1/2) l1 l2 s3 m3 q'2 (c31 = c33 = 0) gives (C q')_3 = "
        "(1/2) m3 l1 l2 s3 q'2^2; the symbolic Christoffel symbols and Pinocchio's RNEA agree "
        "with eq. (8) to ~1e-15, the printed eq. (5) differs by (1/2) m3 l1 l2 s3 "
        "(q'2^2 - q'3^2).",
        "tau3_coriolis_q2dot",
    ),
    Finding(
        "E3", "eq. (5) row T",
        "T = (m1+m2+m3) g r Lambda + (m1+m2+m3) r^2 Lambda tan(delta)",
        "T = (m1+m2+m3) g r Lambda + (m1+m2+m3) r^2 Lambda tan(delta) q''1",
        "the second term is not a torque without q''1; composing eq. (3) T = F r Lambda with "
        "F = M (x'' + g), x = phi r tan(delta) gives m11 q''1 + G1 with eq. (8)'s m11 "
        "(checked against Pinocchio's RNEA row 1, tests/test_crosscheck.py).",
        "t_row_has_q1ddot",
    ),
    Finding(
        "F4", "§II (q1) vs eq. (5) row T and eq. (8) m11",
        "'q1 is the displacement of the nut', while m11 = (m1+m2+m3) r^2 Lambda tan(delta)",
        "m11 = M r^2 Lambda tan(delta) holds only if q1 is the screw angle phi [rad] "
        "(§III.B calls q1d 'the position command signal of the screw'); if q1 is the nut "
        "travel [m], m11 = M r Lambda. pinilc offers both (coordinate='screw_angle' / "
        "'nut_position') and the force-driven 'direct' form. The choice also sets the "
        "scale of §III.B's q1d = sin(pi t/4): +-1 rad of screw turns the nut only "
        "+-r tan(delta) = +-0.80 mm; as nut travel it is +-1 m.",
        "row 1 composed from Pinocchio's RNEA via T = r Lambda F, a_nut = a_phi r tan(delta) "
        "agrees with m11 a1 + G1 in each coordinate to ~1e-16 relative.",
    ),
    Finding(
        "F5", "eq. (4), 'where' clause",
        "delta = p / (2 pi r)",
        "tan(delta) = p / (2 pi r) (lead angle of the helix: one turn unrolls to a right "
        "triangle with legs 2 pi r and p)",
        "at p = 5 mm, r = 16 mm: printed delta = 0.0497359 rad, exact 0.0496950 rad "
        "(+0.082 %); with the printed delta, x = phi r tan(delta) advances 1.00083 p per turn. "
        "Lambda_u changes by 0.021 %, Lambda_d by 0.040 %. Selected by "
        "ScrewNut(lead_angle_mode='paper' | 'exact').",
    ),
    Finding(
        "F6", "§II after eq. (4)",
        "'r is the diameter of the screw'",
        "r is the (mean) radius of the screw",
        "eq. (3) with f = 0 must reduce to the ideal screw T = F p/(2 pi) = F r tan(delta), "
        "which needs the radius (tan(delta) = p/(2 pi r)); the quoted Lambda_u = 0.2064 is "
        "reproduced with r = 16 mm in delta (eq. (4): 0.20665) but not with r = 8 mm "
        "(0.25905).",
    ),
    Finding(
        "F7", "eq. (4) Lambda_d vs §III.B 'Lambda_d = 0.1046'",
        "Lambda_d = -(S_x + f cos delta)/(S_z + f sin delta), quoted as +0.1046",
        "eq. (4) gives Lambda_u = tan(delta + rho), Lambda_d = tan(delta - rho) with "
        "tan(rho) = f sqrt(1 - sin^2 delta sin^2 psi)/cos(psi); at the paper's values "
        "Lambda_d = -0.10469 (negative: the screw is self-locking, rho = 0.1540 > delta = "
        "0.0497). The paper uses the magnitude. pinilc's ScrewNut.lambda_down is the "
        "magnitude (+0.10469), lambda_down_printed the signed value.",
        "friction power T phi' - F x' = F r phi' (Lambda - tan delta) must be >= 0: for "
        "lowering (phi' < 0) the signed -0.10469 gives dissipation > 0, the positive +0.1046 "
        "gives < 0 (the model creates energy when the arm descends); but the signed value "
        "makes m11 < 0 in eq. (8) when moving down, so the paper's model needs the "
        "magnitude. A modelling choice, documented, not a switch.",
    ),
    Finding(
        "F8", "§III.C",
        "'f = 0.19, Lambda_a = 0.3064'",
        "Lambda_u (there is no Lambda_a)",
        "text: the pair (Lambda_a, Lambda_d) mirrors (Lambda_u, Lambda_d) of eq. (4).",
    ),
    Finding(
        "F9", "§III.C quoted values for f = 0.19 (and §III.B for f = 0.15)",
        "f = 0.19: Lambda_u = 0.3064, Lambda_d = 0.1428; f = 0.15: 0.2064, 0.1046",
        "eq. (4) gives, f = 0.19: Lambda_u = 0.24890, |Lambda_d| = 0.14548; "
        "f = 0.15: 0.20665, 0.10469",
        "relative differences quoted/eq.(4) - 1: f = 0.15: -0.12 %, -0.09 % (rounding); "
        "f = 0.19: +23.1 % and -1.8 %. No single f reproduces both f = 0.19 values "
        "(0.3064 needs f = 0.244, 0.1428 needs f = 0.187); 0.3064 = 0.2064 + 0.1 suggests a "
        "typo. `pinilc check` prints these numbers.",
    ),
    Finding(
        "F10", "§III.A and §III.C, equation references",
        "'the system shown in formula (3)', 'the control law expressed in formula (4)', "
        "'larger than it is in formula (2)'",
        "formula (6) (the perturbed system), formula (7) (the control law), formula (4) "
        "(the Lambdas)",
        "text: (3) is T = tau1 r Lambda, (4) defines Lambda, (2) is the psi-zeta property; "
        "the system, the law and Lambda are (6), (7) and (4).",
    ),
    Finding(
        "F11", "§III.A after eq. (7)",
        "phi(q, q', e') in R^{n x n}",
        "phi = [psi(q, q'), sgn(e')] in R^{n x m} = 3 x 5",
        "psi is n x (m-1) = 3 x 4 by eq. (2) (zeta has 4 entries) plus one sign column; "
        "consistent with Gamma in R^{m x m} = diag[15, 15, 15, 15, 15] and theta in R^m.",
    ),
    Finding(
        "F12", "eq. (2)",
        "zeta is printed, psi is not",
        "psi (3 x 4): psi13 = g r Lambda (g in 'direct'), psi21 = s3 q'3, "
        "psi22 = s3 (q'2 + q'3), psi31 = -s3 q'2, all others 0 (column 4 multiplies "
        "zeta4 = 0 and is chosen zero)",
        "G + C(q, q') q'_d = psi zeta^T holds to rounding at >= 100 random states in each "
        "coordinate (tests/test_paper.py).",
    ),
    Finding(
        "F13", "§III.A, theorem",
        "'forall t in [0, T], lim q~_i(t) = 0'",
        "lim_{i -> infinity} q~_i(t) = 0 (the limit over iterations, as for the velocity)",
        "text.",
    ),
    Finding(
        "F14", "§III.B, initial state",
        "'The initial state of the controlled object is [0; pi/4; 0; 2 pi; 1; 0]'",
        "the order is interleaved [q1, q'1, q2, q'2, q3, q'3] (MATLAB S-function style): "
        "q(0) = (0, 0, 1), q'(0) = (pi/4, 2 pi, 0), equal to the desired state at t = 0",
        "q1d = sin(pi t/4), q2d = sin(2 pi t), q3d = cos(2 pi t) give exactly (0, pi/4, 0, "
        "2 pi, 1, 0) in that order; read as [q; q'] it would not match the desired motion.",
    ),
    Finding(
        "F15", "§II and §IV 'ball screw assembly / pair' vs eq. (4) and f",
        "'ball screw'",
        "a sliding (lead/trapezoidal) screw: eq. (4) is sliding friction on a flank of angle "
        "psi, and f = 0.15-0.19 is steel on bronze",
        "at the paper's values the screw is self-locking (rho = 0.1540 rad > delta = "
        "0.0497 rad) with raising efficiency tan(delta)/Lambda_u = 0.241; a ball screw "
        "(rolling friction ~0.005) has efficiency ~0.9 and is not self-locking.",
    ),
    Finding(
        "F16", "notation throughout",
        "psi = thread angle (eq. 4) and psi(q, q') (eq. 2); T = motor torque and trial "
        "length [0, T]; tau_i in eq. (1) with i also the iteration index (eq. 6)",
        "distinct symbols (pinilc: ScrewNut.thread_angle, paper.psi, T_trial)",
        "text.",
    ),
)
"""Every finding about the paper, numerical (E*, with an :class:`~pinilc.model.paper.Errata`
switch) or textual."""
