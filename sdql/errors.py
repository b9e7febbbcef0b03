"""Exceptions the command line turns into one-line messages (light to import)."""

from __future__ import annotations

from typing import Any


class ConfigError(ValueError):
    """A config problem; its message names the key and the allowed values."""


class RunsFailed(RuntimeError):
    """Some runs of a sweep failed; the sweep table records each one's error."""

    def __init__(self, failed: int, total: int, first: str, table: str):
        runs = "run" if total == 1 else "runs"
        super().__init__(f"{failed} of {total} {runs} failed (first: {first}); see {table}")
        self.failed = failed
        self.total = total


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped the work at a safe point (see :mod:`sdql.interrupts`).

    ``episodes`` is what the run's checkpoint holds once it was written, else None;
    ``then`` is what to do next, when it is not the command's usual way to resume.
    """

    def __init__(self, signum: int, episodes: int | None = None, then: str | None = None):
        super().__init__(signum, episodes, then)
        self.signum = signum
        self.episodes = episodes
        self.then = then

    @property
    def exit_status(self) -> int:
        """128 + the signal number, the shell's convention: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum

    def __str__(self) -> str:
        import signal

        name = signal.Signals(self.signum).name
        kept = (
            ""
            if self.episodes is None
            else f"; the checkpoint at episode {self.episodes} is intact"
        )
        return f"interrupted by {name}{kept}"


#: errno codes and what they mean for a file that could not be written: the cause, in
#: words, and what the user can do about it.
_WRITE_CAUSES = {
    "ENOSPC": ("the disk is full", "free space"),
    "EDQUOT": ("the disk quota is exceeded", "free space or raise the quota"),
    "EROFS": ("the file system is read-only", "make it writable or move the folder"),
    "EACCES": ("permission denied", "make the folder writable"),
    "EPERM": ("operation not permitted", "make the folder writable"),
    "EISDIR": ("a folder is in the way", "move it away"),
    "ENOTDIR": ("a file is in the way of a folder on the path", "move it away"),
    "EEXIST": ("a file is in the way", "move it away"),
}


class WriteFailed(OSError):
    """A file could not be written: a full disk, a quota, a read-only or unwritable
    folder, a file in the way. The message names the file, the cause, what the work
    still has (``kept``) and what to do (``then``); the file's old version, if any, is
    intact (every write is atomic) and no partial file is left."""

    def __init__(self, path: str, error: OSError, kept: str = "", then: str = ""):
        super().__init__(error.errno, error.strerror, path)
        self.path = path
        self.kept = kept
        self.then = then or "run the same command again"

    @property
    def cause(self) -> str:
        import errno

        code = errno.errorcode.get(self.errno or 0, "")
        cause, _ = _WRITE_CAUSES.get(code, (self.strerror or "an OS error", ""))
        return cause

    @property
    def remedy(self) -> str:
        import errno

        code = errno.errorcode.get(self.errno or 0, "")
        return _WRITE_CAUSES.get(code, ("", "fix that"))[1]

    def but(self, kept: str | None = None, then: str | None = None) -> WriteFailed:
        """The same failure, with what the work still has and what to do next."""
        error = OSError(self.errno, self.strerror)
        return WriteFailed(
            self.path,
            error,
            self.kept if kept is None else kept,
            self.then if then is None else then,
        )

    def __str__(self) -> str:
        parts = [f"cannot write {self.path}: {self.cause} ({self.strerror})"]
        if self.kept:
            parts.append(self.kept)
        parts.append(f"{self.remedy} and {self.then}")
        return "; ".join(parts)

    def __reduce__(self) -> Any:
        return (_rebuild_write_failed, (self.path, self.errno, self.strerror, self.kept, self.then))


def _rebuild_write_failed(
    path: str, code: int | None, strerror: str | None, kept: str, then: str
) -> WriteFailed:
    return WriteFailed(path, OSError(code, strerror), kept, then)


class UserCodeError(ValueError, TypeError):
    """A plant or task of the user's own does not fit sdql's interface; its message names
    the function, what sdql expected and what it found (a ValueError for the command
    line's exit status 2, and a TypeError, which it is)."""


class NullAddressError(RuntimeError):
    """A compiled callback has no machine address: compiled code would call address 0
    and kill the process, so sdql refuses before the call (see ``sdql.compiled``)."""


class UserCodeWarning(UserWarning):
    """A plant or task of the user's own runs, but does something that is rarely meant
    (a start distribution that ignores its draws); the command line prints it in one line."""
