"""Record the write-side file operations a process makes under one folder, and check them.

In a test, :func:`install` patches this process (pass ``monkeypatch.setattr`` to undo
it afterwards). As a script, ``python tests/_audit.py ARGS`` runs ``sdql ARGS`` with
the hooks set from the environment and saves the log at exit:

- ``SDQL_TEST_FOLDER``: the folder to watch (required);
- ``SDQL_TEST_AUDIT=FILE``: record operations and save them to FILE as JSON;
- ``SDQL_TEST_SLOW_FSYNC=S``: make every fsync take S seconds longer, from the start or,
  with ``SDQL_TEST_SLOW_AFTER=NAME``, once NAME has been replaced, so that a kill timed
  on seeing a temporary file lands inside that write.

A log entry is ``[seconds, kind, ...]``: ``open PATH FD`` (a Python-level open for
writing), ``os.open PATH WRITES FD``, ``fsync FD``, ``replace SRC DST`` and
``rename SRC DST``.
"""

from __future__ import annotations

import builtins
import io
import os
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any


def install(
    folder: str | os.PathLike[str],
    log: list[list[Any]],
    setattr: Callable[[Any, str, Any], None] = setattr,  # e.g. monkeypatch.setattr
    slow: float = 0.0,
    slow_after: str = "",
) -> None:
    """Wrap open, os.open, os.fsync, os.replace and os.rename to append to ``log``."""
    root = os.path.abspath(folder)
    start = time.monotonic()
    state = {"slow": slow > 0 and not slow_after}

    def where(path: Any) -> str | None:
        try:
            return os.path.abspath(os.fsdecode(path))
        except TypeError:
            return None

    def ours(path: Any) -> bool:
        name = where(path)
        return name is not None and (name == root or name.startswith(root + os.sep))

    def note(*event: Any) -> None:
        log.append([time.monotonic() - start, *event])

    real_open, real_os_open = builtins.open, os.open
    real_fsync, real_replace, real_rename = os.fsync, os.replace, os.rename

    def audited_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        handle = real_open(file, mode, *args, **kwargs)
        if not isinstance(file, int) and set(mode) & set("wax+") and ours(file):
            note("open", where(file), handle.fileno())
        return handle

    def audited_os_open(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        fd = real_os_open(path, flags, *args, **kwargs)
        if ours(path):
            writes = bool(flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC))
            note("os.open", where(path), writes, fd)
        return fd

    def audited_fsync(fd: int) -> None:
        if state["slow"]:
            time.sleep(slow)
        note("fsync", fd)
        real_fsync(fd)

    def moved(real: Callable[..., None], kind: str) -> Callable[..., None]:
        def call(src: Any, dst: Any, *args: Any, **kwargs: Any) -> None:
            real(src, dst, *args, **kwargs)
            if ours(dst):
                note(kind, where(src), where(dst))
                if slow and os.path.basename(os.fsdecode(dst)) == slow_after:
                    state["slow"] = True

        return call

    setattr(builtins, "open", audited_open)
    setattr(io, "open", audited_open)
    setattr(os, "open", audited_os_open)
    setattr(os, "fsync", audited_fsync)
    setattr(os, "replace", moved(real_replace, "replace"))
    setattr(os, "rename", moved(real_rename, "rename"))


def check_atomic(log: list[list[Any]], folder: str | os.PathLike[str]) -> Counter:
    """Assert every write under ``folder`` was atomic and durable; count replaces per file.

    Atomic: each file opened for writing is a temporary ``.NAME.tmp`` beside its target,
    never the target, and reaches it only by ``os.replace``. Durable: the temporary file
    is fsynced before the replace, and the folder is fsynced after it (the new entry is
    on disk only then). No file is opened for writing with ``os.open``.
    """
    root = os.path.abspath(folder)
    open_files: dict[int, str] = {}  # fd -> temporary file open for writing
    folders: dict[int, str] = {}  # fd -> folder opened (to fsync it)
    synced: set[str] = set()
    unsynced_folders: set[str] = set()  # folders with a replace not yet fsynced
    replaced: Counter = Counter()
    for _, kind, *rest in log:
        if kind == "open":
            path, fd = rest
            name = os.path.basename(path)
            assert name.startswith(".") and name.endswith(".tmp"), f"{path} written in place"
            open_files[fd] = path
            synced.discard(path)
        elif kind == "os.open":
            path, writes, fd = rest
            assert not writes, f"{path} opened for writing with os.open"
            folders[fd] = path
        elif kind == "fsync":
            (fd,) = rest
            if fd in open_files:
                synced.add(open_files.pop(fd))
            elif fd in folders:
                unsynced_folders.discard(folders[fd])
        elif kind in ("replace", "rename"):
            src, dst = rest
            target = Path(dst)
            assert Path(src) == target.parent / f".{target.name}.tmp", (src, dst)
            assert src in synced, f"{dst} replaced before its temporary file was fsynced"
            synced.discard(src)
            unsynced_folders.add(str(target.parent))
            replaced[str(target.relative_to(root))] += 1
        else:  # pragma: no cover - the log has only these kinds
            raise AssertionError(kind)
    assert not unsynced_folders, f"folders not fsynced after a replace: {unsynced_folders}"
    return replaced


if __name__ == "__main__":
    import atexit
    import json
    import runpy
    import sys

    events: list[list[Any]] = []
    audit = os.environ.get("SDQL_TEST_AUDIT")
    install(
        os.environ["SDQL_TEST_FOLDER"],
        events,
        slow=float(os.environ.get("SDQL_TEST_SLOW_FSYNC", "0")),
        slow_after=os.environ.get("SDQL_TEST_SLOW_AFTER", ""),
    )
    if audit:
        real_open = io.FileIO  # not the patched open: the log itself is not audited

        def save() -> None:
            with real_open(audit, "w") as handle:
                handle.write(json.dumps(events).encode("utf-8"))

        atexit.register(save)
    sys.argv = ["sdql", *sys.argv[1:]]
    runpy.run_module("sdql", run_name="__main__", alter_sys=True)
