"""The scenario of an experiment: one frozen, validated dataclass of flat keys (paper §III).

A :class:`Scenario` holds every setting of one experiment: the controller and its gains
(eq. (7)), the trial length and integration step, the joint-1 coordinate, the disturbance
(eq. (6)), the arm (§III.B) and the screw-nut transmission (eqs. (3)-(4)). Its fields are the
keys declared in :mod:`pinilc.sim.scenario.tables`, one table class each; keys are FLAT, so an
override (``--set friction=0.19``) or a sweep grid names any key directly.

Construction validates: each key by its :class:`~pinilc.sim.scenario.keys.KeySpec`, then the
rules between keys (:mod:`pinilc.sim.scenario.rules`, :mod:`pinilc.sim.scenario.robot`). Every
rejection is a :class:`~pinilc.errors.ScenarioError` (a ``ValueError``) naming the key, the
value received and what is allowed, prefixed by the file or override it came from.

Examples
--------
>>> s = Scenario.paper().with_overrides(["friction=0.19", "kp=[5, 5, 5]", "coordinate=direct"])
>>> s.friction, s.kp, s.coordinate
(0.19, (5.0, 5.0, 5.0), 'direct')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from pinilc.errors import ScenarioError
from pinilc.model.parameters import ArmParameters
from pinilc.model.screw import ScrewNut
from pinilc.sim.scenario import robot as _robot
from pinilc.sim.scenario import rules
from pinilc.sim.scenario.keys import ROLES
from pinilc.sim.scenario.robot import resolve_paths
from pinilc.sim.scenario.tables import LAW_TABLES, SCENARIO_KEYS, TABLE_CLASSES
from pinilc.sim.scenario.toml import (
    TABLES,
    flatten,
    parse_override,
    read_toml,
    toml_value,
    unknown_key,
)
from pinilc.sim.scenario.toml import context as _prefix


# The tables are listed last to first: a dataclass orders inherited fields from the last base,
# so the keys come in the order of TABLE_CLASSES ([experiment] first).
@dataclass(frozen=True)
class Scenario(*reversed(TABLE_CLASSES.values())):
    """Every setting of one experiment, validated on construction (paper §III).

    The defaults are the paper's experiment (§III.B); :data:`SCENARIO_KEYS` documents each
    field (type, unit, allowed values). Vectors are stored as tuples of floats, numbers as
    Python floats/ints, a relative ``trajectory`` file or URDF ``robot`` as an absolute path, so
    a scenario is hashable and compares by value.

    Raises
    ------
    ScenarioError
        On construction, for a value of the wrong type, out of range, or inconsistent with
        another key (``dt`` not dividing ``duration``, ``1/output_rate`` not a multiple of ``dt``,
        fewer than 2 output samples, a screw that jams, a key that does not apply).
    """

    def __post_init__(self):
        for spec in SCENARIO_KEYS.values():
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))
        for key, path in _robot.absolute_paths(self).items():
            object.__setattr__(self, key, path)
        rules.check_steps(self)
        rules.check_models(self)
        rules.check_extensions(self)
        _robot.check_robot(self)
        rules.check_mismatch(self)
        rules.check_applies(self)

    # ------------------------------------------------------------ constructors
    @classmethod
    def paper(cls) -> Scenario:
        """The paper's experiment (§III.B); equal to the shipped ``data/paper.toml``."""
        return cls()

    @classmethod
    def from_dict(cls, data: Mapping, *, context: str = "", folder=None) -> Scenario:
        """Build from a flat or table-grouped mapping (as TOML gives).

        Parameters
        ----------
        data : Mapping
            ``{key: value}`` and/or ``{table: {key: value}}``; missing keys take defaults.
        context : str
            Prefix of error messages (e.g. the file name).
        folder : str or os.PathLike, optional
            The folder a relative ``trajectory`` file or URDF ``robot`` path is taken from (that
            of the scenario file); default: the working directory.

        Raises
        ------
        ScenarioError
            Unknown key or table (with a "did you mean" suggestion), a key in the wrong table or
            twice, or any validation error of the constructor.
        """
        with _prefix(context):
            origin: dict = {}
            flat = flatten(data, origin)
            if folder is not None:
                flat = resolve_paths(flat, folder)
            scenario = cls(**flat)
            rules.check_law_tables(scenario, origin)
            return scenario

    @classmethod
    def from_toml(cls, path) -> Scenario:
        """Load a scenario file; errors name the file.

        Parameters
        ----------
        path : str or os.PathLike
            A TOML file of flat keys, optionally grouped in the tables of :data:`TABLES`. A
            relative ``trajectory`` file or URDF ``robot`` path in it is taken from the file's
            folder.
        """
        p = Path(path)
        try:
            text = p.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError("path", str(p), f"a readable UTF-8 TOML file ({e})") from e
        return cls.from_toml_string(text, source=str(p), folder=p.parent)

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>", folder=None) -> Scenario:
        """Parse TOML text (as written by :meth:`to_toml`); ``source`` names it in errors,
        ``folder`` is where its relative paths are taken from (see :meth:`from_dict`)."""
        return cls.from_dict(read_toml(text, source), context=source, folder=folder)

    # ---------------------------------------------------------------- variants
    def replace(self, **changes) -> Scenario:
        """A copy with some keys changed (validated); unknown keys raise ScenarioError."""
        for key in changes:
            if key not in SCENARIO_KEYS:
                raise unknown_key(key, changes[key])
        return dataclasses.replace(self, **changes)

    def with_overrides(self, overrides) -> Scenario:
        """A copy with ``"key=value"`` overrides applied in order (the last one of a key wins).

        The value is parsed as a TOML value (``kp=[5, 5, 5]``, ``friction=0.19``, ``seed=3``,
        ``name="a b"``); a value that is not valid TOML is taken as a bare string
        (``coordinate=direct``). ``none`` (or ``null``) resets an optional key
        (``lambda_up=none``). A key may carry its table, ``screw.friction=0.19``.

        Parameters
        ----------
        overrides : str or iterable of str
            The overrides.

        Raises
        ------
        ScenarioError
            Naming the override, the key, the value and what is allowed.
        """
        if isinstance(overrides, str):
            overrides = [overrides]
        changes, source, origin = {}, {}, {}
        for text in overrides:
            law_table: dict = {}
            with _prefix(f"override {text!r}"):
                key, value = parse_override(text, law_table)
            changes[key] = value
            source[key] = text
            origin.pop(key, None)  # the last override of a key decides its table
            origin.update(law_table)
        try:
            out = self.replace(**changes)
            rules.check_law_tables(out, origin)
            return out
        except ScenarioError as e:
            # Name the override that set the rejected key (or all of them for a combination).
            where = (f"override {source[e.name]!r}" if e.name in source else
                     "overrides " + ", ".join(repr(t) for t in overrides))
            raise ScenarioError(e.name, e.value, e.allowed, where) from e

    # ---------------------------------------------------------------- exports
    def to_dict(self) -> dict:
        """Flat ``{key: value}`` of plain Python values (vectors as lists, unset as None)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in ((k, getattr(self, k)) for k in SCENARIO_KEYS)}

    def role_values(self, role: str) -> dict:
        """``{key: value}`` (plain values, as :meth:`to_dict`) of the keys whose
        :attr:`~pinilc.sim.scenario.keys.KeySpec.role` is ``role``: ``"controller"`` (what the
        controller computes), ``"plant"`` (only the simulated plant) or ``"run"``."""
        if role not in ROLES:
            raise ScenarioError("role", role, "one of " + ", ".join(map(repr, ROLES)))
        flat = self.to_dict()
        return {k: flat[k] for k, spec in SCENARIO_KEYS.items() if spec.role == role}

    def to_toml(self) -> str:
        """TOML text grouped in tables, one commented line per key; :meth:`from_toml` reads it
        back to an equal scenario. Unset optional keys are written as comments. A law's own
        keys are in its table ``[controller.<law>]``; one of another law than the
        controller's set away from its default (which that table would refuse) is written as
        a flat key before the tables."""
        lines = [f"# pinilc scenario {self.name!r}; "
                 "keys documented by pinilc.sim.scenario.describe_keys()"]
        head, tables = [], []

        def line(spec, value):
            unit = f" [{spec.unit}]" if spec.unit else ""
            if value is None:
                return f"# {spec.name} = (unset: {spec.none_means}){unit}"
            return f"{spec.name} = {toml_value(value)}  #{unit} {spec.range_text}"

        for table in TABLES:
            tables += ["", f"[{table}]"]
            law = LAW_TABLES.get(table)
            for spec in SCENARIO_KEYS.values():
                if spec.table != table:
                    continue
                value = getattr(self, spec.name)
                if law is not None and law != self.controller and value != spec.default:
                    head.append(line(spec, value) + f" (a setting of the law {law!r})")
                else:
                    tables.append(line(spec, value))
        if head:
            lines += ["# settings of other laws than the controller's (flat keys)"] + head
        return "\n".join(lines + tables) + "\n"

    # --------------------------------------------------------- derived objects
    def arm_parameters(self) -> ArmParameters:
        """The arm's masses and lengths (§III.B) as
        :class:`~pinilc.model.parameters.ArmParameters`."""
        return ArmParameters(m1=self.m1, m2=self.m2, m3=self.m3, l1=self.l1, l2=self.l2,
                             g=self.g)

    def screw(self) -> ScrewNut:
        """The screw-nut transmission (eqs. (3)-(4)) as
        :class:`~pinilc.model.screw.ScrewNut`."""
        return ScrewNut(pitch=self.pitch, radius=self.radius, thread_angle=self.thread_angle,
                        friction=self.friction, lead_angle_mode=self.lead_angle_mode)

    @property
    def mismatched(self) -> bool:
        """True when the simulated plant differs from the nominal model (``plant_*_scale``
        away from 1, or what only the plant has: :attr:`plant_only`)."""
        return (any(x != 1.0 for x in self.plant_mass_scale)
                or self.plant_length_scale != (1.0, 1.0) or self.plant_friction_scale != 1.0
                or bool(self.plant_only))

    @property
    def plant_only(self) -> tuple[str, ...]:
        """The keys of what only the simulated plant has, set away from zero
        (``plant_damping``, ``plant_coulomb``, ``plant_payload_mass``; the payload's
        ``plant_payload_com`` counts with its mass): the nominal model has none of them. Each
        is a key of role ``"plant"`` (:func:`~pinilc.sim.scenario.keys.role_of`), as every
        ``plant_*`` key is."""
        keys = [k for k in ("plant_damping", "plant_coulomb") if any(getattr(self, k))]
        if self.plant_payload_mass > 0.0:
            keys.append("plant_payload_mass")
        return tuple(keys)

    # ------------------------------------------------------------ the robot
    @property
    def paper_robot(self) -> bool:
        """True for the paper's arm (``robot = "paper"``, built from the [arm] keys)."""
        return self.robot == "paper"

    def load_robot(self):
        """The nominal :class:`~pinilc.model.robot.Robot` (the paper's :class:`Arm` from the
        [arm] keys; another robot from its URDF, cached)."""
        if self.paper_robot:
            from pinilc.model.arm import Arm

            return Arm.from_parameters(self.arm_parameters())
        from pinilc.model.robots import load_robot

        return load_robot(self.robot, lock=self.lock, g=self.g)

    @property
    def n_joints(self) -> int:
        """Degrees of freedom of the robot."""
        return 3 if self.paper_robot else self.load_robot().n

    @property
    def screw_index(self) -> int:
        """The screw-driven joint (0-based), -1 for none."""
        if self.screw_joint is not None:
            return self.screw_joint
        return 0 if self.paper_robot else -1

    @property
    def psi_form(self) -> str:
        """'paper' or 'regressor' (``psi = "auto"`` resolved)."""
        if self.psi != "auto":
            return self.psi
        return "paper" if self.paper_robot else "regressor"

    def desired_motion(self, plant):
        """The desired motion q_d(t) in ``plant``'s coordinates (key ``trajectory``,
        :func:`pinilc.sim.trajectories.motion.trajectory_of`): what a law that needs it before the
        trials (the regressor ILC's gain) is given through the scenario."""
        from pinilc.sim.trajectories.motion import trajectory_of

        return trajectory_of(self, plant)

    @property
    def trajectory_form(self) -> str:
        """'paper', 'sine', 'exciting' or a file path (``trajectory = "auto"`` resolved)."""
        if self.trajectory != "auto":
            return self.trajectory
        return "paper" if self.paper_robot else "sine"

    def per_joint(self, key: str, n: int | None = None) -> tuple[float, ...]:
        """The value of a per-joint (or per-entry) key for ``n`` joints (default: the robot's).

        ``n`` numbers are used as given; one number applies to every joint, and so does the
        key's default (the paper's, e.g. kp = [10, 10, 10]: the same number for every joint).

        Raises
        ------
        ScenarioError
            Naming the key, its value and how many numbers the robot needs.
        """
        n = self.n_joints if n is None else int(n)
        return self.per_entry(key, n, f"one per joint of robot {self.robot!r}")

    def per_entry(self, key: str, count: int, what: str = "") -> tuple[float, ...]:
        """A list key resolved to ``count`` numbers (as :meth:`per_joint`); ``what`` says what
        the entries are, for the error."""
        value = getattr(self, key)
        if len(value) == count:
            return tuple(value)
        default = SCENARIO_KEYS[key].default
        if len(value) == 1 or (tuple(value) == tuple(default) and len(value) >= 1
                               and all(x == value[0] for x in value)):
            return (value[0],) * count
        what = f" ({what})" if what else ""
        raise ScenarioError(key, list(value), f"{count} numbers{what} or one number for all")

    def gears(self) -> dict:
        """``{joint index: Gear}`` of the joints with gear_ratio > 0."""
        from pinilc.model.gear import Gear

        n = self.n_joints
        ratio = self.per_joint("gear_ratio", n)
        if not any(r > 0 for r in ratio):
            return {}
        inertia, coulomb, viscous, eta_f, eta_b = (self.per_joint(k, n) for k in (
            "gear_rotor_inertia", "gear_coulomb", "gear_viscous", "gear_efficiency_forward",
            "gear_efficiency_backward"))
        return {j: Gear(ratio[j], inertia[j], coulomb[j], viscous[j], eta_f[j], eta_b[j])
                for j in range(n) if ratio[j] > 0}

    def plant_arm_parameters(self) -> ArmParameters:
        """The simulated plant's masses and lengths: the arm's times ``plant_mass_scale`` and
        ``plant_length_scale`` (equal to :meth:`arm_parameters` by default)."""
        if not self.mismatched:
            return self.arm_parameters()
        s, ls = self.per_joint("plant_mass_scale", 3), self.plant_length_scale
        return ArmParameters(m1=self.m1 * s[0], m2=self.m2 * s[1], m3=self.m3 * s[2],
                             l1=self.l1 * ls[0], l2=self.l2 * ls[1], g=self.g)

    def plant_screw(self) -> ScrewNut:
        """The simulated plant's screw: friction times ``plant_friction_scale``."""
        if self.plant_friction_scale == 1.0:
            return self.screw()
        return ScrewNut(pitch=self.pitch, radius=self.radius, thread_angle=self.thread_angle,
                        friction=self.friction * self.plant_friction_scale,
                        lead_angle_mode=self.lead_angle_mode)

    def lambdas(self) -> tuple[float, float]:
        """(Lambda_u, Lambda_d) [-] used in eq. (3), T = F r Lambda.

        Each is the override (``lambda_up`` / ``lambda_down``) if set, else eq. (4) evaluated on
        :meth:`screw`. ``lambda_convention = "paper"`` returns Lambda_d positive, as the paper
        quotes it (0.1046); ``"signed"`` returns eq. (4) literally (negative for a self-locking
        screw), and a ``lambda_down`` override (given positive) is then negated.
        """
        screw = None
        if self.lambda_up is None or self.lambda_down is None:
            screw = self.screw()
        up = self.lambda_up if self.lambda_up is not None else screw.lambda_up
        down = self.lambda_down if self.lambda_down is not None else screw.lambda_down
        if self.lambda_convention == "signed":
            down = -down
        return up, down

    # ------------------------------------------------------------ step counts
    @property
    def n_steps(self) -> int:
        """Integration steps per trial, duration / dt [-]."""
        return round(self.duration / self.dt)

    @property
    def output_stride(self) -> int:
        """Integration steps per stored sample, 1 / (output_rate dt) [-]."""
        return round(1.0 / (self.output_rate * self.dt))


__all__ = ["SCENARIO_KEYS", "Scenario"]
