"""A scenario's true plant simulated by MuJoCo: an independent plant for run-time controllers.

:class:`MujocoPlant` holds a MuJoCo model of the scenario's plant and advances it under a held
command, in the scenario's joint coordinates and command units (those of
:class:`pinilc.model.plant.Plant`): ``reset(q, v, d_m)``, then ``advance(u, steps)`` once per
control period, reading ``t``, ``q``, ``v`` (and ``nut_force``, ``lam``) in between. It owns
its ``MjModel`` and ``MjData``: two plants run side by side.

The model
---------
The robot's URDF text (the paper's arm: :func:`pinilc.model.urdf.generate_urdf` of the plant's
masses and lengths; another robot: its file) is loaded by MuJoCo's own URDF importer after
:func:`mujoco_urdf` has removed every ``<visual>`` and ``<collision>`` (no mesh is read, no
contact can occur; contacts are also disabled) and turned each locked joint into a fixed one at
its reference value (the value ``pinocchio.buildReducedModel`` used: ``Robot.locked``, e.g. the
Panda's fingers). MuJoCo's importer maps ``<limit lower upper>`` to a joint range with
``limited`` set, enforced as a soft constraint, and ``<dynamics damping friction>`` to
``dof_damping`` and ``dof_frictionloss`` (the Panda's URDF has damping 0.003 on its arm joints).
pinilc's plant enforces neither (Pinocchio's ABA ignores them), so here the limits are disabled
(``mjDSBL_LIMIT``) and the URDF's damping and friction are replaced by the gears' only:
``gear_rotor_inertia`` N^2 J_m as ``dof_armature``, ``gear_coulomb`` as ``dof_frictionloss``
(a true stick at q' = 0, where pinilc's explicit Fc sgn(q') is 0), ``gear_viscous`` as
``dof_damping`` (integrated implicitly by ``implicitfast``, explicitly by pinilc's step: an
O(h) difference), and the gears' efficiency (``gear_efficiency_forward`` / ``_backward``) split
as the screw's Lambda is below: the command times 1 - beta in ``qfrc_applied`` and a Coulomb
friction alpha |u| added to ``dof_frictionloss``
(:class:`~pinilc.model.transmission.Gear`), with the command of the same step (pinilc's step
takes the command of the step before). Gravity is (0, 0, -g). ``plant_mass_scale`` multiplies
the mass and the inertia of every MuJoCo body moved by joint j (the bodies fused into joint
j's Pinocchio body) by the j-th scale, which is
:meth:`pinilc.model.robot.Robot.with_inertia_scale` (centres of mass kept); the paper's arm
takes the scaled masses and lengths into its URDF instead, as
:func:`pinilc.sim.plants.build.build_plant` does. What only the plant has goes where pinilc's plant
puts it (:class:`~pinilc.model.plant.Plant`'s ``extra_viscous``, ``extra_coulomb``,
``payload``): ``plant_damping`` is added to ``dof_damping`` and ``plant_coulomb`` to
``dof_frictionloss`` of MuJoCo's joint (on the screw joint the nut's slide, so N s/m and N
on the nut in every coordinate, as in Pinocchio; the screw's own friction b T / r is added
to it at each step), a true stick where pinilc's explicit Fc sgn(q') chatters about q' = 0;
the payload (``plant_payload_mass`` at ``plant_payload_com`` in the frame of the last moving
joint's body, which is Pinocchio's joint frame) is merged into that body's mass, centre of
mass and principal inertia (:func:`add_payload`). The integrator is MuJoCo's (``implicitfast`` by
default; without damping and actuators it is the semi-implicit Euler step of
:mod:`pinilc.sim.kernel.step`: free motion agrees with ``pin.aba`` so integrated to 1e-9, tested),
the timestep the scenario's ``dt`` unless given. ``torque_limit`` clips the command before the
disturbance is added, as the step does. MuJoCo's automatic reset on a bad state is off: a
diverging plant raises :class:`~pinilc.errors.SimulationError` (MuJoCo also writes its
warning to ``MUJOCO_LOG.TXT`` in the working directory).

The screw
---------
On the screw joint tj (a MuJoCo slide joint, x the nut travel) the coordinate is y = scale x
and a command T (motor torque) gives the nut force of eq. (3), F = T / (r Lambda), with
Lambda = Lambda_u while the nut moves up and Lambda_d while it moves down. Writing 1 /
Lambda_u = a - b and 1 / Lambda_d = a + b,

    F = a T / r - (b T / r) sgn(x').

For b T >= 0 (T >= 0 under the paper's positive Lambda_d) the second term is a Coulomb friction
of magnitude c = b T / r on the slide: it is MuJoCo's ``dof_frictionloss`` (set before every
mj_step, since T includes the disturbance d_m sin(t)), and the applied force a T / r is
``qfrc_applied``. MuJoCo's constraint solver then decides stick or slip: the nut holds where
|a T / r - load| <= b T / r, i.e. M g r Lambda_d <= T <= M g r Lambda_u for a nut carrying the
weight M g alone, the model's self-locking band. The friction constraint is made nearly hard:
impedance d = :data:`FRICTION_IMPEDANCE` and time constant 2 h / d (MuJoCo's reference
acceleration -v / h), which alone lets a held nut creep at about (1 - d) / d * h * c / M
(2e-8 m/s for the paper's arm at the top of the band, h = 50 us); MuJoCo's noslip solver
(:data:`NOSLIP_ITERATIONS`) then removes the creep (tested: the nut moves less than 1e-12 m in
0.2 s inside the band). For b T < 0 the term aids the motion (not a friction): the
force is applied explicitly with the Lambda of the nut's direction over the step (that of the
current velocity, x' = 0 counting as up; the step is redone with the other Lambda when the
new velocity has the other sign, as :mod:`pinilc.sim.kernel.step` does). In ``direct`` the command
is the nut force itself. The force and the friction of each step are those of
:func:`pinilc.model.transmission.screw_nut_force` (through
:meth:`pinilc.model.plant.Plant.nut_force_split`), which a loop on ``mujoco.mj_step`` of
one's own calls to put the screw into MuJoCo. The rotor inertia (``rotor_inertia``) would
make the friction depend on the acceleration (F = (T - J phi'') / (r Lambda)), which
``dof_frictionloss`` cannot hold: it is refused.

What is independent of pinilc's own plant
-----------------------------------------
Independent: the rigid-body dynamics (MuJoCo's URDF parser, its composite-rigid-body mass
matrix and recursive Newton-Euler bias, not Pinocchio's or the SymPy model), the joint order
(MuJoCo's, mapped to pinilc's by joint name), the integrator, and the decision between stick
and slip of the nut and of the gears (MuJoCo's constraint solver, not the step's two attempts;
for the nut both are the same Coulomb law, and they agree to 1e-9 over a stick-slip motion,
tested).
Shared with pinilc: the URDF text and the locked joints' reference values, which bodies a mass
scale applies to, the Lambdas (eq. (4) in :mod:`pinilc.model.transmission`, or the scenario's
overrides), the screw law F = T / (r Lambda) itself (eq. (3)), the coordinate's scale, and the
disturbance d_m sin(t) on every joint's command (eq. (6)), all taken from the scenario's
:func:`~pinilc.sim.plants.build.build_plant`.
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    ModelError,
    OptionalDependencyError,
    SimulationError,
)
from pinilc.model.transmission import screw_force_coefficients
from pinilc.sim.plants.external import ExternalPlant
from pinilc.sim.plants.simulator_urdf import mujoco_urdf
from pinilc.validation import as_vector, check_choice, nonnegative_vector

#: MuJoCo's integrators (the ``integrator`` argument, scenario key ``mujoco_integrator``)
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
#: the default integrator
DEFAULT_INTEGRATOR = "implicitfast"
#: impedance d of the friction-loss constraints (MuJoCo's largest is 0.9999): the constraint
#: force is regularised by (1 - d) / d times the joint's inverse inertia
FRICTION_IMPEDANCE = 0.9999
#: iterations and tolerance of MuJoCo's noslip solver (projected Gauss-Seidel on the friction
#: rows), which removes the creep of a held (stuck) joint: one friction row (the screw) converges
#: at once, several coupled ones (gears) to about 1e-10 of their velocity in 50 sweeps
NOSLIP_ITERATIONS = 50
NOSLIP_TOLERANCE = 1e-12
#: a nut slower than this [m/s] before a step in which it sticks counts as at rest (its
#: reported Lambda is then Lambda_u, as for x' = 0 in pinilc.sim.kernel.step)
REST_SPEED = 1e-9


def _mujoco():
    try:
        import mujoco
    except ImportError as e:
        raise OptionalDependencyError("mujoco", "mujoco", "The MuJoCo plant") from e
    return mujoco


def add_payload(model, body: int, mass: float, com) -> None:
    """Add a payload to MuJoCo body ``body`` of a compiled ``model``, in place.

    The payload is :func:`pinilc.model.robot.payload_inertia`: ``mass`` [kg] at ``com`` (3,)
    [m] in the body's frame, a solid sphere of radius
    :data:`~pinilc.model.robot.PAYLOAD_RADIUS` (the Pinocchio plant's payload). The body's
    mass, centre of mass ``body_ipos``, principal axes ``body_iquat`` and principal moments
    ``body_inertia`` become those of the body and the payload together (parallel-axis theorem:
    both inertias about the common centre of mass, summed and diagonalised), and
    ``mj_setConst`` recomputes what the compiler derived from them (subtree masses, the
    constraints' inverse weights).
    """
    from pinilc.model.robot import payload_inertia

    mujoco = _mujoco()

    pay = payload_inertia(mass, com)
    m_p, c_p, i_p = pay.mass, np.array(pay.lever), np.array(pay.inertia)
    m_b, c_b = float(model.body_mass[body]), np.array(model.body_ipos[body])
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    rot = rot.reshape(3, 3)
    i_b = rot @ np.diag(model.body_inertia[body]) @ rot.T
    total = m_b + m_p
    c = (m_b * c_b + m_p * c_p) / total

    def shift(m, d):  # inertia of a point mass m at offset d
        return m * (float(d @ d) * np.eye(3) - np.outer(d, d))

    inertia = i_b + shift(m_b, c_b - c) + i_p + shift(m_p, c_p - c)
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0.0:
        axes[:, 0] = -axes[:, 0]
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    model.body_mass[body] = total
    model.body_ipos[body] = c
    model.body_iquat[body] = quat
    model.body_inertia[body] = moments
    mujoco.mj_setConst(model, mujoco.MjData(model))


class MujocoPlant(ExternalPlant):
    """A plant simulated by MuJoCo, in a pinilc plant's coordinates (see the module docstring).

    Parameters: :class:`~pinilc.sim.plants.external.ExternalPlant`'s (the robot, its
    coordinates, the mass scale and torque limits; :meth:`from_scenario` and
    :meth:`from_plant` fill them) and MuJoCo's own:

    Parameters
    ----------
    timestep : float
        MuJoCo's timestep h [s] (one mj_step).
    integrator : str
        One of :data:`INTEGRATORS`.
    gears : mapping, optional
        ``{joint index: Gear}`` (armature, Coulomb and viscous friction).
    damping, coulomb : sequence of float, optional
        Joint friction beyond the gears' (``plant_damping``, ``plant_coulomb``), per joint in
        pinilc's order, on MuJoCo's joint (the nut's slide on the screw joint: N s/m, N):
        added to ``dof_damping`` and ``dof_frictionloss``.
    payload : (float, sequence of float), optional
        ``(mass, com)`` (``plant_payload_mass``, ``plant_payload_com``): a payload fixed to the
        body of the last of ``joint_names`` (pinilc's order, the last moving joint), ``com`` in
        that body's frame (the joint's child link frame), combined into the body's mass,
        centre of mass and principal inertia (:func:`add_payload`).

    Attributes
    ----------
    n, timestep
        As :class:`~pinilc.sim.plants.external.ExternalPlant`.
    model, data : mujoco.MjModel, mujoco.MjData
        MuJoCo's model and data (this plant's own).
    """

    #: the name a result records as its engine
    name = "mujoco"

    ENGINE = "MuJoCo"

    def __init__(self, urdf_xml: str, joint_names, *, g: float = 9.81,
                 timestep: float = 5e-5, integrator: str = DEFAULT_INTEGRATOR, locked=None,
                 screw_joint: int = -1, transmission: bool = False, scale: float = 1.0,
                 radius: float = 0.0, lambdas=(1.0, 1.0), gears=None, mass_scale=None,
                 torque_limit=None, damping=None, coulomb=None, payload=None):
        mujoco = _mujoco()
        ctx = "MujocoPlant"
        self.integrator = check_choice("integrator", integrator, INTEGRATORS, context=ctx)
        names = self._set_coordinates(joint_names, timestep, screw_joint=screw_joint,
                                      transmission=transmission, scale=scale, radius=radius,
                                      lambdas=lambdas, torque_limit=torque_limit)
        n = self.n
        try:
            model = mujoco.MjModel.from_xml_string(mujoco_urdf(urdf_xml, locked))
        except ValueError as e:
            raise ModelError("URDF", f"MuJoCo cannot load it: {e}") from e
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
        missing = [name for name, j in zip(names, jids, strict=True) if j < 0]
        if missing or model.nv != n:
            found = [model.joint(i).name for i in range(model.njnt)]
            raise ModelError("URDF", f"MuJoCo's joints {found} are not the plant's {list(names)}")
        self._qadr = np.array([model.jnt_qposadr[j] for j in jids], dtype=np.int64)
        self._dadr = np.array([model.jnt_dofadr[j] for j in jids], dtype=np.int64)
        model.opt.timestep = self.timestep
        model.opt.integrator = getattr(mujoco.mjtIntegrator, "mjINT_" + integrator.upper())
        model.opt.gravity[:] = (0.0, 0.0, -float(g))
        model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                                   | mujoco.mjtDisableBit.mjDSBL_LIMIT
                                   | mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        model.dof_damping[:] = 0.0
        model.dof_frictionloss[:] = 0.0
        model.dof_armature[:] = 0.0
        # nearly hard friction: reference acceleration -v / h, regulariser (1 - d) / d
        model.dof_solref[:] = (2.0 * self.timestep / FRICTION_IMPEDANCE, 1.0)
        model.dof_solimp[:] = (FRICTION_IMPEDANCE, FRICTION_IMPEDANCE, 0.001, 0.5, 2.0)
        model.opt.noslip_iterations = NOSLIP_ITERATIONS
        model.opt.noslip_tolerance = NOSLIP_TOLERANCE
        gears = dict(gears or {})
        for j, gear in gears.items():
            dof = self._dadr[j]
            model.dof_armature[dof] = gear.reflected_inertia
            model.dof_frictionloss[dof] = gear.coulomb
            model.dof_damping[dof] = gear.viscous
        # the gears' efficiency as the screw's split: the gain (1 - beta) on the command and a
        # Coulomb friction alpha |u| added to Fc (set at each advance, from its command)
        lossy = sorted(j for j, gear in gears.items() if not gear.lossless)
        self._eff_joints = np.array(lossy, dtype=np.int64)
        self._eff_dofs = self._dadr[self._eff_joints]
        self._eff_gain = np.array([1.0 - gears[j].efficiency_linear for j in lossy])
        self._eff_alpha = np.array([gears[j].efficiency_coulomb for j in lossy])
        # what only the plant has: joint friction on MuJoCo's joints (the nut's on the screw
        # joint), a payload on the last moving body
        if damping is not None:
            model.dof_damping[self._dadr] += nonnegative_vector("plant_damping", damping, n,
                                                                context=ctx)
        if coulomb is not None:
            model.dof_frictionloss[self._dadr] += nonnegative_vector("plant_coulomb", coulomb,
                                                                     n, context=ctx)
        self._eff_fc = model.dof_frictionloss[self._eff_dofs].copy()
        if mass_scale is not None:
            self._scale_bodies(model, as_vector("plant_mass_scale", mass_scale, n))
        if payload is not None and float(payload[0]) != 0.0:
            add_payload(model, int(model.jnt_bodyid[jids[-1]]), *payload)
        # 1 / Lambda_u = a - b, 1 / Lambda_d = a + b; each step applies screw_nut_force's
        # numbers (a T / r and the friction b T / r, or T / (r Lambda) when b T < 0)
        self._a, self._b = screw_force_coefficients(self.lambda_up, self.lambda_down)
        self._tdof = int(self._dadr[self.tj]) if self.tj >= 0 else -1
        # the screw joint's own Coulomb friction (plant_coulomb), under the screw's
        self._fc_screw = float(model.dof_frictionloss[self._tdof]) if self.tj >= 0 else 0.0
        self._identity = bool(np.array_equal(self._dadr, np.arange(n))
                              and np.array_equal(self._qadr, np.arange(n)))
        self._bad = np.array([int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                      mujoco.mjtWarning.mjWARN_BADQVEL,
                                      mujoco.mjtWarning.mjWARN_BADQACC)])
        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        # views into MuJoCo's arrays (an attribute access makes a new view each time)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._applied, self._friction = self.data.qfrc_applied, model.dof_frictionloss
        self.reset(np.zeros(n), np.zeros(n))

    def _scale_bodies(self, model, scale) -> None:
        """Body masses and inertias times the scale of the joint that moves them (the nearest
        body with a joint, up the tree)."""
        joint_of_dof = {int(dof): j for j, dof in enumerate(self._dadr)}
        for body in range(1, model.nbody):
            b = body
            while b > 0 and model.body_dofnum[b] == 0:
                b = model.body_parentid[b]
            if b == 0:
                continue  # fixed to the world: Pinocchio's universe, not scaled
            s = scale[joint_of_dof[int(model.body_dofadr[b])]]
            model.body_mass[body] *= s
            model.body_inertia[body] *= s

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_plant(cls, plant, *, timestep: float, integrator: str = DEFAULT_INTEGRATOR,
                   mass_scale=None, torque_limit=None) -> MujocoPlant:
        """The MuJoCo twin of a :class:`pinilc.model.plant.Plant` (its URDF text, locked joints,
        screw, coordinate, Lambdas, gears, and what only it has: ``extra_viscous``,
        ``extra_coulomb``, ``payload``); ``mass_scale`` as ``plant_mass_scale``."""
        return cls(timestep=timestep, integrator=integrator, **cls._twin_arguments(
            plant, mass_scale=mass_scale, torque_limit=torque_limit))

    @classmethod
    def from_scenario(cls, scenario, *, timestep=None, integrator=None) -> MujocoPlant:
        """The scenario's true plant (under model mismatch the perturbed one) in MuJoCo.

        Parameters
        ----------
        scenario : pinilc.sim.scenario.Scenario
            The experiment; its robot, screw, coordinate, Lambdas, gears, locked joints,
            ``plant_*_scale``, ``plant_damping``, ``plant_coulomb``, ``plant_payload_*`` and
            ``torque_limit`` define the plant.
        timestep : float, optional
            h [s]; default the scenario's ``mujoco_timestep`` if it has one, else ``dt``.
        integrator : str, optional
            One of :data:`INTEGRATORS`; default the scenario's ``mujoco_integrator`` if it has
            one, else ``"implicitfast"``.

        Raises
        ------
        InvalidParameterError
            For ``rotor_inertia`` > 0 (not representable, see the module docstring), a bad
            timestep or integrator.
        """
        if scenario.rotor_inertia > 0.0:
            raise InvalidParameterError(
                "rotor_inertia", scenario.rotor_inertia,
                "0 for the MuJoCo plant (the screw's friction would depend on the rotor's "
                "acceleration, which MuJoCo's frictionloss cannot represent)", "MujocoPlant")
        if timestep is None:
            timestep = getattr(scenario, "mujoco_timestep", None) or scenario.dt
        if integrator is None:
            integrator = getattr(scenario, "mujoco_integrator", None) or DEFAULT_INTEGRATOR
        plant, args = cls._scenario_plant(scenario)
        return cls.from_plant(plant, timestep=timestep, integrator=integrator, **args)

    # ---------------------------------------------------------------- state
    def reset(self, q, v, disturbance: float = 0.0) -> None:
        """Set the state (q, v) in joint coordinates, t = 0, and the disturbance amplitude d_m
        [command units] of d(t) = d_m sin(t) on every joint's command (eq. (6))."""
        q, v = self._nut_state(q, v, disturbance)
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[self._qadr] = q
        d.qvel[self._dadr] = v
        d.time = 0.0
        self._stepped = False
        self._up = True

    @property
    def t(self) -> float:
        """Simulated time since :meth:`reset` [s]."""
        return float(self.data.time)

    def _positions(self) -> np.ndarray:
        return self.data.qpos

    def _velocities(self) -> np.ndarray:
        return self.data.qvel

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (n, n) in nut coordinates (x on the screw joint) and pinilc's joint order, from
        MuJoCo's ``mj_fullM`` at coordinates ``q`` (the state is left unchanged)."""
        mj, d = self._mj, self.data
        q = as_vector("q", q, self.n).copy()
        if self.tj >= 0:
            q[self.tj] /= self.scale
        saved = d.qpos.copy()
        d.qpos[self._qadr] = q
        mj.mj_forward(self.model, d)
        full = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, d, full)
        d.qpos[:] = saved
        mj.mj_forward(self.model, d)
        return full[np.ix_(self._dadr, self._dadr)]

    # ---------------------------------------------------------------- stepping
    def _advance(self, u: np.ndarray, steps: int) -> None:
        """:meth:`ExternalPlant.advance` on MuJoCo (``u`` checked and clipped)."""
        if self._eff_joints.size:
            ue = u[self._eff_joints]
            self._friction[self._eff_dofs] = self._eff_fc + self._eff_alpha * np.abs(ue)
            u[self._eff_joints] = self._eff_gain * ue
        step, m, d = self._mj.mj_step, self.model, self.data
        applied, qvel, friction = self._applied, self._qvel, self._friction
        tdof, dadr, identity, dm = self._tdof, self._dadr, self._identity, self._dm
        a, b, r = self._a, self._b, self.radius
        up = True
        for _ in range(int(steps)):
            dist = dm * math.sin(d.time) if dm != 0.0 else 0.0
            if identity:
                np.add(u, dist, out=applied)
            else:
                applied[dadr] = u + dist
            if not self.transmission:
                step(m, d)
                continue
            torque = float(applied[tdof])
            c = b * torque / r
            if c >= 0.0:
                # a Coulomb friction of magnitude c: MuJoCo's frictionloss decides stick/slip
                friction[tdof] = c + self._fc_screw
                applied[tdof] = a * torque / r
                up = qvel[tdof] > -REST_SPEED
                step(m, d)
            else:
                up = self._aided_step(torque)
        self._check()
        self._up = bool(up)
        self._stepped = True

    def _gain(self, up: bool) -> float:
        return 1.0 / (self.radius * (self.lambda_up if up else self.lambda_down))

    def _aided_step(self, torque: float) -> bool:
        """One step with F = T / (r Lambda) applied explicitly, Lambda by the direction over the
        step (current direction first; the other if the new velocity disagrees). Returns the
        direction applied (True: up)."""
        m, d, tdof = self.model, self.data, self._tdof
        self._friction[tdof] = self._fc_screw
        up = bool(self._qvel[tdof] >= 0.0)
        saved = (self._qpos.copy(), self._qvel.copy(), d.qacc_warmstart.copy(), d.time)
        for is_up in (up, not up):
            self._applied[tdof] = self._gain(is_up) * torque
            self._mj.mj_step(m, d)
            if (self._qvel[tdof] >= 0.0) == is_up:
                break
            if is_up == up:  # redo the step with the other Lambda
                self._qpos[:], self._qvel[:], d.qacc_warmstart[:] = saved[:3]
                d.time = saved[3]
        return is_up

    def _check(self) -> None:
        size = sum(map(abs, self._qpos.tolist())) + sum(map(abs, self._qvel.tolist()))
        if not size < 1e10:  # MuJoCo's bound on |qpos|, |qvel| (NaN fails the test too)
            d = self.data
            bad = d.warning.number[self._bad].tolist()
            raise SimulationError(
                "MujocoPlant", f"MuJoCo found a bad state or acceleration at t = "
                f"{d.time:.6g} s (warnings bad qpos, qvel, qacc: {bad}); the plant "
                "diverged under the commands")

    @property
    def nut_force(self) -> float:
        """The force on the nut [N] in the last step: the applied one plus the screw's friction
        (the holding force while the nut sticks); NaN without a screw joint or before a step."""
        if self.tj < 0 or not self._stepped:
            return math.nan
        d, tdof = self.data, self._tdof
        return float(d.qfrc_applied[tdof] + d.qfrc_constraint[tdof])

    @property
    def lam(self) -> float:
        """Lambda of the last step: Lambda_u while the nut moved up, Lambda_d down; while it
        sticks, that of its direction before the step (at rest, below :data:`REST_SPEED`,
        counts as up), as in :mod:`pinilc.sim.kernel.step`. NaN in ``direct``, without a screw, or
        before a step."""
        if not (self.transmission and self._stepped):
            return math.nan
        d, tdof = self.data, self._tdof
        up = self._up
        if self._friction[tdof] > 0.0:
            mj = self._mj
            rows = np.flatnonzero((d.efc_type == mj.mjtConstraint.mjCNSTR_FRICTION_DOF)
                                  & (d.efc_id == tdof))
            sliding = rows.size > 0 and d.efc_state[rows[0]] != (
                mj.mjtConstraintState.mjCNSTRSTATE_QUADRATIC)
            if sliding:  # the friction -c sgn(x') tells the direction
                up = bool(d.qfrc_constraint[tdof] < 0.0)
        return self.lambda_up if up else self.lambda_down


__all__ = ["DEFAULT_INTEGRATOR", "FRICTION_IMPEDANCE", "INTEGRATORS", "NOSLIP_ITERATIONS",
           "NOSLIP_TOLERANCE", "REST_SPEED", "MujocoPlant", "add_payload", "mujoco_urdf"]
