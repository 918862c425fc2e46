"""What the engines compile, and its digest: part of the key of every engine module.

The driver (:mod:`pinilc.sim.engines.kernel`) compiles the numba functions of the modules of
:data:`KERNEL_SOURCES` (:func:`kernel_sources`: the import closure of :data:`KERNEL_ROOTS` that
defines numba functions), the law dispatch and the modules of the registered laws
(:func:`law_sources`). :func:`sources_digest` hashes each in its :func:`normalised_source` form
(the syntax tree without docstrings), so an edit of a docstring or a comment keeps the key
(:func:`pinilc.sim.engines.codegen.engine_key`) and a change the compiler sees changes it.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
from pathlib import Path

from pinilc.errors import ModelError

#: where the driver's compiled code starts: the template, the Pinocchio block's callback module,
#: the native engine's dynamics and the module the generated block imports
KERNEL_ROOTS = ("pinilc.sim.engines.kernel", "pinilc.sim.engines.pinocchio",
                "pinilc.sim.engines.native", "pinilc.model.polarisation", "pinilc.status",
                "pinilc.sim.kernel.work")
# (pinilc.status: its codes are folded into the compiled code as constants; pinilc.sim.kernel.work:
# the records' layouts. Neither defines a numba function, so the closure's rule would miss
# them.)


def kernel_sources(roots=KERNEL_ROOTS) -> tuple[str, ...]:
    """The pinilc modules in the import closure of ``roots`` (read from their source, nothing
    imported) that define numba functions (import :mod:`pinilc.jit`), with ``pinilc.jit`` and
    the roots (the template aside): every source the driver compiles, sorted."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo.extend(_pinilc_imports(name))
    keep = {name for name in seen if "pinilc.jit" in _pinilc_imports(name)}
    keep |= {"pinilc.jit"} | set(roots)
    keep.discard("pinilc.sim.engines.kernel")  # the driver: its text is the module's text
    return tuple(sorted(keep))


def _pinilc_imports(name: str) -> set[str]:
    """The pinilc modules (and packages) module ``name`` imports anywhere in its source."""
    import ast

    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:  # pragma: no cover - a broken installation
        raise ModelError(name, "its source file is not found (needed for the engine cache key)")
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    package = name if spec.submodule_search_locations else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parent = ".".join(parts[:len(parts) - node.level + 1])
                base = f"{parent}.{base}" if base else parent
            out.add(base)
            for a in node.names:  # ``from pinilc.control import laws`` names a module
                sub = f"{base}.{a.name}"
                if base.startswith("pinilc") and _is_module(base) and _is_module(sub):
                    out.add(sub)
    return {m for m in out if m == "pinilc" or m.startswith("pinilc.")}


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


#: every module whose numba functions the driver compiles (part of the cache key): derived
#: from the imports, :func:`kernel_sources`
KERNEL_SOURCES = kernel_sources()


def normalised_source(text: str) -> str:
    """Python source as its syntax tree without docstrings (what the cache key hashes).

    Comments, blank lines and line breaks are not in the tree; docstrings (the first string
    statement of a module, class or function) are removed. Any change a compiler sees (a
    constant, a name, an operator) changes the result.

    Raises
    ------
    ModelError
        If ``text`` is not valid Python.
    """
    try:
        tree = ast.parse(text)
    except SyntaxError as e:
        raise ModelError("engine cache key", f"a source is not valid Python ({e})") from e
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)


def _source_text(name: str) -> str:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:  # pragma: no cover - a broken installation
        raise ModelError(name, "its source file is not found (needed for the engine cache key)")
    return Path(spec.origin).read_text(encoding="utf-8")


def _digest(text: str) -> bytes:
    return hashlib.sha256(normalised_source(text).encode("utf-8")).digest()


def sources_digest(sources: dict[str, str] | None = None) -> bytes:
    """The SHA-256 over every compiled source (``{module name: source text}``; default: the
    installed files of :data:`KERNEL_SOURCES` and :func:`law_sources`), each in its
    :func:`normalised_source` form."""
    if sources is None:
        sources = {name: _source_text(name) for name in KERNEL_SOURCES}
        sources.update(law_sources())
    h = hashlib.sha256()
    for name in sorted(sources):
        h.update(name.encode("utf-8"))
        h.update(_digest(sources[name]))
    return h.digest()


def law_sources() -> dict[str, str]:
    """The law dispatch the step calls, generated from the registry (``pinilc.control.laws``'s
    ``SOURCE``), and the source of every registered law's module, a law of another package
    (entry point ``pinilc.laws``) too: part of the key, so a law added or changed rebuilds."""
    from pinilc.control import CONTROLLERS, laws

    out = {"pinilc.control.laws:SOURCE": laws.SOURCE}
    for cls in CONTROLLERS.values():
        name = cls.law_module or cls.__module__
        out[name] = _source_text(name)
    return out


__all__ = ["KERNEL_ROOTS", "KERNEL_SOURCES", "kernel_sources", "law_sources",
           "normalised_source", "sources_digest"]
