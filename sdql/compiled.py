"""Compiled code specialised per plant and task, and cached on disk across processes.

numba caches machine code on disk only for functions whose arguments are plain data: a
compiled function passed as an argument makes the caller uncacheable ("dynamic
globals"), so a loop that takes its plant as an argument is compiled again by every
process. sdql therefore writes its loop once, as *templates*: plain Python functions,
marked with :func:`template`, that call the plant and the task through global names
declared with :func:`unbound` (``derivative``, ``task_reset``, ...). :func:`specialise`
clones every template reachable from the entry points with those names bound to one
plant's and one task's compiled functions, and compiles the entry points with
``cache=True``. numba freezes globals at compile time, so each clone is a plain
function of arrays and records, which numba caches. A worked example::

    derivative = unbound("derivative")          # the name a template calls

    @template(allocates=False)
    def euler(state, u, params, dt, out):       # plain Python: never compiled as is
        derivative(state, u, params, out)
        for i in range(state.shape[0]):
            state[i] += dt * out[i]

    made = specialise([euler], {"derivative": plant.derivative}, "MyPlant")
    made["euler"](state, u, plant.as_array(), 0.01, out)   # compiled, cached on disk

What is shared compiles once. A clone's machine code holds everything it reaches, so a
loop specialised per pair would compile the whole loop per pair. The training loop
(:mod:`sdql.learn.kernels`) is therefore specialised on nothing of the plant: it calls
the thin layer bound per pair (command, hold, score, observe) through the address of a
C callback (``specialise(..., signatures=...)`` compiles an entry as one, a
:class:`Callback`; :func:`call_address` calls it), which it reads from its arguments
at run time. The loop is then one machine code for every pair, compiled once per
machine, and a new pair compiles only its small callbacks.

The cache key. numba names a cache file after the function's qualified name and line,
and checks only the modification stamp of the file that defines it: two clones of one
template would share a file, and an edit to a function in another file (the plant's
derivative, a task kernel, a callee of a callee) would leave a stale entry that still
loads. So each clone's qualified name carries the plant and task it is for and a hash
of everything its machine code depends on: the bytecode of every function it reaches
(found by walking the globals and closure cells the code names, user modules
included) as the process loaded it, what numba freezes in (the constants and arrays
they read from their globals, their default arguments and closure cells; a default or
cell the key cannot follow, such as a list, is refused with a TypeError), and which
function each placeholder names. An edit to any of them changes the name, misses the
cache and compiles afresh; stale code cannot load, and a file edited while a process
runs cannot put that process's older code under the newer key. Entries of older hashes
stay on disk, unused, until :func:`clear_cache` (``sdql cache clear``) removes them.

Functions outside this machinery that keep ``cache=True`` must reach no compiled code
in another module (their own file's stamp then covers them); a test checks it.

Across processes. Pool workers compile and save at the same time, and a later process
may load one worker's entries beside another's, so every cache entry must stand alone:
a numba dispatcher's or C callback's entry holds all the machine code it runs. Two
numba constructs break that, and sdql uses neither: a ``guvectorize`` with
``cache=True``, whose loop wrapper is an entry of its own that calls its kernel by a
symbol numbered per process (a mix of two processes' pair called address 0: numba
issue #10128), and an index saved by two processes at once, which numba does not lock
(:func:`lock_numba_cache_index` does). ``tests/test_cache_race.py`` makes every mix of
two processes' entries on purpose. A callback whose address is 0 is refused before any
compiled code could call it (:class:`~sdql.errors.NullAddressError`).

A user's kernels are checked before anything compiles (:func:`check_kernel`), and a
numba failure is cut to one line (:func:`short_error`), see :mod:`sdql.tasks.base`.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import os
import re
import threading
import types
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types as nbtypes
from numba.core.ccallback import CFunc
from numba.extending import intrinsic, is_jitted

from sdql.errors import NullAddressError, UserCodeError

_TEMPLATE = "__sdql_template__"
_UNBOUND = "__sdql_unbound__"
_INLINE = "__sdql_inline__"


def _nrt_flag() -> dict[str, Any]:
    """numba's private ``_nrt=False`` option where this numba has it, else nothing: the
    code is then only slower (reference counting stays on), never different."""
    try:
        from numba.core.cpu import CPUTargetOptions

        return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}
    except ImportError:
        return {}


#: The options that compile a function without reference counting (see :func:`kernel`).
NO_NRT: dict[str, Any] = _nrt_flag()


def _inner_flag() -> dict[str, Any]:
    """numba's ``no_cpython_wrapper=True`` where this numba has it, else nothing: a clone
    that only compiled code calls then compiles no wrapper for calls from Python, which
    for a function of many records took a good part of its compile time."""
    try:
        from numba.core.cpu import CPUTargetOptions

        has = hasattr(CPUTargetOptions, "no_cpython_wrapper")
        return {"no_cpython_wrapper": True} if has else {}
    except ImportError:
        return {}


#: The options of a clone that is not an entry point (see :func:`specialise`).
INNER: dict[str, Any] = _inner_flag()

_made: dict[tuple[Any, ...], dict[str, Any]] = {}
_lock = threading.RLock()


def kernel(
    fn: Callable[..., Any] | None = None,
    *,
    cache: bool = False,
    inline: bool = False,
    allocates: bool = False,
) -> Any:
    """``numba.njit`` for a compiled function that allocates nothing (sdql's leaves).

    It is compiled without numba's reference counting (the private ``_nrt=False``
    option): passing arrays between compiled functions otherwise costs atomic count
    updates that numba cannot prune in a loop, measured at 60% of a one-step RK4 hold.
    Such a function may not create arrays; it may index, slice and write them. One
    that must (``allocates=True``) keeps the counting.
    ``cache=True`` is allowed only for functions that reach no compiled code outside
    their own module (see the module docstring).
    """
    options: dict[str, Any] = {"cache": cache} if allocates else {"cache": cache, **NO_NRT}
    if inline:
        options["inline"] = "always"
    decorate = numba.njit(**options)
    return decorate if fn is None else decorate(fn)


def template(
    fn: Callable[..., Any] | None = None, *, allocates: bool = True, inline: bool = False
) -> Any:
    """Mark ``fn`` as a template: compiled only through :func:`specialise`.

    ``@template(allocates=False)`` compiles the clone like a :func:`kernel`, without
    reference counting; the function may then create no array. ``inline=True`` inlines
    the clone into its callers (numba's ``inline="always"``), as for a kernel; an entry
    point is compiled on its own all the same.
    """

    def mark(f: Callable[..., Any]) -> Callable[..., Any]:
        setattr(f, _TEMPLATE, True if allocates else "leaf")
        if inline:
            setattr(f, _INLINE, True)
        return f

    return mark if fn is None else mark(fn)


def unbound(name: str) -> Callable[..., Any]:
    """A placeholder for the global ``name`` that templates call and specialise binds."""

    def placeholder(*_args: Any) -> Any:
        raise RuntimeError(
            f"{name} is bound per plant and task by sdql.compiled.specialise; call the "
            "specialised function, not the template"
        )

    setattr(placeholder, _UNBOUND, name)
    placeholder.__name__ = name
    return placeholder


def is_template(obj: Any) -> bool:
    return inspect.isfunction(obj) and getattr(obj, _TEMPLATE, False)


def _templates_reached(entries: Iterable[Callable[..., Any]]) -> list[Callable[..., Any]]:
    """The entry templates and every template their globals name, transitively."""
    found: dict[int, Any] = {}
    todo: list[Any] = list(entries)
    while todo:
        fn = todo.pop()
        if id(fn) in found:
            continue
        if not is_template(fn):
            raise TypeError(f"{fn!r} is not marked with sdql.compiled.template")
        found[id(fn)] = fn
        for name in _names(fn.__code__):
            value = fn.__globals__.get(name)
            if is_template(value):
                todo.append(value)
    return list(found.values())


def _names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


def _python_function(obj: Any) -> Any:
    if is_jitted(obj) or isinstance(obj, Callback):
        return obj.py_func
    if isinstance(obj, CFunc):
        return obj.__wrapped__
    if inspect.isfunction(obj):
        return obj
    return None


def _cells(fn: Any) -> list[Any]:
    return [cell.cell_contents for cell in fn.__closure__ or ()]


def reachable(functions: Iterable[Any]) -> list[Any]:
    """Every Python function (compiled or template) the given ones can reach.

    A global a function names is followed when it is a compiled function or a template;
    a module it names is searched for the other names the function uses (``_rng.uniform``
    names ``_rng`` and ``uniform``). Over-reaching is harmless: it only adds to the key.
    """
    seen: dict[int, Any] = {}
    todo = [f for f in (_python_function(obj) for obj in functions) if f is not None]
    while todo:
        fn = todo.pop()
        if id(fn) in seen:
            continue
        seen[id(fn)] = fn
        names = _names(fn.__code__)
        todo.extend(_python_function(c) for c in _cells(fn) if _is_compiled_or_template(c))
        for name in names:
            value = fn.__globals__.get(name)
            if isinstance(value, types.ModuleType):
                for attribute in names:
                    target = getattr(value, attribute, None)
                    if _is_compiled_or_template(target):
                        todo.append(_python_function(target))
            elif _is_compiled_or_template(value):
                todo.append(_python_function(value))
    return sorted(
        seen.values(),
        key=lambda f: (f.__module__, f.__qualname__, f.__code__.co_firstlineno),
    )


def reachable_sources(functions: Iterable[Any]) -> list[Path]:
    """Source files of every compiled function the given ones can reach."""
    return sorted({Path(f.__code__.co_filename).resolve() for f in reachable(functions)})


def _is_compiled_or_template(obj: Any) -> bool:
    return is_jitted(obj) or isinstance(obj, (CFunc, Callback)) or is_template(obj)


_CONSTANT = (int, float, bool, complex, str, bytes, tuple, frozenset, type(None))


def _code_key(code: types.CodeType, digest: Any) -> None:
    """The bytecode, constants and names of ``code`` and its nested code, into ``digest``.

    Line numbers and file names are left out: moving a function or editing a comment
    keeps its cache entry.
    """
    digest.update(code.co_code)
    digest.update(repr(code.co_names).encode())
    digest.update(repr(code.co_varnames).encode())
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _code_key(const, digest)
        else:
            digest.update(_stable_repr(const).encode())


def _stable_repr(value: Any) -> str:
    """``repr`` that does not depend on the process (a frozenset's order does)."""
    if isinstance(value, frozenset):
        return "frozenset(" + repr(sorted(_stable_repr(v) for v in value)) + ")"
    if isinstance(value, tuple):
        return "(" + ", ".join(_stable_repr(v) for v in value) + ",)"
    return repr(value)


def _value_key(where: str, value: Any) -> str | None:
    """What a value numba freezes into machine code contributes to the key: constants by
    value, arrays by dtype, shape and bytes; ``None`` for code (followed by
    :func:`reachable`), modules and classes (whose code their callers' types cover)."""
    if isinstance(value, _CONSTANT):
        return f"{where}={_stable_repr(value)}"
    if isinstance(value, np.ndarray):
        data = hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()
        return f"{where}=array({value.dtype.str}, {value.shape}, {data})"
    if _is_compiled_or_template(value) or isinstance(value, (types.ModuleType, type)):
        return None
    return "?"


def _frozen(fn: Any) -> list[str]:
    """The key entries of what ``fn`` reads besides its code: the globals and module
    attributes it names, its default arguments and the cells of its closure.

    A default or closure cell numba would freeze but the key cannot follow (an object,
    a list) is refused: its edits would load stale code.
    """
    out: list[str] = []
    names = _names(fn.__code__)
    for name in sorted(names):
        value = fn.__globals__.get(name)
        if isinstance(value, types.ModuleType):
            for attribute in sorted(names):
                if attribute.startswith("__") or not hasattr(value, attribute):
                    continue
                entry = _value_key(f"{name}.{attribute}", getattr(value, attribute))
                if entry is not None and entry != "?":
                    out.append(entry)
        elif name in fn.__globals__:
            entry = _value_key(name, value)
            if entry is not None and entry != "?":
                out.append(entry)
    pinned = [("default", v) for v in fn.__defaults__ or ()]
    pinned += [(f"cell {n}", v) for n, v in zip(fn.__code__.co_freevars, _cells(fn), strict=True)]
    for where, value in pinned:
        entry = _value_key(where, value)
        if entry == "?":
            raise TypeError(
                f"{fn.__module__}.{fn.__qualname__}: its {where} is a {type(value).__name__}, "
                "which compiled code freezes but sdql's cache key cannot follow; use a "
                "number, string, tuple or array, or pass it as an argument"
            )
        if entry is not None:
            out.append(entry)
    return out


def _key(functions: Sequence[Any], bound: Mapping[str, Any]) -> str:
    """What the clones' compiled code depends on, hashed: numba's version, the code of
    every function they reach as this process loaded it (an edit made to a file after
    its import does not change what runs, so it must not change the key either), the
    constants, arrays, defaults and closure cells those functions read, which numba
    freezes into the machine code, and which function each placeholder names."""
    digest = hashlib.sha256()
    digest.update(numba.__version__.encode())
    for fn in reachable([*functions, *bound.values()]):
        digest.update(f"{fn.__module__}.{fn.__qualname__}".encode())
        digest.update(
            f"template={getattr(fn, _TEMPLATE, None)} inline={getattr(fn, _INLINE, False)}".encode()
        )
        _code_key(fn.__code__, digest)
        for entry in _frozen(fn):
            digest.update(entry.encode())
    for name in sorted(bound):
        fn = _python_function(bound[name])
        digest.update(f"{name}={fn.__module__}.{fn.__qualname__}".encode())
    return digest.hexdigest()[:16]


def specialise(
    entries: Sequence[Callable[..., Any]],
    bindings: Mapping[str, Any],
    label: str,
    cache: bool = True,
    signatures: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Compiled clones of ``entries`` (templates) with ``bindings`` for their placeholders.

    Parameters
    ----------
    entries : sequence of template functions
        The functions to return, compiled with ``cache=True``; the templates they reach
        are cloned too and compiled into them.
    bindings : mapping of str to compiled function or template
        A compiled function (or a template, cloned like the others) for every
        :func:`unbound` placeholder the templates name.
    label : str
        Says what the bindings are for (e.g. ``"CartPoleParams_BalanceTask"``); part of
        the clones' qualified names, so the cache files can be told apart.
    signatures : mapping of str to numba signature, optional
        Entries named here are compiled as C callbacks (``numba.cfunc``) of that
        signature, to be called through their ``address`` by :func:`call_address`.

    Returns
    -------
    dict of str to numba dispatcher or C callback
        The compiled entry points by template name. The same entries and bindings give
        the same dispatchers for the life of the process.
    """
    signatures = dict(signatures or {})
    key = (tuple(id(e) for e in entries), tuple(sorted((n, id(f)) for n, f in bindings.items())))
    with _lock:
        made = _made.get(key)
        if made is not None:
            return made
        bound_templates = [f for f in bindings.values() if is_template(f)]
        templates = _templates_reached([*entries, *bound_templates])
        for fn in templates:
            missing = sorted(
                name
                for name in _names(fn.__code__)
                if getattr(fn.__globals__.get(name), _UNBOUND, None) not in (None, *bindings)
            )
            if missing:
                raise ValueError(
                    f"{fn.__qualname__} calls {', '.join(missing)}, which no binding gives"
                )
        digest = _key(templates, bindings)
        safe_label = "".join(c if c.isalnum() else "_" for c in label)
        entry_ids = {id(e) for e in entries}
        clones: dict[int, Any] = {}
        namespaces: list[dict[str, Any]] = []
        for fn in templates:
            namespace = dict(fn.__globals__)
            clone = types.FunctionType(
                fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__
            )
            clone.__qualname__ = f"{fn.__name__}__{safe_label}__{digest}"
            clone.__module__ = fn.__module__
            clone.__doc__ = fn.__doc__
            if fn.__name__ in signatures and id(fn) in entry_ids:
                clones[id(fn)] = Callback(clone, signatures[fn.__name__], cache)
            else:
                options = dict(NO_NRT) if getattr(fn, _TEMPLATE) == "leaf" else {}
                if id(fn) not in entry_ids:
                    options.update(INNER)
                    if getattr(fn, _INLINE, False):
                        options["inline"] = "always"
                clones[id(fn)] = numba.njit(cache=cache and id(fn) in entry_ids, **options)(clone)
            namespaces.append(namespace)
        # Every name that refers to a reached template or a placeholder now refers to the
        # clone or the binding; numba reads these globals when it compiles.
        for namespace in namespaces:
            for name, value in list(namespace.items()):
                if is_template(value) and id(value) in clones:
                    namespace[name] = clones[id(value)]
                elif getattr(value, _UNBOUND, None) in bindings:
                    target = bindings[getattr(value, _UNBOUND)]
                    namespace[name] = clones[id(target)] if is_template(target) else target
        made = {e.__name__: clones[id(e)] for e in entries}
        _made[key] = made
        return made


class Callback:
    """A template compiled as a C callback (``numba.cfunc``) on the first use of its
    :attr:`address`, so what compiles it is timed where it is used."""

    def __init__(self, fn: Callable[..., Any], signature: Any, cache: bool):
        self.py_func = fn
        self.signature = signature
        self.cache = cache
        self._compiled: CFunc | None = None
        self.__name__ = fn.__name__

    @property
    def address(self) -> int:
        """The callback's address, compiled (or loaded from the disk cache) on first use.

        :class:`~sdql.errors.NullAddressError` if numba gives none: compiled code calls
        the address without a check, and a call to 0 kills the process with SIGSEGV.
        """
        compiled = self._compiled
        if compiled is None:
            with _lock:
                compiled = self._compiled
                if compiled is None:
                    compiled = numba.cfunc(self.signature, cache=self.cache)(self.py_func)
                    self._compiled = compiled
        address: Any = compiled.address
        if not address:
            template, _, rest = self.py_func.__qualname__.partition("__")
            label = rest.rpartition("__")[0] or rest
            raise NullAddressError(
                f"the compiled callback {template} of {label} has no address (numba found "
                f"no machine code for it); clear the cache with `sdql cache clear --all` "
                "and run again"
            )
        return int(address)

    def stats(self) -> dict[str, int]:
        """Cache hits and misses of this process (none before it is compiled)."""
        if self._compiled is None:
            return {"hits": 0, "misses": 0}
        hits = int(self._compiled.cache_hits)
        return {"hits": hits, "misses": 1 - min(hits, 1)}


def _c_type(ty: Any) -> Any:
    """The C type a value of numba type ``ty`` crosses :func:`call_address` as."""
    if isinstance(ty, nbtypes.Array):
        return nbtypes.CPointer(ty.dtype)
    if isinstance(ty, nbtypes.Float):
        return nbtypes.float64
    if isinstance(ty, (nbtypes.Integer, nbtypes.Boolean)):
        return nbtypes.int64
    raise TypeError(f"call_address passes numbers and contiguous arrays, not {ty}")


def c_signature(*arg_types: Any) -> Any:
    """``int64(...)``: the C signature of a callback :func:`call_address` calls with
    arguments of these numba types (arrays as pointers to their data)."""
    return nbtypes.int64(*(_c_type(t) for t in arg_types))


@intrinsic
def call_address(typingctx: Any, address: Any, args: Any) -> Any:
    """Call the C callback at ``address`` (an int) with the tuple ``args``; its int64 result.

    Numbers pass as int64 or double and C-contiguous arrays as a pointer to their data
    (:func:`c_signature` gives the callback's signature). The call is compiled without
    knowing its target, so the caller's machine code does not depend on it and numba
    caches the caller once for every callback it will be handed.
    """
    for ty in args.types:
        if isinstance(ty, nbtypes.Array) and ty.layout != "C":
            raise TypeError(f"call_address passes C-contiguous arrays only, got {ty}")
        _c_type(ty)
    sig = nbtypes.int64(address, args)

    def codegen(context: Any, builder: Any, signature: Any, values: Any) -> Any:
        target, packed = values
        c_args, c_types = [], []
        for i, ty in enumerate(signature.args[1].types):
            value = builder.extract_value(packed, i)
            if isinstance(ty, nbtypes.Array):
                value = context.make_array(ty)(context, builder, value).data
            elif isinstance(ty, nbtypes.Float):
                value = context.cast(builder, value, ty, nbtypes.float64)
            else:
                value = context.cast(builder, value, ty, nbtypes.int64)
            c_args.append(value)
            c_types.append(value.type)
        fnty = ir.FunctionType(ir.IntType(64), c_types)
        pointer = context.cast(builder, target, signature.args[0], nbtypes.int64)
        return builder.call(builder.inttoptr(pointer, fnty.as_pointer()), c_args)

    return sig, codegen


def check_kernel(owner: str, role: str, fn: Any, arguments: Sequence[str]) -> None:
    """Refuse a user kernel that is not compiled, or whose parameters do not match the
    ``arguments`` sdql calls it with (their number, or the same names in another
    order); :class:`~sdql.errors.UserCodeError` naming ``owner``'s ``role``."""
    name = fn.__name__ if hasattr(fn, "__name__") else repr(fn)
    call = f"{role}({', '.join(arguments)})"
    if not is_jitted(fn):
        what = "a plain Python function" if inspect.isfunction(fn) else type(fn).__name__
        raise UserCodeError(
            f"{owner}: its {role} kernel {name} is {what}, not compiled: decorate it with "
            f"@numba.njit (sdql calls {call} from compiled code)"
        )
    found = tuple(
        p.name
        for p in inspect.signature(fn.py_func).parameters.values()
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
    )
    expected = tuple(arguments)
    if len(found) != len(expected) or (sorted(found) == sorted(expected) and found != expected):
        raise UserCodeError(
            f"{owner}: its {role} kernel {name}({', '.join(found)}) does not match how sdql calls "
            f"it: {call}"
        )


def short_error(error: BaseException, limit: int = 300) -> str:
    """numba's message cut to its first informative line (no colour codes, at most
    ``limit`` characters) and the first source line it points at; the whole of it stays
    on the exception's ``__cause__``."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(error))
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    informative = [
        line
        for line in lines
        if not line.startswith(("Failed in ", "File ", "During:", "^", "<source"))
    ]
    first = informative[0] if informative else type(error).__name__
    if len(first) > limit:
        first = first[: limit - 3] + "..."
    where = re.search(r'File "([^"]+)", line (\d+)', text)
    if where is not None and not where.group(1).startswith("<"):
        first += f" ({Path(where.group(1)).name}:{where.group(2)})"
    return first


def cache_stats(dispatchers: Iterable[Any]) -> dict[str, int]:
    """Cache hits and misses of compiled functions in this process (for tests, benchmarks)."""
    hits = misses = 0
    for d in dispatchers:
        if isinstance(d, Callback):
            counts = d.stats()
            hits += counts["hits"]
            misses += counts["misses"]
            continue
        hits += sum(d.stats.cache_hits.values())
        misses += sum(d.stats.cache_misses.values())
    return {"hits": hits, "misses": misses}


# ------------------------------------------------------------------ the disk cache
# numba files each compiled function as an index ``MODULE.QUALNAME-LINE.pyXY.nbi`` and
# data ``MODULE.QUALNAME-LINE.pyXY.N.nbc``. A specialisation's QUALNAME ends in the hash
# of its code (``__0123456789abcdef``), so every edit, and every move of a function to
# another line, files a new entry beside the old, which nothing loads again.
_INDEX = re.compile(r"^(?P<name>.+)-(?P<line>\d+)\.py\d+\.nbi$")
_DIGEST = re.compile(r"__[0-9a-f]{16}$")


def cache_root() -> Path:
    """Where numba caches: ``NUMBA_CACHE_DIR``, else the ``__pycache__`` folders beside
    sdql's sources."""
    configured = numba.config.CACHE_DIR
    return Path(configured) if configured else Path(__file__).resolve().parent


def cache_entries(root: Path | None = None) -> list[dict[str, Any]]:
    """Every cache entry under ``root``: its function (``group``: the module and name
    without the code hash), files, size in bytes, modification time and whether a newer
    entry of the same group makes it stale (an older specialisation or line)."""
    root = cache_root() if root is None else root
    entries: list[dict[str, Any]] = []
    for index in sorted(root.rglob("*.nbi")) if root.is_dir() else []:
        match = _INDEX.match(index.name)
        if match is None:
            continue
        stem = index.name[: -len(".nbi")]
        files = [index, *sorted(index.parent.glob(f"{glob_escape(stem)}.*.nbc"))]
        entries.append(
            {
                "group": (str(index.parent), _DIGEST.sub("", match["name"])),
                "files": files,
                "bytes": sum(f.stat().st_size for f in files),
                "mtime": index.stat().st_mtime,
            }
        )
    newest: dict[Any, float] = {}
    for entry in entries:
        newest[entry["group"]] = max(newest.get(entry["group"], 0.0), entry["mtime"])
    for entry in entries:
        entry["stale"] = entry["mtime"] < newest[entry["group"]]
    return entries


def glob_escape(text: str) -> str:
    """``text`` with glob's special characters matched literally."""
    return re.sub(r"([*?\[])", r"[\1]", text)


def cache_info(root: Path | None = None) -> dict[str, Any]:
    """The disk cache's folder, size and entries, and how much of it is stale."""
    entries = cache_entries(root)
    stale = [e for e in entries if e["stale"]]
    return {
        "folder": str(cache_root() if root is None else root),
        "entries": len(entries),
        "bytes": sum(e["bytes"] for e in entries),
        "stale_entries": len(stale),
        "stale_bytes": sum(e["bytes"] for e in stale),
    }


def clear_cache(root: Path | None = None, everything: bool = False) -> dict[str, int]:
    """Delete the stale entries (or, with ``everything``, all of them); what was removed.

    Only numba's ``.nbi``/``.nbc`` files are touched; a removed entry that is needed
    again is compiled again.
    """
    removed = freed = 0
    for entry in cache_entries(root):
        if everything or entry["stale"]:
            for file in entry["files"]:
                file.unlink(missing_ok=True)
            removed += 1
            freed += entry["bytes"]
    return {"removed_entries": removed, "freed_bytes": freed}


# ------------------------------------------------------------------ the index lock
#: The lock file of one cache folder (see :func:`lock_numba_cache_index`).
INDEX_LOCK = ".sdql-index.lock"


def lock_numba_cache_index() -> None:
    """Make numba's cache index safe to save from several processes at once.

    numba saves an entry by reading its function's index, adding the entry's key and
    data file, and writing the index back, with no lock: two processes that save two
    signatures of one function at once both read the old index, both take data file 1,
    and the index keeps one key only, which may name the other's machine code. Each
    save here holds an exclusive ``flock`` on one lock file per cache folder (a save
    takes milliseconds). Loads need none: numba replaces every file whole. Applied when
    this module is imported, once per process; where ``fcntl`` is missing (Windows)
    nothing changes.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        return
    from numba.core import caching

    save = caching.IndexDataCacheFile.save
    if getattr(save, "__sdql_locked__", False):
        return

    @functools.wraps(save)
    def locked_save(self: Any, key: Any, data: Any) -> Any:
        try:
            fd = os.open(os.path.join(self._cache_path, INDEX_LOCK), os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:  # an unwritable folder: numba's own save fails and says so
            return save(self, key, data)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            return save(self, key, data)
        finally:
            os.close(fd)  # which releases the lock

    locked_save.__sdql_locked__ = True  # type: ignore[attr-defined]
    caching.IndexDataCacheFile.save = locked_save


lock_numba_cache_index()
