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
function of arrays and records, which numba caches.

The cache key. numba names a cache file after the function's qualified name and line,
and checks only the modification stamp of the file that defines it: two clones of one
template would share a file, and an edit to a function in another file (the plant's
derivative, a task kernel, a callee of a callee) would leave a stale entry that still
loads. So each clone's qualified name carries the plant and task it is for and a hash
of everything its machine code depends on: the bytecode of every function it reaches
(found by walking the globals the code names, user modules included) as the process
loaded it, the constants they read from their globals (numba freezes them in), and
which function each placeholder names. An edit to any of them changes the name,
misses the cache and compiles afresh; stale code cannot load, and a file edited while
a process runs cannot put that process's older code under the newer key. Entries of
older hashes stay on disk, unused.

Functions outside this machinery that keep ``cache=True`` must reach no compiled code
in another module (their own file's stamp then covers them); a test checks it.
"""

from __future__ import annotations

import hashlib
import inspect
import threading
import types
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numba
from numba.core.registry import CPUDispatcher

_TEMPLATE = "__sdql_template__"
_UNBOUND = "__sdql_unbound__"

_made: dict[tuple[Any, ...], dict[str, Any]] = {}
_lock = threading.Lock()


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
    options: dict[str, Any] = {"cache": cache} if allocates else {"cache": cache, "_nrt": False}
    if inline:
        options["inline"] = "always"
    decorate = numba.njit(**options)
    return decorate if fn is None else decorate(fn)


def template(fn: Callable[..., Any] | None = None, *, allocates: bool = True) -> Any:
    """Mark ``fn`` as a template: compiled only through :func:`specialise`.

    ``@template(allocates=False)`` compiles the clone like a :func:`kernel`, without
    reference counting; the function may then create no array.
    """

    def mark(f: Callable[..., Any]) -> Callable[..., Any]:
        setattr(f, _TEMPLATE, True if allocates else "leaf")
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
    if isinstance(obj, CPUDispatcher):
        return obj.py_func
    if inspect.isfunction(obj):
        return obj
    return None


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
    return isinstance(obj, CPUDispatcher) or is_template(obj)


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


def _key(functions: Sequence[Any], bound: Mapping[str, Any]) -> str:
    """What the clones' compiled code depends on, hashed: numba's version, the code of
    every function they reach as this process loaded it (an edit made to a file after
    its import does not change what runs, so it must not change the key either), the
    constants those functions read from their globals, which numba freezes into the
    machine code, and which function each placeholder names."""
    digest = hashlib.sha256()
    digest.update(numba.__version__.encode())
    for fn in reachable([*functions, *bound.values()]):
        digest.update(f"{fn.__module__}.{fn.__qualname__}".encode())
        _code_key(fn.__code__, digest)
        names = _names(fn.__code__)
        for name in sorted(names):
            value = fn.__globals__.get(name)
            if isinstance(value, _CONSTANT):
                digest.update(f"{name}={_stable_repr(value)}".encode())
            elif isinstance(value, types.ModuleType):
                for attribute in sorted(names):
                    constant = getattr(value, attribute, None)
                    if isinstance(constant, _CONSTANT) and not attribute.startswith("__"):
                        digest.update(f"{name}.{attribute}={_stable_repr(constant)}".encode())
    for name in sorted(bound):
        fn = _python_function(bound[name])
        digest.update(f"{name}={fn.__module__}.{fn.__qualname__}".encode())
    return digest.hexdigest()[:16]


def specialise(
    entries: Sequence[Callable[..., Any]],
    bindings: Mapping[str, Any],
    label: str,
    cache: bool = True,
) -> dict[str, Any]:
    """Compiled clones of ``entries`` (templates) with ``bindings`` for their placeholders.

    Parameters
    ----------
    entries : sequence of template functions
        The functions to return, compiled with ``cache=True``; the templates they reach
        are cloned too and compiled into them.
    bindings : mapping of str to compiled function
        A compiled function for every :func:`unbound` placeholder the templates name.
    label : str
        Says what the bindings are for (e.g. ``"CartPoleParams_BalanceTask"``); part of
        the clones' qualified names, so the cache files can be told apart.

    Returns
    -------
    dict of str to numba dispatcher
        The compiled entry points by template name. The same entries and bindings give
        the same dispatchers for the life of the process.
    """
    key = (tuple(id(e) for e in entries), tuple(sorted((n, id(f)) for n, f in bindings.items())))
    with _lock:
        made = _made.get(key)
        if made is not None:
            return made
        templates = _templates_reached(entries)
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
            options = {"_nrt": False} if getattr(fn, _TEMPLATE) == "leaf" else {}
            clones[id(fn)] = numba.njit(cache=cache and id(fn) in entry_ids, **options)(clone)
            namespaces.append(namespace)
        # Every name that refers to a reached template or a placeholder now refers to the
        # clone or the binding; numba reads these globals when it compiles.
        for namespace in namespaces:
            for name, value in list(namespace.items()):
                if is_template(value) and id(value) in clones:
                    namespace[name] = clones[id(value)]
                elif getattr(value, _UNBOUND, None) in bindings:
                    namespace[name] = bindings[getattr(value, _UNBOUND)]
        made = {e.__name__: clones[id(e)] for e in entries}
        _made[key] = made
        return made


def cache_stats(dispatchers: Iterable[Any]) -> dict[str, int]:
    """Cache hits and misses of compiled functions in this process (for tests, benchmarks)."""
    hits = misses = 0
    for d in dispatchers:
        hits += sum(d.stats.cache_hits.values())
        misses += sum(d.stats.cache_misses.values())
    return {"hits": hits, "misses": misses}
