"""Rigid-body algorithms of a fixed-base arm in numba, from constant tables of its Pinocchio model.

:func:`pack` reads, once, what the algorithms need from a :class:`pinocchio.Model` whose joints
each have one degree of freedom (revolute, continuous -- the angle, its cos and sin taken
here -- or prismatic; a model reduced by ``buildReducedModel`` is such a model, its locked
joints folded into the placements and inertias): per joint its parent, kind, axis, placement,
the body's mass, centre of mass and rotational inertia about it, and the armature; the
gravity. It returns one float array, the *chain table*. The numba functions below take that
table and joint coordinates theta (the angle of a continuous joint, not its cos and sin) and
evaluate, in Pinocchio's conventions (local frames, spatial vectors as (linear, angular)):

* :func:`rnea` -- tau = M(q) a + C(q, v) v + G(q) (with the armature times a, as
  ``pin.rnea``), and :func:`bilinear`, its symmetric bilinear form in the velocity: C(q, v) w
  + G(q) for the Christoffel C (Pinocchio's ``computeCoriolisMatrix``) with no polarisation
  difference taken (each velocity product v x w is (v x w' + w x v') / 2);
* :func:`crba` -- M(q), both triangles, the armature on the diagonal (as ``pin.crba``);
* :func:`regressor` -- the joint-torque regressor Y(q, v, a) (n x 10 n) in Pinocchio's
  parameter order (m, m c, then the inertia about the joint frame's origin Ixx, Ixy, Iyy,
  Ixz, Iyz, Izz per body; ``pin.computeJointTorqueRegressor``; no armature).

Joints are in Pinocchio's order (a parent before its children), one velocity each, so joint j
is velocity j. The agreement with Pinocchio on every robot ``pinilc robots`` lists and the
paper's arm is tested (``tests/test_native_dynamics.py``).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import ModelError
from pinilc.jit import jit

#: the chain table's header: n, the gravity (linear, angular)
HEAD = 8
#: entries per joint: parent, kind, axis (3), placement rotation (9) and translation (3),
#: mass, lever (3), inertia about the centre of mass (9), armature
JOINT = 31
#: joint kinds in the table
REVOLUTE, PRISMATIC = 0.0, 1.0
# offsets inside a joint's entries
_PARENT, _KIND, _AXIS, _ROT, _POS, _MASS, _LEVER, _INERTIA, _ARMATURE = 0, 1, 2, 5, 14, 17, 18, \
    21, 30


def table_size(n: int) -> int:
    """Length of the chain table of an n-joint model."""
    return HEAD + JOINT * int(n)


def pack(model) -> np.ndarray:
    """The chain table of a Pinocchio ``model`` (see the module docstring).

    Raises
    ------
    ModelError
        If a joint is not a one-degree-of-freedom revolute, continuous or prismatic joint.
    """
    from pinilc.model.robot import joint_kind

    n = int(model.njoints - 1)
    t = np.zeros(table_size(n))
    t[0] = n
    t[1:4] = model.gravity.linear
    t[4:7] = model.gravity.angular
    data = model.createData()
    import pinocchio as pin

    pin.forwardKinematics(model, data, pin.neutral(model))
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = joint_kind(jm.shortname())
        if kind is None or jm.nv != 1 or jm.idx_v != i - 1:
            raise ModelError(model.names[i], f"joint of type {jm.shortname()}: the native "
                             "dynamics take revolute, continuous and prismatic joints, one "
                             "velocity each")
        S = np.asarray(data.joints[i].S).reshape(6)
        b = HEAD + JOINT * (i - 1)
        t[b + _PARENT] = model.parents[i] - 1
        if kind == "prismatic":
            t[b + _KIND] = PRISMATIC
            t[b + _AXIS:b + _AXIS + 3] = S[:3]
        else:
            t[b + _KIND] = REVOLUTE
            t[b + _AXIS:b + _AXIS + 3] = S[3:]
        M = model.jointPlacements[i]
        t[b + _ROT:b + _ROT + 9] = np.asarray(M.rotation).reshape(9)
        t[b + _POS:b + _POS + 3] = M.translation
        inertia = model.inertias[i]
        t[b + _MASS] = inertia.mass
        t[b + _LEVER:b + _LEVER + 3] = inertia.lever
        t[b + _INERTIA:b + _INERTIA + 9] = np.asarray(inertia.inertia).reshape(9)
        t[b + _ARMATURE] = model.armature[i - 1]
    return t


# ------------------------------------------------------------------ the joints' frames
@jit
def frames(t, q, R, p):
    """The placement of each joint's frame in its parent's, (R[j], p[j]), at coordinates q."""
    n = int(t[0])
    for j in range(n):
        b = HEAD + JOINT * j
        ax, ay, az = t[b + _AXIS], t[b + _AXIS + 1], t[b + _AXIS + 2]
        if t[b + _KIND] == PRISMATIC:
            for r in range(3):
                rx, ry, rz = t[b + _ROT + 3 * r], t[b + _ROT + 3 * r + 1], t[b + _ROT + 3 * r + 2]
                R[j, r, 0], R[j, r, 1], R[j, r, 2] = rx, ry, rz
                p[j, r] = t[b + _POS + r] + (rx * ax + ry * ay + rz * az) * q[j]
        else:
            c, s = math.cos(q[j]), math.sin(q[j])
            k = 1.0 - c
            # Rodrigues: c I + s [a]x + (1 - c) a a^T
            j00, j01, j02 = c + k * ax * ax, k * ax * ay - s * az, k * ax * az + s * ay
            j10, j11, j12 = k * ay * ax + s * az, c + k * ay * ay, k * ay * az - s * ax
            j20, j21, j22 = k * az * ax - s * ay, k * az * ay + s * ax, c + k * az * az
            for r in range(3):
                rx, ry, rz = t[b + _ROT + 3 * r], t[b + _ROT + 3 * r + 1], t[b + _ROT + 3 * r + 2]
                R[j, r, 0] = rx * j00 + ry * j10 + rz * j20
                R[j, r, 1] = rx * j01 + ry * j11 + rz * j21
                R[j, r, 2] = rx * j02 + ry * j12 + rz * j22
                p[j, r] = t[b + _POS + r]


@jit
def _subspace(t, j, S):
    """The motion subspace S (6,) of joint j, (linear, angular)."""
    b = HEAD + JOINT * j
    for r in range(6):
        S[r] = 0.0
    off = 0 if t[b + _KIND] == PRISMATIC else 3
    for r in range(3):
        S[off + r] = t[b + _AXIS + r]


@jit
def _to_child(R, p, j, x, out):
    """The parent-frame motion x (6,) in joint j's frame: R^T (x_lin - p x x_ang), R^T x_ang."""
    wx, wy, wz = x[3], x[4], x[5]
    px, py, pz = p[j, 0], p[j, 1], p[j, 2]
    lx = x[0] - (py * wz - pz * wy)
    ly = x[1] - (pz * wx - px * wz)
    lz = x[2] - (px * wy - py * wx)
    for c in range(3):
        out[c] = R[j, 0, c] * lx + R[j, 1, c] * ly + R[j, 2, c] * lz
        out[3 + c] = R[j, 0, c] * wx + R[j, 1, c] * wy + R[j, 2, c] * wz


@jit
def _force_to_parent(R, p, j, f, out):
    """Joint j's force f (6,) in its parent's frame: R f_lin, R f_ang + p x (R f_lin)."""
    fx, fy, fz, nx, ny, nz = f[0], f[1], f[2], f[3], f[4], f[5]
    for r in range(3):
        out[r] = R[j, r, 0] * fx + R[j, r, 1] * fy + R[j, r, 2] * fz
        out[3 + r] = R[j, r, 0] * nx + R[j, r, 1] * ny + R[j, r, 2] * nz
    px, py, pz = p[j, 0], p[j, 1], p[j, 2]
    lx, ly, lz = out[0], out[1], out[2]
    out[3] += py * lz - pz * ly
    out[4] += pz * lx - px * lz
    out[5] += px * ly - py * lx


@jit
def _inertia_times(t, j, x, out):
    """Body j's spatial inertia times the motion x (6,): m (x_lin - c x x_ang),
    I_c x_ang + c x that (Pinocchio's ``Inertia * Motion``)."""
    b = HEAD + JOINT * j
    m = t[b + _MASS]
    cx, cy, cz = t[b + _LEVER], t[b + _LEVER + 1], t[b + _LEVER + 2]
    wx, wy, wz = x[3], x[4], x[5]
    fx = m * (x[0] - (cy * wz - cz * wy))
    fy = m * (x[1] - (cz * wx - cx * wz))
    fz = m * (x[2] - (cx * wy - cy * wx))
    out[0], out[1], out[2] = fx, fy, fz
    for r in range(3):
        i0, i1, i2 = t[b + _INERTIA + 3 * r], t[b + _INERTIA + 3 * r + 1], \
            t[b + _INERTIA + 3 * r + 2]
        out[3 + r] = i0 * wx + i1 * wy + i2 * wz
    out[3] += cy * fz - cz * fy
    out[4] += cz * fx - cx * fz
    out[5] += cx * fy - cy * fx


@jit
def _cross_motion(v, m, out, k):
    """out += k v x m (motion x motion): (w x m_lin + v_lin x m_ang, w x m_ang)."""
    out[0] += k * (v[4] * m[2] - v[5] * m[1] + v[1] * m[5] - v[2] * m[4])
    out[1] += k * (v[5] * m[0] - v[3] * m[2] + v[2] * m[3] - v[0] * m[5])
    out[2] += k * (v[3] * m[1] - v[4] * m[0] + v[0] * m[4] - v[1] * m[3])
    out[3] += k * (v[4] * m[5] - v[5] * m[4])
    out[4] += k * (v[5] * m[3] - v[3] * m[5])
    out[5] += k * (v[3] * m[4] - v[4] * m[3])


@jit
def _cross_force(v, f, out, k):
    """out += k v x* f (motion x force): (w x f_lin, w x f_ang + v_lin x f_lin)."""
    out[0] += k * (v[4] * f[2] - v[5] * f[1])
    out[1] += k * (v[5] * f[0] - v[3] * f[2])
    out[2] += k * (v[3] * f[1] - v[4] * f[0])
    out[3] += k * (v[4] * f[5] - v[5] * f[4] + v[1] * f[2] - v[2] * f[1])
    out[4] += k * (v[5] * f[3] - v[3] * f[5] + v[2] * f[0] - v[0] * f[2])
    out[5] += k * (v[3] * f[4] - v[4] * f[3] + v[0] * f[1] - v[1] * f[0])


# ------------------------------------------------------------------ RNEA
@jit
def bilinear(t, q, u, w, a, gravity, tau):
    """tau = M(q) a + c(u, w) (+ G(q) if ``gravity``), c the symmetric bilinear form of
    C(q, v) v: c(v, v) = C(q, v) v, c(v, w) = C(q, v) w for the Christoffel C. With u = w = v
    this is the RNEA (:func:`rnea`; 0.5 (x + x) = x exactly). No armature."""
    n = int(t[0])
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    frames(t, q, R, p)
    Vu = np.zeros((n, 6))
    Vw = np.zeros((n, 6))
    A = np.zeros((n, 6))
    F = np.zeros((n, 6))
    S = np.empty(6)
    a0 = np.zeros(6)
    if gravity:
        for r in range(6):
            a0[r] = -t[1 + r]
    h1 = np.empty(6)
    h2 = np.empty(6)
    for j in range(n):
        par = int(t[HEAD + JOINT * j + _PARENT])
        _subspace(t, j, S)
        if par >= 0:
            _to_child(R, p, j, Vu[par], Vu[j])
            _to_child(R, p, j, Vw[par], Vw[j])
            _to_child(R, p, j, A[par], A[j])
        else:
            _to_child(R, p, j, a0, A[j])
        for r in range(6):
            Vu[j, r] += S[r] * u[j]
            Vw[j, r] += S[r] * w[j]
            A[j, r] += S[r] * a[j]
            h1[r] = S[r] * w[j]
            h2[r] = S[r] * u[j]
        _cross_motion(Vu[j], h1, A[j], 0.5)
        _cross_motion(Vw[j], h2, A[j], 0.5)
        _inertia_times(t, j, A[j], F[j])
        _inertia_times(t, j, Vw[j], h1)
        _cross_force(Vu[j], h1, F[j], 0.5)
        _inertia_times(t, j, Vu[j], h2)
        _cross_force(Vw[j], h2, F[j], 0.5)
    for j in range(n - 1, -1, -1):
        _subspace(t, j, S)
        s = 0.0
        for r in range(6):
            s += S[r] * F[j, r]
        tau[j] = s
        par = int(t[HEAD + JOINT * j + _PARENT])
        if par >= 0:
            _force_to_parent(R, p, j, F[j], h1)
            for r in range(6):
                F[par, r] += h1[r]


@jit
def rnea(t, q, v, a, tau):
    """tau = M(q) a + C(q, v) v + G(q), the armature times a included (``pin.rnea``)."""
    bilinear(t, q, v, v, a, True, tau)
    n = int(t[0])
    for j in range(n):
        tau[j] += t[HEAD + JOINT * j + _ARMATURE] * a[j]


@jit
def nonlinear_effects(t, q, v, out):
    """C(q, v) v + G(q) (``pin.nonLinearEffects``)."""
    zero = np.zeros(int(t[0]))
    bilinear(t, q, v, v, zero, True, out)


@jit
def gravity(t, q, out):
    """G(q) (``pin.computeGeneralizedGravity``)."""
    zero = np.zeros(int(t[0]))
    bilinear(t, q, zero, zero, zero, True, out)


@jit
def coriolis_gravity(t, q, v, w, out):
    """C(q, v) w + G(q), C Pinocchio's (``computeCoriolisMatrix``, the Christoffel form)."""
    zero = np.zeros(int(t[0]))
    bilinear(t, q, v, w, zero, True, out)


# ------------------------------------------------------------------ CRBA
@jit
def _spatial_inertia(t, j, I):
    """Body j's 6 x 6 spatial inertia about its joint frame's origin, (linear, angular)."""
    b = HEAD + JOINT * j
    m = t[b + _MASS]
    cx, cy, cz = t[b + _LEVER], t[b + _LEVER + 1], t[b + _LEVER + 2]
    for r in range(6):
        for c in range(6):
            I[r, c] = 0.0
    for r in range(3):
        I[r, r] = m
        for c in range(3):
            I[3 + r, 3 + c] = t[b + _INERTIA + 3 * r + c]
    # [[m, -m [c]x], [m [c]x, I_c - m [c]x [c]x]]
    C = np.array(((0.0, -cz, cy), (cz, 0.0, -cx), (-cy, cx, 0.0)))
    for r in range(3):
        for c in range(3):
            I[3 + r, c] = m * C[r, c]
            I[r, 3 + c] = -m * C[r, c]
            s = 0.0
            for k in range(3):
                s += C[r, k] * C[k, c]
            I[3 + r, 3 + c] -= m * s


@jit
def crba(t, q, M):
    """M(q) (n, n), both triangles, the armature on the diagonal (``pin.crba``)."""
    n = int(t[0])
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    frames(t, q, R, p)
    Ic = np.empty((n, 6, 6))
    for j in range(n):
        _spatial_inertia(t, j, Ic[j])
    S = np.empty(6)
    Sk = np.empty(6)
    F = np.empty(6)
    G = np.empty(6)
    X = np.zeros((6, 6))
    T = np.empty((6, 6))
    for j in range(n - 1, -1, -1):
        _subspace(t, j, S)
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += Ic[j, r, c] * S[c]
            F[r] = s
        d = 0.0
        for r in range(6):
            d += S[r] * F[r]
        M[j, j] = d + t[HEAD + JOINT * j + _ARMATURE]
        k = j
        par = int(t[HEAD + JOINT * k + _PARENT])
        while par >= 0:
            _force_to_parent(R, p, k, F, G)
            for r in range(6):
                F[r] = G[r]
            k = par
            _subspace(t, k, Sk)
            d = 0.0
            for r in range(6):
                d += Sk[r] * F[r]
            M[k, j] = d
            M[j, k] = d
            par = int(t[HEAD + JOINT * k + _PARENT])
        par = int(t[HEAD + JOINT * j + _PARENT])
        if par >= 0:
            # Ic[par] += X Ic[j] X^T, X the force transform [[R, 0], [[p]x R, R]]
            px, py, pz = p[j, 0], p[j, 1], p[j, 2]
            for r in range(3):
                for c in range(3):
                    X[r, c] = R[j, r, c]
                    X[3 + r, 3 + c] = R[j, r, c]
            for c in range(3):
                X[3, c] = py * R[j, 2, c] - pz * R[j, 1, c]
                X[4, c] = pz * R[j, 0, c] - px * R[j, 2, c]
                X[5, c] = px * R[j, 1, c] - py * R[j, 0, c]
            for r in range(6):
                for c in range(6):
                    s = 0.0
                    for k2 in range(6):
                        s += X[r, k2] * Ic[j, k2, c]
                    T[r, c] = s
            for r in range(6):
                for c in range(6):
                    s = 0.0
                    for k2 in range(6):
                        s += T[r, k2] * X[c, k2]
                    Ic[par, r, c] += s


# ------------------------------------------------------------------ regressor
@jit
def _body_regressor(v, a, Phi):
    """The 6 x 10 regressor of I a + v x* (I v) in (m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)
    (the inertia about the frame's origin)."""
    for r in range(6):
        for c in range(10):
            Phi[r, c] = 0.0
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    ax, ay, az, bx, by, bz = a[0], a[1], a[2], a[3], a[4], a[5]
    # m: linear a_lin + w x v_lin
    Phi[0, 0] = ax + (wy * vz - wz * vy)
    Phi[1, 0] = ay + (wz * vx - wx * vz)
    Phi[2, 0] = az + (wx * vy - wy * vx)
    # h = m c: linear [a_ang]x h + [w]x [w]x h; angular -[a_lin]x h - [w]x [v_lin]x h
    # + [v_lin]x [w]x h
    for k in range(3):
        e0, e1, e2 = 0.0, 0.0, 0.0
        if k == 0:
            e0 = 1.0
        elif k == 1:
            e1 = 1.0
        else:
            e2 = 1.0
        # w x e, then w x (w x e) and a_ang x e
        c0, c1, c2 = wy * e2 - wz * e1, wz * e0 - wx * e2, wx * e1 - wy * e0
        Phi[0, 1 + k] = (by * e2 - bz * e1) + (wy * c2 - wz * c1)
        Phi[1, 1 + k] = (bz * e0 - bx * e2) + (wz * c0 - wx * c2)
        Phi[2, 1 + k] = (bx * e1 - by * e0) + (wx * c1 - wy * c0)
        d0, d1, d2 = vy * e2 - vz * e1, vz * e0 - vx * e2, vx * e1 - vy * e0  # v_lin x e
        Phi[3, 1 + k] = -(ay * e2 - az * e1) - (wy * d2 - wz * d1) + (vy * c2 - vz * c1)
        Phi[4, 1 + k] = -(az * e0 - ax * e2) - (wz * d0 - wx * d2) + (vz * c0 - vx * c2)
        Phi[5, 1 + k] = -(ax * e1 - ay * e0) - (wx * d1 - wy * d0) + (vx * c1 - vy * c0)
    # the inertia: I a_ang + w x (I w), I x = L(x) (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)
    L = np.empty((3, 6))
    Lw = np.empty((3, 6))
    _inertia_columns(bx, by, bz, L)
    _inertia_columns(wx, wy, wz, Lw)
    for c in range(6):
        Phi[3, 4 + c] = L[0, c] + (wy * Lw[2, c] - wz * Lw[1, c])
        Phi[4, 4 + c] = L[1, c] + (wz * Lw[0, c] - wx * Lw[2, c])
        Phi[5, 4 + c] = L[2, c] + (wx * Lw[1, c] - wy * Lw[0, c])


@jit
def _inertia_columns(x0, x1, x2, L):
    """L (3, 6) with I x = L (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    for r in range(3):
        for c in range(6):
            L[r, c] = 0.0
    L[0, 0] = x0
    L[0, 1], L[1, 1] = x1, x0
    L[1, 2] = x1
    L[0, 3], L[2, 3] = x2, x0
    L[1, 4], L[2, 4] = x2, x1
    L[2, 5] = x2


@jit
def regressor(t, q, v, a, Y):
    """The joint-torque regressor Y(q, v, a) (n, 10 n): tau = Y pi, pi the bodies' parameters
    in Pinocchio's order (``pin.computeJointTorqueRegressor``; the armature is not in it)."""
    n = int(t[0])
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    frames(t, q, R, p)
    V = np.zeros((n, 6))
    A = np.zeros((n, 6))
    S = np.empty(6)
    a0 = np.empty(6)
    h = np.empty(6)
    for r in range(6):
        a0[r] = -t[1 + r]
    for j in range(n):
        par = int(t[HEAD + JOINT * j + _PARENT])
        _subspace(t, j, S)
        if par >= 0:
            _to_child(R, p, j, V[par], V[j])
            _to_child(R, p, j, A[par], A[j])
        else:
            _to_child(R, p, j, a0, A[j])
        for r in range(6):
            V[j, r] += S[r] * v[j]
            A[j, r] += S[r] * a[j]
            h[r] = S[r] * v[j]
        _cross_motion(V[j], h, A[j], 1.0)
    for r in range(n):
        for c in range(10 * n):
            Y[r, c] = 0.0
    Phi = np.empty((6, 10))
    col = np.empty(6)
    out = np.empty(6)
    for i in range(n):
        _body_regressor(V[i], A[i], Phi)
        k = i
        while True:
            _subspace(t, k, S)
            for c in range(10):
                s = 0.0
                for r in range(6):
                    s += S[r] * Phi[r, c]
                Y[k, 10 * i + c] = s
            par = int(t[HEAD + JOINT * k + _PARENT])
            if par < 0:
                break
            for c in range(10):
                for r in range(6):
                    col[r] = Phi[r, c]
                _force_to_parent(R, p, k, col, out)
                for r in range(6):
                    Phi[r, c] = out[r]
            k = par


__all__ = ["HEAD", "JOINT", "PRISMATIC", "REVOLUTE", "bilinear", "coriolis_gravity", "crba",
           "frames", "gravity", "nonlinear_effects", "pack", "regressor", "rnea", "table_size"]
