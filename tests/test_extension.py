"""A system of your own: the double-integrator example, kinds named by import path or
entry point, Gymnasium environments from configs, ``sdql grid suggest``, and the CLI's
progress output.

The example (``examples/double_integrator.py``) runs as a user runs it: as a script, and
through ``sdql train`` on its config in a fresh process, whose checkpoint another
process then loads and evaluates.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from _ray import local_ray
from _refusal import assert_refused, nothing_written, run_cli

from sdql import distribute
from sdql.envs import SampledDataEnv
from sdql.experiments import config as cfg
from sdql.learn import SDQL
from sdql.tasks import kinds

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_CONFIG = EXAMPLES / "double_integrator.toml"


def _env_with_examples() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(EXAMPLES), env.get("PYTHONPATH")]))
    return env


def _sdql(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sdql", *argv],
        capture_output=True,
        text=True,
        env=_env_with_examples(),
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture(scope="module")
def example(request):
    """The example module, imported as a user's own package would be."""
    sys.path.insert(0, str(EXAMPLES))
    request.addfinalizer(lambda: sys.path.remove(str(EXAMPLES)))
    import double_integrator

    return double_integrator


# ------------------------------------------------------------ the worked example
def test_the_example_script_trains_saves_loads_and_evaluates():
    result = subprocess.run(
        [sys.executable, "double_integrator.py"],
        capture_output=True,
        text=True,
        cwd=EXAMPLES,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("largest workable T = ")
    # Every candidate is reported, with what the search decided about it.
    assert len([line for line in lines if line.startswith("  T = ")]) == 5
    # The script exits 0 only if the loaded learner's greedy success is >= 90%.
    assert lines[-1].startswith("greedy success ")


@pytest.fixture(scope="module")
def example_run(tmp_path_factory) -> Path:
    """``sdql train examples/double_integrator.toml`` in its own process."""
    out = tmp_path_factory.mktemp("example") / "run"
    result = _sdql("train", str(EXAMPLE_CONFIG), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "largest workable T = " in result.stdout
    return out


def test_the_example_config_trains_through_the_cli(example_run):
    summary = json.loads((example_run / "summary.json").read_text("utf-8"))
    config = tomllib.loads((example_run / "config.toml").read_text("utf-8"))
    assert config["system"]["kind"] == "double_integrator:KIND"
    selection = summary["selection"]
    assert selection["rule"] == "workable" and selection["finished"]
    workable = [float(t) for t, c in selection["candidates"].items() if c["status"] == "workable"]
    assert summary["best_sample_time"] == max(workable)
    assert summary["evaluation"]["best"]["success_rate"] >= selection["target"] - 0.05


def test_another_process_loads_and_evaluates_the_example_run(example_run):
    result = _sdql("evaluate", str(example_run), "--episodes", "200", "--json")
    assert result.returncode == 0, result.stderr
    evaluation = json.loads(result.stdout)
    summary = json.loads((example_run / "summary.json").read_text("utf-8"))
    assert evaluation["sample_time"] == summary["best_sample_time"]
    assert evaluation["episodes"] == 200
    # Without the module on the path the class cannot be found, and the user is told.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    bare = subprocess.run(
        [sys.executable, "-m", "sdql", "evaluate", str(example_run), "--episodes", "10"],
        capture_output=True,
        text=True,
        env=env,
        cwd=example_run,
        timeout=600,
    )
    assert bare.returncode == 2, bare.stderr
    assert bare.stderr.count("\n") == 1 and "double_integrator" in bare.stderr


def test_a_registered_plant_steps_in_the_gymnasium_env(example):
    env = SampledDataEnv(example.DoubleIntegrator(), example.ReachOrigin(), 0.2)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (2,) and abs(obs[0]) <= 1.0 and obs[1] == 0.0
    # Full force to the right for one T from rest: x grows by F T² / 2m, v by F T / m.
    after, _, _, truncated, _ = env.step(2)
    np.testing.assert_allclose(after, [obs[0] + 0.5 * 0.2**2, 0.2], atol=1e-9)
    assert not truncated


def test_a_registered_plant_evaluates_the_same_on_every_backend(example):
    learner = SDQL(
        example.DoubleIntegrator(),
        example.ReachOrigin(),
        example.GRID,
        sample_times=(0.2,),
        seed=5,
    )
    learner.learn(600)
    # Rollouts go out in blocks of 1,000 (the first runs here), so 2,500 reach workers.
    here = learner.evaluate(2500, seed=9)
    # Spawned workers import the plant by module name, as a user's package would be.
    pool = distribute.PoolBackend(workers=2, start_method="spawn")
    try:
        pooled = learner.evaluate(2500, seed=9, backend=pool)
    finally:
        pool.close()
    np.testing.assert_array_equal(pooled.outcomes, here.outcomes)
    assert pooled.to_dict() == here.to_dict()


def test_a_registered_plant_evaluates_the_same_on_ray(example, monkeypatch):
    # Ray's workers find the module the way spawned ones do: on PYTHONPATH.
    monkeypatch.setenv("PYTHONPATH", _env_with_examples()["PYTHONPATH"])
    learner = SDQL(example.DoubleIntegrator(), example.ReachOrigin(), example.GRID, seed=5)
    learner.learn(300)
    here = learner.evaluate(2500, seed=2)
    # Ray hands the Q table over read-only, which the rollouts must cope with.
    with local_ray():
        remote = learner.evaluate(2500, seed=2, backend=distribute.RayBackend())
    np.testing.assert_array_equal(remote.outcomes, here.outcomes)
    assert remote.to_dict() == here.to_dict()


# ------------------------------------------------------------- naming a kind
def test_a_kind_is_found_by_name_import_path_or_entry_point(example, monkeypatch):
    assert kinds.lookup("double_integrator") is example.KIND
    by_path = kinds.lookup("double_integrator:KIND")
    assert by_path.plant is example.DoubleIntegrator and by_path.task is example.ReachOrigin

    class EntryPoint:
        name = "pushed-mass"

        def load(self):
            return example.KIND

    import importlib.metadata

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: [EntryPoint()])
    monkeypatch.delitem(kinds.KINDS, "pushed-mass", raising=False)
    found = kinds.lookup("pushed-mass")
    assert found.name == "pushed-mass" and found.plant is example.DoubleIntegrator
    monkeypatch.delitem(kinds.KINDS, "pushed-mass")


def test_a_name_taken_by_another_plant_is_refused(example):
    with pytest.raises(ValueError, match="already registered"):
        kinds.register_system("double_integrator", example.DoubleIntegrator, kinds.BalanceTask)
    # The same definition registered again (a script, then imported by name) is fine.
    assert kinds.register_system(
        "double_integrator", example.DoubleIntegrator, example.ReachOrigin
    ) == kinds.lookup("double_integrator")


EXAMPLE_TEXT = EXAMPLE_CONFIG.read_text("utf-8")
BAD_KINDS = {
    "no-such-module": ('"no_such_module:KIND"', ("system.kind", "cannot be imported")),
    "not-a-kind": ('"sdql:__version__"', ("system.kind", "must name a sdql.tasks.kinds.Kind")),
    "unknown-name": ('"double-integrator"', ("system.kind", "must be one of", "entry point")),
}


@pytest.mark.parametrize("case", sorted(BAD_KINDS))
def test_a_bad_kind_is_one_line(tmp_path, monkeypatch, case):
    kind, needles = BAD_KINDS[case]
    path = tmp_path / "bad.toml"
    path.write_text(EXAMPLE_TEXT.replace('"double_integrator:KIND"', kind, 1), "utf-8")
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", str(path)]), *needles)


# ------------------------------------------------------- Gymnasium configs
# Every shipped config of a Gymnasium environment (test_cli.NAMES lists what ships).
GYM_NAMES = [
    name
    for name in cfg.builtin_names()
    if cfg.load_raw(name).get("system", {}).get("kind") == "gymnasium"
]


@pytest.mark.parametrize("name", GYM_NAMES)
def test_a_shipped_gymnasium_config_trains_from_the_cli(tmp_path, name):
    if name == "lunarlander-v3-network":
        pytest.importorskip("Box2D")  # gymnasium[box2d], not a dependency of sdql
    out = tmp_path / name
    code, _, stderr = run_cli(
        ["train", name, "--episodes", "20", "--set", "evaluation.episodes=5", "--out", str(out)]
    )
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text("utf-8"))
    assert summary["evaluation"]["best"]["episodes"] == 5
    code, _, stderr = run_cli(["evaluate", str(out), "--episodes", "3"])
    assert code == 0, stderr


def test_sweep_and_range_run_a_gymnasium_config(tmp_path):
    tiny = ["--set", "learning.episodes=10", "--set", "evaluation.episodes=3", "--workers", "1"]
    sweep = ["sweep", "mountaincar-v0", "--grid", "learning.alpha=0.1,0.2", "--seeds", "1"]
    code, _, stderr = run_cli([*sweep, *tiny, "--out", str(tmp_path / "sweep"), "--no-figures"])
    assert code == 0, stderr
    study = ["range", "mountaincar-v0", "--sample-times", "1,4", "--seeds", "1", "--json"]
    code, stdout, stderr = run_cli([*study, *tiny, "--out", str(tmp_path / "range")])
    assert code == 0, stderr
    assert json.loads(stdout)["sample_times"] == [1.0, 4.0]


GYM_TEXT = """name = "gym"
[system]
kind = "gymnasium"
id = "MountainCar-v0"
inner_dt = 1.0
[task]
success = "terminated"
[learning]
episodes = 5
grid = { low = [-1.2, -0.07], high = [0.6, 0.07], bins = [4, 4] }
[sdql]
sample_times = [1.0]
shaping = "none"
"""
BAD_GYM = {
    "no-inner-dt": (("inner_dt = 1.0\n", ""), ("inner_dt must be given",)),
    "success-rule": (('"terminated"', '"goal"'), ("task.success", "truncated")),
    "unknown-id": (('"MountainCar-v0"', '"NoSuchEnv-v9"'), ("system.id", "NoSuchEnv-v9")),
    "kwargs-misfit": (("inner_dt = 1.0", "inner_dt = 1.0\nkwargs = { wings = 2 }"), ("kwargs",)),
    "bad-inner-dt": (("inner_dt = 1.0", "inner_dt = -1.0"), ("system.inner_dt", "> 0")),
}


@pytest.mark.parametrize("case", sorted(BAD_GYM))
def test_a_bad_gymnasium_config_is_one_line(tmp_path, monkeypatch, case):
    (old, new), needles = BAD_GYM[case]
    assert old in GYM_TEXT
    path = tmp_path / "gym.toml"
    path.write_text(GYM_TEXT.replace(old, new, 1), "utf-8")
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", str(path)]), *needles)


def test_the_gymnasium_base_config_is_valid(tmp_path):
    path = tmp_path / "gym.toml"
    path.write_text(GYM_TEXT, "utf-8")
    code, _, stderr = run_cli(["train", str(path), "--out", str(tmp_path / "run")])
    assert code == 0, stderr


# ----------------------------------------------------------- grid suggest
def test_grid_suggest_proposes_a_grid_the_config_accepts(capsys):
    code, stdout, stderr = run_cli(["grid", "suggest", "cartpole-v1", "--episodes", "50"])
    assert code == 0, stderr
    lines = stdout.splitlines()
    assert lines[0].split()[:3] == ["observation", "min", "seen"]
    grid_line = lines[-1]
    assert grid_line.startswith("grid = ")
    grid = tomllib.loads(grid_line)["grid"]
    assert grid["bins"] == [9, 9, 9, 9] or 2 in grid["bins"]
    assert all(lo < hi for lo, hi in zip(grid["low"], grid["high"], strict=True))
    # The proposal holds the middle of what was seen, within the extremes widened.
    rows = [line.split() for line in lines[1:5]]
    for row, lo, hi in zip(rows, grid["low"], grid["high"], strict=True):
        seen_min, seen_max = float(row[1]), float(row[2])
        assert lo <= seen_max and hi >= seen_min
        assert lo >= seen_min - 0.2 * (seen_max - seen_min)
    # It can be handed straight back as an override.
    values = ", ".join(f"{k} = {grid[k]}" for k in ("low", "high", "bins"))
    config = cfg.load("cartpole-v1", [f"learning.grid={{ {values} }}"])
    assert config["learning"]["grid"]["bins"] == grid["bins"]


def test_grid_suggest_on_a_built_in_plant_is_deterministic():
    first = run_cli(["grid", "suggest", "pendulum-constant", "--episodes", "20", "--seed", "4"])
    second = run_cli(["grid", "suggest", "pendulum-constant", "--episodes", "20", "--seed", "4"])
    assert first[0] == 0 and first == second
    other = run_cli(["grid", "suggest", "pendulum-constant", "--episodes", "20", "--seed", "5"])
    assert other[1] != first[1]


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["grid", "suggest", "cartpole-v1", "--episodes", "0"], ("--episodes", ">= 1")),
        (["grid", "suggest", "cartpole-v1", "--bins", "1"], ("--bins", ">= 2")),
        (["grid", "suggest", "no-such-config"], ("no-such-config",)),
        (["grid"], ("suggest",)),
    ],
)
def test_grid_suggest_bad_input_is_one_line(tmp_path, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), *needles)


# --------------------------------------------------------- progress output
def test_progress_is_one_line_per_checkpoint_when_not_a_terminal(tmp_path):
    result = _sdql(
        "train",
        "pendulum-constant",
        "--episodes",
        "600",
        "--set",
        "run.checkpoint_every=200",
        "--set",
        "evaluation.episodes=5",
        "--out",
        str(tmp_path / "run"),
    )
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    # One line for the compile: begun before it (a log shows it is under way), ended after.
    assert lines[0].startswith("pendulum-constant: compiling or loading the training loop... ")
    assert any(w in lines[0] for w in ("compiled in", "loaded from the cache in"))
    progress = lines[1:]
    assert [line.split(":")[1].split()[0] for line in progress] == ["200/600", "400/600", "600/600"]
    assert all(" episodes done, " in line and "episodes/s" in line for line in progress)
    assert all(" elapsed, ETA " in line and "best T = " in line for line in progress)


def test_the_bar_starts_after_the_compile_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    from sdql import logs
    from sdql.experiments import runner

    config = cfg.load("pendulum-constant", ["learning.episodes=300", "evaluation.episodes=5"])
    with logs.echo_to_stderr():  # as the CLI prints the runner's log records
        runner.train(config, tmp_path / "run", figures=False)
    err = capsys.readouterr().err
    compiled = err.index(" in ", err.index("pendulum-constant: compiling or loading"))
    # tqdm's first frame (0 of 300) is drawn only after the loop is compiled, so its rate
    # and ETA measure training alone.
    assert err.index("0/300") > compiled
    assert "compiling or loading" in err[:compiled]


def test_a_bad_set_value_is_refused_even_when_a_flag_sets_the_key(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["train", "pendulum-constant", "--set", "learning.episodes=abc", "--episodes", "100"]
    with nothing_written(tmp_path):
        assert_refused(*run_cli(argv), "learning.episodes")


def test_grid_suggest_bounds_the_pendulum_angle_by_its_failure_limit():
    # Random pushes topple the pendulum past 12° before the episode ends; the proposal
    # keeps the angle to the band an episode goes on in, and says where it came from.
    from sdql.experiments.grids import FROM_LIMIT, FROM_ROLLOUTS, suggest

    proposal = suggest(cfg.load("pendulum-constant"), episodes=30)
    limit = math.radians(12.0)
    theta = proposal.names.index("theta")
    assert proposal.observed_max[theta] > limit or proposal.observed_min[theta] < -limit
    assert (proposal.low[theta], proposal.high[theta]) == pytest.approx((-limit, limit))
    assert proposal.sources == [FROM_ROLLOUTS, FROM_LIMIT, FROM_ROLLOUTS]
    assert "theta: the task's failure limits" in proposal.assumptions()


def test_grid_suggest_bounds_a_user_task_by_its_declared_failure_band(tmp_path, monkeypatch):
    from test_one_path import MODULE, _config, _module

    from sdql.experiments.grids import suggest

    # The weight of test_one_path, with its |x| <= 1 band declared and no hold force,
    # so that random pushes fall through the band.
    kernels = "    @property\n    def kernels(self):"
    assert kernels in MODULE
    limits = "    @property\n    def failure_limits(self):\n        return ((-1.0, 1.0), None)\n\n"
    declared = MODULE.replace(kernels, limits + kernels).replace("hold_force=plant.mass * plant.gravity", "hold_force=0.0")
    _module(tmp_path, monkeypatch, "banded", declared)
    proposal = suggest(cfg.load(_config(tmp_path, "banded")), episodes=30)
    assert proposal.observed_min[0] < -1.0  # the falls went past the band
    assert (proposal.low[0], proposal.high[0]) == (-1.0, 1.0)
