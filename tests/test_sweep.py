"""Sweeps: grids × seeds on the local pool and on Ray, resume, failures, lost workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _ray import local_ray

from sdql import distribute
from sdql.cli import main
from sdql.distribute import PoolBackend, SerialBackend
from sdql.experiments import runner
from sdql.experiments import sweep as sw
from sdql.experiments.config import ConfigError

# Small runs: what is under test is the machinery, not the learning.
TINY = [
    "learning.episodes=150",
    "sdql.sample_times=[0.02, 0.05]",
    "evaluation.episodes=20",
    "run.checkpoint_every=50",
]
GRID = ["sdql.shaping=none,square", "learning.alpha=0.1,0.2"]


def sweep_argv(out: Path, *extra: str) -> list[str]:
    argv = ["sweep", "pendulum-constant", "--seeds", "2", "--out", str(out), "--no-figures"]
    for item in GRID:
        argv += ["--grid", item]
    for item in TINY:
        argv += ["--set", item]
    return [*argv, *extra]


def tables(out: Path) -> tuple[str, list[dict]]:
    return (out / sw.TABLE_CSV).read_text(), json.loads((out / sw.TABLE_JSON).read_text())["runs"]


def tree(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweeps") / "local"
    assert main(sweep_argv(out, "--workers", "2")) == 0
    return out


# ------------------------------------------------------------------ planning
def test_values_split_at_top_level_commas_only():
    assert sw.split_values("[0.01, 0.02],[0.03],'a,b',{x = 1, y = 2}") == [
        "[0.01, 0.02]",
        "[0.03]",
        "'a,b'",
        "{x = 1, y = 2}",
    ]


def test_grid_values_are_toml_and_bare_words_are_strings():
    grid = sw.parse_grid(["sdql.shaping=none,square", "sdql.sample_times=[0.01],[0.02, 0.03]"])
    assert grid == [
        ("sdql.shaping", ["none", "square"]),
        ("sdql.sample_times", [[0.01], [0.02, 0.03]]),
    ]


@pytest.mark.parametrize(
    "items, words",
    [
        (["sdql.shaping"], "key=v1,v2"),
        (["sdql.shaping="], "empty value"),
        (["sdql.shaping=none,"], "empty value"),
        ([".shaping=none"], "section.key"),
        (["learning.alpha=0.1", "learning.alpha=0.2"], "given twice"),
        (["learning.alpha=0.1,0.1"], "lists a value twice"),
    ],
)
def test_bad_grids_are_refused(items, words):
    with pytest.raises(ConfigError, match=words):
        sw.parse_grid(items)


def test_seeds_are_spawned_from_the_root_and_shared_by_grid_points(tmp_path):
    specs = sw.plan("pendulum-constant", sw.parse_grid(GRID), 3, TINY, tmp_path)
    assert len(specs) == 2 * 2 * 3
    expected = [int(c.generate_state(1, np.uint32)[0]) for c in np.random.SeedSequence(0).spawn(3)]
    for spec in specs:
        assert spec.config["run"]["seed"] == expected[spec.labels["seed"]]
    other_root = sw.plan("pendulum-constant", [], 3, [*TINY, "run.seed=7"], tmp_path)
    assert [s.config["run"]["seed"] for s in other_root] != expected
    assert not any(tmp_path.iterdir())  # planning writes nothing


def test_a_grid_over_run_seed_sets_the_seeds_by_hand(tmp_path):
    specs = sw.plan("pendulum-constant", sw.parse_grid(["run.seed=0,1"]), None, TINY, tmp_path)
    assert [s.config["run"]["seed"] for s in specs] == [0, 1]
    with pytest.raises(ConfigError, match="not both"):
        sw.plan("pendulum-constant", sw.parse_grid(["run.seed=0,1"]), 2, TINY, tmp_path)


def test_a_bad_grid_value_names_its_grid_point_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(sweep_argv(out, "--grid", "learning.gamma=0.9,1.5"))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("sdql: error: grid point ") and "learning.gamma=1.5" in err
    assert not out.exists()


# ------------------------------------------------------------------ running
def test_a_sweep_writes_one_folder_and_one_row_per_run(local_sweep):
    csv_text, rows = tables(local_sweep)
    assert len(rows) == 8 and len(csv_text.strip().splitlines()) == 9
    assert {r["status"] for r in rows} == {"ok"}
    for row in rows:
        summary = json.loads((local_sweep / row["run"] / "summary.json").read_text())
        assert row["best_sample_time"] == summary["best_sample_time"]
        assert row["success_rate"] == summary["evaluation"]["best"]["success_rate"]
        assert row["episodes"] == 150
    assert {(r["sdql.shaping"], r["learning.alpha"], r["seed"]) for r in rows} == {
        (s, a, i) for s in ("none", "square") for a in (0.1, 0.2) for i in (0, 1)
    }
    assert not list(local_sweep.rglob(".*.tmp"))


def test_the_in_process_backend_gives_the_same_table(local_sweep, tmp_path):
    out = tmp_path / "serial"
    assert main(sweep_argv(out, "--workers", "1")) == 0
    assert tables(out) == tables(local_sweep)


def test_a_local_ray_instance_gives_the_same_table(local_sweep, tmp_path):
    with local_ray():
        out = tmp_path / "ray"
        backend = distribute.RayBackend()  # the instance this test started
        rows = sw.sweep(
            "pendulum-constant", sw.parse_grid(GRID), 2, TINY, out, backend=backend, figures=False
        )
        assert backend.describe().startswith("ray")
    assert rows == tables(local_sweep)[1]
    assert tables(out) == tables(local_sweep)
    # The Ray workers loaded the loop the sweep compiled ahead; none compiled it again.
    caches = [json.loads(p.read_text())["compile_cache"] for p in out.glob("*/summary.json")]
    assert len(caches) == 8 and all(c["misses"] == 0 for c in caches), caches


def test_spawned_workers_load_the_compiled_loop_from_the_cache(tmp_path):
    # Not forked, so nothing compiled is inherited: each worker starts a fresh process.
    backend = distribute.PoolBackend(workers=2, start_method="spawn")
    out = tmp_path / "spawned"
    rows = sw.sweep("pendulum-constant", [], 2, TINY, out, backend=backend, figures=False)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    caches = [json.loads(p.read_text())["compile_cache"] for p in out.glob("*/summary.json")]
    assert all(c["hits"] >= 1 and c["misses"] == 0 for c in caches), caches


def test_an_interrupted_sweep_resumes_to_the_same_table(tmp_path):
    # Longer runs than TINY's, so that the kill lands while runs are still going.
    longer = ["--set", "learning.episodes=4000", "--set", "run.checkpoint_every=250"]
    reference = tmp_path / "uninterrupted"
    assert main(sweep_argv(reference, "--workers", "1", *longer)) == 0
    out = tmp_path / "interrupted"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    process = subprocess.Popen(
        [sys.executable, "-m", "sdql", *sweep_argv(out, "--workers", "2", *longer)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the kill takes the workers too, as a Ctrl-C or job kill does
    )
    deadline = time.monotonic() + 180
    while len(list(out.glob("*/summary.json"))) < 2 and time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail("the sweep ended before it could be interrupted")
        time.sleep(0.01)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    finished = len(list(out.glob("*/summary.json")))
    assert 2 <= finished < 8 and not (out / sw.TABLE_CSV).exists()

    assert main(sweep_argv(out, "--workers", "2", *longer)) == 0
    assert tables(out) == tables(reference)
    meta = json.loads((out / sw.TABLE_JSON).read_text())["meta"]
    assert meta["skipped"] >= finished  # finished runs were read back, not retrained
    assert not list(out.rglob(".*.tmp"))


def test_a_finished_sweep_is_read_back(local_sweep):
    before = tree(local_sweep)
    assert main(sweep_argv(local_sweep, "--workers", "2")) == 0
    after = tree(local_sweep)
    assert {k: v for k, v in after.items() if not k.startswith("sweep.")} == {
        k: v for k, v in before.items() if not k.startswith("sweep.")
    }
    assert json.loads((local_sweep / sw.TABLE_JSON).read_text())["meta"]["skipped"] == 8


def test_a_folder_of_another_sweep_is_refused_untouched(local_sweep, capsys):
    before = tree(local_sweep)
    argv = sweep_argv(local_sweep, "--set", "learning.gamma=0.9")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "differs at learning.gamma" in err
    assert tree(local_sweep) == before


# ------------------------------------------------------------------ failures
@pytest.mark.parametrize("backend", [SerialBackend, lambda: PoolBackend(2, start_method="fork")])
def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch, backend):
    real_train = runner.train

    def train(config, out, *args, **kwargs):
        if config["sdql"]["shaping"] == "square" and config["learning"]["alpha"] == 0.2:
            raise FloatingPointError("the plant blew up")
        return real_train(config, out, *args, **kwargs)

    monkeypatch.setattr(runner, "train", train)  # forked workers inherit the patch
    specs = sw.plan("pendulum-constant", sw.parse_grid(GRID), 1, TINY, tmp_path, figures=False)
    rows = sw.run(specs, tmp_path, backend())
    failed = [r for r in rows if r["status"] == "failed"]
    assert [r["run"] for r in failed] == ["sdql.shaping=square,learning.alpha=0.2,seed0"]
    assert failed[0]["error"] == "FloatingPointError: the plant blew up"
    assert "best_sample_time" not in failed[0]
    assert sum(r["status"] == "ok" for r in rows) == 3

    # Run again without the fault: the failed run is tried again, the others read back.
    monkeypatch.setattr(runner, "train", real_train)
    rows = sw.run(specs, tmp_path, backend())
    assert {r["status"] for r in rows} == {"ok"}
    assert json.loads((tmp_path / sw.TABLE_JSON).read_text())["meta"]["skipped"] == 3


def test_the_command_exits_1_when_a_run_failed(tmp_path, monkeypatch, capsys):
    def train(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(runner, "train", train)
    out = tmp_path / "failing"
    assert main(sweep_argv(out, "--workers", "1")) == 1
    err = capsys.readouterr().err
    assert "8 of 8 runs failed" in err
    assert (out / sw.TABLE_CSV).read_text().count("RuntimeError: boom") == 8


def _dies_once(marker: str) -> str:
    # Kills its own worker the first time (as the OOM killer or a lost node would).
    path = Path(marker)
    if not path.exists():
        path.write_text("died")
        os._exit(1)
    return "survived"


def _always_dies(_: object) -> None:
    os._exit(1)


def _square(x: int) -> int:
    return x * x


def test_a_lost_worker_is_retried_once(tmp_path):
    markers = [str(tmp_path / f"marker{i}") for i in range(3)]
    outcomes = PoolBackend(2).map(_dies_once, markers)
    assert [o.value for o in outcomes] == ["survived"] * 3
    assert all(Path(m).exists() for m in markers)


def test_a_worker_lost_twice_fails_its_task_only():
    outcomes = PoolBackend(2).map(_always_dies, [None])
    assert not outcomes[0].ok and outcomes[0].error.startswith("WorkerLost")
    assert [o.value for o in PoolBackend(2).map(_square, range(5))] == [0, 1, 4, 9, 16]


def _crashes_or_counts(marker: str) -> str:
    # "crash" segfaults its worker, as a call through a null pointer in compiled code
    # does; any other marker is a file that counts how often its task ran.
    if marker == "crash":
        import ctypes

        ctypes.string_at(0)
    path = Path(marker)
    runs = int(path.read_text()) + 1 if path.exists() else 1
    path.write_text(str(runs))
    time.sleep(0.3)  # still running when its neighbour crashes
    return "ran"


def test_a_crashed_worker_is_named_by_its_signal_and_its_neighbours_run_once(tmp_path):
    markers = [str(tmp_path / f"marker{i}") for i in range(3)]
    outcomes = PoolBackend(2).map(_crashes_or_counts, [markers[0], "crash", *markers[1:]])
    assert [o.value for o in outcomes] == ["ran", None, "ran", "ran"]
    error = outcomes[1].error
    assert error.startswith("WorkerLost: the worker died of SIGSEGV (at ")
    assert error.endswith(" 2 times on this task")
    assert "in string_at" in error  # where the Python stack was when it crashed
    assert [Path(m).read_text() for m in markers] == ["1", "1", "1"]


def test_a_crashed_run_is_named_in_the_table_and_the_other_workers_stay_quiet(
    tmp_path, monkeypatch, capfd
):
    real_train = runner.train

    def train(config, out, *args, **kwargs):
        if config["sdql"]["shaping"] == "square" and config["learning"]["alpha"] == 0.2:
            import ctypes

            ctypes.string_at(0)
        return real_train(config, out, *args, **kwargs)

    monkeypatch.setattr(runner, "train", train)  # forked workers inherit the patch
    monkeypatch.setenv(distribute.START_METHOD_VARIABLE, "fork")  # forked, torch or not
    out = tmp_path / "crashing"
    assert main(sweep_argv(out, "--workers", "2")) == 1
    err = capfd.readouterr().err  # the workers' output too
    last = err.strip().splitlines()[-1]
    assert last.startswith("sdql: 2 of 8 runs failed (first: ")
    assert "WorkerLost: the worker died of SIGSEGV" in last
    assert "Traceback" not in err and "Exception ignored" not in err
    failed = [r for r in tables(out)[1] if r["status"] != "ok"]
    assert [r["run"] for r in failed] == [
        "sdql.shaping=square,learning.alpha=0.2,seed0",
        "sdql.shaping=square,learning.alpha=0.2,seed1",
    ]
    assert all("died of SIGSEGV" in r["error"] for r in failed)


def test_results_come_back_in_item_order_whatever_finishes_first():
    outcomes = PoolBackend(2).map(time.sleep, [0.3, 0.0, 0.1])
    assert [o.ok for o in outcomes] == [True, True, True]
    assert [o.value for o in PoolBackend(2).map(_square, [3, 1, 2])] == [9, 1, 4]


# ------------------------------------------------------------------ addresses
def test_ray_without_the_extra_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    out = tmp_path / "ray"
    assert main(sweep_argv(out, "--address", "local-ray")) == 2
    err = capsys.readouterr().err
    assert (
        err
        == "sdql: error: --address local-ray needs Ray, an optional extra: pip install 'sdql[ray]'\n"
    )
    assert not out.exists()


def test_joining_a_cluster_that_is_not_there_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    out = tmp_path / "auto"
    assert main(sweep_argv(out, "--address", "auto")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdql: error: --address auto: no Ray cluster")
    assert not out.exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--address", "cluster"], "--address must be local"),
        (["--workers", "0"], "--workers must be an integer >= 1"),
        (["--seeds", "0"], "--seeds must be an integer >= 1"),
    ],
)
def test_bad_backend_arguments(tmp_path, capsys, extra, words):
    out = tmp_path / "bad"
    assert main(sweep_argv(out, *extra)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err
    assert not out.exists()


# ------------------------------------------------------------------ Monte Carlo
def test_monte_carlo_blocks_give_the_same_evaluation_on_any_backend(local_sweep):
    learner, _ = runner.load_run(local_sweep / "sdql.shaping=none,learning.alpha=0.1,seed0")
    serial = learner.evaluate(2500, keep=3)
    with PoolBackend(2) as pool:
        fanned = learner.evaluate(2500, keep=3, backend=pool)
    assert np.array_equal(serial.outcomes, fanned.outcomes)
    assert np.array_equal(serial.returns, fanned.returns)
    assert len(fanned.trajectories) == 3
    # Block 0 is the evaluation stream itself: a short evaluation is its prefix.
    assert np.array_equal(learner.evaluate(300).outcomes, serial.outcomes[:300])
    # Later blocks draw other starts than block 0.
    assert not np.array_equal(serial.returns[:1000], serial.returns[1000:2000])


def test_evaluate_command_fans_out_to_the_same_result(local_sweep, capsys):
    run_dir = str(local_sweep / "sdql.shaping=none,learning.alpha=0.1,seed0")
    assert main(["evaluate", run_dir, "--episodes", "2100", "--json", "--workers", "1"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert main(["evaluate", run_dir, "--episodes", "2100", "--json", "--workers", "2"]) == 0
    assert json.loads(capsys.readouterr().out) == one
    assert one["episodes"] == 2100


# ------------------------------------------------------------------ callers
def test_per_goal_agent_training_runs_as_a_sweep(tmp_path):
    from sdql.multiagent import scenario as scen
    from sdql.multiagent.training import train_profiles

    path = tmp_path / "two-by-two.toml"
    plant = "{ max_speed = 1.0, tau_speed = 1.0, heading_order = 1, tau_heading = 0.2 }"
    path.write_text(
        'name = "two-by-two"\n[goals]\nG1 = [0.0, 0.0]\nG2 = [3.0, 6.0]\n'
        f"[agents.A1]\ninitial = [-5.0, -5.0, 0.0]\nplant = {plant}\n"
        f"[agents.A2]\ninitial = [0.0, 4.0, 90.0]\nplant = {plant}\n"
    )
    scenario = scen.load(str(path))
    with PoolBackend(2) as pool:
        # max_chunks=0: the sweep of one round, not the training until flown.
        profiles = train_profiles(
            scenario, tmp_path, episodes=30, seed=3, backend=pool, max_chunks=0
        )
    rows = json.loads((tmp_path / "training" / sw.TABLE_JSON).read_text())["runs"]
    pairs = [(a.name, g) for a in scenario.agents for g in scenario.goals]
    assert [(r["agent"], r["goal"]) for r in rows] == pairs
    assert {r["status"] for r in rows} == {"ok"}
    # Agent i trains every goal with the i-th seed spawned from the root seed.
    seeds = distribute.spawn_seeds(3, len(scenario.agents))
    assert [r["run_seed"] for r in rows] == [s for s in seeds for _ in scenario.goals]
    for row in rows:
        assert profiles[row["agent"]].sample_times[row["goal"]] == row["best_sample_time"]
    assert (tmp_path / "profiles.json").is_file()


def test_a_finished_gymnasium_run_whose_success_auto_chose_is_read_back(tmp_path):
    """The run's config states the rule ``task.success = "auto"`` chose (and the grid of
    a discrete observation); planned again with "auto", the folder is the same run."""
    argv = ["sweep", "frozenlake-v1", "--seeds", "1", "--out", str(tmp_path), "--no-figures"]
    argv += ["--grid", "learning.alpha=0.1,0.2", "--set", "task.success=auto"]
    argv += ["--set", "learning.episodes=20", "--set", "evaluation.episodes=5"]
    assert main(argv) == 0
    stored = (tmp_path / "learning.alpha=0.1,seed0" / "config.toml").read_text()
    assert 'success = "auto"' not in stored and "grid = {" in stored  # stated
    assert main(argv) == 0
    assert json.loads((tmp_path / sw.TABLE_JSON).read_text())["meta"]["skipped"] == 2
    assert main([*argv, "--set", "task.success=terminated"]) == 2  # another run
