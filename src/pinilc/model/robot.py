"""Any fixed-base arm from a URDF, as a Pinocchio model in joint coordinates.

:class:`Robot` owns a :class:`pinocchio.Model` (and its visual ``GeometryModel``, built on
demand) of a fixed-base serial or tree arm whose joints are revolute, continuous or prismatic,
any number of them. The paper's arm (:class:`pinilc.model.arm.Arm`) is one instance of this
class, built from :class:`~pinilc.model.parameters.ArmParameters`.

Coordinates
-----------
Every method's ``q`` is the vector of joint coordinates (not Pinocchio's configuration).
Everything the simulator and the controllers see is in *joint coordinates* theta, one per
degree of freedom (n = ``model.nv``): the angle of a revolute or continuous joint [rad], the
travel of a prismatic one [m]. Pinocchio represents a continuous (unbounded revolute) joint by
two configuration numbers (cos theta, sin theta), so nq != nv; :meth:`Robot.configuration` maps
theta to Pinocchio's q (the identity for the other joints) and every dynamics method takes
theta. The angle is the natural ILC coordinate: a desired motion crossing +-pi stays continuous.

Checks (each a :class:`~pinilc.errors.ModelError` naming the file and the joint or link)
---------------------------------------------------------------------------------------
* the file is well-formed XML and yourdfpy parses it;
* no floating or planar joint (pinilc's arms are fixed-base), no joint type Pinocchio maps to a
  spherical, planar or composite joint;
* a mimic joint must be locked (``lock``): its motion is not independent;
* every ``<inertial>`` is physical (:func:`pinilc.model.arm.check_link_inertias`), and the mass
  matrix at the reference configuration is positive definite (a joint that moves no mass or
  inertia -- a missing ``<inertial>`` -- is named).

Locking: joints named in ``lock`` are fixed at a reference configuration
(``pinocchio.buildReducedModel``): by default the neutral configuration, moved to the middle of
the joint's range when neutral lies outside it (a gripper's fingers at half opening).
"""

from __future__ import annotations

import math
import pathlib
import threading

import numpy as np
import pinocchio as pin

from pinilc.errors import InvalidParameterError, ModelError
from pinilc.model.polarisation import polarised_arrays
from pinilc.validation import as_vector

#: Pinocchio joint models pinilc accepts, by kind
REVOLUTE_MODELS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
CONTINUOUS_MODELS = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
                     "JointModelRevoluteUnboundedUnaligned")
PRISMATIC_MODELS = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")
#: URDF joint types pinilc refuses, with the reason
REFUSED_URDF_TYPES = {
    "floating": "a floating joint (pinilc simulates fixed-base arms)",
    "planar": "a planar joint (3 degrees of freedom in one joint are not supported)",
}
#: the smallest eigenvalue of M at the reference configuration, relative to the largest, below
#: which a joint is said to move no mass (a missing or zero ``<inertial>``)
MASS_RCOND = 1e-12


def joint_kind(shortname: str) -> str | None:
    """'revolute', 'continuous', 'prismatic' for a Pinocchio joint model name, else None."""
    if shortname in REVOLUTE_MODELS:
        return "revolute"
    if shortname in CONTINUOUS_MODELS:
        return "continuous"
    if shortname in PRISMATIC_MODELS:
        return "prismatic"
    return None


class ThreadData:
    """A Pinocchio Data of ``self.model`` per calling thread (:attr:`data`), or one the caller
    owns (:meth:`create_data`, passed as ``data=``): what :class:`Robot` and
    :class:`~pinilc.model.plant.Plant` share. The class sets ``self._local =
    threading.local()`` when it sets ``self.model``; a copy or a pickle makes its own."""

    def create_data(self) -> pin.Data:
        """A new :class:`pinocchio.Data` of :attr:`model`, owned by the caller (pass it as
        ``data=`` to the dynamics methods, or to Pinocchio's functions)."""
        return self.model.createData()

    @property
    def data(self) -> pin.Data:
        """The calling thread's :class:`pinocchio.Data` of :attr:`model`, made on the thread's
        first use: the default ``data`` of every dynamics method, and the Data for calling
        Pinocchio directly (``pin.crba(robot.model, robot.data, q)``; then ``robot.data.M`` is
        this thread's result). Two threads sharing one object each get their own."""
        local = self._local
        data = getattr(local, "data", None)
        if data is None:
            data = local.data = self.model.createData()
        return data

    def _data(self, data) -> pin.Data:
        """``data``, or the calling thread's :attr:`data` for None."""
        return self.data if data is None else data

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_local"]  # the per-thread Data is made again on use
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()


class Robot(ThreadData):
    """A fixed-base arm: Pinocchio model, joint coordinates, limits and dynamics.

    Use :meth:`from_urdf` (any URDF) or :func:`pinilc.model.robots.load_robot` (by name);
    :class:`pinilc.model.arm.Arm` is the paper's arm.

    Attributes
    ----------
    name : str
        A label (the robot's name, or the URDF's ``<robot name>``).
    model : pinocchio.Model
        The (reduced, if joints are locked) model; ``model.gravity`` is (0, 0, -g). Read-only
        once built: a cached robot (:func:`~pinilc.model.robots.load_robot`) is shared.
    data : pinocchio.Data
        The calling thread's Data of ``model`` (:attr:`data`): each thread has its own, so
        threads sharing one robot do not overwrite each other's results. Every dynamics method
        takes ``data=`` (one of :meth:`create_data`, owned by the caller) and uses this one by
        default.
    n : int
        Degrees of freedom (= ``model.nv``).
    joint_names, joint_kinds : tuple of str
        Per degree of freedom, in model order; kinds 'revolute', 'continuous', 'prismatic'.
    lower, upper : numpy.ndarray
        Position limits in joint coordinates (-inf, inf for a continuous joint).
    velocity_limit, effort_limit : numpy.ndarray
        The URDF's limits (inf where the URDF gives none or 0).
    urdf_path : pathlib.Path or None
        The file the model was read from.
    package_dirs : tuple of str
        Directories where ``package://`` mesh paths are resolved.
    locked : dict
        ``{joint name: value}`` of the joints locked at a reference configuration.
    """

    def __init__(self, model: pin.Model, *, name: str, urdf_path=None, urdf_xml: str = "",
                 package_dirs=(), locked=None, source: str = "URDF", g: float | None = None):
        kinds = []
        idx_q, idx_v = [], []
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            kind = joint_kind(jm.shortname())
            if kind is None:
                raise ModelError(source, f"joint '{model.names[jid]}' is a {jm.shortname()}: "
                                         "pinilc supports revolute, continuous and prismatic "
                                         "joints (lock it, or remove it from the URDF)")
            kinds.append(kind)
            idx_q.append(jm.idx_q)
            idx_v.append(jm.idx_v)
        if not kinds:
            raise ModelError(source, "the model has no movable joint")
        if g is not None:
            model.gravity.linear = np.array([0.0, 0.0, -float(g)])
        self.model = model
        self._local = threading.local()
        self.name = str(name)
        self.n = int(model.nv)
        self.nq = int(model.nq)
        self.joint_names = tuple(model.names[1:])
        self.joint_kinds = tuple(kinds)
        self._idx_q = np.array(idx_q, dtype=np.int64)
        self._idx_v = np.array(idx_v, dtype=np.int64)
        self._continuous = np.array([k == "continuous" for k in kinds])
        self.urdf_path = None if urdf_path is None else pathlib.Path(urdf_path)
        self.urdf_xml = urdf_xml
        self.package_dirs = tuple(str(p) for p in package_dirs)
        self.locked = dict(locked or {})
        lo = np.empty(self.n)
        hi = np.empty(self.n)
        vel = np.empty(self.n)
        eff = np.empty(self.n)
        for j in range(self.n):
            iq, iv = self._idx_q[j], self._idx_v[j]
            if self._continuous[j]:
                lo[j], hi[j] = -np.inf, np.inf
            else:
                lo[j], hi[j] = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            vel[j] = model.velocityLimit[iv]
            eff[j] = model.effortLimit[iv]
        vel[~(vel > 0)] = np.inf
        eff[~(eff > 0)] = np.inf
        # Pinocchio marks an absent limit with +-max float; a URDF without <limit> lower/upper
        # gives lower = upper = 0: both mean no position limit
        big = 0.5 * np.finfo(float).max
        none = ~(lo < hi)
        lo[(lo < -big) | none] = -np.inf
        hi[(hi > big) | none] = np.inf
        self.lower, self.upper = lo, hi
        self.velocity_limit, self.effort_limit = vel, eff
        self._visual = None
        self.body_names = tuple(self._body_name(j) for j in range(1, model.njoints))

    def _body_name(self, joint_id: int) -> str:
        for f in self.model.frames:
            if f.parentJoint == joint_id and f.type == pin.FrameType.BODY:
                return f.name
        return self.model.names[joint_id]  # pragma: no cover

    def parameter_names(self) -> list[str]:
        """Names of :meth:`inertial_parameters`: '<body>.m', '<body>.mx', ..., '<body>.Izz'."""
        order = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
        return [f"{body}.{p}" for body in self.body_names for p in order]

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(cls, path, *, lock=(), reference=None, package_dirs=None, g: float = 9.81,
                  name: str | None = None) -> Robot:
        """Build from a URDF file (see the module docstring for the checks).

        Parameters
        ----------
        path : str or os.PathLike
            The URDF file.
        lock : sequence of str
            Joints to fix at the reference configuration (``pinocchio.buildReducedModel``).
        reference : mapping, optional
            ``{joint name: value}`` of locked joints (default: neutral, or mid-range when
            neutral is outside the limits).
        package_dirs : sequence of str, optional
            Where ``package://`` paths resolve (for the viewer's meshes).
        g : float
            Gravitational acceleration [m/s^2] along -z.
        name : str, optional
            Label (default: the URDF's robot name).
        """
        from pinilc.model.urdf import parse_urdf

        path = pathlib.Path(path)
        src = str(path)
        urdf = parse_urdf(path)
        lock = tuple(str(x) for x in (lock or ()))
        joints = {j.name: j for j in urdf.robot.joints}
        for jname in lock:
            if jname not in joints:
                raise ModelError(src, f"cannot lock joint '{jname}': no such joint (joints: "
                                      f"{', '.join(sorted(joints))})")
        for j in urdf.robot.joints:
            if j.type in REFUSED_URDF_TYPES and j.name not in lock:
                raise ModelError(src, f"joint '{j.name}' is {REFUSED_URDF_TYPES[j.type]}")
            if getattr(j, "mimic", None) is not None and j.name not in lock:
                raise ModelError(src, f"joint '{j.name}' mimics joint '{j.mimic.joint}': a "
                                      "mimic joint is not independent; lock it "
                                      f"(lock = [\"{j.name}\"])")
        check_link_inertias(urdf, source=src)
        check_joint_limits(urdf, source=src, skip=lock)
        try:
            model = pin.buildModelFromUrdf(src)
        except Exception as e:
            raise ModelError(src, f"Pinocchio cannot build a model from it: {e}") from e
        locked = {}
        if lock:
            ids = [model.getJointId(jname) for jname in lock]
            bad = [jname for jname, i in zip(lock, ids) if i >= model.njoints]
            if bad:
                raise ModelError(src, f"cannot lock {bad}: not movable joints of the model")
            qref = cls._reference(model, ids, reference or {}, src)
            locked = {jname: float(qref[model.joints[i].idx_q]) for jname, i in zip(lock, ids)}
            model = pin.buildReducedModel(model, ids, qref)
        xml = path.read_text(encoding="utf-8")
        robot = cls(model, name=name or urdf.robot.name, urdf_path=path, urdf_xml=xml,
                    package_dirs=package_dirs or (), locked=locked, source=src, g=g)
        robot._check_mass(src, urdf)
        return robot

    @staticmethod
    def _reference(model, ids, reference, src) -> np.ndarray:
        q = pin.neutral(model)
        for jid in ids:
            jm = model.joints[jid]
            name = model.names[jid]
            if jm.nq != 1:
                raise ModelError(src, f"cannot lock joint '{name}' ({jm.shortname()}): only "
                                      "one-coordinate joints can be locked")
            iq = jm.idx_q
            lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            if name in reference:
                value = float(reference[name])
                if not (math.isfinite(value) and lo <= value <= hi):
                    raise InvalidParameterError("reference", {name: value},
                                                f"a value in [{lo}, {hi}] for joint '{name}'",
                                                src)
                q[iq] = value
            elif not (lo <= q[iq] <= hi):
                q[iq] = 0.5 * (lo + hi)
        for name in reference:
            if name not in [model.names[j] for j in ids]:
                raise InvalidParameterError("reference", name, "the name of a locked joint", src)
        return q

    def _check_mass(self, src, urdf=None) -> None:
        """M(q_ref) positive definite, else name the joint that moves no mass."""
        theta = self.reference_coordinates()
        M = self.mass_matrix(theta)
        w = np.linalg.eigvalsh(M)
        if w[0] > MASS_RCOND * max(1e-300, w[-1]):
            return
        diag = np.diag(M)
        j = int(np.argmin(diag))
        raise ModelError(src, f"joint '{self.joint_names[j]}' moves no mass or inertia (M "
                              f"has eigenvalue {w[0]:.3g} at the reference configuration; "
                              "is an <inertial> missing from the links it moves?)")

    # ------------------------------------------------------------------ coordinates
    def configuration(self, theta) -> np.ndarray:
        """Pinocchio's q (nq,) for joint coordinates theta (n,) (or (..., n) -> (..., nq))."""
        theta = np.asarray(theta, dtype=float)
        if self.nq == self.n:
            return theta.copy()
        out = np.empty(theta.shape[:-1] + (self.nq,))
        for j in range(self.n):
            iq = self._idx_q[j]
            if self._continuous[j]:
                out[..., iq] = np.cos(theta[..., j])
                out[..., iq + 1] = np.sin(theta[..., j])
            else:
                out[..., iq] = theta[..., j]
        return out

    def coordinates(self, q) -> np.ndarray:
        """Joint coordinates theta of a Pinocchio configuration q (inverse of
        :meth:`configuration`; a continuous joint's angle in (-pi, pi])."""
        q = np.asarray(q, dtype=float)
        if self.nq == self.n:
            return q.copy()
        out = np.empty(q.shape[:-1] + (self.n,))
        for j in range(self.n):
            iq = self._idx_q[j]
            if self._continuous[j]:
                out[..., j] = np.arctan2(q[..., iq + 1], q[..., iq])
            else:
                out[..., j] = q[..., iq]
        return out

    @property
    def continuous(self) -> np.ndarray:
        """Boolean mask of the continuous joints."""
        return self._continuous.copy()

    @property
    def configuration_indices(self) -> np.ndarray:
        """Index of each joint's first configuration number in Pinocchio's q."""
        return self._idx_q.copy()

    def reference_coordinates(self) -> np.ndarray:
        """The neutral configuration in joint coordinates, moved to mid-range where neutral is
        outside the limits."""
        theta = self.coordinates(pin.neutral(self.model))
        for j in range(self.n):
            lo, hi = self.lower[j], self.upper[j]
            if math.isfinite(lo) and math.isfinite(hi) and not lo <= theta[j] <= hi:
                theta[j] = 0.5 * (lo + hi)
        return theta

    def _vec(self, label, x) -> np.ndarray:
        """A validated contiguous float copy of an n-vector (ShapeError naming ``label``)."""
        return np.ascontiguousarray(as_vector(label, x, self.n))

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q, data=None) -> np.ndarray:
        """M(theta) (n, n), symmetric (CRBA; the model's armature on the diagonal)."""
        x = self.configuration(self._vec("q", q))
        m = pin.crba(self.model, self._data(data), x)
        return np.triu(m) + np.triu(m, 1).T

    def coriolis_matrix(self, q, v, data=None) -> np.ndarray:
        """C(theta, v) (n, n) (Pinocchio's, the Christoffel form: M' - 2C skew-symmetric)."""
        x = self.configuration(self._vec("q", q))
        return np.array(pin.computeCoriolisMatrix(self.model, self._data(data), x,
                                                  self._vec("v", v)))

    def gravity(self, q, data=None) -> np.ndarray:
        """G(theta) (n,)."""
        x = self.configuration(self._vec("q", q))
        return np.array(pin.computeGeneralizedGravity(self.model, self._data(data), x))

    def nonlinear_effects(self, q, v, data=None) -> np.ndarray:
        """C(theta, v) v + G(theta) (n,)."""
        x = self.configuration(self._vec("q", q))
        return np.array(pin.nonLinearEffects(self.model, self._data(data), x, self._vec("v", v)))

    def inverse_dynamics(self, q, v, a, data=None) -> np.ndarray:
        """tau = M a + C v + G (RNEA), eq. (1)."""
        x = self.configuration(self._vec("q", q))
        return np.array(pin.rnea(self.model, self._data(data), x, self._vec("v", v),
                                 self._vec("a", a)))

    def forward_dynamics(self, q, v, tau, data=None) -> np.ndarray:
        """a = M^-1 (tau - C v - G) (ABA); refuses torques whose accelerations are not finite."""
        x = self.configuration(self._vec("q", q))
        tau = self._vec("tau", tau)
        a = np.array(pin.aba(self.model, self._data(data), x, self._vec("v", v), tau))
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError("tau", tau.tolist(), "torques whose accelerations are "
                                        f"finite (ABA gave {a.tolist()})",
                                        f"{type(self).__name__}.forward_dynamics")
        return a

    def regressor(self, q, v, a, data=None) -> np.ndarray:
        """Joint-torque regressor Y(theta, v, a), (n, 10 bodies): tau = Y @ pi."""
        x = self.configuration(self._vec("q", q))
        return np.array(pin.computeJointTorqueRegressor(self.model, self._data(data), x,
                                                        self._vec("v", v), self._vec("a", a)))

    def coriolis_regressor(self, q, v, w, data=None) -> np.ndarray:
        """Y_c(theta, v, w) with Y_c @ inertial_parameters() = C(theta, v) w + G(theta).

        Polarisation of the regressor (see :func:`coriolis_regressor`): C(q, v) v is the
        quadratic form of the bilinear map c(v, w) = C(q, v) w, which is symmetric for the
        Christoffel C (Pinocchio's), so c(v, w) = [Y(q, v+w, 0) - Y(q, v-w, 0)] pi / 4.
        """
        x = self.configuration(self._vec("q", q))
        return coriolis_regressor(self.model, self._data(data), x, self._vec("v", v),
                                  self._vec("w", w))

    def inertial_parameters(self) -> np.ndarray:
        """The 10 inertial parameters of every body in Pinocchio's order (about each joint
        frame's origin)."""
        return np.concatenate([np.asarray(self.model.inertias[j].toDynamicParameters())
                               for j in range(1, self.model.njoints)])

    def kinetic_energy(self, q, v, data=None) -> float:
        """(1/2) v' M v [J]."""
        x = self.configuration(self._vec("q", q))
        return float(pin.computeKineticEnergy(self.model, self._data(data), x, self._vec("v", v)))

    # ------------------------------------------------------------------ geometry
    def visual_model(self):
        """The visual :class:`pinocchio.GeometryModel` (meshes resolved in
        :attr:`package_dirs`), or None for a model without a URDF file."""
        if self._visual is None and self.urdf_path is not None:
            self._visual = build_visual_model(self)
        return self._visual

    def _with_model(self, model) -> Robot:
        """A copy of this robot on another Pinocchio ``model`` (its own per-thread Data; the
        visual model rebuilt on demand)."""
        out = type(self).__new__(type(self))
        out.__dict__.update(self.__dict__)
        out.model = model
        out._local = threading.local()  # its own per-thread Data
        out._visual = None
        return out

    def with_inertia_scale(self, scale) -> Robot:
        """A copy whose body j (moved by joint j) has mass, first moments and inertia times
        ``scale[j]`` (a model-mismatch plant; centre of mass and radius of gyration kept)."""
        s = self._vec("scale", scale)
        if np.any(s <= 0):
            raise InvalidParameterError("plant_mass_scale", s.tolist(), "numbers > 0")
        model = self.model.copy()
        for j in range(1, model.njoints):
            I = model.inertias[j]
            model.inertias[j] = pin.Inertia(I.mass * s[j - 1], I.lever, I.inertia * s[j - 1])
        return self._with_model(model)

    @property
    def payload_joint(self) -> int:
        """The Pinocchio joint id carrying a payload: the last moving joint (``njoints - 1``;
        on a serial chain the joint that moves the tool, on a URDF robot its child link frame
        is that of the last non-locked joint)."""
        return int(self.model.njoints - 1)

    def with_payload(self, mass: float, com) -> Robot:
        """A copy with a payload rigidly fixed to the last moving link (:attr:`payload_joint`):
        :func:`payload_inertia` (``mass`` [kg] at ``com`` [m] in that joint's frame) added to
        its body's inertia (a model-mismatch plant; the original is untouched)."""
        inertia = payload_inertia(mass, com)
        model = self.model.copy()
        j = self.payload_joint
        model.inertias[j] = model.inertias[j] + inertia
        return self._with_model(model)

    def with_length_scale(self, scale: float) -> Robot:
        """A copy with every length times ``scale``: the joints' and frames' placements, the
        bodies' centres of mass, and their rotational inertias about the centre of mass times
        ``scale``^2 (each body's mass kept, spread over a body scaled uniformly; a
        model-mismatch plant). Visual and collision geometry are not scaled."""
        k = float(scale)
        if not k > 0:
            raise InvalidParameterError("plant_length_scale", scale, "a number > 0")
        model = self.model.copy()
        for j in range(1, model.njoints):
            M = model.jointPlacements[j]
            model.jointPlacements[j] = pin.SE3(M.rotation, M.translation * k)
            I = model.inertias[j]
            model.inertias[j] = pin.Inertia(I.mass, I.lever * k, I.inertia * k * k)
        for f in model.frames:
            f.placement = pin.SE3(f.placement.rotation, f.placement.translation * k)
        return self._with_model(model)

    def __repr__(self) -> str:
        src = self.urdf_path if self.urdf_path is not None else "generated"
        return f"Robot({self.name!r}, n={self.n}, source={str(src)!r})"


#: relative tolerance of the inertia checks (of the largest principal moment)
INERTIA_RTOL = 1e-12


#: radius [m] of the solid sphere a payload's own rotational inertia is that of (2/5 m r^2
#: about every axis through its centre): "point-like", and positive, so that a body of the
#: payload alone still has a positive-definite inertia in every simulator
PAYLOAD_RADIUS = 0.01


def payload_inertia(mass: float, com) -> pin.Inertia:
    """The payload of ``plant_payload_mass`` / ``plant_payload_com``: ``mass`` [kg] at ``com``
    (3,) [m], a uniform solid sphere of radius :data:`PAYLOAD_RADIUS` about it."""
    try:
        m = float(mass)
        c = np.asarray(com, dtype=float)
    except (TypeError, ValueError):
        m, c = math.nan, np.full(3, math.nan)
    if not (math.isfinite(m) and m >= 0.0):
        raise InvalidParameterError("plant_payload_mass", mass, "a finite number >= 0 [kg]")
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise InvalidParameterError("plant_payload_com", np.asarray(com).tolist(),
                                    "3 finite numbers [m] (x, y, z in the last moving joint's "
                                    "frame)")
    return pin.Inertia(m, c, np.eye(3) * (0.4 * m * PAYLOAD_RADIUS ** 2))


def check_link_inertias(robot, *, source: str = "URDF") -> None:
    """Check that every ``<inertial>`` of a URDF describes a physical rigid body.

    For each link with an ``<inertial>``: the mass is finite and >= 0, the six inertia values
    are finite, the principal moments (eigenvalues of the inertia matrix about the centre of
    mass) are >= 0, and each is at most the sum of the other two (the triangle inequality,
    which every real mass distribution satisfies). Zero moments are allowed (a point mass, or
    a thin rod about its own axis); both checks use a tolerance of :data:`INERTIA_RTOL` times
    the largest moment.

    Parameters
    ----------
    robot : yourdfpy.URDF
        As returned by :func:`pinilc.model.urdf.load_urdf`.
    source : str
        Name of the file in messages.

    Raises
    ------
    ModelError
        Naming the link, its values and the rule broken.
    """
    for link in robot.robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        where = f"link '{link.name}'"
        mass = inertial.mass
        if mass is not None and not (np.isfinite(mass) and mass >= 0.0):
            raise ModelError(source, f"{where} has mass {mass}: a finite mass >= 0 is required")
        inertia = inertial.inertia
        if inertia is None:
            continue
        matrix = np.asarray(inertia, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise ModelError(source, f"{where} has inertia {matrix.tolist()}: six finite values "
                                     "are required")
        if (mass is None or mass == 0.0) and np.any(matrix != 0.0):
            raise ModelError(source, f"{where} has mass {mass or 0} but inertia "
                                     f"{matrix.tolist()} kg m^2: a body without mass has no "
                                     "inertia (give its mass, or zero inertia)")
        moments = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
        tol = INERTIA_RTOL * max(1.0e-300, float(np.max(np.abs(moments))))
        shown = ", ".join(f"{x:.6g}" for x in moments)
        if moments[0] < -tol:
            raise ModelError(source, f"{where} has a negative principal moment of inertia "
                                     f"(principal moments {shown} kg m^2): the inertia matrix of "
                                     "a rigid body is positive semi-definite")
        a, b, c = moments  # ascending: only c <= a + b can fail
        if c > a + b + tol:
            raise ModelError(source, f"{where} has principal moments of inertia {shown} kg m^2 "
                                     f"that violate the triangle inequality ({c:.6g} > "
                                     f"{a:.6g} + {b:.6g}): no mass distribution has them")


def check_joint_limits(robot, *, source: str = "URDF", skip=()) -> None:
    """Check that every revolute or prismatic joint's ``<limit>`` has lower < upper.

    Reversed limits (lower > upper) and equal ones other than 0 = 0 (which URDF files write
    for "no limit") are refused: they were read as "no limit" before, and the sine motion
    then left them. Joints in ``skip`` (locked) are not checked.

    Raises
    ------
    ModelError
        Naming the joint, its limits and what is allowed.
    """
    for j in robot.robot.joints:
        if j.type not in ("revolute", "prismatic") or j.name in skip or j.limit is None:
            continue
        lo, hi = j.limit.lower, j.limit.upper
        if lo is None or hi is None:
            continue
        lo, hi = float(lo), float(hi)
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi or (lo == hi and lo != 0.0):
            raise ModelError(source, f"joint '{j.name}' has limits lower = {lo:g}, upper = "
                                     f"{hi:g}: lower < upper is required (or 0 and 0 for no "
                                     "limit)")


def coriolis_regressor(model, data, q, v, w) -> np.ndarray:
    """Y_c with Y_c pi = C(q, v) w + G(q), by polarisation of Pinocchio's regressor
    (:func:`pinilc.model.polarisation.polarised`).

    Three regressor evaluations (exact in exact arithmetic; tested against
    ``pin.computeCoriolisMatrix`` to 1e-10).
    """
    z = np.zeros(model.nv)
    yp = pin.computeJointTorqueRegressor(model, data, q, v + w, z).copy()
    ym = pin.computeJointTorqueRegressor(model, data, q, v - w, z).copy()
    y0 = pin.computeJointTorqueRegressor(model, data, q, z, z)
    return polarised_arrays(yp, ym, y0)


def build_visual_model(robot):
    """The visual GeometryModel of ``robot``'s URDF, reduced like the model when joints are
    locked (package paths resolved in ``robot.package_dirs``)."""
    dirs = list(robot.package_dirs)
    full = pin.buildModelFromUrdf(str(robot.urdf_path))
    try:
        geom = pin.buildGeomFromUrdf(full, str(robot.urdf_path), pin.GeometryType.VISUAL, None,
                                     dirs)
    except (ValueError, RuntimeError) as e:
        raise ModelError(str(robot.urdf_path), f"cannot build its visual geometry: {e}") from e
    if robot.locked:
        ids = [full.getJointId(name) for name in robot.locked]
        q = pin.neutral(full)
        for name, value in robot.locked.items():
            q[full.joints[full.getJointId(name)].idx_q] = value
        _, geom = pin.buildReducedModel(full, geom, ids, q)
    return geom


__all__ = ["CONTINUOUS_MODELS", "INERTIA_RTOL", "PAYLOAD_RADIUS", "PRISMATIC_MODELS",
           "REVOLUTE_MODELS", "Robot", "ThreadData", "build_visual_model", "check_joint_limits",
           "check_link_inertias", "coriolis_regressor", "joint_kind", "payload_inertia"]
