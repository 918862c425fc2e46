"""Building the engines: the driver written out whole per engine, cached on disk.

An engine module is the text of :mod:`pinilc.sim.engines.kernel` (the trial driver: a short
loop over :mod:`pinilc.sim.kernel.step`) under a do-not-edit header, with one line of its own: the
line marked ``# engine: dynamics``, which imports ``dynamics`` (the plant's M(q) and bias, then
the nominal model's terms), ``nominal_dynamics`` (the nominal model's terms alone, on the sampled
controller's record) and ``ENGINE``:

``compiled``
    from a generated module, ``<cache>/pinilc_dynamics_<key>.py``: :func:`dynamics_source`
    prints, from the SymPy derivation (:func:`pinilc.model.symbolic.derive` and
    :func:`~pinilc.model.symbolic.derive_base_regressor`; no hand-typed dynamics),
    ``mass_matrix``, ``bias`` (C q' + G), ``coriolis`` (C(q, q') w), ``gravity`` and
    ``regressor`` (Y_b) with SymPy's Python printer (``math`` only, common subexpressions
    shared), and the ``nominal_dynamics`` and ``dynamics`` functions that evaluate them inside
    the compiled loop (``dynamics`` calls ``nominal_dynamics``: one nominal code). The
    parameters are *arguments*, so one compiled engine serves every parameter set.
``pinocchio``
    from :mod:`pinilc.sim.engines.pinocchio` (a normal numba function): the compiled loop
    calls back into Pinocchio (CRBA, ``nonLinearEffects``, ...) through ``numba.objmode``.
    This is the line the driver's own file has.

:func:`load_engine` writes the module text to ``<cache>/pinilc_<engine>_<key>.py`` (atomically)
and imports it; the driver is ``numba.njit(cache=True)``, so numba stores its machine code in
``<cache>/__pycache__`` and a second process loads it instead of compiling. The key is the
SHA-256 of the module text *and of every source the driver compiles*
(:data:`~pinilc.sim.engines.sources.KERNEL_SOURCES`: the step, the solvers, the laws): numba's
own cache checks only the file of the cached function, so without this a change to a law could
reuse stale machine code. Each text is hashed in its
:func:`~pinilc.sim.engines.sources.normalised_source` form (the syntax tree without docstrings;
comments and layout are not in a tree), so an edit of a docstring or a comment keeps the key and
the machine code; a module already written under a key is kept, not rewritten (numba would see a
new file and compile again). :mod:`pinilc.sim.engines.build` tells from numba's cache files
whether a build is due.

The cache key's sources and digest are :mod:`pinilc.sim.engines.sources`; the variants
(``load_engine(engine, law=name, folds=...)``: one law's dispatch alone, its settings folded,
opt-in) are written by :mod:`pinilc.sim.engines.variants`; ``load_engine(engine)`` (no law) is
the engine for every law, nothing folded: the driver's text with the engine's line alone. The
cache directory (:func:`~pinilc.sim.engines.cache.cache_dir`, :mod:`pinilc.sim.engines.cache`)
holds the engine modules, the generated dynamics module (keyed by its generator) and numba's
machine code; deleting it is always safe.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import sys
import threading
from pathlib import Path
from types import ModuleType

from pinilc.errors import InvalidParameterError, ModelError, OptionalDependencyError
from pinilc.files import atomic_write
from pinilc.sim.engines.cache import cache_dir
from pinilc.sim.engines.sources import (
    _digest,
    _source_text,
    normalised_source,
    sources_digest,
)
from pinilc.sim.engines.variants import (
    EVERY_LAW,
    _folds,
    fold_tag,
    law_tag,
    redirect_imports,
    variant_name,
    variant_sources,
)

#: the mark of the driver's one engine-specific line (where ``dynamics`` comes from)
ENGINE_MARK = "# engine: dynamics"
#: the generated dynamics module's names the compiled engine imports
GENERATED = ("ENGINE", "bias", "coriolis", "dynamics", "gravity", "mass_matrix",
             "nominal_dynamics", "regressor")
#: argument names of the generated functions (parameters last, in ArmParameters order)
PARAMETER_ARGS = ("m1", "m2", "m3", "l1", "l2", "g")
#: the driver (see :mod:`pinilc.sim.engines.kernel`)
KERNEL_TEMPLATE = Path(__file__).with_name("kernel.py")


def dynamics_source() -> str:
    """Print the compiled engine's dynamics block from the SymPy model.

    Returns
    -------
    str
        The generated module's Python source (``math`` only, each function decorated ``@jit``).

    Raises
    ------
    ModelError
        If the derived M(q) is not symmetric (a broken derivation).
    """
    import sympy as sp
    from sympy.printing.pycode import PythonCodePrinter

    from pinilc.model.symbolic import derive, derive_base_regressor

    model = derive()
    M = sp.Matrix(model.M)
    if sp.simplify(M - M.T) != sp.zeros(3, 3):
        raise ModelError("pinilc.model.symbolic.derive()", "M(q) is not symmetric")
    v = sp.Matrix(model.v)
    w = sp.Matrix(sp.symbols("w1 w2 w3", real=True))
    C, G = sp.Matrix(model.C), sp.Matrix(model.G)
    bias_expr = [sp.factor_terms(sp.expand(e)) for e in (C * v + G)]
    coriolis_expr = [sp.factor_terms(sp.expand(e)) for e in (C * w)]
    Y = derive_base_regressor()
    par = tuple(model.parameters[n] for n in PARAMETER_ARGS)
    printer = PythonCodePrinter({"fully_qualified_modules": True, "standard": "python3"})
    specs = (
        ("mass_matrix", model.q + par, list(M), (3, 3),
         "Inertia matrix M(q) [kg, kg m^2] in nut coordinates (q1 = nut travel [m])."),
        ("bias", model.q + model.v + par, bias_expr, (3,),
         "Bias C(q, q') q' + G(q) [N, N m, N m] in nut coordinates (eq. (1))."),
        ("coriolis", model.q + model.v + tuple(w) + par, coriolis_expr, (3,),
         "C(q, q') w in nut coordinates (the PD+ feed-forward uses w = q'_d)."),
        ("gravity", model.q + par, list(G), (3,), "G(q) [N, N m, N m] in nut coordinates."),
        ("regressor", model.q + model.v + model.a + par, list(Y), (3, 5),
         "The base regressor Y_b(q, q', q'') (pinilc.model.symbolic.derive_base_regressor)."),
    )
    lines = ['"""The compiled engine\'s dynamics, generated by pinilc.sim.engines.codegen from',
             'pinilc.model.symbolic (do not edit; delete the cache directory to rebuild)."""', "",
             "import math", "",
             "from pinilc.control.base import (", "    NEED_BIAS,", "    NEED_CORIOLIS_VD,",
             "    NEED_MASS,", "    NEED_PSI,", "    NEED_REGRESSOR,", ")",
             "from pinilc.jit import jit", "from pinilc.model.polarisation import polarised",
             "", ""]
    for name, args, entries, shape, doc in specs:
        subexprs, reduced = sp.cse(entries, symbols=sp.numbered_symbols("x"))
        lines += ["@jit", f"def {name}({', '.join(str(a) for a in args)}):", f'    """{doc}"""']
        for sym, sub in subexprs:
            lines.append(f"    {sym} = {printer.doprint(sub)}")
        texts = [printer.doprint(e) if e != 0 else "0.0" for e in reduced]
        if len(shape) == 2:
            cols = shape[1]
            rows = [f"({', '.join(texts[cols * i:cols * i + cols])})" for i in range(shape[0])]
            lines.append(f"    return ({', '.join(rows)})")
        else:
            lines.append(f"    return ({', '.join(texts)})")
        lines += ["", ""]
    lines.append(_COMPILED_DYNAMICS)
    return "\n".join(lines)


#: the compiled engine's dynamics functions (appended to the generated block): the nominal
#: model's terms alone (``nominal_dynamics``, what the sampled controller's record gets) and
#: the plant's M(q), bias followed by that same function (``dynamics``, the plant's record)
_COMPILED_DYNAMICS = '''@jit
def nominal_dynamics(X, nom, npar, needs):
    """The nominal model's numbers ``needs`` asks, at X.qxn, X.vxn (X.vdxn, X.adxn), into
    ``nom``."""
    if needs == 0:
        return
    n1, n2, n3 = X.qxn[0], X.qxn[1], X.qxn[2]
    u1, u2, u3 = X.vxn[0], X.vxn[1], X.vxn[2]
    p1, p2, p3, p4, p5, p6 = npar[0], npar[1], npar[2], npar[3], npar[4], npar[5]
    if needs & NEED_MASS:
        Mn = mass_matrix(n1, n2, n3, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            for j in range(3):
                nom.M[i, j] = Mn[i][j]
    if needs & NEED_BIAS:
        bn = bias(n1, n2, n3, u1, u2, u3, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            nom.b[i] = bn[i]
    if needs & NEED_CORIOLIS_VD:
        cn = coriolis(n1, n2, n3, u1, u2, u3, X.vdxn[0], X.vdxn[1], X.vdxn[2], p1, p2, p3, p4,
                      p5, p6)
        gn = gravity(n1, n2, n3, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            nom.c[i] = cn[i] + gn[i]
    if needs & NEED_REGRESSOR:
        Yn = regressor(n1, n2, n3, u1, u2, u3, X.adxn[0], X.adxn[1], X.adxn[2], p1, p2, p3,
                       p4, p5, p6)
        for i in range(3):
            for j in range(5):
                nom.Y[i, j] = Yn[i][j]
    if needs & NEED_PSI:
        # C(q, q') q'_d + G on the base parameters, by polarisation of the regressor
        # (pinilc.model.polarisation.polarised, the one definition)
        w1, w2, w3 = X.vdxn[0], X.vdxn[1], X.vdxn[2]
        Yp = regressor(n1, n2, n3, u1 + w1, u2 + w2, u3 + w3, 0.0, 0.0, 0.0, p1, p2, p3, p4,
                       p5, p6)
        Ym = regressor(n1, n2, n3, u1 - w1, u2 - w2, u3 - w3, 0.0, 0.0, 0.0, p1, p2, p3, p4,
                       p5, p6)
        Y0 = regressor(n1, n2, n3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            for j in range(5):
                nom.Y[i, j] = polarised(Yp[i][j], Ym[i][j], Y0[i][j])


@jit
def dynamics(W, nom, par, npar, needs):
    """The plant's M(q), bias into W.Mx, W.bx; the nominal model's numbers into ``nom``
    (:func:`nominal_dynamics`)."""
    q1, q2, q3 = W.qx[0], W.qx[1], W.qx[2]
    m1, m2, m3, l1, l2, g = par[0], par[1], par[2], par[3], par[4], par[5]
    M = mass_matrix(q1, q2, q3, m1, m2, m3, l1, l2, g)
    b = bias(q1, q2, q3, W.vx[0], W.vx[1], W.vx[2], m1, m2, m3, l1, l2, g)
    for i in range(3):
        for j in range(3):
            W.Mx[i, j] = M[i][j]
        W.bx[i] = b[i]
    nominal_dynamics(W, nom, npar, needs)


ENGINE = "compiled"
'''


def _generator_key() -> str:
    """Hash of what :func:`dynamics_source` depends on."""
    import sympy

    h = hashlib.sha256()
    for name in ("pinilc.model.symbolic", __name__):
        h.update(_digest(_source_text(name)))
    h.update(hashlib.sha256(sympy.__version__.encode()).digest())
    return h.hexdigest()[:20]


def dynamics_module_name() -> str:
    """The generated dynamics module's name (its generator's key)."""
    return f"pinilc_dynamics_{_generator_key()}"


def cached_dynamics_source() -> str:
    """:func:`dynamics_source`, read from the cache directory when the generator is unchanged
    (written there on first use)."""
    path = cache_dir() / f"{dynamics_module_name()}.py"
    if path.exists():
        text = path.read_text(encoding="utf-8")
        try:
            normalised_source(text)
            if "\nENGINE = \"compiled\"" in text:
                return text
        except ModelError:  # a damaged file: written again
            pass
    text = dynamics_source()
    atomic_write(path, text)
    return text


def _engine_line(engine: str) -> str | None:
    """The engine's line of where ``dynamics`` comes from (None: the driver's own)."""
    if engine == "compiled":
        return f"from {dynamics_module_name()} import {', '.join(GENERATED)}  {ENGINE_MARK}"
    if engine == "pinocchio":
        return None  # the driver's own line
    if engine == "native":
        return (f"from pinilc.sim.engines.native import ENGINE, dynamics, nominal_dynamics  "
                f"{ENGINE_MARK}")
    raise InvalidParameterError("engine", engine, "'compiled', 'pinocchio' or 'native'")


def engine_source(engine: str = "compiled", law: str | None = None, folds=None) -> str:
    """The engine module's text: the driver's, under a do-not-edit header, with the engine's
    line of where ``dynamics`` comes from; for ``law`` (a registry name) or ``folds`` also its
    import of the step redirected to the copies (:func:`variant_sources`: of that law alone,
    or of every law with the settings of ``folds`` folded)."""
    line = _engine_line(engine)
    template = KERNEL_TEMPLATE.read_text(encoding="utf-8")
    lines = template.split("\n")
    marked = [i for i, text in enumerate(lines) if text.endswith(ENGINE_MARK)]
    if len(marked) != 1:  # pragma: no cover - the driver broken
        raise ModelError(str(KERNEL_TEMPLATE), f"needs exactly one line marked {ENGINE_MARK!r}")
    if line is not None:
        lines[marked[0]] = line
    body = "\n".join(lines)
    what = f"the {engine} engine"
    if law is not None or fold_tag(folds):
        body = redirect_imports(body, variant_sources(law, folds)[1])
        what += " for every law" if law is None else f" for the law {law!r} alone"
        if fold_tag(folds):
            what += f", settings {fold_tag(folds)} folded"
    header = (f"# Generated by pinilc.sim.engines.codegen: {what} (the driver of\n"
              "# pinilc/sim/engines/kernel.py, its line marked 'engine: dynamics' the engine's).\n"
              "# Do not edit; delete the cache directory to rebuild.\n")
    return header + body


def _key_text(engine: str, text: str) -> str:
    """What the key hashes besides the compiled sources: the module's text and, for the
    compiled engine, the generated dynamics module's."""
    return text + "\n" + cached_dynamics_source() if engine == "compiled" else text


def engine_key(text: str, sources: dict[str, str] | None = None) -> str:
    """The cache key of an engine module: its text and every source it compiles.

    Parameters
    ----------
    text : str
        The engine module's text (:func:`engine_source`).
    sources : dict, optional
        ``{module name: source text}`` of the compiled sources (default: the installed files
        of :data:`KERNEL_SOURCES`).

    Returns
    -------
    str
        16 hex digits of the SHA-256 of every :func:`normalised_source` (docstrings, comments
        and layout do not count).
    """
    h = hashlib.sha256(_digest(text))
    h.update(sources_digest(sources))
    return h.hexdigest()[:16]


def engine_path(engine: str = "compiled", text: str | None = None,
                law: str | None = None, folds=None) -> Path:
    """Where the engine module (for every law, or its variant for ``law`` alone or for every
    law with ``folds``) is stored."""
    text = engine_source(engine, law, folds) if text is None else text
    if law is None and not fold_tag(folds):
        stem = engine
    else:
        stem = "_".join(x for x in (engine, EVERY_LAW if law is None else law_tag(law),
                                    fold_tag(folds)) if x)
    return cache_dir() / f"pinilc_{stem}_{engine_key(_key_text(engine, text))}.py"


def write_engine(engine: str = "compiled", law: str | None = None, folds=None) -> Path:
    """Write the engine module into the cache directory unless it holds the same code.

    A file under the same key whose text differs only in docstrings, comments or layout is
    kept as it is: rewriting it would change the file numba stamps its cache with, and numba
    would compile again.

    Returns
    -------
    pathlib.Path
        The module's path (:func:`engine_path`).
    """
    text = engine_source(engine, law, folds)
    path = engine_path(engine, text, law, folds)
    if not _holds_same_code(path, text):
        atomic_write(path, text)
    return path


def _holds_same_code(path: Path, text: str) -> bool:
    """Whether ``path`` exists and holds ``text`` up to docstrings, comments and layout."""
    try:
        old = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    if old == text:
        return True
    try:
        return normalised_source(old) == normalised_source(text)
    except ModelError:  # a truncated or damaged file: write it again
        return False


_LOCK = threading.Lock()


def load_engine(engine: str = "compiled", law: str | None = None, folds=None) -> ModuleType:
    """Write (if absent) and import an engine module; numba compiles it lazily, cached on disk.

    Parameters
    ----------
    engine : str
        ``"compiled"`` or ``"pinocchio"``.
    law : str, optional
        A registry name (:data:`pinilc.control.CONTROLLERS`): the engine's variant that
        compiles that law alone (see the module docstring). Default: every law.
    folds : mapping, optional
        Settings (:data:`FOLDABLE`) the variant takes as constants; it must run only records
        with these values (:mod:`pinilc.sim.setup` picks them from the records). Without
        ``law``: the module for every law with these settings folded (opt-in; no set-up picks
        it).

    Returns
    -------
    module
        With ``run_trial`` (the driver), ``dynamics``, ``ENGINE``, ``VARIANT``
        (:func:`variant_name`) and ``FOLDS`` (the folded settings, a dict); the compiled one
        also the generated ``mass_matrix``, ``bias``,
        ``coriolis``, ``gravity``, ``regressor``.

    Raises
    ------
    OptionalDependencyError
        If numba is not installed.
    """
    with _LOCK:  # threads of one process (e.g. a threaded Dask worker) share one module
        return _load_engine(engine, law, _folds(folds))


@functools.lru_cache(maxsize=64)
def _load_engine(engine: str, law: str | None = None, folds=None) -> ModuleType:
    try:
        import numba  # noqa: F401
    except ImportError as e:  # pragma: no cover - numba is a dependency
        raise OptionalDependencyError("numba", "fast", f"The {engine} engine") from e
    _engine_line(engine)  # an unknown engine is refused before anything is written
    if engine == "compiled":
        _import_file(cache_dir() / f"{dynamics_module_name()}.py", cached_dynamics_source())
    if law is not None or folds:
        for name, text in variant_sources(law, folds)[0].items():
            _import_file(cache_dir() / f"{name}.py", text)
    path = write_engine(engine, law, folds)
    module = _exec_file(path)
    if getattr(module, "ENGINE", None) != engine:  # pragma: no cover - driver broken
        raise ModelError(str(path), f"its dynamics are not the {engine} engine's")
    module.VARIANT = variant_name(engine, law, folds)
    module.FOLDS = dict(folds or ())
    return module


def _import_file(path: Path, text: str) -> ModuleType:
    """Import the generated module at ``path`` (written with ``text`` if absent) under its
    file's name, so that an engine module's ``from <name> import ...`` finds it."""
    name = path.stem
    if name in sys.modules:
        return sys.modules[name]
    if not _holds_same_code(path, text):
        atomic_write(path, text)
    return _exec_file(path)


def _exec_file(path: Path) -> ModuleType:
    """Import the module file ``path`` under its file's name (in ``sys.modules``; removed
    again if it fails)."""
    name = path.stem
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


__all__ = ["ENGINE_MARK", "GENERATED", "KERNEL_TEMPLATE", "cached_dynamics_source",
           "dynamics_module_name", "dynamics_source", "engine_key", "engine_path", "engine_source",
           "load_engine", "write_engine"]
