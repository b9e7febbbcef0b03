"""What sdql logs, and where training figures go: :mod:`logging`, CSV, TensorBoard.

**Logging.** The library's messages (the run-folder runner's "compiling or loading the
training loop...", its line per checkpoint) are records of the ``"sdql"`` logger
hierarchy, one logger per module (``logging.getLogger(__name__)``), at ``INFO``. The
library never adds a handler, sets a level or prints them: an application decides
(``logging.basicConfig(level=logging.INFO)`` shows them). The ``sdql`` command does so
with :func:`echo_to_stderr`, which prints each message on stderr exactly as the command
printed it before it went through logging.

A message that begins a line and one that ends it (a compile: begun before, timed
after) are two records. The first carries ``sdql_open=True``; the second, a whole
message of its own for any other handler, carries ``sdql_tail``, the words that
:func:`echo_to_stderr` appends to the open line instead.

**Figures of a run.** :class:`CSVLogger` is a ``learn`` callback (see
:mod:`sdql.learn.callbacks`) that appends one row per chunk; :class:`TensorBoardLogger`
writes the same figures as TensorBoard scalars, with the ``tensorboard`` extra.

This module imports nothing heavy: the command line imports it on every start.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

#: The root of the library's loggers.
LOGGER = "sdql"
#: The extra that installs TensorBoard's writer.
TENSORBOARD_EXTRA = "tensorboard"

#: The columns of :class:`CSVLogger`, in order (see ``sdql.learn.callbacks.TrainingStatus``).
COLUMNS = (
    "episodes",
    "decisions",
    "wall_time_s",
    "sample_time",
    "searching",
    "checked_sample_time",
    "check_success",
)


# ---------------------------------------------------------------------- logging
class _Echo(logging.Handler):
    """Each record's message alone on stderr (``sys.stderr`` looked up at each write),
    joining an ``sdql_open`` record and the ``sdql_tail`` of the next on one line. Only
    the process that made it writes: a forked worker that inherits it stays silent."""

    def __init__(self, level: int) -> None:
        super().__init__(level)
        self._pid = os.getpid()
        self._open = False

    def emit(self, record: logging.LogRecord) -> None:
        if os.getpid() != self._pid:
            return
        try:
            tail = getattr(record, "sdql_tail", None)
            leave_open = bool(getattr(record, "sdql_open", False))
            if self._open and tail is not None:
                text = str(tail)
            else:
                text = ("\n" if self._open else "") + record.getMessage()
            self._open = leave_open
            self._write(text if leave_open else text + "\n")
        except Exception:
            self.handleError(record)

    def end_line(self) -> None:
        """End a line left open (the work stopped between its two records)."""
        if self._open and os.getpid() == self._pid:
            self._open = False
            self._write("\n")

    @staticmethod
    def _write(text: str) -> None:
        stream: TextIO = sys.stderr
        stream.write(text)
        stream.flush()


@contextlib.contextmanager
def echo_to_stderr(level: int = logging.INFO) -> Iterator[None]:
    """For the block, the ``"sdql"`` loggers' records at ``level`` and above printed on
    stderr, one message a line, as the ``sdql`` command shows them. The command line
    calls this; the library never does."""
    logger = logging.getLogger(LOGGER)
    handler = _Echo(level)
    previous = logger.level
    logger.addHandler(handler)
    if previous == logging.NOTSET or previous > level:
        logger.setLevel(level)
    try:
        yield
    finally:
        handler.end_line()
        logger.removeHandler(handler)
        logger.setLevel(previous)


# ------------------------------------------------------------------------ CSV
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


class CSVLogger:
    """A ``learn`` callback that appends one row per chunk to a CSV file.

    The columns are :data:`COLUMNS`: the episodes and decisions learned, the seconds
    spent learning (``wall_time_s_``), T in s being trained (the candidate the workable
    search probes, else the best T), whether a search is running, and the T and the
    greedy success of the search's last check (empty without one). ``learn`` calls it
    after every chunk (``chunk`` sets how many episodes that is); it only observes.

    Parameters
    ----------
    path : str or Path
        The file. One that exists gets rows appended (a resumed run continues its
        log); a new or empty one gets the header first.

    Examples
    --------
    >>> learner.learn(3000, callback=CSVLogger("runs/log.csv"), chunk=100)  # doctest: +SKIP
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: TextIO | None = None

    def on_training_start(self, learner: Any, episodes: int) -> None:
        self._open()

    def _open(self) -> TextIO:
        if self._file is None:
            if self.path.parent != Path():
                self.path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not self.path.exists() or self.path.stat().st_size == 0
            self._file = open(self.path, "a", newline="", encoding="utf-8")
            if fresh:
                csv.writer(self._file).writerow(COLUMNS)
        return self._file

    def __call__(self, learner: Any) -> None:
        from sdql.learn.callbacks import training_status

        status = training_status(learner)
        out = self._open()
        csv.writer(out).writerow([_cell(getattr(status, name)) for name in COLUMNS])
        out.flush()

    def on_training_end(self, learner: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


# ----------------------------------------------------------------- TensorBoard
def summary_writer_class() -> Any:
    """TensorBoard's ``SummaryWriter`` (PyTorch's, else tensorboardX's); an ImportError
    in one line naming the extra when neither is installed."""
    import importlib

    for module in ("torch.utils.tensorboard", "tensorboardX"):
        try:
            return importlib.import_module(module).SummaryWriter
        except ImportError:  # torch without tensorboard raises here too
            continue
    raise ImportError(
        "TensorBoard logging needs TensorBoard, an optional extra: pip install "
        f"'sdql[{TENSORBOARD_EXTRA}]' (sdql.logs.CSVLogger writes the same figures without it)"
    )


class TensorBoardLogger:
    """A ``learn`` callback that writes :class:`CSVLogger`'s figures as TensorBoard
    scalars (``sdql/<column>``, the step being the episode count), one per chunk.

    Needs the ``tensorboard`` extra; without it, building one raises an ImportError in
    one line naming it.

    Parameters
    ----------
    log_dir : str or Path
        The folder of the event files (``tensorboard --logdir`` reads it).
    """

    def __init__(self, log_dir: str | Path) -> None:
        self.log_dir = Path(log_dir)
        self._writer_class = summary_writer_class()
        self._writer: Any = None

    def on_training_start(self, learner: Any, episodes: int) -> None:
        if self._writer is None:
            self._writer = self._writer_class(log_dir=str(self.log_dir))

    def __call__(self, learner: Any) -> None:
        from sdql.learn.callbacks import training_status

        self.on_training_start(learner, 0)
        status = training_status(learner)
        for name in COLUMNS[1:]:
            value = getattr(status, name)
            if value is not None:
                self._writer.add_scalar(f"sdql/{name}", float(value), status.episodes)
        self._writer.flush()

    def on_training_end(self, learner: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
