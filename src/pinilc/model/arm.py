"""The arm as a Pinocchio model: rigid-body dynamics of eq. (1) with CRBA, RNEA and ABA.

:class:`Arm` owns a :class:`pinocchio.Model` built from the URDF of :mod:`pinilc.model.urdf` and
its :class:`pinocchio.Data`. Joint order lift, shoulder, elbow; q1 is the nut travel [m]
(the "nut_position" coordinate) and the lift's generalised force is the force on the nut
[N]; the screw-nut transmission (eq. (3)-(4)) is applied elsewhere (``plant.py``).

Every method checks its inputs and returns fresh arrays (never views into ``data``). For
inner loops call Pinocchio directly, e.g. ``pin.aba(arm.model, arm.data, q, v, tau)``.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pinocchio as pin

from pinilc.errors import ModelError, ShapeError
from pinilc.model.parameters import ArmParameters
from pinilc.model.robot import INERTIA_RTOL, Robot, check_link_inertias  # noqa: F401
from pinilc.model.urdf import MOVABLE_JOINTS, generate_urdf, load_urdf, parameters_from_urdf

#: Joint names in model order.
JOINT_NAMES = tuple(name for name, _ in MOVABLE_JOINTS)
#: Name of the tool-tip frame.
TOOL_FRAME = "tool"
#: Pinocchio's order of the ten inertial parameters of one body
#: (:meth:`pinocchio.Inertia.toDynamicParameters`): mass [kg], first moments m c [kg m],
#: inertia about the body-frame ORIGIN (not the centre of mass) [kg m^2].
DYNAMIC_PARAMETER_ORDER = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

NQ = 3


class Arm(Robot):
    """Pinocchio model of the three-joint arm (paper §II, eq. (1)): a :class:`Robot`.

    Use the constructors :meth:`paper`, :meth:`from_parameters` or :meth:`from_urdf`.

    Attributes
    ----------
    model : pinocchio.Model
        The kinematic tree; ``model.gravity`` is (0, 0, -g) [m/s^2].
    data : pinocchio.Data
        Work space of ``model`` (shared by all methods; not thread-safe).
    parameters : ArmParameters
        Masses [kg] and lengths [m] of the arm (for a user URDF: read from it with
        :func:`pinilc.model.urdf.parameters_from_urdf`; the dynamics come from the URDF's own
        inertial data).
    urdf_path : pathlib.Path or None
        The file the model was read from, or None when built from generated text.
    urdf_xml : str
        The URDF text the model was built from (for building geometry models).
    """

    def __init__(self, model: pin.Model, parameters: ArmParameters, urdf_xml: str,
                 urdf_path: pathlib.Path | None = None, *, source: str = "URDF"):
        names = tuple(model.names[1:])
        if names != JOINT_NAMES:
            raise ModelError(source, f"Pinocchio joints are {list(names)}, expected "
                                     f"{list(JOINT_NAMES)} in this order")
        if model.nq != NQ or model.nv != NQ:
            raise ModelError(source, f"model has nq={model.nq}, nv={model.nv}, expected 3 and 3 "
                                     "(continuous joints are not supported)")
        if not model.existFrame(TOOL_FRAME):
            raise ModelError(source, f"frame '{TOOL_FRAME}' is missing (need a fixed "
                                     "'tool_joint' to a link 'tool')")
        super().__init__(model, name="paper arm", urdf_path=urdf_path, urdf_xml=urdf_xml,
                         source=source, g=parameters.g)
        self.parameters = parameters
        self._tool_id = model.getFrameId(TOOL_FRAME)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def paper(cls) -> Arm:
        """The arm with the paper's masses and lengths (§III.B)."""
        return cls.from_parameters(ArmParameters.paper())

    @classmethod
    def from_parameters(cls, params: ArmParameters) -> Arm:
        """Build from :func:`pinilc.model.urdf.generate_urdf` ``(params)`` (no file involved)."""
        if not isinstance(params, ArmParameters):
            raise TypeError(f"`params` must be an ArmParameters, got {type(params).__name__}")
        xml = generate_urdf(params)
        try:
            model = pin.buildModelFromXML(xml)
        except Exception as e:  # pragma: no cover - generated text is always valid
            raise ModelError("generated URDF", f"Pinocchio cannot build it: {e}") from e
        return cls(model, params, xml, None, source="generated URDF")

    @classmethod
    def from_urdf(cls, path, g: float = 9.81) -> Arm:
        """Build from a URDF file, validated first with :func:`pinilc.model.urdf.load_urdf`.

        Parameters
        ----------
        path : str or os.PathLike
            The URDF file.
        g : float, optional
            Gravitational acceleration [m/s^2].

        Raises
        ------
        ModelError
            Naming the file, if it is invalid or Pinocchio cannot read it, and naming the link
            whose inertia is not physical (:func:`check_link_inertias`).
        """
        path = pathlib.Path(path)
        robot = load_urdf(path)
        check_link_inertias(robot, source=str(path))
        params = parameters_from_urdf(robot, g=g, source=str(path))
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as e:
            raise ModelError(str(path), f"Pinocchio cannot build a model from it: {e}") from e
        xml = path.read_text(encoding="utf-8")
        return cls(model, params, xml, path, source=str(path))

    def __repr__(self) -> str:
        src = self.urdf_path if self.urdf_path is not None else "generated URDF"
        return f"Arm({self.parameters!r}, source={str(src)!r})"

    # ----------------------------------------------------------------- dynamics
    # mass_matrix, coriolis_matrix, gravity, nonlinear_effects, inverse_dynamics,
    # forward_dynamics, regressor, coriolis_regressor, inertial_parameters, kinetic_energy:
    # inherited from Robot (the paper's arm is one Robot; q1 = nut travel [m])

    # ----------------------------------------------------------------- kinematics
    def tool_position(self, q) -> np.ndarray:
        """Position of the tool tip (frame ``tool``) in the base frame, (3,) [m]."""
        q = self._vec("q", q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self._tool_id].translation)

    def tool_path(self, Q) -> np.ndarray:
        """Tool-tip positions for a sequence of configurations.

        Parameters
        ----------
        Q : array_like, shape (N, 3)
            Joint positions [m, rad, rad], one row per sample.

        Returns
        -------
        numpy.ndarray, shape (N, 3)
            Tool-tip positions [m].
        """
        try:
            Q = np.asarray(Q, dtype=float)
        except (TypeError, ValueError) as e:
            raise ShapeError("Q", Q, "a real array of shape (N, 3)") from e
        if Q.ndim != 2 or Q.shape[1] != NQ:
            raise ShapeError("Q", f"array of shape {Q.shape}", "a real array of shape (N, 3)")
        if not np.all(np.isfinite(Q)):
            raise ShapeError("Q", "array with NaN or inf", "finite numbers only")
        out = np.empty((Q.shape[0], 3))
        model, data, fid = self.model, self.data, self._tool_id
        for i, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            out[i] = pin.updateFramePlacement(model, data, fid).translation
        return out
