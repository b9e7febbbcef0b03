"""Bad input to ``sdql``: exit status 2, one ``sdql: error:`` line, nothing written.

Every case runs the real command (in-process through :func:`sdql.cli.main`, a few as
real processes) and checks, through ``tests/_refusal.py``: exit status 2, nothing on
stdout, exactly one stderr line starting ``sdql: error:`` that names the field or
problem *and what is allowed*, no traceback, and a file system left exactly as it was
(names, bytes, modes and mtimes of everything under the test's folder, so an existing
run folder stays byte-identical and no half-written or temporary file appears).

These cases add to the ~30 in ``tests/test_cli.py`` (a bracket-malformed file, unknown
``[bogus]``, ``learning.alpha``/``gamma``/``epsilon`` ranges, one-bin and over-budget
grids, ``--set`` syntax, a missing config file, ``--out`` a file, a truncated checkpoint,
``--resume`` with another ``learning.alpha``). Checkpoints and run folders of another
``format_version`` are refused in ``tests/test_crash.py``. Each config and scenario case
is one edit of a base text that is itself valid, so a case can only fail for its edit.
"""

from __future__ import annotations

import builtins
import contextlib
import errno
import io
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, refuse_reads, run_cli, write_run

from sdql import integrate
from sdql.experiments import config as cfg
from sdql.multiagent import scenario as scen
from sdql.systems import CartPoleParams

COARSE = "planar-robot-coarse"
PENDULUM = "pendulum-constant"


def shipped(name: str) -> str:
    return (resources.files("sdql.experiments") / "configs" / f"{name}.toml").read_text("utf-8")


def edit(name: str, old: str, new: str) -> str:
    """The shipped config ``name`` with its first ``old`` replaced by ``new``."""
    text = shipped(name)
    assert old in text, f"{old!r} not in {name}"
    return text.replace(old, new, 1)


def coarse(old: str, new: str) -> str:
    return edit(COARSE, old, new)


def pendulum(old: str, new: str) -> str:
    return edit(PENDULUM, old, new)


COARSE_GRID = "grid = { low = [-10.0, -10.0], high = [10.0, 10.0], bins = [5, 5] }"
COARSE_RUN = "[run]\nseed = 0\ncheckpoint_every = 1000\n"

# Each case: (config text, substrings of the error line: the field, then what is allowed).
BAD_CONFIGS: dict[str, tuple[str | bytes, tuple[str, ...]]] = {
    # ---- malformed files
    "toml-duplicate-key": (
        coarse("alpha = 0.1", "alpha = 0.1\nalpha = 0.2"),
        ("is not valid TOML", "line"),
    ),
    "toml-unterminated-string": (
        coarse('kind = "planar_robot"', 'kind = "planar_robot'),
        ("is not valid TOML",),
    ),
    "toml-not-utf8": (
        coarse("tau = 0.01", "tau = 0.01\n# caf\udce9").encode("utf-8", "surrogateescape"),
        ("is not UTF-8 text", "must be UTF-8"),
    ),
    # ---- unknown sections and keys: the message lists the allowed keys
    "unknown-top-level-key": ('colour = "red"\n' + shipped(COARSE), ("config.colour", "allowed:")),
    "unknown-system-key": (coarse("tau = 0.01", "tau = 0.01\nwings = 2"), ("system.wings",)),
    # A key of another plant lists only this plant's keys.
    "key-of-another-plant": (
        coarse("tau = 0.01", "tau = 0.01\ncart_mass = 5.0"),
        ("system.cart_mass", "allowed: kind, tau"),
    ),
    "unknown-task-key": (
        coarse("step = 5.0", "step = 5.0\ncolour = 1"),
        ("task.colour", "allowed:"),
    ),
    "unknown-grid-key": (
        coarse("bins = [5, 5] }", "bins = [5, 5], step = 1.0 }"),
        ("learning.grid.step", "allowed: bins, high, low"),
    ),
    "unknown-run-key": (
        coarse("checkpoint_every = 1000", "checkpoint_every = 1000\nresume = true"),
        ("run.resume", "allowed: checkpoint_every, seed"),
    ),
    "unknown-subsection": (
        shipped(COARSE) + "\n[learning.schedule]\nkind = 1\n",
        ("learning.schedule", "allowed:"),
    ),
    "unknown-sample-time-range-key": (
        coarse(
            "sample_times = [0.05]",
            "sample_times = { start = 0.05, stop = 0.1, step = 0.01, count = 3 }",
        ),
        ("sdql.sample_times.count", "allowed: start, step, stop"),
    ),
    # ---- wrong types
    "section-not-a-table": (
        "run = 3\n" + shipped(COARSE).replace(COARSE_RUN, ""),
        ("[run] must be a table",),
    ),
    "episodes-string": (
        coarse("episodes = 3000", 'episodes = "many"'),
        ("learning.episodes", "integer >= 1"),
    ),
    "bins-float": (coarse("bins = [5, 5]", "bins = [5.5, 5]"), ("learning.grid.bins[0]", ">= 2")),
    "kind-number": (
        coarse('kind = "planar_robot"', "kind = 3"),
        ("system.kind", "one of cartpole, planar_robot"),
    ),
    "seed-float": (coarse("seed = 0", "seed = 1.5"), ("run.seed", "integer >= 0")),
    "alpha-boolean": (coarse("alpha = 0.1", "alpha = true"), ("learning.alpha", "in (0, 1]")),
    # A string is not split into per-dimension widths.
    "knn-widths-string": (
        coarse("\nk = 1\n", '\nk = 1\nknn_widths = "grid"\n'),
        ("learning.knn_widths", "list of widths > 0"),
    ),
    # Nor is a string goal split into characters.
    "goal-string": (
        coarse("goal = [0.0, 0.0]", 'goal = "origin"'),
        ("task.goal", "a list like [0.0, 0.0]"),
    ),
    "goal-table": (
        coarse("goal = [0.0, 0.0]", "goal = { x = 0.0, y = 0.0 }"),
        ("task.goal", "a list like"),
    ),
    "evaluation-sample-times-scalar": (
        coarse("episodes = 200", "episodes = 200\nsample_times = 0.1"),
        ("evaluation.sample_times", "list of seconds"),
    ),
    "shaping-number": (
        coarse('shaping = "none"', "shaping = 2"),
        ("sdql.shaping", "one of 'none'"),
    ),
    "grid-low-string": (
        coarse("low = [-10.0, -10.0]", 'low = "auto"'),
        ("learning.grid.low", "list with one entry per observation dimension"),
    ),
    # ---- NaN and infinity, as TOML writes them
    "tau-nan": (coarse("tau = 0.01", "tau = nan"), ("system.tau", "finite and > 0")),
    "gamma-inf": (
        coarse("gamma = 0.99", "gamma = inf"),
        ("learning.gamma", "finite and in [0, 1)"),
    ),
    "alpha-nan": (coarse("alpha = 0.1", "alpha = nan"), ("learning.alpha", "finite and in (0, 1]")),
    "sample-time-inf": (
        coarse("sample_times = [0.05]", "sample_times = [inf]"),
        ("sdql.sample_times[0]", "finite and > 0"),
    ),
    "sample-time-range-stop-nan": (
        coarse("sample_times = [0.05]", "sample_times = { start = 0.05, stop = nan, step = 0.01 }"),
        ("sdql.sample_times.stop", "finite and > 0"),
    ),
    "grid-low-minus-inf": (
        coarse("low = [-10.0, -10.0]", "low = [-inf, -10.0]"),
        ("learning.grid.low[0]", "finite"),
    ),
    "goal-nan": (coarse("goal = [0.0, 0.0]", "goal = [nan, 0.0]"), ("task.goal", "finite")),
    "max-time-inf": (
        coarse("max_time = 30.0", "max_time = inf"),
        ("task.max_time", "finite and > 0"),
    ),
    "h-nan": (pendulum("h = 0.01", "h = nan"), ("learning.h", "finite and > 0")),
    "evaluation-sample-time-nan": (
        coarse("episodes = 200", "episodes = 200\nsample_times = [nan]"),
        ("evaluation.sample_times[0]", "finite and > 0"),
    ),
    # ---- zero and negative times, masses, lengths, grids and episode counts
    "pole-mass-zero": (pendulum("pole_mass = 1.0", "pole_mass = 0.0"), ("system.pole_mass", "> 0")),
    "cart-mass-negative": (
        pendulum("cart_mass = 5.0", "cart_mass = -5.0"),
        ("system.cart_mass", "> 0"),
    ),
    "pole-length-zero": (
        pendulum("pole_length = 2.0", "pole_length = 0.0"),
        ("system.pole_length", "> 0"),
    ),
    "tau-negative": (coarse("tau = 0.01", "tau = -0.01"), ("system.tau", "> 0")),
    "max-time-zero": (coarse("max_time = 30.0", "max_time = 0.0"), ("task.max_time", "> 0")),
    "max-time-negative": (pendulum("max_time = 5.0", "max_time = -5.0"), ("task.max_time", "> 0")),
    "h-zero": (pendulum("h = 0.01", "h = 0.0"), ("learning.h", "> 0")),
    "h-negative": (pendulum("h = 0.01", "h = -0.01"), ("learning.h", "> 0")),
    "sample-time-zero": (
        coarse("sample_times = [0.05]", "sample_times = [0.05, 0.0]"),
        ("sdql.sample_times[1]", "> 0"),
    ),
    "sample-time-range-start-zero": (
        pendulum("start = 0.01", "start = 0.0"),
        ("sdql.sample_times.start", "> 0"),
    ),
    "sample-time-range-step-negative": (
        pendulum("step = 0.01", "step = -0.01"),
        ("sdql.sample_times.step", "> 0"),
    ),
    "sample-time-range-backwards": (
        pendulum("stop = 0.1", "stop = 0.001"),
        ("sdql.sample_times.stop", ">= start"),
    ),
    "bins-zero": (coarse("bins = [5, 5]", "bins = [0, 5]"), ("learning.grid.bins[0]", ">= 2")),
    "bins-negative": (coarse("bins = [5, 5]", "bins = [5, -5]"), ("learning.grid.bins[1]", ">= 2")),
    "grid-high-not-above-low": (
        coarse("high = [10.0, 10.0]", "high = [-10.0, 10.0]"),
        ("learning.grid.high[0]", "> low[0]"),
    ),
    "episodes-negative": (
        coarse("episodes = 3000", "episodes = -3"),
        ("learning.episodes", "integer >= 1"),
    ),
    "evaluation-episodes-zero": (
        coarse("episodes = 200", "episodes = 0"),
        ("evaluation.episodes", "integer >= 1"),
    ),
    "checkpoint-every-negative": (
        coarse("checkpoint_every = 1000", "checkpoint_every = -1"),
        ("run.checkpoint_every", "integer >= 1"),
    ),
    "move-step-zero": (coarse("step = 5.0", "step = 0.0"), ("task.step", "> 0")),
    "goal-tolerance-negative": (
        coarse("goal_tolerance = 1.0", "goal_tolerance = -1.0"),
        ("task.goal_tolerance", "> 0"),
    ),
    "memory-budget-negative": (
        coarse("\nk = 1\n", "\nk = 1\nmemory_budget_mb = -1\n"),
        ("learning.memory_budget_mb", "integer >= 1"),
    ),
    # ---- empty and misshapen grids: the message names the observation's dimensions
    "grid-empty-lists": (
        coarse(COARSE_GRID, "grid = { low = [], high = [], bins = [] }"),
        ("learning.grid", "2 entries", "(x, y)"),
    ),
    "grid-empty-table": (
        coarse(COARSE_GRID, "grid = {}"),
        ("learning.grid.low", "one entry per observation dimension"),
    ),
    "grid-missing": (coarse(COARSE_GRID, ""), ("learning.grid is required",)),
    "grid-too-few-dimensions": (
        pendulum("low = [-10.0, -0.20944, -0.5236]", "low = [-0.20944, -0.5236]"),
        ("learning.grid", "3 entries", "(x_ddot_est, theta, theta_dot)"),
    ),
    # ---- Q tables over the memory budget
    # 10^6 points x 100 sample times x 5 actions x 8 B = 3815 MiB > the default 2048 MiB.
    "grid-over-the-default-budget": (
        pendulum("bins = [5, 25, 31]", "bins = [300, 300, 100]"),
        ("learning.grid", "3433 MiB", "2048 MiB budget", "fewer bins"),
    ),
    "grid-over-a-set-budget": (
        coarse("bins = [5, 5] }", "bins = [200, 200] }\nmemory_budget_mb = 1"),
        ("learning.grid", "over the 1 MiB budget"),
    ),
    # Refused before a billion-entry list is built (it would exhaust memory first).
    "sample-time-range-too-many": (
        coarse("sample_times = [0.05]", "sample_times = { start = 0.01, stop = 1.0, step = 1e-9 }"),
        ("sdql.sample_times", "990000000 sample times", "at most 100000"),
    ),
    # ---- the name becomes the default run folder runs/NAME-seedSEED
    "name-escapes-runs": (
        coarse('name = "planar-robot-coarse"', 'name = "../escape"'),
        ("name", "without /"),
    ),
}


def test_every_config_case_edits_a_valid_base():
    # The base texts resolve, so each case is refused for its edit alone.
    for name in (COARSE, PENDULUM):
        cfg.resolve(cfg.parse_text(shipped(name), name))
    assert len(BAD_CONFIGS) >= 40


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config_file(tmp_path, monkeypatch, case):
    text, needles = BAD_CONFIGS[case]
    path = tmp_path / f"{case}.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    monkeypatch.chdir(tmp_path)  # the default run folder runs/NAME-seed0 would land here
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", str(path)]), *needles)


# ------------------------------------------------------------- T below h
def test_advance_holds_a_sample_time_below_the_step_for_exactly_that_time():
    # T < h is one RK4 step of length T (not h, and not zero steps).
    plant = CartPoleParams()
    state = np.array([0.0, 0.0, 0.1, 0.0])
    force = np.array([20.0])
    assert integrate.step_plan(0.004, 0.01) == (1, 0.004)
    assert integrate.step_plan(0.015, 0.01) == (2, 0.0075)
    work = integrate.work_array(4)
    one_step = state.copy()
    integrate.plant_kernels(plant)["rk4_step"](one_step, force, plant.as_array(), 0.004, work)
    held = integrate.advance(plant, state, force, 0.004, h=0.01)
    assert np.array_equal(held, one_step)
    longer = state.copy()
    integrate.plant_kernels(plant)["rk4_step"](longer, force, plant.as_array(), 0.01, work)
    assert not np.allclose(held, longer)  # a step of h would overshoot T


def test_a_run_with_sample_times_below_the_step_trains(tmp_path):
    # T = 0.004 s and 0.006 s are below h = 0.01 s and allowed: each decision is one RK4
    # step of T; 0.015 s is two steps of 0.0075 s. A short max_time makes some episodes
    # time out, and a timed-out episode at T lasts exactly ceil(max_time / T) decisions,
    # which it would not if the clock advanced by h.
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(
        [
            "train",
            PENDULUM,
            "--episodes",
            "60",
            "--no-eval",
            "--out",
            str(out),
            "--set",
            "sdql.sample_times=[0.004, 0.006, 0.015]",
            "--set",
            "learning.h=0.01",
            "--set",
            "task.max_time=0.12",
        ]
    )
    assert code == 0, stderr
    assert "60 episodes" in stdout
    summary = json.loads((out / "summary.json").read_text("utf-8"))
    rows = [line.split(",") for line in (out / "curves.csv").read_text("utf-8").splitlines()[1:]]
    assert len(rows) == 60
    steps_per_decision = {0.004: 1, 0.006: 1, 0.015: 2}
    assert summary["rk4_steps"] == sum(steps_per_decision[float(r[1])] * int(r[3]) for r in rows)
    assert summary["decisions"] == sum(int(r[3]) for r in rows)
    timeouts = {(float(r[1]), int(r[3])) for r in rows if r[4] == "timeout"}
    assert {t for t, _ in timeouts} >= {0.004, 0.006}  # below-h sample times did run
    for t, steps in timeouts:
        assert steps == {0.004: 30, 0.006: 20, 0.015: 8}[t], (t, steps)


# --------------------------------------------------------------- paths
@contextlib.contextmanager
def denied(target: Path) -> Iterator[None]:
    """Make ``target`` unreadable: chmod 000, or, where that does not stop reads (root),
    make every open, stat and listing of it fail with EACCES as it would for a user.
    """
    mode = target.stat().st_mode
    if refuse_reads(target):
        try:
            yield
        finally:
            os.chmod(target, mode)
        return
    os.chmod(target, mode)  # root reads it anyway; simulate the refusal instead
    root = os.path.abspath(target)
    is_dir = target.is_dir()  # decided now: the patched calls must not stat the target

    def blocked(path: object) -> bool:
        if isinstance(path, int) or not isinstance(path, str | bytes | os.PathLike):
            return False
        name = os.path.abspath(os.fsdecode(path))
        # A folder's own entry stays visible; what is inside it does not.
        return name.startswith(root + os.sep) if is_dir else name == root

    def guard(real, *, listing: bool = False):
        def call(path=".", *args, **kwargs):
            inside = listing and os.path.abspath(os.fsdecode(path)) == root
            if inside or blocked(path):
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(path))
            return real(path, *args, **kwargs)

        return call

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(builtins, "open", guard(builtins.open))
        patch.setattr(io, "open", guard(io.open))
        if is_dir:
            patch.setattr(os, "stat", guard(os.stat))
            patch.setattr(os, "lstat", guard(os.lstat))
            patch.setattr(os, "listdir", guard(os.listdir, listing=True))
            patch.setattr(os, "scandir", guard(os.scandir, listing=True))
        yield


@pytest.fixture(scope="module")
def template_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("template") / "run"
    write_run(folder, COARSE)
    return folder


@pytest.fixture
def run_folder(template_run, tmp_path) -> Path:
    """A fresh copy of an untrained run folder of ``planar-robot-coarse``."""
    folder = tmp_path / "run"
    shutil.copytree(template_run, folder)
    return folder


def test_config_file_missing(tmp_path):
    path = tmp_path / "missing.toml"
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", str(path), "--out", str(tmp_path / "out")]),
            str(path),
            "does not exist or is not a file",
        )


def test_config_path_is_a_folder(tmp_path):
    path = tmp_path / "folder.toml"
    path.mkdir()
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", str(path), "--out", str(tmp_path / "out")]),
            str(path),
            "does not exist or is not a file",
        )


def test_config_file_unreadable(tmp_path):
    path = tmp_path / "secret.toml"
    path.write_text(shipped(COARSE), "utf-8")
    with nothing_written(tmp_path), denied(path):
        assert_refused(
            *run_cli(["train", str(path), "--out", str(tmp_path / "out")]),
            f"config file {path} cannot be read",
            "Permission denied",
        )


def test_evaluate_a_folder_without_config(tmp_path):
    folder = tmp_path / "empty"
    folder.mkdir()
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["evaluate", str(folder)]), "is not a run folder", "config.toml is missing"
        )


def test_evaluate_a_run_without_checkpoint(run_folder, tmp_path):
    (run_folder / "checkpoint.npz").unlink()
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["evaluate", str(run_folder)]), "has no checkpoint.npz")


def test_evaluate_a_file(tmp_path):
    path = tmp_path / "results.txt"
    path.write_text("keep me\n", "utf-8")
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["evaluate", str(path)]), str(path), "is a file")


def test_evaluate_an_unreadable_checkpoint(run_folder, tmp_path):
    with nothing_written(tmp_path), denied(run_folder / "checkpoint.npz"):
        assert_refused(
            *run_cli(["evaluate", str(run_folder)]), "checkpoint", "unreadable", "Permission"
        )


def test_evaluate_an_unreadable_run_config(run_folder, tmp_path):
    with nothing_written(tmp_path), denied(run_folder / "config.toml"):
        assert_refused(*run_cli(["evaluate", str(run_folder)]), "config.toml", "cannot be read")


def test_evaluate_an_unreadable_run_folder(run_folder, tmp_path):
    with nothing_written(tmp_path), denied(run_folder):
        assert_refused(*run_cli(["evaluate", str(run_folder)]), str(run_folder), "cannot be read")


def test_resume_with_an_unreadable_stored_config(run_folder, tmp_path):
    with nothing_written(tmp_path), denied(run_folder / "config.toml"):
        assert_refused(
            *run_cli(["train", COARSE, "--out", str(run_folder), "--resume"]),
            "--resume: cannot read",
            "config.toml",
        )


def test_out_inside_a_file(tmp_path):
    blocker = tmp_path / "results.txt"
    blocker.write_text("keep me\n", "utf-8")
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", COARSE, "--out", str(blocker / "run")]), "--out", "is a file"
        )


def test_resume_into_a_file(tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("keep me\n", "utf-8")
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", COARSE, "--out", str(target), "--resume"]),
            "--out",
            "is a file; give a folder path",
        )


# --------------------------------------------------- resume with another config
@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--set", "system.tau=0.02"], ("system.tau", "0.01 in the checkpoint, 0.02 now")),
        (["--set", "sdql.sample_times=[0.05, 0.1]"], ("sdql.sample_times",)),
        (["--seed", "1"], ("run.seed", "0 in the checkpoint, 1 now")),
        (["--set", "learning.grid.bins=[5, 6]"], ("learning.grid.bins",)),
    ],
    ids=["plant", "sample-times", "seed", "grid"],
)
def test_resume_with_another_config(run_folder, tmp_path, argv, needles):
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", COARSE, "--out", str(run_folder), "--resume", *argv]),
            "--resume: the config differs",
            *needles,
            "only learning.episodes may change",
        )


def test_resume_with_another_experiment(run_folder, tmp_path):
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", PENDULUM, "--out", str(run_folder), "--resume"]),
            "--resume: the config differs",
            "only learning.episodes may change",
        )


# --------------------------------------------------- corrupt checkpoints
def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def _corrupt(path: Path, how: str) -> None:
    arrays = _arrays(path)
    if how == "garbage":
        path.write_bytes(b"this is not a zip archive\n")
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif how == "no-meta":
        del arrays["meta"]
        np.savez(path, **arrays)
    elif how == "meta-not-json":
        np.savez(path, **{**arrays, "meta": np.array("{format_version: 2")})
    elif how == "meta-not-an-object":
        np.savez(path, **{**arrays, "meta": np.array("[2]")})
    elif how == "array-missing":
        del arrays["q_table"]
        np.savez(path, **arrays)
    elif how == "wrong-shape":
        np.savez(path, **{**arrays, "q_table": np.zeros((1, 9, 5))})
    elif how == "folder":
        path.unlink()
        path.mkdir()
    else:  # pragma: no cover - a typo in the parametrization
        raise AssertionError(how)


CORRUPTIONS = {
    "garbage": ("checkpoint", "unreadable or truncated", "expected an .npz"),
    "empty": ("checkpoint", "unreadable or truncated"),
    "truncated": ("checkpoint", "unreadable or truncated"),
    "no-meta": ("checkpoint", "has no meta entry"),
    "meta-not-json": ("checkpoint", "corrupt meta entry", "JSON object"),
    "meta-not-an-object": ("checkpoint", "corrupt meta entry", "JSON object"),
    "array-missing": ("checkpoint", "lacks q_table", "format-2"),
    "wrong-shape": ("Q table has shape (1, 9, 5)", "the config gives (1, 25, 5)"),
    "folder": ("checkpoint.npz",),
}


@pytest.mark.parametrize("command", ["resume", "evaluate"])
@pytest.mark.parametrize("how", sorted(CORRUPTIONS))
def test_corrupt_checkpoint(run_folder, tmp_path, how, command):
    _corrupt(run_folder / "checkpoint.npz", how)
    argv = (
        ["train", COARSE, "--out", str(run_folder), "--resume"]
        if command == "resume"
        else ["evaluate", str(run_folder)]
    )
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), *CORRUPTIONS[how])


# ------------------------------------------------------------ scenarios
SCENARIO = """\
name = "bad-input"
time_limit = 30.0

[goals]
G1 = [0.0, 0.0]
G2 = [3.0, 6.0]

[agents.A1]
initial = [-5.0, -5.0, -90.0]
plant = { max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }
learned = { tau_speed = 1.0, tau_heading = 0.2, sample_times = { G1 = 0.05, G2 = 0.05 } }

[agents.A2]
initial = [0.0, 5.0, 180.0]
plant = { max_speed = 2.0, tau_speed = 1.0, heading_order = 2, omega_heading = 6.0, zeta_heading = 0.8 }
learned = { tau_speed = 1.0, omega_heading = 6.0, zeta_heading = 0.8, sample_times = { G1 = 0.05, G2 = 0.05 } }
"""
A1_LEARNED = (
    "learned = { tau_speed = 1.0, tau_heading = 0.2, sample_times = { G1 = 0.05, G2 = 0.05 } }"
)
A1_PLANT = "plant = { max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }"


def scenario(old: str, new: str) -> str:
    assert old in SCENARIO, old
    return SCENARIO.replace(old, new, 1)


def drop_learned(text: str) -> str:
    """The scenario without its hand-written profiles (allocate then needs --profiles)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("learned"))


BAD_SCENARIOS: dict[str, tuple[str, tuple[str, ...]]] = {
    "malformed": (scenario("[agents.A2]", "[agents.A2"), ("is not valid TOML",)),
    "unknown-top-level-key": ("colour = 1\n" + SCENARIO, ("unknown key colour", "allowed:")),
    "unknown-agent-key": (
        scenario("initial = [-5.0, -5.0, -90.0]", "initial = [-5.0, -5.0, -90.0]\nwings = 2"),
        ("agents.A1.wings", "allowed: initial, learned, plant"),
    ),
    "unknown-plant-key": (
        scenario("max_speed = 1.0,", "max_speed = 1.0, wings = 2,"),
        ("agents.A1.plant.wings", "allowed:"),
    ),
    # Without learned profiles, which would first lack a sample time for G3.
    "more-goals-than-agents": (
        drop_learned(scenario("G2 = [3.0, 6.0]", "G2 = [3.0, 6.0]\nG3 = [-5.0, 8.0]")),
        ("3 goals but only 2 agents", "each goal needs its own agent"),
    ),
    "no-goals": (
        scenario("G1 = [0.0, 0.0]\nG2 = [3.0, 6.0]\n", "").replace(
            ", sample_times = { G1 = 0.05, G2 = 0.05 }", ""
        ),
        ("at least one goal", "G1 = [x, y]"),
    ),
    "no-agents": (SCENARIO.split("[agents.A1]")[0], ("at least one [agents.NAME] table",)),
    "agents-not-a-table": (
        "agents = 3\n" + SCENARIO.split("[agents.A1]")[0],
        ("agents must be a table",),
    ),
    "name-not-a-string": (scenario('name = "bad-input"', "name = 3"), ("name", "string")),
    "goal-nan": (scenario("G2 = [3.0, 6.0]", "G2 = [nan, 6.0]"), ("goals.G2", "finite")),
    "goal-inf": (scenario("G2 = [3.0, 6.0]", "G2 = [3.0, inf]"), ("goals.G2", "finite")),
    "goal-outside-arena": (
        scenario("G2 = [3.0, 6.0]", "G2 = [30.0, 6.0]"),
        ("goals.G2", "inside the ±10 m arena"),
    ),
    "goal-three-coordinates": (
        scenario("G2 = [3.0, 6.0]", "G2 = [3.0, 6.0, 1.0]"),
        ("goals.G2", "[x, y]"),
    ),
    "goal-table": (
        scenario("G2 = [3.0, 6.0]", "G2 = { x = 3.0, y = 6.0 }"),
        ("goals.G2", "[x, y]"),
    ),
    "goal-name-a-path": (
        scenario("G2 = [3.0, 6.0]", '"../G2" = [3.0, 6.0]'),
        ("goal name '../G2'", "without /"),
    ),
    "time-limit-zero": (scenario("time_limit = 30.0", "time_limit = 0.0"), ("time_limit", "> 0")),
    "time-limit-negative": (
        scenario("time_limit = 30.0", "time_limit = -3.0"),
        ("time_limit", "> 0"),
    ),
    "time-limit-inf": (
        scenario("time_limit = 30.0", "time_limit = inf"),
        ("time_limit", "finite and > 0"),
    ),
    "time-limit-string": (
        scenario("time_limit = 30.0", 'time_limit = "long"'),
        ("time_limit", "real number > 0"),
    ),
    "max-speed-zero": (
        scenario("max_speed = 1.0,", "max_speed = 0.0,"),
        ("agents.A1.plant.max_speed", "> 0"),
    ),
    "max-speed-nan": (
        scenario("max_speed = 1.0,", "max_speed = nan,"),
        ("agents.A1.plant.max_speed", "finite and > 0"),
    ),
    "tau-heading-negative": (
        scenario("tau_heading = 0.2 }", "tau_heading = -0.2 }"),
        ("agents.A1.plant.tau_heading", "> 0"),
    ),
    "heading-order-three": (
        scenario("heading_order = 1", "heading_order = 3"),
        ("agents.A1.plant.heading_order", "one of 1, 2"),
    ),
    "plant-not-a-table": (scenario(A1_PLANT, "plant = 3"), ("agents.A1.plant must be a table",)),
    "initial-two-numbers": (
        scenario("initial = [-5.0, -5.0, -90.0]", "initial = [-5.0, -5.0]"),
        ("agents.A1.initial", "[x m, y m, heading deg]"),
    ),
    "initial-nan": (
        scenario("initial = [-5.0, -5.0, -90.0]", "initial = [nan, -5.0, -90.0]"),
        ("agents.A1.initial", "finite"),
    ),
    "initial-outside-arena": (
        scenario("initial = [-5.0, -5.0, -90.0]", "initial = [-50.0, -5.0, -90.0]"),
        ("agents.A1.initial", "inside the ±10 m arena"),
    ),
    "learned-unknown-key": (
        scenario("learned = { tau_speed = 1.0,", "learned = { bogus = 1, tau_speed = 1.0,"),
        ("agents.A1.learned.bogus", "allowed:"),
    ),
    "learned-string-value": (
        scenario("learned = { tau_speed = 1.0,", "learned = { tau_speed = 'fast',"),
        ("agents.A1.learned.tau_speed", "real number > 0"),
    ),
    "learned-nan": (
        scenario("learned = { tau_speed = 1.0,", "learned = { tau_speed = nan,"),
        ("agents.A1.learned.tau_speed", "finite and > 0"),
    ),
    "learned-negative-sample-time": (
        scenario("sample_times = { G1 = 0.05", "sample_times = { G1 = -0.05"),
        ("agents.A1.learned.sample_times.G1", "> 0"),
    ),
    "learned-sample-times-not-a-table": (
        scenario(
            A1_LEARNED, "learned = { tau_speed = 1.0, tau_heading = 0.2, sample_times = 0.05 }"
        ),
        ("agents.A1.learned.sample_times must be a table",),
    ),
    "learned-sample-time-missing-for-a-goal": (
        scenario(A1_LEARNED, A1_LEARNED.replace(", G2 = 0.05", "")),
        ("agents.A1.learned.sample_times lacks G2", "every goal (G1, G2)"),
    ),
    "learned-sample-time-for-no-goal": (
        scenario(A1_LEARNED, A1_LEARNED.replace("G2 = 0.05", "G2 = 0.05, G9 = 0.05")),
        ("agents.A1.learned.sample_times.G9 is not a goal", "goals: G1, G2"),
    ),
    "learned-missing-time-constant": (
        scenario(A1_LEARNED, A1_LEARNED.replace("tau_speed = 1.0, ", "")),
        ("agents.A1.learned lacks tau_speed", "needs tau_speed, tau_heading"),
    ),
    # A first-order agent's learned heading is tau_heading, not (omega, zeta).
    "learned-other-heading-order": (
        scenario("tau_heading = 0.2, sample", "omega_heading = 6.0, zeta_heading = 0.8, sample"),
        ("agents.A1.learned lacks tau_heading", "heading-order-1"),
    ),
}


def test_every_scenario_case_edits_a_valid_base():
    parsed = scen.parse(cfg.parse_text(SCENARIO, "base"), "base")
    assert [a.name for a in parsed.agents] == ["A1", "A2"]
    assert parsed.agents[0].learned is not None


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_file(tmp_path, monkeypatch, case):
    text, needles = BAD_SCENARIOS[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text, "utf-8")
    monkeypatch.chdir(tmp_path)  # the default output folder runs/allocate-NAME lands here
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["allocate", str(path)]), *needles)


def test_scenario_file_missing(tmp_path):
    path = tmp_path / "missing.toml"
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["allocate", str(path), "--out", str(tmp_path / "out")]),
            "unknown scenario",
            "not a file and not one of heterogeneous-sim1",
        )


def test_scenario_file_unreadable(tmp_path):
    path = tmp_path / "secret.toml"
    path.write_text(SCENARIO, "utf-8")
    with nothing_written(tmp_path), denied(path):
        assert_refused(
            *run_cli(["allocate", str(path), "--out", str(tmp_path / "out")]),
            f"scenario file {path} cannot be read",
            "Permission denied",
        )


def test_allocate_out_is_a_file(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO, "utf-8")
    target = tmp_path / "results.txt"
    target.write_text("keep me\n", "utf-8")
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["allocate", str(path), "--out", str(target)]),
            "--out",
            "is a file; give a folder path",
        )


# A scenario whose agents have no learned profile, so allocate reads --profiles.
UNLEARNED = drop_learned(SCENARIO)


@pytest.mark.parametrize(
    ("content", "needles"),
    [
        (None, ("--profiles", "does not exist")),
        ("not json\n", ("profiles file", "written by sdql allocate --train")),
        ("[1, 2]\n", ("profiles file", "written by sdql allocate --train")),
        ('{"A1": {"name": "A1"}}\n', ("profiles file", "written by sdql allocate --train")),
    ],
    ids=["missing", "not-json", "a-list", "incomplete-profile"],
)
def test_bad_profiles_file(tmp_path, content, needles):
    path = tmp_path / "scenario.toml"
    path.write_text(UNLEARNED, "utf-8")
    profiles = tmp_path / "profiles.json"
    if content is not None:
        profiles.write_text(content, "utf-8")
    argv = ["allocate", str(path), "--profiles", str(profiles), "--out", str(tmp_path / "out")]
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), *needles)


def test_unreadable_profiles_file(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(UNLEARNED, "utf-8")
    profiles = tmp_path / "profiles.json"
    profiles.write_text("{}\n", "utf-8")
    argv = ["allocate", str(path), "--profiles", str(profiles), "--out", str(tmp_path / "out")]
    with nothing_written(tmp_path), denied(profiles):
        assert_refused(*run_cli(argv), "profiles file", "cannot be read")


# ------------------------------------------------------- flag values
@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--sample-time", "nan"], ("--sample-time", "finite and > 0")),
        (["--sample-time", "inf"], ("--sample-time", "finite and > 0")),
        (["--sample-time", "0"], ("--sample-time", "> 0")),
    ],
    ids=["nan", "inf", "zero"],
)
def test_bad_evaluate_sample_time(run_folder, tmp_path, argv, needles):
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["evaluate", str(run_folder), *argv]), *needles)


def test_negative_seed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", COARSE, "--seed", "-1"]), "run.seed", "integer >= 0")


def test_allocate_zero_episodes(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(UNLEARNED, "utf-8")
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["allocate", str(path), "--train", "--episodes", "0", "--out", str(tmp_path)]),
            "--episodes",
            "integer >= 1",
        )


def test_set_value_that_is_not_toml(tmp_path, monkeypatch):
    # An unparsable --set value is taken as a string, which the key's check then names.
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", COARSE, "--set", "learning.grid.bins=[5,"]),
            "learning.grid.bins",
            "list with one entry per observation dimension",
        )


# ------------------------------------------------- as a real process
# The in-process cases cannot see what the interpreter itself prints (warnings at import,
# a traceback from a crash outside main): these run `python -m sdql` for real.
@pytest.mark.parametrize(
    "case", ["malformed-config", "more-goals-than-agents", "corrupt-checkpoint"]
)
def test_refusal_of_a_real_process(run_folder, tmp_path, case):
    path = tmp_path / "input.toml"
    if case == "malformed-config":
        path.write_text(coarse('kind = "planar_robot"', 'kind = "planar_robot'), "utf-8")
        argv, needles = ["train", str(path), "--out", str(tmp_path / "out")], ("not valid TOML",)
    elif case == "more-goals-than-agents":
        path.write_text(BAD_SCENARIOS["more-goals-than-agents"][0], "utf-8")
        argv = ["allocate", str(path), "--out", str(tmp_path / "out")]
        needles = ("3 goals but only 2 agents",)
    else:
        _corrupt(run_folder / "checkpoint.npz", "garbage")
        argv, needles = ["evaluate", str(run_folder)], ("unreadable or truncated",)
    with nothing_written(tmp_path):
        result = subprocess.run(
            [sys.executable, "-m", "sdql", *argv],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
            cwd=tmp_path,
        )
    assert_refused(result.returncode, result.stdout, result.stderr, *needles)
