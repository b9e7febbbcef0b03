"""``sdql tune``: Optuna over a config, deterministic for a seed, trial 0 the default."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from _refusal import assert_refused, nothing_written, run_cli

from sdql._io import read_toml_file
from sdql.distribute import SerialBackend, spawn_seeds
from sdql.experiments import config as cfg
from sdql.experiments import runner
from sdql.experiments import tune as tn
from sdql.experiments import tune_space as ts

#: Without Optuna only the space and the refusal naming the extra can be tested.
needs_optuna = pytest.mark.skipif(
    importlib.util.find_spec("optuna") is None, reason="needs Optuna (sdql[tune])"
)

NAME = "pendulum-constant"
# Tiny budgets: what is under test is the machinery, not the tuning.
EPISODES = 300
TINY = ["--set", "evaluation.episodes=50"]


def tune_argv(out: Path, trials: int, *extra: str) -> list[str]:
    return [
        "tune", NAME, "--trials", str(trials), "--seeds", "1", "--episodes", str(EPISODES),
        "--out", str(out), *TINY, *extra,
    ]  # fmt: skip


def without_timings(out: Path) -> dict:
    document = json.loads((out / tn.TUNE_JSON).read_text())
    for key in ("backend", "skipped_runs", "wall_time_s"):
        document["meta"].pop(key)
    return document


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """Four trials in this process (the reference the other tests compare with)."""
    out = tmp_path_factory.mktemp("tune") / "serial"
    result = tn.tune(
        NAME,
        trials=4,
        seeds=1,
        episodes=EPISODES,
        overrides=["evaluation.episodes=50"],
        out=out,
        backend=SerialBackend(),
    )
    return out, result


@needs_optuna
def test_deterministic_for_a_seed_on_any_backend_and_resumed(serial, tmp_path):
    reference, _ = serial
    out = tmp_path / "pool"
    # Two trials on a pool of two, then the same command with four: the first two are
    # read back from their run folders and the study goes on as if never stopped.
    assert run_cli(tune_argv(out, 2, "--workers", "2"))[0] == 0
    code, stdout, _ = run_cli(tune_argv(out, 4, "--workers", "2"))
    assert code == 0
    assert json.loads((out / tn.TUNE_JSON).read_text())["meta"]["skipped_runs"] == 2
    assert without_timings(out) == without_timings(reference)
    assert (out / tn.TUNE_CSV).read_text() == (reference / tn.TUNE_CSV).read_text()
    assert (out / tn.BEST_TOML).read_text() == (reference / tn.BEST_TOML).read_text()
    last = stdout.splitlines()[-1]
    assert last.startswith("best: ") and "the default (trial 0)" in last
    # Another sampler seed asks other trials.
    other = tmp_path / "seed1"
    assert run_cli(tune_argv(other, 4, "--seed", "1"))[0] == 0
    params = [t["params"] for t in without_timings(other)["trials"]]
    assert params[0] == without_timings(reference)["trials"][0]["params"]
    assert params[1:] != [t["params"] for t in without_timings(reference)["trials"][1:]]


@needs_optuna
def test_trial_zero_is_the_shipped_config_and_the_best_is_at_least_it(serial):
    out, result = serial
    shipped = cfg.load(NAME)
    zero = result.rows[0]
    assert zero["overrides"] == []
    learning = shipped["learning"]
    assert zero["params"]["learning.alpha"] == learning["alpha"] == 0.01
    assert zero["params"]["learning.gamma"] == learning["gamma"]
    assert zero["params"]["learning.k"] == learning["k"]
    bins = [zero["params"][f"learning.grid.bins[{i}]"] for i in range(3)]
    assert bins == learning["grid"]["bins"]
    # A constant ε is a schedule whose start is its end.
    assert zero["params"]["learning.epsilon.start"] == learning["epsilon"]
    assert zero["params"]["learning.epsilon.end"] == learning["epsilon"]
    # Its run is the shipped config's, at the tune's budget and the sweep's seed.
    seed = spawn_seeds(shipped["run"]["seed"], 1)[0]
    expected = cfg.load(
        NAME, [f"learning.episodes={EPISODES}", "evaluation.episodes=50", f"run.seed={seed}"]
    )
    stored = cfg.resolve(read_toml_file(out / "trial0000/seed0" / runner.CONFIG_FILE, "run"))
    assert runner.config_difference(stored, expected) is None
    assert stored["learning"]["episodes"] == EPISODES
    assert result.default["trial"] == 0
    complete = [r for r in result.rows if r["state"] == "complete"]
    assert result.best["objective"] == max(r["objective"] for r in complete)
    assert result.best["objective"] >= result.default["objective"]
    document = json.loads((out / tn.TUNE_JSON).read_text())
    assert document["best"]["trial"] == result.best["trial"]
    assert [t["state"] for t in document["trials"]] == ["complete"] * 4


@needs_optuna
def test_best_toml_is_the_best_trial_and_trains(serial, tmp_path):
    out, result = serial
    best = cfg.load(str(out / tn.BEST_TOML))
    assert best["name"] == f"{NAME}-tuned"
    number = result.best["trial"]
    run = cfg.resolve(read_toml_file(out / f"trial{number:04d}/seed0/config.toml", "run"))
    for key in ("learning", "sdql", "system", "task", "evaluation"):
        assert best[key] == run[key], key
    code, stdout, _ = run_cli(
        ["train", str(out / tn.BEST_TOML), "--episodes", "50", "--out", str(tmp_path / "run")]
    )
    assert code == 0, stdout
    assert (tmp_path / "run" / runner.SUMMARY_FILE).is_file()


@needs_optuna
def test_a_folder_of_other_settings_is_refused(serial):
    out, _ = serial
    with nothing_written(out):
        code, stdout, stderr = run_cli(tune_argv(out, 4, "--seed", "7"))
    assert_refused(code, stdout, stderr, "holds a tune of other settings", "seed", "--out")


@needs_optuna
def test_pruned_trials_stop_after_their_first_seeds(tmp_path):
    result = tn.tune(
        NAME,
        trials=10,
        seeds=3,
        episodes=200,
        overrides=["evaluation.episodes=50"],
        batch=2,
        out=tmp_path / "pruned",
        backend=SerialBackend(),
    )
    pruned = [r for r in result.rows if r["state"] == "pruned"]
    assert pruned, "no trial was pruned"
    for row in pruned:
        assert row["seeds_run"] == 1 and row["objective"] is None
        # Below the median of the completed trials told before it, at the first seed.
        before = sorted(
            r["first_success"]
            for r in result.rows
            if r["state"] == "complete" and r["trial"] < row["trial"] - row["trial"] % 2
        )
        assert len(before) >= tn.PRUNER_STARTUP
        middle = len(before) // 2
        median = before[middle] if len(before) % 2 else (before[middle - 1] + before[middle]) / 2
        assert row["first_success"] < median
    for row in result.rows:
        if row["state"] == "complete":
            assert row["seeds_run"] == 3 and len(row["success"]) == 3


@needs_optuna
@pytest.mark.parametrize(
    ("space", "needles"),
    [
        ("learning.alpha=log:0:0.5", ["learning.alpha", "LOW > 0", "cat:V1,V2"]),
        ("learning.alpha=uniform:0:1", ["unknown form 'uniform'", "float:LOW:HIGH"]),
        ("learning.alpha", ["takes KEY=SPEC", "log:LOW:HIGH"]),
        ("learning.k=int:1:x", ["learning.k", "integers", "int:LOW:HIGH"]),
        ("learning.alpha=log:0.005:2", ["learning.alpha", "(0, 1]"]),
        ("learning.alpah=float:0:1", ["learning.alpah", "no setting"]),
        ("learning.alpha=log:0.05:0.5", ["0.01 is outside", "trial 0"]),
        ("sdql.shaping=cat:none,squre", ["sdql.shaping", "'square'"]),
        ("network.learning_rate=log:1e-4:1e-2", ["no [network] section"]),
        ("sdql.shaping=fixed", ["not searched by default", "learning.alpha"]),
    ],
)
def test_a_bad_space_exits_2_in_one_line(tmp_path, space, needles):
    with nothing_written(tmp_path):
        code, stdout, stderr = run_cli(tune_argv(tmp_path / "out", 2, "--space", space))
    assert_refused(code, stdout, stderr, f"--space {space.split('=')[0]}", *needles)


def test_space_overrides_the_defaults():
    config = cfg.load(NAME)
    raw = cfg.load_raw(NAME)
    items = [
        "learning.alpha=log:0.005:0.5",
        "learning.k=fixed",
        "sdql.shaping=cat:none,square",
        "learning.grid.bins=int:3:40",
        "learning.epsilon.episodes=fixed",
    ]
    space = {d.key: d for d in ts.build_space(config, raw, items)}
    assert space["learning.alpha"].spec() == "log:0.005:0.5"
    assert "learning.k" not in space and "learning.epsilon.episodes" not in space
    assert space["sdql.shaping"].choices == ("none", "square")
    assert [space[f"learning.grid.bins[{i}]"].spec() for i in range(3)] == ["int:3:40"] * 3
    params = {k: d.default for k, d in space.items()}
    assert ts.overrides_for(config, list(space.values()), params) == []
    params.update({"sdql.shaping": "square", "learning.grid.bins[1]": 9})
    params.update({"learning.epsilon.start": 0.5})
    assert ts.overrides_for(config, list(space.values()), params) == [
        'sdql.shaping="square"',
        "learning.grid.bins=[5, 9, 31]",
        'learning.epsilon={ schedule = "linear", start = 0.5, end = 0.1, episodes = 1.0 }',
    ]


def test_default_space_per_learner_kind():
    table = [d.key for d in ts.default_space(cfg.load(NAME))]
    assert table[:2] == ["learning.alpha", "learning.gamma"]
    assert {"learning.epsilon.start", "learning.grid.bins[2]", "learning.k"} <= set(table)
    discrete = [d.key for d in ts.default_space(cfg.load("taxi-v4"))]
    assert "learning.k" not in discrete and not any("bins" in k for k in discrete)
    network = [d.key for d in ts.default_space(cfg.load("cartpole-v1-network"))]
    assert "learning.alpha" not in network and "learning.k" not in network
    assert {"network.learning_rate", "network.batch_size", "network.target_update"} <= set(network)
    for name in (NAME, "taxi-v4", "cartpole-v1-network"):
        config = cfg.load(name)
        for dim in ts.default_space(config):
            assert dim.contains(dim.default), (name, dim)


def test_without_optuna_the_command_names_the_extra(tmp_path):
    code = (
        "import sys; sys.modules['optuna'] = None\n"
        "from sdql.cli import main\n"
        f"sys.exit(main(['tune', '{NAME}', '--trials', '2', '--out', {str(tmp_path / 'x')!r}]))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert_refused(done.returncode, done.stdout, done.stderr, "Optuna", "pip install 'sdql[tune]'")
    assert not (tmp_path / "x").exists()


@needs_optuna
def test_a_failed_trial_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    execute = tn._execute

    def flaky(spec):
        if spec.name.startswith("trial0001/"):
            raise RuntimeError("boom")
        return execute(spec)

    monkeypatch.setattr(tn, "_execute", flaky)
    result = tn.tune(
        NAME,
        trials=3,
        seeds=1,
        episodes=EPISODES,
        overrides=["evaluation.episodes=50"],
        out=tmp_path / "flaky",
        backend=SerialBackend(),
    )
    assert [r["state"] for r in result.rows] == ["complete", "failed", "complete"]
    assert result.rows[1]["error"] == "RuntimeError: boom"
    assert "failed: RuntimeError: boom" in result.table()
    assert result.best["trial"] in (0, 2)
