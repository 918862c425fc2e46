"""Building the engines: the driver written out whole per engine, cached on disk.

An engine module is the text of :mod:`pinilc.sim.engines.kernel` (the trial driver: a short
loop over :mod:`pinilc.sim.kernel.step`) under a do-not-edit header, with one line of its own: the
line marked ``# engine: dynamics``, which imports ``dynamics`` (M(q) and the bias) and ``ENGINE``:

``compiled``
    from a generated module, ``<cache>/pinilc_dynamics_<key>.py``: :func:`dynamics_source`
    prints, from the SymPy derivation (:func:`pinilc.model.symbolic.derive` and
    :func:`~pinilc.model.symbolic.derive_base_regressor`; no hand-typed dynamics),
    ``mass_matrix``, ``bias`` (C q' + G), ``coriolis`` (C(q, q') w), ``gravity`` and
    ``regressor`` (Y_b) with SymPy's Python printer (``math`` only, common subexpressions
    shared), and a ``dynamics`` function that evaluates them inside the compiled loop. The
    parameters are *arguments*, so one compiled engine serves every parameter set.
``pinocchio``
    from :mod:`pinilc.sim.engines.pinocchio` (a normal numba function): the compiled loop
    calls back into Pinocchio (CRBA, ``nonLinearEffects``, ...) through ``numba.objmode``.
    This is the line the driver's own file has.

:func:`load_engine` writes the module text to ``<cache>/pinilc_<engine>_<key>.py`` (atomically)
and imports it; the driver is ``numba.njit(cache=True)``, so numba stores its machine code in
``<cache>/__pycache__`` and a second process loads it instead of compiling. The key is the
SHA-256 of the module text *and of every source the driver compiles* (:data:`KERNEL_SOURCES`:
the step, the solvers, the laws): numba's own cache checks only the file of the cached function,
so without this a change to a law could reuse stale machine code. Each text is hashed in its
:func:`normalised_source` form (the syntax tree without docstrings; comments and layout are not
in a tree), so an edit of a docstring or a comment keeps the key and the machine code; a module
already written under a key is kept, not rewritten (numba would see a new file and compile
again). :mod:`pinilc.sim.engines.build` tells from numba's cache files whether a build is due.

**Variants: one law, its settings folded.** ``load_engine(engine, law=name, folds=...)`` loads
the *variant* of the engine for one law of the registry: the law dispatch it compiles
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
with the engine's line alone.

The cache directory is ``$PINILC_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pinilc/engines``
(default ``~/.cache/pinilc/engines``); without a usable home directory (``HOME`` unset and a
uid without a passwd entry, as in a container run with ``--user``) or a writable one, a folder
of this user's own in the temporary directory, ``<tmp>/pinilc-<uid>/engines`` (mode 0700,
refused if another user owns it). The generated dynamics module is kept there too, keyed by
its generator. Deleting the directory is always safe.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import importlib.util
import os
import stat
import sys
import tempfile
import threading
from pathlib import Path
from types import ModuleType

from pinilc.errors import InvalidParameterError, ModelError, OptionalDependencyError
from pinilc.files import atomic_write

#: environment variable naming the cache directory
CACHE_ENV = "PINILC_CACHE_DIR"
#: the mark of the driver's one engine-specific line (where ``dynamics`` comes from)
ENGINE_MARK = "# engine: dynamics"
#: the generated dynamics module's names the compiled engine imports
GENERATED = ("ENGINE", "bias", "coriolis", "dynamics", "gravity", "mass_matrix", "regressor")
#: argument names of the generated functions (parameters last, in ArmParameters order)
PARAMETER_ARGS = ("m1", "m2", "m3", "l1", "l2", "g")
#: the driver (see :mod:`pinilc.sim.engines.kernel`)
KERNEL_TEMPLATE = Path(__file__).with_name("kernel.py")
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


def cache_dir() -> Path:
    """The engine cache directory (created if needed); see the module docstring.

    Raises
    ------
    InvalidParameterError
        If ``PINILC_CACHE_DIR`` names a directory that cannot be created, or, without it, no
        place (the XDG or home cache, the temporary folder) can hold the cache: the message
        names each place tried and why it failed.
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        try:
            path = Path(env).expanduser()
        except RuntimeError as e:  # "~/..." without a known home directory
            raise InvalidParameterError(CACHE_ENV, env, f"a writable directory ({_no_home()})",
                                        "compiled engine cache") from e
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InvalidParameterError(CACHE_ENV, str(path), f"a writable directory ({e})",
                                        "compiled engine cache") from e
        return path
    tried = []
    for path in _default_cache_dirs(tried):
        problem = _usable_dir(path)
        if problem is None:
            return path
        tried.append(f"{path}: {problem}")
    raise InvalidParameterError(
        "engine cache directory", None,
        f"a writable directory: set {CACHE_ENV} to one",
        f"no place for the compiled engine cache (tried {'; '.join(tried)})")


def _default_cache_dirs(tried: list):
    """The cache directories tried in turn without ``PINILC_CACHE_DIR`` (a place that cannot be
    one is described in ``tried``)."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):  # the XDG rule: a relative value is ignored
        yield Path(xdg) / "pinilc" / "engines"
    home = _home()
    if home is not None:
        yield home / ".cache" / "pinilc" / "engines"
    else:
        tried.append(f"~/.cache/pinilc/engines: {_no_home()}")
    try:
        tmp = Path(tempfile.gettempdir())
    except OSError as e:  # no usable temporary directory at all
        tried.append(f"the temporary directory: {e}")
        return
    private = _private_dir(tmp, tried)
    if private is not None:
        yield private / "engines"


def _home() -> Path | None:
    """The home directory, None when it cannot be known (``HOME`` unset or not absolute, and
    no passwd entry for this uid)."""
    try:
        home = Path.home()
    except (RuntimeError, KeyError, OSError):
        return None
    return home if home.is_absolute() else None


def _no_home() -> str:
    """Why the home directory is unknown, in words."""
    uid = getattr(os, "getuid", lambda: None)()
    home = os.environ.get("HOME")
    said = "HOME is unset" if home is None else f"HOME = {home!r} is not an absolute path"
    return (f"the home directory is unknown: {said} and uid {uid} has no passwd entry"
            if uid is not None else f"the home directory is unknown: {said}")


def _user_tag() -> str:
    """This user's name in a shared folder: the uid, else the login name."""
    if hasattr(os, "getuid"):
        return str(os.getuid())
    try:  # pragma: no cover - Windows
        import getpass

        return getpass.getuser()
    except Exception:  # noqa: BLE001
        return "user"


def _private_dir(tmp: Path, tried: list) -> Path | None:
    """``<tmp>/pinilc-<uid>``, created with mode 0700; None (described in ``tried``) when it is
    not a directory of this user's own."""
    path = tmp / f"pinilc-{_user_tag()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
    except OSError as e:
        tried.append(f"{path}: {e.strerror or e}")
        return None
    if not stat.S_ISDIR(st.st_mode):
        tried.append(f"{path}: not a directory (a symlink or a file), refused")
        return None
    if hasattr(os, "getuid"):
        if st.st_uid != os.getuid():
            tried.append(f"{path}: owned by uid {st.st_uid}, not by this user (uid "
                         f"{os.getuid()}), refused")
            return None
        if st.st_mode & 0o077:
            try:
                os.chmod(path, 0o700)
            except OSError as e:
                tried.append(f"{path}: open to other users and cannot be closed ({e})")
                return None
    return path


def _usable_dir(path: Path) -> str | None:
    """None when ``path`` is (made) a writable directory, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return e.strerror or str(e)
    if not os.access(path, os.W_OK | os.X_OK):
        return "not writable"
    return None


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


#: the compiled engine's dynamics function (appended to the generated block)
_COMPILED_DYNAMICS = '''@jit
def dynamics(W, nom, par, npar, needs):
    """The plant's M(q), bias into W.Mx, W.bx; the nominal model's numbers into ``nom``."""
    q1, q2, q3 = W.qx[0], W.qx[1], W.qx[2]
    m1, m2, m3, l1, l2, g = par[0], par[1], par[2], par[3], par[4], par[5]
    M = mass_matrix(q1, q2, q3, m1, m2, m3, l1, l2, g)
    b = bias(q1, q2, q3, W.vx[0], W.vx[1], W.vx[2], m1, m2, m3, l1, l2, g)
    for i in range(3):
        for j in range(3):
            W.Mx[i, j] = M[i][j]
        W.bx[i] = b[i]
    if needs == 0:
        return
    n1, n2, n3 = W.qxn[0], W.qxn[1], W.qxn[2]
    u1, u2, u3 = W.vxn[0], W.vxn[1], W.vxn[2]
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
        cn = coriolis(n1, n2, n3, u1, u2, u3, W.vdxn[0], W.vdxn[1], W.vdxn[2], p1, p2, p3, p4,
                      p5, p6)
        gn = gravity(n1, n2, n3, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            nom.c[i] = cn[i] + gn[i]
    if needs & NEED_REGRESSOR:
        Yn = regressor(n1, n2, n3, u1, u2, u3, W.adxn[0], W.adxn[1], W.adxn[2], p1, p2, p3,
                       p4, p5, p6)
        for i in range(3):
            for j in range(5):
                nom.Y[i, j] = Yn[i][j]
    if needs & NEED_PSI:
        # C(q, q') q'_d + G on the base parameters, by polarisation of the regressor
        # (pinilc.model.polarisation.polarised, the one definition)
        w1, w2, w3 = W.vdxn[0], W.vdxn[1], W.vdxn[2]
        Yp = regressor(n1, n2, n3, u1 + w1, u2 + w2, u3 + w3, 0.0, 0.0, 0.0, p1, p2, p3, p4,
                       p5, p6)
        Ym = regressor(n1, n2, n3, u1 - w1, u2 - w2, u3 - w3, 0.0, 0.0, 0.0, p1, p2, p3, p4,
                       p5, p6)
        Y0 = regressor(n1, n2, n3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p1, p2, p3, p4, p5, p6)
        for i in range(3):
            for j in range(5):
                nom.Y[i, j] = polarised(Yp[i][j], Ym[i][j], Y0[i][j])


ENGINE = "compiled"
'''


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
        return f"from pinilc.sim.engines.native import ENGINE, dynamics  {ENGINE_MARK}"
    raise InvalidParameterError("engine", engine, "'compiled', 'pinocchio' or 'native'")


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
    lines = ["", "", "# the settings this variant folds (pinilc.sim.engines.codegen)"]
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
        ``{generated module name: text}``: the law dispatch for ``law`` alone, then the copies
        of :data:`LAW_CALLERS`, each importing the dispatch and the copies before it, with the
        settings of ``folds`` folded; and ``{pinilc module: generated module name}``.
    """
    from pinilc.control import laws

    tag = law_tag(law)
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


def engine_source(engine: str = "compiled", law: str | None = None, folds=None) -> str:
    """The engine module's text: the driver's, under a do-not-edit header, with the engine's
    line of where ``dynamics`` comes from; for ``law`` (a registry name) also its import of the
    step redirected to the law's copies (:func:`variant_sources`)."""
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
    if law is not None:
        body = redirect_imports(body, variant_sources(law, folds)[1])
        what += f" for the law {law!r} alone"
        if fold_tag(folds):
            what += f", settings {fold_tag(folds)} folded"
    elif folds:
        raise InvalidParameterError("folds", dict(folds), "none without a law")
    header = (f"# Generated by pinilc.sim.engines.codegen: {what} (the driver of\n"
              "# pinilc/sim/engines/kernel.py, its line marked 'engine: dynamics' the engine's).\n"
              "# Do not edit; delete the cache directory to rebuild.\n")
    return header + body


def variant_name(engine: str, law: str | None = None, folds=None) -> str:
    """The name of an engine's variant: ``engine``, or ``engine/law`` for one law's, with
    ``/<letters>`` of its folded settings (:func:`fold_tag`)."""
    if law is None:
        return engine
    tag = fold_tag(folds)
    return f"{engine}/{law}/{tag}" if tag else f"{engine}/{law}"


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


def engine_path(engine: str = "compiled", text: str | None = None,
                law: str | None = None, folds=None) -> Path:
    """Where the engine module (for every law, or its variant for ``law`` alone with
    ``folds``) is stored."""
    text = engine_source(engine, law, folds) if text is None else text
    stem = engine if law is None else "_".join(x for x in (engine, law_tag(law),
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
        With ``law``: settings (:data:`FOLDABLE`) the variant takes as constants; it must run
        only records with these values (:mod:`pinilc.sim.setup` picks them from the records).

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
        return _load_engine(engine, law, _folds(folds) if law is not None else folds)


@functools.lru_cache(maxsize=64)
def _load_engine(engine: str, law: str | None = None, folds=None) -> ModuleType:
    try:
        import numba  # noqa: F401
    except ImportError as e:  # pragma: no cover - numba is a dependency
        raise OptionalDependencyError("numba", "fast", f"The {engine} engine") from e
    _engine_line(engine)  # an unknown engine is refused before anything is written
    if engine == "compiled":
        _import_file(cache_dir() / f"{dynamics_module_name()}.py", cached_dynamics_source())
    if law is not None:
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


__all__ = ["CACHE_ENV", "ENGINE_MARK", "FOLDABLE", "GENERATED", "KERNEL_ROOTS",
           "KERNEL_SOURCES", "LAWS_MODULE", "LAW_CALLERS", "cache_dir", "cached_dynamics_source",
           "cached_jit_line", "dynamics_module_name", "dynamics_source", "engine_key",
           "engine_path", "engine_source", "fold_settings", "fold_tag", "kernel_sources",
           "law_tag", "load_engine", "normalised_source", "redirect_imports", "sources_digest",
           "variant_name", "variant_sources", "write_engine"]
