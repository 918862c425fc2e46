"""The engines and the one policy that picks one.

Both engines are the same compiled trial driver (:mod:`pinilc.sim.engines.kernel`) over the same
step (:mod:`pinilc.sim.kernel.step`) and laws (:mod:`pinilc.control`); they differ only in where
M(q) and the bias come from (:mod:`pinilc.sim.engines.codegen`):

``compiled``
    code generated from the SymPy model (:mod:`pinilc.model.symbolic`), evaluated inside the
    compiled loop: the fastest. It needs the arm as :class:`~pinilc.model.parameters.
    ArmParameters` (the rods the derivation models).
``pinocchio``
    Pinocchio's CRBA and ``nonLinearEffects`` (and the nominal model's terms), called back from
    the compiled loop once per step: any arm Pinocchio loads.
``native``
    the same terms computed inside the compiled loop (:mod:`pinilc.sim.engines.native`, the
    rigid-body algorithms of :mod:`pinilc.model.chain` on tables read once from the Pinocchio
    models): any arm pinilc loads, no Python call per step. Chosen only when named.

:func:`select_engine` is the one place that decides which runs (used by
:func:`pinilc.sim.simulate.run_experiment`, hence by reproduce, the studies, sweeps and the CLI).
"""

from __future__ import annotations

from pinilc.errors import InvalidParameterError

#: the engines a scenario may name (key ``engine``); "auto" is :func:`select_engine`'s choice
ENGINES = ("auto", "pinocchio", "compiled", "native")


def compiled_refusal(scenario, plant=None, nominal=None) -> str | None:
    """Why the compiled engine cannot run ``scenario`` (None if it can).

    Every controller and every scenario key is covered. What it cannot run: a plant or nominal
    model whose arm was read from a URDF file (``Arm.from_urdf``): the generated dynamics are
    the SymPy derivation of :class:`~pinilc.model.parameters.ArmParameters`' uniform rods, and a
    file may describe other inertias; a plant with joint friction or a payload (gears, or what
    only the plant has: ``plant_damping``, ``plant_coulomb``, ``plant_payload_mass``), which the
    generated dynamics do not hold.

    Without a ``plant`` the scenario's own true plant is meant (its plant-only keys decide);
    with one, that plant's friction and payload decide, so a controller that is given its
    nominal model as its plant (:class:`pinilc.ServoController`) picks the same engine with
    and without the plant-only keys.
    """
    if not scenario.paper_robot:
        return (f"robot {scenario.robot!r} is not the paper's arm; the compiled engine's "
                "dynamics are generated from ArmParameters (uniform rods), so it runs on "
                "engine = 'pinocchio'")
    for label, p in (("plant", plant), ("nominal", nominal)):
        if p is not None and getattr(p.arm, "urdf_path", None) is not None:
            return (f"the {label} arm comes from the URDF file {p.arm.urdf_path}; the compiled "
                    "engine's dynamics are generated from ArmParameters (uniform rods), so it "
                    "runs on engine = 'pinocchio'")
        if p is not None and getattr(p, "gears", None):
            return (f"the {label} has gears (armature, friction and efficiency are not in the "
                    "generated dynamics), so it runs on engine = 'pinocchio'")
    if plant is None:
        keys = list(scenario.plant_only)
    else:
        import numpy as np  # here: the CLI imports the registry at its start

        keys = [key for key, has in (("plant_damping", np.any(plant.extra_viscous)),
                                     ("plant_coulomb", np.any(plant.extra_coulomb)),
                                     ("plant_payload_mass", plant.payload is not None)) if has]
        if not keys and plant.has_friction:
            keys = ["joint friction"]
    if keys:
        return (f"the plant has {', '.join(keys)} (joint friction and a payload are not in "
                "the generated dynamics), so it runs on engine = 'pinocchio'")
    return None


def select_engine(scenario, plant=None, nominal=None) -> str:
    """The engine that runs ``scenario`` (with these plant and nominal models, if given).

    ``engine = "pinocchio"`` and ``"native"`` are taken as given. ``"compiled"`` is taken as
    given too, and is an error (:class:`~pinilc.errors.InvalidParameterError`, with
    :func:`compiled_refusal`'s reason) where the compiled engine cannot run it. ``"auto"`` (the
    default) is the fastest engine that can: the compiled one unless :func:`compiled_refusal`
    objects (never the native one). Nothing is tried and caught: a failure of the compiled
    engine reaches the user.
    """
    engine = scenario.engine
    if engine not in ENGINES:
        raise InvalidParameterError("engine", engine, ", ".join(ENGINES))
    if engine in ("pinocchio", "native"):
        return engine
    why = compiled_refusal(scenario, plant, nominal)
    if why is None:
        return "compiled"
    if engine == "compiled":
        raise InvalidParameterError("engine", engine, "'auto' or 'pinocchio' here: " + why)
    return "pinocchio"


__all__ = ["ENGINES", "compiled_refusal", "select_engine"]
