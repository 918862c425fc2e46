"""The interface every controller implements: a law in affine-plus-sign form, in numba.

A controller is asked once per integration step for its law in *affine-plus-sign* form in the
velocity error w that the step will end with::

    u(w) = tau0 + K w + s o Sgn(w) + gamma Sgn(w) |w|_1

(``law``), the step solves for w (implicitly, or w = the measured e' under the explicit scheme
and the sampled-data controller) and the selection sigma of Sgn(w), and hands them back
(``commit``), which returns the command applied and updates the learning memory. Commands are
in the plant coordinate's units: motor torque T [N m] (or nut force [N] in ``direct``) for the
screw-driven joint, joint torques [N m] for the others.

The extension contract (one numba function pair per law, one Python class per controller):

1. ``law(P, k, W, up, lam, mem_prev, mem, state, nom)`` reads the measured errors and state
   and the desired motion from the law record ``W`` (``pinilc.sim.kernel.work.law_dtype``, the
   plant's ``W.law`` or the sampled controller's ``X.law``: ``W.e``, ``W.ed``, ``W.q``,
   ``W.v``, ``W.d`` = q_d, q'_d, q''_d), writes ``W.tau0`` (n), ``W.K`` (n x n), ``W.s`` (n)
   and returns ``(gamma, code, value)``; ``code`` is :data:`LAW_OK` or :data:`LAW_FAILED`
   (``value`` is then the number the message shows).
2. ``commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)`` reads the step's solution
   ``W.w``, ``W.sigma`` and writes the command ``W.u`` (n) and the memory row k; a law may
   compute ``W.u`` from its own terms rather than from ``W.tau0``, so something added to the
   command from outside the law acts on ``W.u`` after ``commit`` (as the learned feedforward,
   :mod:`pinilc.control.feedforward`, does). (The law
   record is passed whole: one pointer, where a dozen array arguments cost about 0.08 us per
   call.)
3. ``P`` is one :func:`law_params_dtype` record for every law (unused fields stay zero): the
   common header (:func:`record_header`) and the fields every registered class declares in
   :meth:`Controller.record_fields`;
   ``mem_prev``/``mem`` are the learning memory of the previous and current trial on the time
   grid (rows = steps), ``state`` what a law carries from step to step and trial to trial,
   ``W.ls`` scratch shared by ``law`` and ``commit`` of one step. ``up`` is the measured
   direction of the screw-driven joint and ``lam`` the plant's Lambda for it.
4. ``nom`` (a :func:`nominal_dtype` record) holds what the law's nominal model gives at the
   measured state, in nut coordinates (q1 = nut travel), filled by the engine as the class's
   :attr:`needs` asks: M(q) (:data:`NEED_MASS`), C(q, q') q' + G(q) (:data:`NEED_BIAS`),
   C(q, q') q'_d + G(q) (:data:`NEED_CORIOLIS_VD`), the base regressor Y_b(q, q', q''_d)
   (:data:`NEED_REGRESSOR`), or the regressor Y_c(q, q', q'_d) of C(q, q') q'_d + G(q) on its
   base parameters (:data:`NEED_PSI`, the psi of eq. (7) for any robot; the same field ``Y``).
   :func:`force_to_command_units` and :func:`mass_to_command_units` map them to the
   coordinate.
5. The Python class validates the gains, builds ``P`` (:meth:`Controller.law_params`) and owns
   the arrays; the engines (:mod:`pinilc.sim.engines`) never look inside a law. It declares
   its own settings (:attr:`Controller.settings`, the scenario's ``[controller.<name>]``
   table); the settings several laws share are declared once by the piece that owns them
   (:data:`PD_SETTINGS`, :data:`LEARNING_SETTINGS`, ...) in the scenario's ``[controller]``.
"""

from __future__ import annotations

import abc
import functools

import numpy as np

from pinilc import status
from pinilc.control.joint_friction import fill_friction_columns, friction_columns_of
from pinilc.errors import ModelError
from pinilc.jit import jit, jit_inline
from pinilc.records import Fields, Record, width
from pinilc.settings import NONNEG
from pinilc.settings import key as _key
from pinilc.validation import as_vector

#: status codes of a law (the one namespace, :mod:`pinilc.status`: the step passes them on)
LAW_OK = status.OK
LAW_FAILED = status.LAW_FAILED

#: what a law needs from its nominal model each step (bit flags; see the module docstring)
NEED_MASS = 1
NEED_BIAS = 2
NEED_CORIOLIS_VD = 4
NEED_REGRESSOR = 8
NEED_PSI = 16

def param_capacity(n: int) -> int:
    """The widest parameter vector a law record of per-joint width n holds: 10 inertial
    parameters per link bound every base-parameter set, and eq. (7)'s five. The records'
    shapes depend on the width only, so every law of every arm up to
    :data:`pinilc.records.WIDTH` joints runs on one compiled signature; the law's
    own width is the value ``P.p``."""
    return max(5, 10 * int(n))


#: the settings of the PD feedback every law shares (the scenario's [controller] table)
PD_SETTINGS = {
    "kp": _key((10.0, 10.0, 10.0), "joints", "diagonal of K_P, eq. (7) (§III.B: 10, 10, 10)",
              **NONNEG),
    "kd": _key((10.0, 10.0, 10.0), "joints", "diagonal of K_D, eq. (7) (§III.B: 10, 10, 10)",
              **NONNEG),
}
#: the settings of the P-type learning the feed-forward ILC laws share ([controller])
LEARNING_SETTINGS = {
    "ilc_position_gain": _key(
        (0.0, 0.0, 0.0), "joints", "P-type learning gain on e of the feed-forward ILC laws "
        "(baselines arimoto_ilc, p_ilc)", **NONNEG),
}


def record_header(fields: Fields, n: int, w: int, c: int) -> None:
    """The fields of every law record, first: ``kind``, ``n``, ``p``, ``tj``, ``nscale``,
    ``nradius`` (written by :meth:`Controller.law_params`)."""
    for name in ("kind",         # index of the law in pinilc.control.laws.LAWS
                 "n",            # number of joints
                 "p",            # the law's parameters: columns of psi / base parameters
                 "tj"):          # the screw-driven joint (0-based), -1 for none
        fields.add(name, "i8")
    fields.add("nscale", "f8")   # y_tj = nscale * x_tj of the nominal model's coordinate
    fields.add("nradius", "f8")  # the nominal screw radius r [m] (F = T / (r Lambda)); 0: none


def record_layout(controllers, n: int) -> Fields:
    """The law record's fields for the registry ``controllers`` (``{name: class}``) and per-joint
    width n: :func:`record_header`, then each class's :meth:`Controller.record_fields` in the
    registry's order, a field declared again kept once.

    Raises
    ------
    ModelError
        If two classes declare one field name with different types or shapes.
    """
    w = width(n)
    c = param_capacity(w)
    out = Fields()
    record_header(out, n, w, c)
    owner = {item[0]: "the record's header" for item in out.items}
    for cls in controllers.values():
        own = Fields()
        cls.record_fields(own, n, w, c)
        for item in own.items:
            name = item[0]
            logical = own.logical.get(name)
            if name in owner:
                first = next(x for x in out.items if x[0] == name)
                if first != item or out.logical.get(name) != logical:
                    raise ModelError(f"law {cls.name!r}", f"declares the law record's field "
                                     f"{name!r} as {item[1:]} where {owner[name]} declares "
                                     f"it as {first[1:]}; one name, one type and shape")
                continue
            out.items.append(item)
            if logical is not None:
                out.logical[name] = logical
            owner[name] = f"law {cls.name!r}"
    return out


#: the law registry ``{name: class}``, the default of :func:`law_params_dtype`: the very dict
#: :data:`pinilc.control.CONTROLLERS` (filled there, once)
REGISTRY: dict = {}


@functools.lru_cache(maxsize=64)
def _record_dtype(classes: tuple, n: int) -> np.dtype:
    return record_layout({cls.name: cls for cls in classes}, n).dtype()


def law_params_dtype(n: int, controllers=None) -> np.dtype:
    """Every law's settings as one NumPy record (fields a law does not use stay zero); numba
    reads its fields by name, and a record carries no reference counts. The fields are
    :func:`record_layout`'s for the registry ``controllers`` (default:
    :data:`pinilc.control.CONTROLLERS`). Per-joint fields are :func:`pinilc.records.width`
    wide and the parameter fields :func:`param_capacity` of that width, so every law of every
    arm up to ``WIDTH`` joints shares one layout; ``n`` and ``p`` say how many entries a law
    uses."""
    controllers = REGISTRY if controllers is None else controllers
    return _record_dtype(tuple(controllers.values()), int(n))


def nominal_dtype(n: int) -> np.dtype:
    """What the nominal model gives the law each step (nut coordinates): M, the bias b,
    c = C(q, q') q'_d + G, and the base regressor Y (n x p used of its
    :func:`param_capacity` columns)."""
    w = width(n)
    c = param_capacity(w)
    f = Fields()
    f.add("M", "f8", (n, n), (w, w)).add("b", "f8", (n,), (w,)).add("c", "f8", (n,), (w,))
    f.add("Y", "f8", (n, c), (w, c))
    return f.dtype()


def fill_record(dtype, fields: dict) -> Record:
    """A record of ``dtype`` with ``fields`` written; an array shorter than its field's
    (logical) part fills the leading entries (the rest stays zero)."""
    rec = Record(dtype)
    for key, value in fields.items():
        if not dtype[key].shape:
            rec.buffer[key][0] = value
            continue
        field = getattr(rec, key)
        value = np.asarray(value, dtype=field.dtype)
        if value.ndim == 0 or value.shape == field.shape:
            field[...] = value
        else:
            field[tuple(slice(0, k) for k in value.shape)] = value
    return rec


@jit
def command_gain(P, lam):
    """F / (u + d) of the nominal screw for Lambda ``lam``: 1 / (r Lambda), 1 without a screw."""
    if P.tj < 0 or P.nradius == 0.0:
        return 1.0
    return 1.0 / (P.nradius * lam)


@jit_inline
def regressor_rows(P, W, lam, nom, n, m, y):
    """The law's regressor, row-major n x m into ``y``: the nominal model's ``nom.Y`` in
    command units (row tj / (F / u)), then the joint friction columns of the measured velocity,
    if any (:mod:`pinilc.control.joint_friction`: the last of the m columns). Eq. (7)
    generalised's psi and the regressor ILC's Y_b."""
    g = command_gain(P, lam)
    mb = m - friction_columns_of(P.fric, n)
    for i in range(n):
        for j in range(mb):
            v = nom.Y[i, j]
            y[i * m + j] = v / g if i == P.tj else v
    if P.fric != 0:
        fill_friction_columns(P, W.v, n, m, y)


@jit_inline
def affine_commit(tau0, K, s, gamma, w, sigma, n, u):
    """u = tau0 + K w + s o sigma + gamma sigma |w|_1 (the affine-plus-sign form)."""
    l1 = 0.0
    for j in range(n):
        l1 += abs(w[j])
    for i in range(n):
        acc = tau0[i]
        for j in range(n):
            acc += K[i, j] * w[j]
        u[i] = acc + s[i] * sigma[i] + gamma * sigma[i] * l1


@jit
def commit_memoryless(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """The commit of a law without learning memory: the affine-plus-sign command itself."""
    w, sigma, tau0, K, s, u = W.w, W.sigma, W.tau0, W.K, W.s, W.u
    affine_commit(tau0, K, s, gamma, w, sigma, P.n, u)


@jit_inline
def diagonal_gain(kd, n, K):
    """K = diag(kd)."""
    for i in range(n):
        for j in range(n):
            K[i, j] = kd[i] if i == j else 0.0


@jit_inline
def pd_feedback(P, W, n):
    """The PD part of a law, added to the feed-forward already in W.tau0: tau0 += Kp e,
    K = Kd, no switching terms (s = 0). The one definition PD and PD+ share."""
    for i in range(n):
        W.tau0[i] += P.kp[i] * W.e[i]
        W.s[i] = 0.0
    diagonal_gain(P.kd, n, W.K)


def allocated_floats(n_steps: int, width: int, state: int) -> int:
    """Floats :meth:`Controller.begin_experiment` allocates for a memory ``width`` per step and
    a ``state`` of that many floats (one float stands in for an empty array)."""
    rows = n_steps if width else 1
    return 2 * rows * max(1, width) + max(1, state)


def base_parameters_of(model):
    """The base parameters of the full joint-torque regressor of the nominal ``model``'s robot
    (:func:`pinilc.model.regressor.arm_base_parameters` on the paper's arm,
    :func:`~pinilc.model.regressor.robot_base_parameters` otherwise)."""
    from pinilc.model.regressor import arm_base_parameters, robot_base_parameters

    if hasattr(model.arm, "parameters"):
        return arm_base_parameters(model.arm)
    return robot_base_parameters(model.arm, "full")


def base_parameter_count(scenario) -> int:
    """The number of base parameters :func:`base_parameters_of` finds for the scenario's
    robot, without building its plant."""
    from pinilc.model.regressor import ARM_BASE_PARAMETER_LEADS, robot_base_parameters

    if scenario.paper_robot:
        return len(ARM_BASE_PARAMETER_LEADS)
    return robot_base_parameters(scenario.load_robot(), "full").rank


class Controller(abc.ABC):
    """Python side of a law: validated gains, the law's parameter record, the memory arrays.

    Subclasses set :attr:`name` (the registry name), :attr:`needs`, :attr:`memory_width`,
    :attr:`state_size`, implement :meth:`from_scenario` (and :meth:`memory_floats` when the
    memory depends on the robot) and override :meth:`_fill` to set their fields of the
    parameter record. The numba pair the step calls is ``law`` / ``commit`` of
    :attr:`law_module` (default: the module that defines the class), found there by
    :mod:`pinilc.control.laws`.
    """

    #: registry name (``controller`` key)
    name = "base"
    #: True if the law has switching terms (s or gamma may be non-zero)
    switching = False
    #: True if K is symmetric (needed by the sign-inclusion solver)
    symmetric_gain = True
    #: bit flags of the nominal-model quantities the law needs
    needs = 0
    #: learning-memory columns per time step (0: none)
    memory_width = 0
    #: floats of step-to-step state
    state_size = 0
    #: True if the memory is the theta of eq. (7) (recorded in the Trial)
    records_theta = False
    #: index of the law in the registry (``pinilc.control.CONTROLLERS``, set there)
    kind = -1
    #: the module holding this controller's numba ``law`` and ``commit`` (None: the class's)
    law_module = None
    #: True if the scenario's ``adaptation`` chooses this law's theta update (eq. (7))
    adapts_theta = False
    #: the psi provider the class always uses (eq. (7)'s forms; None: the scenario's ``psi``)
    psi_fixed = None
    #: columns of Pinocchio's joint-torque regressor the law uses (None: none)
    columns = None
    #: what a result's message says of the controller's set-up ("" : nothing)
    setup_note = ""
    #: True if the law has diagonal PD gains ``kp``, ``kd`` (the sampled controller's
    #: ``servo_bandwidth`` sets them)
    pd_gains = True
    #: the law's own settings, ``{key: pinilc.settings.key(...)}``: the scenario's
    #: ``[controller.<name>]`` table (read from the class itself, not inherited; a setting
    #: several laws share is declared by its shared piece in [controller])
    settings: dict = {}

    @classmethod
    def record_fields(cls, fields: Fields, n: int, w: int, c: int) -> None:
        """Declare the law record's fields this law writes (:func:`record_layout`), after the
        header: ``fields.add(name, kind, logical shape, physical shape)``, per-joint fields
        ``(n,)`` logical and ``(w,)`` physical, parameter fields of ``c`` entries. Here the
        PD gains ``kp``, ``kd``; a subclass adds its own after ``super().record_fields``."""
        fields.add("kp", "f8", (n,), (w,)).add("kd", "f8", (n,), (w,))

    @classmethod
    def extends_regressor(cls, scenario) -> bool:
        """True if the law has a regressor that ``friction_columns`` can extend
        (:mod:`pinilc.control.joint_friction`) under ``scenario``."""
        return False

    @classmethod
    @abc.abstractmethod
    def from_scenario(cls, scenario, model) -> Controller:
        """The controller with ``scenario``'s gains; ``model`` is the nominal
        :class:`~pinilc.model.plant.Plant` (for model-based laws)."""

    @classmethod
    def memory_floats(cls, n_steps: int, scenario) -> int:
        """Floats of ``mem_prev``, ``mem`` and ``state`` that :meth:`begin_experiment` allocates
        for an ``n_steps`` trial of ``scenario`` (here: the class's :attr:`memory_width` and
        :attr:`state_size`; a controller whose memory depends on the robot overrides it)."""
        return allocated_floats(n_steps, cls.memory_width, cls.state_size)

    @classmethod
    def failure_text(cls, value: float) -> str:
        """What a :data:`LAW_FAILED` of this law with ``value`` means, in words."""
        return f"the law {cls.name!r} refused the step (value {value})"

    n = 3

    #: memory columns after the law's own (the learned feedforward's f, e, e':
    #: :class:`pinilc.control.feedforward.LearnedFeedforward`, set by the trial set-up)
    extra_columns = 0

    def begin_experiment(self, n_steps: int, iterations: int) -> None:
        """Allocate the memory of a ``n_steps`` trial (theta_0 = 0; f_0 = 0), the law's
        :attr:`memory_width` columns and the :attr:`extra_columns` after them."""
        self.n_steps = n_steps
        # (allocated_floats counts these arrays)
        total = self.memory_width + self.extra_columns
        rows = n_steps if total else 1
        width = max(1, total)
        self.mem_prev = np.zeros((rows, width))
        self.mem = np.zeros((rows, width))
        self.state = np.zeros(max(1, self.state_size))

    def begin_trial(self, iteration: int) -> None:
        """Before each trial (1-based): last trial's memory becomes the previous one."""
        self.iteration = iteration
        if iteration > 1:
            self.mem_prev, self.mem = self.mem, self.mem_prev

    def end_trial(self) -> None:  # noqa: B027 (a hook: most laws do nothing here)
        """After each trial that ran to its end."""

    def memory(self):
        """The learning memory of the current trial on the time grid, or None."""
        return self.mem if self.memory_width else None

    #: number of base parameters of a regressor law (1 otherwise: the record's minimum)
    n_params = 1

    def law_params(self, plant):
        """The numba-side settings of this law (a :func:`law_params_dtype` record, see
        :class:`pinilc.sim.kernel.step.Record`) for the simulated ``plant`` (whose Lambdas the laws
        are given each step, as ``lam``)."""
        n = self.n
        fields = dict(kind=self.kind, n=n, tj=-1, nscale=1.0, nradius=0.0)
        model = getattr(self, "model", None)
        if model is not None:
            fields.update(tj=int(model.tj), nscale=float(model.scale),
                          nradius=float(model.radius) if model.transmission else 0.0)
        self._fill(fields, plant)
        p = max(1, int(self.n_params))
        if p > param_capacity(width(n)):
            raise ModelError(type(self).__name__, f"{p} parameters exceed the law record's "
                             f"{param_capacity(width(n))} for {n} joints")
        fields["p"] = p
        return fill_record(law_params_dtype(n), fields)

    def _set_pd_gains(self, kp, kd, n: int | None = None) -> None:
        """Kp, Kd diagonals (n numbers each; n = len(kp) unless given), validated; sets
        :attr:`n`."""
        n = int(np.size(kp)) if n is None else int(n)
        self.kp = [float(x) for x in as_vector("kp", kp, n)]
        self.kd = [float(x) for x in as_vector("kd", kd, n)]
        self.n = n

    def _fill(self, fields: dict, plant) -> None:
        fields["kp"] = self.kp
        fields["kd"] = self.kd


class GainController(Controller):
    """A memoryless law with diagonal Kp, Kd and, if it :attr:`needs` one, a nominal model."""

    def __init__(self, kp, kd, model=None):
        self._set_pd_gains(kp, kd)
        self.model = model

    @classmethod
    def from_scenario(cls, scenario, model):
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n),
                   model if cls.needs else None)


class FeedforwardILC(Controller):
    """A learning controller whose memory is one learned feed-forward per joint on the
    integration grid (the ILC laws that learn a command, not parameters): PD feedback plus
    v_i(t), the law :func:`feedforward_law`, the P-type learning gain ``Pg`` in its record
    (set :attr:`learning_gain`; the shared setting ``ilc_position_gain``)."""

    #: L_p per joint, the record's ``Pg`` (set by the subclass)
    learning_gain: list = []

    @classmethod
    def record_fields(cls, fields, n, w, c):
        """The PD gains and the P-type learning gain ``Pg`` (n per joint)."""
        super().record_fields(fields, n, w, c)
        fields.add("Pg", "f8", (n,), (w,))

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields["Pg"] = self.learning_gain

    @classmethod
    def memory_floats(cls, n_steps, scenario):
        """The previous and the current trial's feed-forward on the grid, one per joint."""
        return allocated_floats(n_steps, scenario.n_joints, cls.state_size)

    @property
    def memory_width(self):
        """One learned feed-forward per joint."""
        return self.n


@jit
def feedforward_law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """The law of a feed-forward ILC: tau0 = Kp e + v_i(t_k), K = Kd, no switching (v_i the
    previous trial's memory row k; the one definition of :class:`FeedforwardILC`'s laws)."""
    e, tau0, K, s = W.e, W.tau0, W.K, W.s
    n = P.n
    ff = mem_prev[k]
    for i in range(n):
        tau0[i] = P.kp[i] * e[i] + ff[i]
        s[i] = 0.0
    diagonal_gain(P.kd, n, K)
    return 0.0, LAW_OK, 0.0


@jit_inline
def feedforward_command(P, W, n):
    """u = tau0 + Kd w: the command of :func:`feedforward_law` at the step's solution w."""
    for j in range(n):
        W.u[j] = W.tau0[j] + P.kd[j] * W.w[j]


@jit_inline
def mass_in_command_units(Mx, n, tj, gain, scale, My):
    """M in the coordinate's command units, M_y = D_g^-1 M_x D_s^-1: row tj divided by the
    screw's F / u = ``gain``, column tj by y / x = ``scale`` (the one definition: the step and
    the model-based laws call it)."""
    for i in range(n):
        for j in range(n):
            d = 1.0
            if i == tj:
                d *= gain
            if j == tj:
                d *= scale
            My[i, j] = Mx[i, j] / d


@jit
def mass_to_command_units(P, lam, Mx, n, My):
    """M of the law's nominal model in command units (:func:`mass_in_command_units`)."""
    mass_in_command_units(Mx, n, P.tj, command_gain(P, lam), P.nscale, My)


@jit
def force_to_command_units(P, lam, fx, n, fy):
    """A generalised force in command units: entry tj / (F / u)."""
    g = command_gain(P, lam)
    for i in range(n):
        fy[i] = fx[i] / g if i == P.tj else fx[i]


__all__ = ["LAW_FAILED", "LAW_OK", "LEARNING_SETTINGS", "NEED_BIAS", "NEED_CORIOLIS_VD",
           "NEED_MASS", "NEED_PSI", "NEED_REGRESSOR", "PD_SETTINGS", "REGISTRY", "Controller",
           "FeedforwardILC", "GainController", "affine_commit", "allocated_floats",
           "base_parameter_count", "base_parameters_of", "command_gain", "commit_memoryless",
           "diagonal_gain", "feedforward_command", "feedforward_law", "fill_record",
           "force_to_command_units", "law_params_dtype", "mass_in_command_units",
           "mass_to_command_units", "nominal_dtype", "param_capacity", "pd_feedback",
           "record_header", "record_layout"]
