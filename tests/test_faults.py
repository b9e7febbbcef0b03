"""The faults a long run meets: a full disk, an unwritable folder, SIGTERM.

At each write site of a run (config, checkpoint, curves, summary), of a sweep (its
tables, a run's checkpoint inside it) and of a reproduction (the report), a patched
``open`` makes one write fail: ENOSPC after half the data (a disk that fills up
midway), EACCES when the file is opened (a folder that refuses it). Each must end in
one ``sdql: error:`` line naming the file, the cause and what is left, exit status 1;
the folder must hold exactly what it held before the write began (no partial file);
and going on afterwards (``--resume``, or the same sweep again) must end identical to
an uninterrupted run. SIGTERM is sent to a real ``sdql train`` at seeded moments, like
the SIGKILL tests of ``test_crash.py``: it must exit within 2 s, say where its
checkpoint is, hold at least the episodes of its last progress line, and resume
bit-identical.

No test needs root or a real full disk. The runs share one compiled pair (the
pendulum of ``test_crash.py``) and run a few hundred episodes in this process.
"""

from __future__ import annotations

import builtins
import errno
import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from _refusal import FillsUp, run_cli

from sdql import _io

PENDULUM = "pendulum-constant"
EPISODES, EVERY = 300, 100
SETS = [
    "sdql.sample_times=[0.01, 0.02, 0.05]",
    f"run.checkpoint_every={EVERY}",
    "evaluation.episodes=20",
]
TRAIN = ["train", PENDULUM, "--episodes", str(EPISODES), *(a for s in SETS for a in ("--set", s))]
RUN_FILES = {"config.toml", "checkpoint.npz", "curves.csv", "summary.json"}
TIMING_FIELDS = {"wall_time_s", "compile_time_s", "compile_cache"}
CAUSES = {errno.ENOSPC: "the disk is full", errno.EACCES: "permission denied"}
CODES = pytest.mark.parametrize("code", sorted(CAUSES), ids=lambda c: errno.errorcode[c])


# ------------------------------------------------------------------ the fault
@dataclass
class Fault:
    """The ``nth`` write of file ``name`` fails with ``code``; ``before`` is what the
    watched folder held (names and bytes) when that write began."""

    name: str
    nth: int
    code: int
    watch: Path
    seen: int = 0
    before: dict[str, bytes] | None = None
    fired: bool = False


def contents(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by relative path, with its bytes."""
    if not root.exists():
        return {}
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture
def inject(monkeypatch) -> Iterator:
    """``inject(name, nth, code, watch)``: make that write fail (see :class:`Fault`)."""
    real_open = builtins.open

    def arm(name: str, nth: int, code: int, watch: Path) -> Fault:
        fault = Fault(name, nth, code, watch)

        def patched(path, mode="r", *args, **kwargs):
            if Path(path).name == f".{name}.tmp" and "w" in mode and not fault.fired:
                fault.seen += 1
                if fault.seen == fault.nth:
                    fault.fired = True
                    fault.before = contents(fault.watch)
                    if code == errno.EACCES:
                        raise PermissionError(code, os.strerror(code), str(path))
                    return FillsUp(real_open(path, mode, *args, **kwargs))
            return real_open(path, mode, *args, **kwargs)

        # sdql._io looks ``open`` up in its own globals first: only its writes fail.
        monkeypatch.setattr(_io, "open", patched, raising=False)
        return fault

    yield arm
    monkeypatch.delattr(_io, "open", raising=False)


def the_error(code: int, out: str, err: str, max_lines: int = 3) -> str:
    """Exit 1, no traceback, at most ``max_lines`` on stderr, the last one the error."""
    assert code == 1, f"exit status {code}; stderr: {err!r}"
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert 1 <= len(lines) <= max_lines, lines
    assert sum(line.startswith("sdql: error:") for line in lines) == 1, lines
    assert lines[-1].startswith("sdql: error: cannot write "), lines
    return lines[-1]


# ------------------------------------------------------------------ comparing runs
def checkpoint_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def episodes_in(folder: Path) -> int:
    return int(checkpoint_arrays(folder / "checkpoint.npz")["curve_steps"].shape[0])


def assert_same_run(folder: Path, reference: Path) -> None:
    """Bit-identical runs: every checkpoint array, the config, the curves, the summary
    (timings aside), and no temporary file."""
    assert {p.name for p in folder.iterdir()} == {p.name for p in reference.iterdir()}
    got, want = (checkpoint_arrays(f / "checkpoint.npz") for f in (folder, reference))
    assert got.keys() == want.keys()
    for key in sorted(got.keys() - {"wall_time_s", "meta"}):
        assert got[key].dtype == want[key].dtype, key
        assert np.array_equal(got[key], want[key]), key
    assert json.loads(str(got["meta"])) == json.loads(str(want["meta"]))
    for name in ("config.toml", "curves.csv"):
        if (reference / name).exists():
            assert (folder / name).read_bytes() == (reference / name).read_bytes(), name
    got_summary, want_summary = (
        {
            k: v
            for k, v in json.loads((f / "summary.json").read_text("utf-8")).items()
            if k not in TIMING_FIELDS
        }
        for f in (folder, reference)
    )
    assert got_summary == want_summary


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted run (it compiles or loads the shared pair for the module)."""
    folder = tmp_path_factory.mktemp("faults") / "reference"
    code, _, err = run_cli([*TRAIN, "--out", str(folder)])
    assert code == 0, err
    return folder


# ------------------------------------------------------------------ a run's files
# (file, which write of it fails, what the run still has afterwards)
RUN_SITES = [
    ("config.toml", 1, "nothing was written"),
    ("checkpoint.npz", 1, "no checkpoint was written yet"),
    ("checkpoint.npz", 2, f"the last checkpoint, at episode {EVERY}, is intact"),
    ("curves.csv", 1, f"the last checkpoint, at episode {EPISODES}, is intact"),
    ("summary.json", 1, f"the last checkpoint, at episode {EPISODES}, is intact"),
]


@CODES
@pytest.mark.parametrize(
    ("name", "nth", "kept"), RUN_SITES, ids=[f"{n}#{i}" for n, i, _ in RUN_SITES]
)
def test_a_refused_write_of_a_run_is_one_line_and_resumes_identical(
    tmp_path, inject, reference, name, nth, kept, code
):
    folder = tmp_path / "run"
    fault = inject(name, nth, code, folder)
    # The compile line, a line per checkpoint written, the error: three lines when the
    # second checkpoint fails (the done-when of a disk too small for a second one).
    checkpoints = {"checkpoint.npz": nth - 1, "config.toml": 0}.get(name, EPISODES // EVERY)
    line = the_error(*run_cli([*TRAIN, "--out", str(folder)]), max_lines=2 + checkpoints)
    assert fault.fired
    assert f"cannot write {folder / name}: {CAUSES[code]} ({os.strerror(code)})" in line
    assert kept in line
    # The folder holds what it held when the write began: the old files, no partial one.
    assert contents(folder) == fault.before
    if kept == "nothing was written":
        assert line.endswith("and run it again") and not folder.exists()
        argv = [*TRAIN, "--out", str(folder)]
    else:
        assert line.endswith("and resume with --resume")
        argv = [*TRAIN, "--out", str(folder), "--resume"]
    code_after, _, err = run_cli(argv)  # the fault fires once: this write succeeds
    assert code_after == 0, err
    assert_same_run(folder, reference)


def test_a_refused_write_names_the_cause_of_each_error():
    # Quota, read-only, a folder or a file in the way: the words and the remedy.
    from sdql.errors import WriteFailed

    for code, cause, remedy in [
        (errno.EDQUOT, "the disk quota is exceeded", "free space or raise the quota"),
        (errno.EROFS, "the file system is read-only", "make it writable or move the folder"),
        (errno.EISDIR, "a folder is in the way", "move it away"),
        (errno.ENOTDIR, "a file is in the way of a folder on the path", "move it away"),
    ]:
        error = WriteFailed("run/checkpoint.npz", OSError(code, os.strerror(code)))
        text = str(error.but("the last checkpoint, at episode 5, is intact", "resume"))
        assert text == (
            f"cannot write run/checkpoint.npz: {cause} ({os.strerror(code)}); "
            f"the last checkpoint, at episode 5, is intact; {remedy} and resume"
        )


def test_a_folder_in_the_way_of_a_file_is_a_runtime_failure(tmp_path, reference):
    # A real one, no patch: curves.csv is a folder when the run comes to write it.
    folder = tmp_path / "run"
    argv = [*TRAIN, "--out", str(folder)]
    code, _, err = run_cli([*argv[:3], "200", *argv[4:]])  # 200 of the 300 episodes
    assert code == 0, err
    (folder / "curves.csv").unlink()
    (folder / "curves.csv").mkdir()
    line = the_error(*run_cli([*argv, "--resume"]), max_lines=3)
    assert f"cannot write {folder / 'curves.csv'}: a folder is in the way" in line
    assert f"the last checkpoint, at episode {EPISODES}, is intact" in line
    assert not list(folder.glob(".*.tmp"))
    (folder / "curves.csv").rmdir()
    code, _, err = run_cli([*argv, "--resume"])
    assert code == 0, err
    assert_same_run(folder, reference)


# ------------------------------------------------------------------ a sweep's files
SWEEP = [
    "sweep",
    PENDULUM,
    "--grid",
    "sdql.shaping=none,square",
    "--workers",
    "1",
    "--set",
    "learning.episodes=200",
    *(a for s in SETS for a in ("--set", s)),
]


@pytest.fixture(scope="module")
def sweep_reference(tmp_path_factory, reference) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "reference"
    code, _, err = run_cli([*SWEEP, "--out", str(out)])
    assert code == 0, err
    return out


def assert_same_sweep(out: Path, reference: Path) -> None:
    assert (out / "sweep.csv").read_bytes() == (reference / "sweep.csv").read_bytes()
    rows = [json.loads((f / "sweep.json").read_text("utf-8"))["runs"] for f in (out, reference)]
    assert rows[0] == rows[1]
    for run in rows[1]:
        assert_same_run(out / run["run"], reference / run["run"])


@CODES
@pytest.mark.parametrize("name", ["sweep.csv", "sweep.json"])
def test_a_refused_sweep_table_is_one_line_and_the_rerun_is_identical(
    tmp_path, inject, sweep_reference, name, code
):
    out = tmp_path / "sweep"
    fault = inject(name, 1, code, out)
    code_now, stdout, err = run_cli([*SWEEP, "--out", str(out)])
    # Progress lines come first (one per run and the first), then the error.
    line = the_error(code_now, stdout, err, max_lines=5)
    assert f"cannot write {out / name}: {CAUSES[code]}" in line
    assert "every finished run is intact in its folder" in line
    assert line.endswith("and run the same command again")
    assert contents(out) == fault.before
    code_after, _, err = run_cli([*SWEEP, "--out", str(out)])
    assert code_after == 0, err
    assert_same_sweep(out, sweep_reference)


def rows_first(out: Path) -> str:
    """The name of a sweep's first run."""
    return json.loads((out / "sweep.json").read_text("utf-8"))["runs"][0]["run"]


@CODES
def test_a_run_refused_a_write_inside_a_sweep_is_a_failed_row_that_resumes(
    tmp_path, inject, sweep_reference, code
):
    out = tmp_path / "sweep"
    inject("checkpoint.npz", 2, code, out)  # the first run's second checkpoint
    code_now, stdout, err = run_cli([*SWEEP, "--out", str(out)])
    assert code_now == 1 and "Traceback" not in err, err
    last = err.splitlines()[-1]
    assert last.startswith(f"sdql: 1 of 2 runs failed (first: {rows_first(out)}: WriteFailed: ")
    assert last.endswith(f"; see {out / 'sweep.csv'}")
    progress = [line for line in err.splitlines() if line.startswith("sdql sweep: ")]
    assert progress[-2].startswith("sdql sweep: 1/2 runs done, 1 failed, ")
    assert progress[-1].startswith("sdql sweep: 2/2 runs done, 1 failed, ")
    rows = json.loads((out / "sweep.json").read_text("utf-8"))["runs"]
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert rows[0]["error"].startswith(f"WriteFailed: cannot write {out / rows[0]['run']}")
    assert CAUSES[code] in rows[0]["error"]
    assert f"the last checkpoint, at episode {EVERY}, is intact" in rows[0]["error"]
    assert "failed: WriteFailed: cannot write" in stdout  # the table printed says why
    assert episodes_in(out / rows[0]["run"]) == EVERY
    code_after, _, err = run_cli([*SWEEP, "--out", str(out)])
    assert code_after == 0, err
    assert_same_sweep(out, sweep_reference)


# ------------------------------------------------------------------ the report
REPRODUCE = ["reproduce", PENDULUM, "--quick", "--seeds", "1", "--workers", "1"]


def _results(out: Path) -> dict:
    """results.json without its timings (of the whole, and of each run)."""
    results = json.loads((out / "results.json").read_text("utf-8"))
    results.pop("meta")
    for row in results[PENDULUM]["seeds"]:
        row.pop("wall_time_s")
    return results


@pytest.fixture(scope="module")
def report_reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "reference"
    code, _, err = run_cli([*REPRODUCE, "--out", str(out)])
    assert code == 0, err
    return out


@CODES
def test_a_refused_report_is_one_line_and_the_rerun_is_identical(
    tmp_path, inject, report_reference, code
):
    out = tmp_path / "reproduction"
    fault = inject("report.md", 1, code, out)
    line = the_error(*run_cli([*REPRODUCE, "--out", str(out)]), max_lines=6)
    assert f"cannot write {out / 'report.md'}: {CAUSES[code]}" in line
    assert "every run and results.json are intact" in line
    assert contents(out) == fault.before
    code_after, _, err = run_cli([*REPRODUCE, "--out", str(out)])
    assert code_after == 0, err
    assert _results(out) == _results(report_reference)
    assert (out / "report.md").is_file() and (out / "report.html").is_file()


# ------------------------------------------------------------------ SIGTERM
TERM_EPISODES, TERM_EVERY = 8000, 1000
TERM_SETS = ["sdql.sample_times=[0.01, 0.02, 0.05]", f"run.checkpoint_every={TERM_EVERY}"]
TERM_TRAIN = [
    "train",
    PENDULUM,
    "--episodes",
    str(TERM_EPISODES),
    "--no-eval",
    *(a for s in TERM_SETS for a in ("--set", s)),
]
PROGRESS_LINE = re.compile(rf"^{PENDULUM}: (\d+)/{TERM_EPISODES} episodes done")
SEED = 25  # of the SIGTERM moments


@dataclass
class Terminated:
    """One ``sdql train`` sent SIGTERM: when, how long it took to exit, what it said."""

    plan: str
    exit_status: int
    seconds_to_exit: float
    before: list[str]  # the stderr lines printed before the signal
    stderr: list[str]
    episodes: int | None  # in the checkpoint afterwards
    progress: list[int] = field(default_factory=list)  # episodes of each progress line


def terminate(folder: Path, log: Path, ready, delay: float, plan: str) -> Terminated:
    """Start ``sdql train`` (resuming once the folder holds a run), SIGTERM it ``delay``
    seconds after ``ready(stderr_text)`` holds, and wait for it to exit."""
    resume = ["--resume"] if (folder / "config.toml").exists() else []
    log.write_bytes(b"")
    with open(log, "ab") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sdql", *TERM_TRAIN, "--out", str(folder), *resume],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
        )
    try:
        deadline = time.monotonic() + 180
        while not ready(log.read_text("utf-8", "replace")):
            assert proc.poll() is None, f"{plan}: ended before the signal\n{log.read_text()}"
            assert time.monotonic() < deadline, f"{plan}: never ready\n{log.read_text()}"
            time.sleep(0.002)
        time.sleep(delay)
        before = log.read_text("utf-8", "replace").splitlines()
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
        seconds = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = log.read_text("utf-8", "replace").splitlines()
    episodes = episodes_in(folder) if (folder / "checkpoint.npz").exists() else None
    progress = [int(m.group(1)) for line in before if (m := PROGRESS_LINE.match(line))]
    return Terminated(plan, proc.returncode, seconds, before, lines, episodes, progress)


def progress_lines(n: int):
    return lambda text: sum(bool(PROGRESS_LINE.match(line)) for line in text.splitlines()) >= n


@pytest.fixture(scope="module")
def terminated(tmp_path_factory, reference) -> dict:
    """A run sent SIGTERM mid-training at a seeded moment, then resumed to the end in
    this process, and the same run uninterrupted."""
    base = tmp_path_factory.mktemp("sigterm")
    rng = random.Random(SEED)
    folder = base / "run"
    attempts = [
        terminate(
            folder,
            base / "training.log",
            progress_lines(rng.randint(1, 4)),
            rng.uniform(0.0, 0.2),
            "training",
        )
    ]
    code, _, err = run_cli([*TERM_TRAIN, "--out", str(folder), "--resume"])
    assert code == 0, err
    want = base / "reference"
    code, _, err = run_cli([*TERM_TRAIN, "--out", str(want)])
    assert code == 0, err
    return {"folder": folder, "reference": want, "attempts": attempts}


def assert_clean_stop(attempt: Terminated) -> None:
    """Exit 143 within 2 s with one line naming the checkpoint, which holds at least
    the episodes of the last progress line printed before the signal."""
    assert attempt.exit_status == 128 + signal.SIGTERM, attempt
    assert attempt.seconds_to_exit < 2.0, attempt
    assert "Traceback" not in "\n".join(attempt.stderr), attempt.stderr
    last = attempt.stderr[-1]
    if attempt.episodes is None:
        assert last == "sdql: interrupted by SIGTERM; resume with --resume", last
    else:
        assert last == (
            f"sdql: interrupted by SIGTERM; the checkpoint at episode {attempt.episodes} "
            "is intact; resume with --resume"
        ), last
    if attempt.progress:
        assert attempt.episodes is not None and attempt.episodes >= attempt.progress[-1]


def test_sigterm_mid_training_stops_cleanly_within_two_seconds(terminated):
    (attempt,) = terminated["attempts"]
    assert attempt.progress, attempt.before  # the signal came after a progress line
    assert_clean_stop(attempt)
    # Stopped at the end of a chunk, not at the last periodic checkpoint.
    assert attempt.episodes < TERM_EPISODES


def test_sigterm_then_resume_is_bit_identical(terminated):
    assert_same_run(terminated["folder"], terminated["reference"])
    assert not list(terminated["folder"].glob(".*.tmp"))


@pytest.mark.expensive
def test_sigterm_at_seeded_moments_then_resume_is_bit_identical(tmp_path, reference):
    # Start-up (compiling or loading the loop), then twice in training at seeded moments.
    rng = random.Random(SEED + 1)
    folder = tmp_path / "run"
    log = tmp_path / "attempt.log"
    attempts = [
        terminate(folder, log, lambda t: "compiling or loading" in t, 0.0, "starting"),
        terminate(folder, log, progress_lines(rng.randint(1, 3)), rng.uniform(0, 0.3), "a"),
        terminate(folder, log, progress_lines(rng.randint(1, 2)), rng.uniform(0, 0.3), "b"),
    ]
    for attempt in attempts:
        assert_clean_stop(attempt)
    code, _, err = run_cli([*TERM_TRAIN, "--out", str(folder), "--resume"])
    assert code == 0, err
    want = tmp_path / "reference"
    code, _, err = run_cli([*TERM_TRAIN, "--out", str(want)])
    assert code == 0, err
    assert_same_run(folder, want)


SWEEP_EPISODES = 20000  # each run trains for seconds, so the signal finds both under way


@pytest.mark.expensive
@pytest.mark.parametrize("backend", [["--workers", "2"], ["--address", "local-ray"]])
def test_sigterm_to_a_sweep_checkpoints_its_runs_and_the_rerun_resumes(
    tmp_path, reference, backend
):
    # The driver passes SIGTERM on to its workers (a pool's by a signal, Ray's by
    # ray.cancel), which stop their runs at a chunk's end with a checkpoint; the same
    # sweep run again resumes them.
    if "local-ray" in backend:
        pytest.importorskip("ray")
    out, log = tmp_path / "sweep", tmp_path / "sweep.log"
    argv = [
        "sweep",
        PENDULUM,
        "--grid",
        "sdql.shaping=none,square",
        *backend,
        "--no-eval",
        *(a for s in TERM_SETS for a in ("--set", s)),
        "--set",
        f"learning.episodes={SWEEP_EPISODES}",
    ]
    with open(log, "ab") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sdql", *argv, "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
        )
    try:
        deadline = time.monotonic() + 180
        while len(runs := sorted(p.parent for p in out.glob("*/checkpoint.npz"))) < 2:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.005)
        proc.send_signal(signal.SIGTERM)  # to the driver only
        sent = time.monotonic()
        proc.wait(timeout=60)
        seconds = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = log.read_text("utf-8").splitlines()
    assert proc.returncode == 128 + signal.SIGTERM, lines
    assert lines[-1] == "sdql: interrupted by SIGTERM; run the same command again to resume"
    # A chunk, a checkpoint, the workers' exit after sending their results (and Ray's
    # shutdown, 4-5 s here).
    assert seconds < (5.0 if "--workers" in backend else 20.0), seconds
    stopped = [episodes_in(r) for r in runs]
    assert all(0 < e < SWEEP_EPISODES for e in stopped), stopped
    assert not list(out.rglob(".*.tmp"))
    serial = [*argv[:4], "--workers", "1", *argv[6:]]
    code, _, err = run_cli([*serial, "--out", str(out)])
    assert code == 0, err
    want = tmp_path / "reference"
    code, _, err = run_cli([*serial, "--out", str(want)])
    assert code == 0, err
    assert_same_sweep(out, want)
