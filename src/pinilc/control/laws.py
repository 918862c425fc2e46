"""The numba dispatch over the laws, generated from the registry: one ``law`` and one
``commit`` for the step to call.

:data:`LAWS` orders the registry names of :data:`pinilc.control.CONTROLLERS`; a law's
``P.kind`` (a field of its parameter record) is its index here. :func:`law` / :func:`commit`
are written from the registry when this module is imported (:func:`dispatch_source`: one
branch per kind, to the ``law`` / ``commit`` of the class's :attr:`~pinilc.control.base.
Controller.law_module`) and compiled by numba like hand-written code. A kind outside the
registry makes :func:`law` return ``(0.0, UNKNOWN_LAW, kind)`` (:mod:`pinilc.status`), which
the step reports (:func:`failure_message`); nothing falls through to another law.

:func:`module_source` writes the same dispatch as a module's text, for every law or for one
(``only``: the other kinds are unknown laws there): :mod:`pinilc.sim.engines.codegen` compiles
an engine for one law from it.
"""

from __future__ import annotations

import importlib

from pinilc import status
from pinilc.control import CONTROLLERS
from pinilc.jit import jit

#: the laws, by ``P.kind``: the registry's order
LAWS = tuple(CONTROLLERS)

_LAW_ARGS = "P, k, W, up, lam, mem_prev, mem, state, nom"
_COMMIT_ARGS = "P, k, W, gamma, up, lam, mem_prev, mem, state, nom"


def law_module(cls):
    """The module holding ``cls``'s numba ``law`` and ``commit``."""
    return importlib.import_module(cls.law_module or cls.__module__)


def dispatch_source(controllers=None, only=None) -> tuple[str, dict]:
    """The source of :func:`law` and :func:`commit` for the registry ``controllers`` (default:
    :data:`~pinilc.control.CONTROLLERS`) and the globals it names (``law_<kind>``,
    ``commit_<kind>``). With ``only`` (a registry name) the source has that law's branch alone:
    every other kind is an unknown law."""
    controllers = CONTROLLERS if controllers is None else controllers
    if only is not None and only not in controllers:
        from pinilc.errors import InvalidParameterError

        raise InvalidParameterError("law", only, "one of " + ", ".join(controllers))
    names: dict = {"UNKNOWN_LAW": status.UNKNOWN_LAW}
    law_lines = [f"def law({_LAW_ARGS}):",
                 '    """The law of ``P.kind`` (see :mod:`pinilc.control.base`)."""',
                 "    kind = P.kind"]
    commit_lines = [f"def commit({_COMMIT_ARGS}):",
                    '    """The commit of ``P.kind``: the command into ``u``, the memory row '
                    '``k`` updated."""',
                    "    kind = P.kind"]
    for kind, (name, cls) in enumerate(controllers.items()):
        if only is not None and name != only:
            continue
        module = law_module(cls)
        names[f"law_{kind}"] = module.law
        names[f"commit_{kind}"] = module.commit
        law_lines += [f"    if kind == {kind}:  # {cls.name}",
                      f"        return law_{kind}({_LAW_ARGS})"]
        commit_lines += [f"    if kind == {kind}:  # {cls.name}",
                         f"        commit_{kind}({_COMMIT_ARGS})",
                         "        return"]
    law_lines.append("    return 0.0, UNKNOWN_LAW, float(kind)  # not a law of the registry")
    return "\n".join(law_lines + ["", ""] + commit_lines) + "\n", names


def module_source(only=None, controllers=None) -> str:
    """The text of a module holding :func:`law` and :func:`commit` (numba functions) for
    every law of ``controllers`` (default: the registry) or, with ``only``, for that law alone
    (:func:`dispatch_source`): each law's functions imported from its module by name."""
    controllers = CONTROLLERS if controllers is None else controllers
    source, names = dispatch_source(controllers, only)
    lines = ['"""The law dispatch of pinilc.control.laws, for '
             + ("every law" if only is None else f"the law {only!r} alone") + '."""', "",
             "from pinilc.jit import jit"]
    for kind, (name, cls) in enumerate(controllers.items()):
        if only is None or name == only:
            module = law_module(cls).__name__
            lines.append(f"from {module} import commit as commit_{kind}, law as law_{kind}")
    lines += ["", f"UNKNOWN_LAW = {int(names['UNKNOWN_LAW'])}", "", ""]
    return "\n".join(lines) + source.replace("\ndef ", "\n@jit\ndef ").replace(
        "def law(", "@jit\ndef law(", 1)


def _build():
    source, names = dispatch_source()
    scope = dict(names, __name__=__name__)
    exec(compile(source, "<pinilc.control.laws: generated from CONTROLLERS>", "exec"), scope)
    return jit(scope["law"]), jit(scope["commit"]), source


law, commit, SOURCE = _build()


def failure_message(kind: int, value: float) -> str:
    """What a :data:`~pinilc.control.base.LAW_FAILED` from :func:`law` means: the law's own
    text (:meth:`~pinilc.control.base.Controller.failure_text`), or the unknown kind."""
    kind = int(kind)
    if not 0 <= kind < len(LAWS):
        return (f"no law has kind {kind} (P.kind; the registry has 0..{len(LAWS) - 1}: "
                + ", ".join(LAWS) + ")")
    return CONTROLLERS[LAWS[kind]].failure_text(value)


__all__ = ["LAWS", "SOURCE", "commit", "dispatch_source", "failure_message", "law",
           "law_module", "module_source"]
