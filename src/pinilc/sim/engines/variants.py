"""Engine variants: one law, its settings folded (:func:`pinilc.sim.engines.codegen.load_engine`
with ``law`` and ``folds``; opt-in, :mod:`pinilc.sim.setup`).

``load_engine(engine, law=name, folds=...)`` loads the *variant* of the engine for one law of
the registry: the law dispatch it compiles
(:func:`pinilc.control.laws.module_source` with ``only``, a module ``pinilc_law_<law>_<hash>``)
has that law's branch alone, and a record whose ``P.kind`` is another law gets
``UNKNOWN_LAW``. The step's modules that reach the dispatch or read a setting it folds
(:data:`LAW_CALLERS`) are written beside it with their imports of the dispatch and of each
other redirected to the copies (:func:`variant_sources`), and each ``S.<field>`` of ``folds``
(:data:`FOLDABLE`) reading a module constant, so that numba prunes the branches a run cannot
take (and does not compile the solvers only they call); the engine module's import of the step
is redirected the same way. Every copy ends with the digest of every compiled source and is
named by the hash of its text, and the engine module's key covers its text (which names the
copies) and every compiled source, so each variant is cached under its own key. The copies
that do not reach the dispatch (the solvers) and the dispatch itself are cached by numba
function by function, so a variant of another law with the same folds loads the solvers.
``load_engine(engine)`` (no law) is the engine for every law, nothing folded: the driver's text
with the engine's line alone; ``load_engine(engine, folds=...)`` (no law) is every law's dispatch
with the step's copies folding ``folds`` (named ``<engine>/every_law/<letters>``, opt-in: no
set-up picks it).
"""

from __future__ import annotations

import ast
import hashlib

from pinilc.errors import InvalidParameterError, ModelError
from pinilc.sim.engines.sources import (
    _pinilc_imports,
    _source_text,
    normalised_source,
    sources_digest,
)

#: the law dispatch the driver compiles
LAWS_MODULE = "pinilc.control.laws"
#: the modules of the step a variant compiles copies of, in import order (each imports only
#: the dispatch and those before it): the ones that call the law dispatch (directly or through
#: each other) and the ones that read a folded setting (:data:`FOLDABLE`)
LAW_CALLERS = ("pinilc.sim.kernel.inclusion", "pinilc.sim.kernel.implicit",
               "pinilc.sim.kernel.step", "pinilc.sim.kernel.servo")
#: the settings fields (:func:`pinilc.sim.kernel.work.settings_dtype`, booleans) a variant may fold
#: into constants, with their letters in a variant's name (upper case: True): in the copies of
#: :data:`LAW_CALLERS` every ``S.<field>`` reads a module constant instead, so numba prunes
#: the branches not taken before it types them (the solvers they call are not compiled)
FOLDABLE = {"implicit": "i", "use_tanh": "t", "switching": "s", "symmetric": "y",
            "limited": "l"}


def redirect_imports(text: str, renames: dict[str, str]) -> str:
    """``text`` with its module-level imports of the modules in ``renames`` (``{pinilc module:
    generated module}``) importing the generated ones instead; every other line as it was.

    ``from a import b`` where ``a`` is renamed imports from the new module; where ``a.b`` is
    renamed, ``b`` becomes ``import <new> as b`` (the other names of the line stay).

    Raises
    ------
    ModelError
        If ``text`` imports a renamed module in a form not covered (``import a.b``).
    """
    tree = ast.parse(text)
    lines = text.split("\n")
    edits = []
    for node in tree.body:
        if isinstance(node, ast.Import):
            if any(a.name in renames for a in node.names):
                raise ModelError("engine variant", f"line {node.lineno}: write the import of "
                                 "a step module as 'from ... import ...'")
            continue
        if not isinstance(node, ast.ImportFrom) or node.level or node.module is None:
            continue
        base = node.module
        names = [(a.name, a.asname) for a in node.names]
        if base in renames:
            new = ["from " + renames[base] + " import " + ", ".join(
                n if a is None else f"{n} as {a}" for n, a in names)]
        else:
            moved = [(n, a) for n, a in names if f"{base}.{n}" in renames]
            if not moved:
                continue
            kept = [(n, a) for n, a in names if (n, a) not in moved]
            new = ["from " + base + " import " + ", ".join(
                n if a is None else f"{n} as {a}" for n, a in kept)] if kept else []
            new += [f"import {renames[f'{base}.{n}']} as {a or n}" for n, a in moved]
        comment = lines[node.end_lineno - 1].partition("#")[2]
        if comment and new:
            new[-1] += "  #" + comment
        edits.append((node.lineno - 1, node.end_lineno, new))
    for start, end, new in sorted(edits, reverse=True):
        lines[start:end] = new
    return "\n".join(lines)


def _short_hash(text: str) -> str:
    return hashlib.sha256(normalised_source(text).encode("utf-8")).hexdigest()[:12]


#: a variant's name in place of the law's for the dispatch of every law (``law`` None, settings
#: folded)
EVERY_LAW = "every_law"


def law_tag(law: str) -> str:
    """A law's name as it appears in file names (letters, digits and ``_``)."""
    return "".join(c if c.isalnum() or c == "_" else "_" for c in law)


def _folds(folds) -> tuple[tuple[str, bool], ...]:
    """``folds`` (a mapping or pairs of :data:`FOLDABLE` fields and values) in a canonical
    order."""
    items = dict(folds or {})
    unknown = sorted(set(items) - set(FOLDABLE))
    if unknown:
        raise InvalidParameterError("folds", unknown, "fields of " + ", ".join(FOLDABLE))
    return tuple((f, bool(items[f])) for f in FOLDABLE if f in items)


def fold_tag(folds) -> str:
    """The letters of ``folds`` (:data:`FOLDABLE`; upper case: True), '' for none."""
    return "".join(FOLDABLE[f].upper() if v else FOLDABLE[f] for f, v in _folds(folds))


def fold_settings(text: str, folds) -> str:
    """``text`` with every ``S.<field>`` of ``folds`` reading the module constant
    ``FOLD_<field>`` (defined at its end)."""
    folds = _folds(folds)
    if not folds:
        return text
    import re

    for field, _ in folds:
        text = re.sub(rf"\bS\.{field}\b", f"FOLD_{field}", text)
    tree = ast.parse(text)
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr in FOLDABLE
                and isinstance(node.ctx, ast.Store)):  # pragma: no cover - never written
            raise ModelError("engine variant", f"line {node.lineno} writes a setting")
    lines = ["", "", "# the settings this variant folds (pinilc.sim.engines.variants)"]
    lines += [f"FOLD_{field} = {value}" for field, value in folds]
    return text.rstrip("\n") + "\n" + "\n".join(lines) + "\n"


def cached_jit_line() -> str:
    """The assignment of :data:`pinilc.jit.jit` (its one statement of the step's compile
    options) with ``cache=True``: the decorator of a shared copy's numba functions."""
    tree = ast.parse(_source_text("pinilc.jit"))
    for node in tree.body:
        if (isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets]
                == ["jit"] and isinstance(node.value, ast.Call)):
            call = node.value
            call.keywords = [k for k in call.keywords if k.arg != "cache"]
            call.keywords.append(ast.keyword(arg="cache", value=ast.Constant(True)))
            return "jit = " + ast.unparse(call)
    raise ModelError("pinilc.jit", "has no 'jit = njit(...)' statement")  # pragma: no cover


def _cached_decorator(text: str) -> str:
    """``text`` with its ``jit`` (imported from :mod:`pinilc.jit`) numba's on-disk cached
    form (:func:`cached_jit_line`)."""
    tree = ast.parse(text)
    lines = text.split("\n")
    for node in tree.body:
        if (isinstance(node, ast.ImportFrom) and node.module == "pinilc.jit" and not node.level
                and any(a.name == "jit" and a.asname is None for a in node.names)):
            kept = [a.name if a.asname is None else f"{a.name} as {a.asname}"
                    for a in node.names if not (a.name == "jit" and a.asname is None)]
            new = [f"from pinilc.jit import {', '.join(kept)}"] if kept else []
            new += ["from numba import njit", cached_jit_line()]
            lines[node.lineno - 1:node.end_lineno] = new
            return "\n".join(lines)
    return text


def variant_sources(law: str, folds=None,
                    sources: dict[str, str] | None = None) -> tuple[dict[str, str], dict[str, str]]:
    """The generated modules of the variant for ``law`` (a registry name) with ``folds``
    (:data:`FOLDABLE` fields and their values), in import order, and the renames they make.

    Every module ends with ``SOURCES_KEY``, :func:`sources_digest` of ``sources``, and is
    named by the hash of its text, so a change to any compiled source names new modules. The
    copies that do not reach the dispatch (the solvers, :mod:`pinilc.sim.kernel.implicit`) are the
    same text for every law: their numba functions are cached on disk by numba
    (:func:`cached_jit_line`), so that the variants of other laws with the same folded
    settings load them instead of compiling them; the law's dispatch is cached the same way,
    for the law's variants with other settings.

    Returns
    -------
    (modules, renames)
        ``{generated module name: text}``: the law dispatch for ``law`` alone (every law's for
        ``law`` None), then the copies
        of :data:`LAW_CALLERS`, each importing the dispatch and the copies before it, with the
        settings of ``folds`` folded; and ``{pinilc module: generated module name}``.
    """
    from pinilc.control import laws

    tag = law_tag(law) if law is not None else EVERY_LAW
    stamp = f'\n\nSOURCES_KEY = "{sources_digest(sources).hex()[:32]}"\n'
    # the dispatch of one law, cached by numba: shared by the law's variants of other settings
    text = _cached_decorator(laws.module_source(only=law)).rstrip("\n") + stamp
    name = f"pinilc_law_{tag}_{_short_hash(text)}"
    modules = {name: text}
    renames = {LAWS_MODULE: name}
    bound = {LAWS_MODULE}  # the modules that reach the dispatch
    for caller in LAW_CALLERS:
        text = redirect_imports(_source_text(caller), renames)
        reach = _pinilc_imports(caller) & bound
        if reach:
            bound.add(caller)
        else:
            text = _cached_decorator(text)
        text = fold_settings(text, folds).rstrip("\n") + stamp
        short = caller.rpartition(".")[2]
        name = (f"pinilc_{short}_{tag}_{_short_hash(text)}" if reach
                else f"pinilc_{short}_{_short_hash(text)}")
        modules[name] = text
        renames[caller] = name
    return modules, renames


def variant_name(engine: str, law: str | None = None, folds=None) -> str:
    """The name of an engine's variant: ``engine``, or ``engine/law`` for one law's, with
    ``/<letters>`` of its folded settings (:func:`fold_tag`); ``engine/every_law/<letters>``
    for every law's with settings folded."""
    tag = fold_tag(folds)
    if law is None and not tag:
        return engine
    law = EVERY_LAW if law is None else law
    return f"{engine}/{law}/{tag}" if tag else f"{engine}/{law}"


__all__ = ["EVERY_LAW", "FOLDABLE", "LAWS_MODULE", "LAW_CALLERS", "cached_jit_line",
           "fold_settings", "fold_tag", "law_tag", "redirect_imports", "variant_name",
           "variant_sources"]
