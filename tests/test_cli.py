"""The ``sdql`` command: help, listing, training, evaluation, bad input, kill and resume.

Most tests call :func:`sdql.cli.main` in-process (it returns the exit status); the
kill-and-resume tests run real ``python -m sdql train`` processes and SIGKILL them.
Every user mistake must exit 2 with one ``sdql: error:`` line naming the key, and
write nothing.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from _process import kill_when

from sdql import __version__
from sdql.cli import main
from sdql.experiments import config as cfg
from sdql.learn.checkpoint import FORMAT_VERSION
from sdql.tasks import OUTCOME_NAMES

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

NAMES = [
    "planar-robot-coarse",
    "planar-robot-fine",
    "pendulum-constant",
    "pendulum-quadratic",
    "robot-sdql",
    "robot-qlearning-0.05",
    "reward-shaping-study",
    # Chapter 4 (dynamics learning)
    "robot-fodl-tau0.2",
    "robot-fodl-tau1",
    "robot-sodl-6-0.8",
    "robot-sodl-10-1.2",
    "robot-multistate",
    "fodl-sample-times",
    "sodl-sample-times",
    # Beyond the dissertation: Gymnasium environments sdql did not write
    "cartpole-v1",
    "mountaincar-v0",
    "acrobot-v1",
    "taxi-v4",
    "frozenlake-v1",
    "cliffwalking-v1",
    "blackjack-v1",
    # Beyond the dissertation: linear plants and the modes of coupled systems
    "linear-two-modes",
    "linear-heading-lag",
    "aircraft-pitch",
    # A first run that shows the tool (the README's first training command)
    "pendulum-workable",
    # Beyond the table: six continuous observations, and a neural Q-function
    "quadrotor-hover",
    "quadrotor-network",
    "cartpole-v1-network",
    "acrobot-v1-network",
    "lunarlander-v3-network",
]
COARSE = "planar-robot-coarse"
RUN_FILES = {"config.toml", "checkpoint.npz", "curves.csv", "summary.json"}


def shipped_text(name: str) -> str:
    return (resources.files("sdql.experiments") / "configs" / f"{name}.toml").read_text("utf-8")


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included) with its bytes."""
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def run_main(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def checkpoint_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


# ------------------------------------------------------------ information
def test_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: sdql")
    for command in ("train", "evaluate", "list", "config", "bench"):
        assert command in out


def test_train_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for option in ("--episodes", "--seed", "--out", "--set", "--resume", "--no-eval"):
        assert option in out


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert capsys.readouterr().out.startswith("usage: sdql")


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"sdql {__version__}"


def test_version_as_a_module():
    result = subprocess.run(
        [sys.executable, "-m", "sdql", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0
    assert result.stdout.strip() == f"sdql {__version__}"


def test_list_names_every_shipped_config(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert sorted(line.split()[0] for line in lines) == sorted(NAMES)
    for line in lines:
        name = line.split()[0]
        description = tomllib.loads(shipped_text(name))["description"]
        assert line.endswith(description)


@pytest.mark.parametrize("name", NAMES)
def test_config_show_prints_the_file(capsys, name):
    assert main(["config", "show", name]) == 0
    out = capsys.readouterr().out
    assert tomllib.loads(out) == tomllib.loads(shipped_text(name))
    cfg.resolve(tomllib.loads(out))  # and it is a valid config


def test_config_show_unknown_name(capsys):
    assert main(["config", "show", "no-such-config"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdql: error:")
    assert "no-such-config" in err


# ---------------------------------------------------------------- training
@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> tuple[Path, str]:
    """``sdql train planar-robot-coarse --episodes 300`` into a fresh folder."""
    out = tmp_path_factory.mktemp("run") / "coarse"
    code, stdout, stderr = run_main(["train", COARSE, "--episodes", "300", "--out", str(out)])
    assert code == 0, stderr
    return out, stdout


def test_train_writes_the_run_folder(trained_run):
    out, stdout = trained_run
    assert {p.name for p in out.iterdir()} == RUN_FILES  # and no temporary file
    first = stdout.splitlines()[0]
    assert first.startswith(f"{COARSE}: 300 episodes in ")
    # Every figure says what it is: the training time, the rule's T, the success.
    assert " s of training, best T (argmax V_T) = 0.05 s; final evaluation: greedy success " in first
    assert first.endswith(" at T = 0.05 s")
    # The folder, and what it holds, in one line.
    files = ", ".join(sorted(n + "/" if (out / n).is_dir() else n for n in RUN_FILES))
    assert stdout.splitlines()[1] == f"run folder: {out} ({files})"
    # config.toml is the resolved config: it resolves to itself.
    written = cfg.resolve(tomllib.loads((out / "config.toml").read_text("utf-8")))
    assert written == cfg.load(COARSE, ["learning.episodes=300"])
    assert written["learning"]["episodes"] == 300


def test_train_writes_curves(trained_run):
    out, _ = trained_run
    lines = (out / "curves.csv").read_text("utf-8").splitlines()
    assert lines[0] == "episode,sample_time,average_reward,steps,outcome"
    assert len(lines) == 301
    rows = list(csv.reader(lines[1:]))
    assert [int(r[0]) for r in rows] == list(range(300))
    assert all(len(r) == 5 for r in rows)
    assert all(int(r[3]) >= 1 for r in rows)
    assert {r[4] for r in rows} <= set(OUTCOME_NAMES.values()) - {"running"}


def test_curves_are_numbers(trained_run):
    out, _ = trained_run
    rows = list(csv.DictReader(io.StringIO((out / "curves.csv").read_text("utf-8"))))
    arrays = checkpoint_arrays(out / "checkpoint.npz")
    assert [float(r["sample_time"]) for r in rows] == [0.05] * 300
    assert [float(r["average_reward"]) for r in rows] == arrays["curve_average_reward"].tolist()


def test_train_writes_summary(trained_run):
    out, _ = trained_run
    summary = json.loads((out / "summary.json").read_text("utf-8"))
    for key in (
        "best_sample_time",
        "sample_time_values",
        "episodes",
        "decisions",
        "rk4_steps",
        "wall_time_s",
        "evaluation",
    ):
        assert key in summary, key
    arrays = checkpoint_arrays(out / "checkpoint.npz")
    assert summary["episodes"] == 300
    assert summary["best_sample_time"] == 0.05
    assert list(summary["sample_time_values"]) == ["0.05"]
    assert summary["sample_time_values"]["0.05"] == float(arrays["v_sample_time"][0])
    assert summary["decisions"] == int(arrays["curve_steps"].sum())
    assert summary["rk4_steps"] == 5 * summary["decisions"]  # T = 0.05 s in RK4 steps of 0.01 s
    assert summary["wall_time_s"] > 0
    best = summary["evaluation"]["best"]
    assert best["episodes"] == 200 and best["sample_time"] == 0.05
    assert 0.0 <= best["success_ci95"][0] <= best["success_rate"] <= best["success_ci95"][1]
    assert sum(best["outcomes"].values()) == 200


def test_checkpoint_holds_the_learner(trained_run):
    out, _ = trained_run
    arrays = checkpoint_arrays(out / "checkpoint.npz")
    meta = json.loads(str(arrays["meta"]))
    assert meta["format_version"] == FORMAT_VERSION and meta["sdql_version"] == __version__
    assert arrays["q_table"].shape == (1, 25, 5)
    assert arrays["rng_state"].dtype == np.uint64 and arrays["rng_state"].shape == (4,)
    for name in ("sample_time_index", "average_reward", "steps", "outcome"):
        assert arrays[f"curve_{name}"].shape == (300,)


def test_evaluate_json(trained_run, capsys):
    out, _ = trained_run
    assert main(["evaluate", str(out), "--json", "--episodes", "50"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 50 and result["sample_time"] == 0.05
    assert sum(result["outcomes"].values()) == 50
    # The rate is the run's own: the learner the folder holds, evaluated in-process on
    # the same (default) stream, gives the same rollouts; on the planar robot a success
    # is an episode that reached the goal.
    from sdql.experiments import runner

    learner, _ = runner.load_run(out)
    again = learner.evaluate(50)
    assert result["success_rate"] == again.success_rate
    assert result["success_rate"] == result["outcomes"]["goal"] / 50
    assert result["success_ci95"] == list(again.interval)
    # Evaluation does not depend on the call: the same seed, the same rollouts.
    assert main(["evaluate", str(out), "--json", "--episodes", "50"]) == 0
    assert json.loads(capsys.readouterr().out) == result


def test_evaluate_at_another_sample_time(trained_run, capsys):
    out, _ = trained_run
    before = snapshot(out)
    assert main(["evaluate", str(out), "--sample-time", "0.08", "--episodes", "40"]) == 0
    text = capsys.readouterr().out
    # 0.08 s is not a candidate: the output says whose policy acted.
    assert text.startswith(
        "T = 0.08 s (acting with the policy learned at T = 0.05 s, the best candidate; "
        "0.08 s is not one): greedy success "
    )
    assert ", 40 rollouts; " in text
    assert main(["evaluate", str(out), "--sample-time", "0.08", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["sample_time"] == 0.08 and result["episodes"] == 200
    assert snapshot(out) == before  # evaluating writes nothing


# --------------------------------------------------------------- bad input
def edited(old: str, new: str) -> str:
    text = shipped_text(COARSE)
    assert old in text
    return text.replace(old, new, 1)


BAD_FILES = {
    "malformed": ('name = "x"\n[system\nkind = 1\n', "not valid TOML"),
    "unknown-section": (shipped_text(COARSE) + "\n[bogus]\nvalue = 1\n", "bogus"),
    "unknown-learning-key": (edited("alpha = 0.1", "alpha = 0.1\nbogus = 3"), "learning.bogus"),
    "alpha-string": (edited("alpha = 0.1", 'alpha = "x"'), "learning.alpha"),
    "alpha-zero": (edited("alpha = 0.1", "alpha = 0"), "learning.alpha"),
    "alpha-above-one": (edited("alpha = 0.1", "alpha = 1.5"), "learning.alpha"),
    "gamma-one": (edited("gamma = 0.99", "gamma = 1"), "learning.gamma"),
    "epsilon-two": (edited("epsilon = 0.1", "epsilon = 2"), "learning.epsilon"),
    "no-sample-times": (edited("sample_times = [0.05]", "sample_times = []"), "sdql.sample_times"),
    "negative-sample-time": (
        edited("sample_times = [0.05]", "sample_times = [0.05, -0.1]"),
        "sdql.sample_times[1]",
    ),
    "one-bin": (edited("bins = [5, 5]", "bins = [1, 5]"), "learning.grid.bins[0]"),
    "over-memory-budget": (edited("bins = [5, 5]", "bins = [30000, 30000]"), "learning.grid"),
    "zero-episodes": (edited("episodes = 3000", "episodes = 0"), "learning.episodes"),
}

BAD_ARGS = {
    "unknown-experiment": (["train", "no-such-experiment"], "no-such-experiment"),
    "episodes-zero": (["train", COARSE, "--episodes", "0"], "learning.episodes"),
    "set-alpha-zero": (["train", COARSE, "--set", "learning.alpha=0"], "learning.alpha"),
    "set-alpha-nan": (["train", COARSE, "--set", "learning.alpha=nan"], "learning.alpha"),
    "set-alpha-string": (["train", COARSE, "--set", "learning.alpha=x"], "learning.alpha"),
    "set-gamma-one": (["train", COARSE, "--set", "learning.gamma=1.0"], "learning.gamma"),
    "set-no-equals": (["train", COARSE, "--set", "learning.alpha"], "--set"),
    "set-unknown-section": (["train", COARSE, "--set", "bogus.key=1"], "bogus"),
    "set-sample-times-empty": (
        ["train", COARSE, "--set", "sdql.sample_times=[]"],
        "sdql.sample_times",
    ),
    "set-budget": (
        ["train", COARSE, "--set", "learning.memory_budget_mb=0"],
        "learning.memory_budget_mb",
    ),
    "set-tiny-budget": (
        [
            "train",
            COARSE,
            "--set",
            "learning.grid.bins=[400, 400]",
            "--set",
            "learning.memory_budget_mb=1",
        ],
        "learning.grid",
    ),
    "set-bad-shaping": (["train", COARSE, "--set", "sdql.shaping=sextic"], "sdql.shaping"),
    "missing-file": (["train", "no/such/file.toml"], "no/such/file.toml"),
}


def assert_one_error_line(code: int, out: str, err: str, key: str) -> None:
    assert code == 2, (out, err)
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sdql: error:"), err
    assert key in lines[0], err


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_config_file(tmp_path, case):
    text, key = BAD_FILES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text, "utf-8")
    out = tmp_path / "out"
    code, stdout, stderr = run_main(["train", str(path), "--out", str(out)])
    assert_one_error_line(code, stdout, stderr, key)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


@pytest.mark.parametrize("case", sorted(BAD_ARGS))
def test_bad_arguments(tmp_path, case, monkeypatch):
    argv, key = BAD_ARGS[case]
    monkeypatch.chdir(tmp_path)  # the default run folder would land here
    out = tmp_path / "out"
    code, stdout, stderr = run_main([*argv, "--out", str(out)])
    assert_one_error_line(code, stdout, stderr, key)
    assert list(tmp_path.iterdir()) == []


def test_out_is_a_file(tmp_path):
    target = tmp_path / "results.txt"
    target.write_bytes(b"keep me\n")
    code, stdout, stderr = run_main(["train", COARSE, "--out", str(target)])
    assert_one_error_line(code, stdout, stderr, "--out")
    assert target.read_bytes() == b"keep me\n"
    assert [p.name for p in tmp_path.iterdir()] == ["results.txt"]


@pytest.fixture
def run_copy(trained_run, tmp_path) -> tuple[Path, dict[str, bytes]]:
    """A copy of the trained run folder and its bytes."""
    copy = tmp_path / "run"
    shutil.copytree(trained_run[0], copy)
    return copy, snapshot(copy)


def test_existing_run_without_resume(run_copy):
    folder, before = run_copy
    code, stdout, stderr = run_main(["train", COARSE, "--episodes", "300", "--out", str(folder)])
    assert_one_error_line(code, stdout, stderr, "--resume")
    assert snapshot(folder) == before


def test_resume_with_a_different_config(run_copy):
    folder, before = run_copy
    code, stdout, stderr = run_main(
        [
            "train",
            COARSE,
            "--episodes",
            "400",
            "--out",
            str(folder),
            "--resume",
            "--set",
            "learning.alpha=0.2",
        ]
    )
    assert_one_error_line(code, stdout, stderr, "learning.alpha")
    assert snapshot(folder) == before


def test_resume_with_fewer_episodes_than_done(run_copy):
    folder, before = run_copy
    code, stdout, stderr = run_main(
        ["train", COARSE, "--episodes", "200", "--out", str(folder), "--resume"]
    )
    assert_one_error_line(code, stdout, stderr, "learning.episodes")
    assert snapshot(folder) == before


def test_resume_from_a_truncated_checkpoint(run_copy):
    folder, _ = run_copy
    checkpoint = folder / "checkpoint.npz"
    data = checkpoint.read_bytes()
    checkpoint.write_bytes(data[: len(data) // 3])
    before = snapshot(folder)
    code, stdout, stderr = run_main(
        ["train", COARSE, "--episodes", "400", "--out", str(folder), "--resume"]
    )
    assert_one_error_line(code, stdout, stderr, "checkpoint")
    assert "truncated" in stderr
    assert snapshot(folder) == before


def test_resume_without_a_checkpoint(tmp_path):
    folder = tmp_path / "empty"
    folder.mkdir()
    code, stdout, stderr = run_main(["train", COARSE, "--out", str(folder), "--resume"])
    assert_one_error_line(code, stdout, stderr, "checkpoint.npz")
    assert list(folder.iterdir()) == []


def test_resume_of_a_finished_run_adds_episodes(run_copy):
    folder, before = run_copy
    code, _, stderr = run_main(
        ["train", COARSE, "--episodes", "350", "--out", str(folder), "--resume", "--no-eval"]
    )
    assert code == 0, stderr
    assert {p.name for p in folder.iterdir()} == RUN_FILES
    arrays = checkpoint_arrays(folder / "checkpoint.npz")
    assert arrays["curve_steps"].shape == (350,)
    with np.load(io.BytesIO(before["checkpoint.npz"])) as old:
        assert np.array_equal(arrays["curve_steps"][:300], old["curve_steps"])
        assert not np.array_equal(arrays["q_table"], old["q_table"])


@pytest.mark.parametrize(
    ("argv", "key"),
    [
        (["evaluate", "{missing}"], "does not exist"),
        (["evaluate", "{run}", "--sample-time", "-0.1"], "--sample-time"),
        (["evaluate", "{run}", "--episodes", "-3"], "--episodes"),
    ],
)
def test_bad_evaluate(trained_run, tmp_path, argv, key):
    run = trained_run[0]
    before = snapshot(run)
    argv = [a.format(missing=tmp_path / "missing", run=run) for a in argv]
    code, stdout, stderr = run_main(argv)
    assert_one_error_line(code, stdout, stderr, key)
    assert snapshot(run) == before


def test_evaluate_rejects_zero_episodes(trained_run):
    code, stdout, stderr = run_main(["evaluate", str(trained_run[0]), "--episodes", "0"])
    assert_one_error_line(code, stdout, stderr, "--episodes")


def test_argparse_errors_use_the_same_format(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", COARSE, "--episodes", "many"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith("sdql: error:") and "--episodes" in err


# ------------------------------------------------------ kill and resume
KILL_EPISODES = 20000  # about 0.4 s of training after a 6-9 s compile
KILL_EVERY = 2000  # a kill right after the first checkpoint lands between writes


def train_cmd(out: Path, episodes: int, every: int, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "sdql",
        "train",
        COARSE,
        "--episodes",
        str(episodes),
        "--out",
        str(out),
        "--no-eval",
        "--set",
        f"run.checkpoint_every={every}",
        *extra,
    ]


def temporary_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in RUN_FILES)


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> dict[str, object]:
    """A real training run SIGKILLed once its first checkpoint appears, then resumed,
    and the same run uninterrupted."""
    base = tmp_path_factory.mktemp("kill")
    folder, reference = base / "killed", base / "reference"
    proc = subprocess.Popen(
        train_cmd(folder, KILL_EPISODES, KILL_EVERY),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    kill_when(proc, (folder / "checkpoint.npz").exists, "first checkpoint")
    killed_at = sorted(p.name for p in folder.iterdir())
    episodes_at_kill = int(checkpoint_arrays(folder / "checkpoint.npz")["curve_steps"].shape[0])
    resume = subprocess.Popen(
        train_cmd(folder, KILL_EPISODES, KILL_EVERY, "--resume"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # The uninterrupted run, in this process while the resumed one runs.
    code, _, stderr = run_main(
        [
            "train",
            COARSE,
            "--episodes",
            str(KILL_EPISODES),
            "--out",
            str(reference),
            "--no-eval",
            "--set",
            f"run.checkpoint_every={KILL_EVERY}",
        ]
    )
    assert code == 0, stderr
    output = resume.communicate(timeout=120)
    assert resume.returncode == 0, output
    return {
        "folder": folder,
        "reference": reference,
        "killed_at": killed_at,
        "episodes_at_kill": episodes_at_kill,
    }


def assert_same_checkpoint(folder: Path, reference: Path) -> None:
    got = checkpoint_arrays(folder / "checkpoint.npz")
    want = checkpoint_arrays(reference / "checkpoint.npz")
    assert got.keys() == want.keys()
    for key in (
        "q_table",
        "v_sample_time",
        "rng_state",
        "curve_sample_time_index",
        "curve_average_reward",
        "curve_steps",
        "curve_outcome",
    ):
        assert key in got, key
    for key in got:
        if key in ("wall_time_s", "meta"):
            continue
        assert got[key].dtype == want[key].dtype, key
        assert np.array_equal(got[key], want[key]), key
    assert json.loads(str(got["meta"])) == json.loads(str(want["meta"]))


def test_killed_run_was_interrupted(killed_run):
    assert killed_run["episodes_at_kill"] == KILL_EVERY < KILL_EPISODES
    assert killed_run["killed_at"] == ["checkpoint.npz", "config.toml"]


def test_killed_and_resumed_run_is_bit_identical(killed_run):
    folder, reference = killed_run["folder"], killed_run["reference"]
    assert_same_checkpoint(folder, reference)
    for name in ("config.toml", "curves.csv"):
        assert (folder / name).read_bytes() == (reference / name).read_bytes(), name
    summary = json.loads((folder / "summary.json").read_text("utf-8"))
    assert summary["episodes"] == KILL_EPISODES
    assert {p.name for p in folder.iterdir()} == RUN_FILES  # no temporary file left


# A process that rewrites a run's checkpoint with sdql's own atomic write, forever.
_REWRITER = """
import sys
from pathlib import Path
from sdql import _io
path = Path(sys.argv[1])
data = path.read_bytes()
while True:
    _io.atomic_write_bytes(path, data)
"""


@pytest.fixture
def killed_inside_a_write(trained_run, tmp_path) -> dict[str, Path]:
    """A copy of the 300-episode run whose checkpoint write was SIGKILLed midway, resumed
    to 400 episodes, and an uninterrupted 400-episode run."""
    folder, reference = tmp_path / "run", tmp_path / "reference"
    shutil.copytree(trained_run[0], folder)
    before = (folder / "checkpoint.npz").read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-c", _REWRITER, str(folder / "checkpoint.npz")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    kill_when(proc, lambda: bool(temporary_files(folder)), "temporary file", timeout=60)
    assert temporary_files(folder)  # killed inside a write
    assert (folder / "checkpoint.npz").read_bytes() == before  # which left the old file whole
    code, _, stderr = run_main(
        ["train", COARSE, "--episodes", "400", "--out", str(folder), "--resume", "--no-eval"]
    )
    assert code == 0, stderr
    code, _, stderr = run_main(
        ["train", COARSE, "--episodes", "400", "--out", str(reference), "--no-eval"]
    )
    assert code == 0, stderr
    return {"folder": folder, "reference": reference}


def test_run_killed_inside_a_checkpoint_write_resumes_bit_identical(killed_inside_a_write):
    assert_same_checkpoint(killed_inside_a_write["folder"], killed_inside_a_write["reference"])


def test_run_killed_inside_a_checkpoint_write_leaves_no_temporary_file(killed_inside_a_write):
    assert temporary_files(killed_inside_a_write["folder"]) == []


def test_refused_resume_leaves_a_stale_temporary_file_alone(run_copy):
    folder, _ = run_copy
    (folder / ".checkpoint.npz.tmp").write_bytes(b"half a checkpoint")
    before = snapshot(folder)
    code, stdout, stderr = run_main(
        [
            "train",
            COARSE,
            "--episodes",
            "400",
            "--out",
            str(folder),
            "--resume",
            "--set",
            "learning.alpha=0.2",
        ]
    )
    assert_one_error_line(code, stdout, stderr, "learning.alpha")
    assert snapshot(folder) == before


@pytest.mark.expensive
def test_bench_quick_reports_every_figure():
    # sdql bench is run by hand, not by the default suite (it times fresh processes):
    # this keeps its code paths working. Nothing about speed is asserted.
    from sdql import bench

    result = bench.run(quick=True)
    for key in ("train_to_ceiling", "python_loop_speedup", "compile_time_s", "gym_twins"):
        assert key in result, key
    for name in bench.TWIN_CONFIGS:
        assert result["gym_twins"][name]["env_steps_speedup"] > 0


@pytest.mark.parametrize("argv", [["list"], ["config", "show", "robot-sdql"]])
def test_a_reader_that_leaves_early_ends_the_command_quietly(argv):
    # `sdql list | head -1`: the pipe closes after the first line.
    import subprocess
    import sys

    command = " ".join([sys.executable, "-m", "sdql", *argv])
    done = subprocess.run(
        ["bash", "-c", f"set -o pipefail; {command} | head -1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert done.stdout.count("\n") == 1
