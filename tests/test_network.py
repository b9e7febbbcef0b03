"""SDQL on a neural Q-function (``sdql.learn.network``, the ``sdql[network]`` extra).

Covers: the shipped CartPole-v1 twin config reaches 95% greedy success (deterministic
for its seed); a run is the same for the same seed, in one call or in chunks, and
resumed from a checkpoint bit for bit (from Python and from the command line); the
workable search's warm start copies a head; ``predict`` and ``evaluate`` of a loaded
run; bad ``[network]`` values, and the extra missing, refused in one line with exit
status 2 and nothing written.

Python Gymnasium environments (``GymNetworkSDQL``): CartPole-v1 through the Python path
and a small environment of a 2 × 2 ``Box`` observation and a binned ``Box`` action
train from a config alone, the same for the same seed, in SyncVectorEnv and
AsyncVectorEnv alike, and resume bit for bit; finite observation bounds scale the
input when ``learning.grid`` is left out, infinite ones are refused; the LunarLander
config without Box2D is refused in one line naming the install.
"""

from __future__ import annotations

import json
import sys

import gymnasium
import numpy as np
import pytest

pytest.importorskip("torch")

from _network import CONFIG, assert_same_state, small_learner
from _network import SMALL_VALUE as SMALL

from sdql.cli import main
from sdql.experiments import config as cfg
from sdql.experiments import runner


def test_the_cartpole_twin_reaches_95_percent_success(tmp_path):
    # Seeds 0, 1 and 2 all confirm and reach 100% of 200 final rollouts (see the
    # config); seed 1 is the quickest of them (about 11 s here).
    out = tmp_path / "run"
    assert main(["train", CONFIG, "--seed", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["selection"]["largest_workable"] == 0.02
    assert summary["evaluation"]["best"]["success_rate"] >= 0.95
    assert summary["evaluation"]["best"]["episodes"] == 200


@pytest.mark.expensive
def test_the_network_flies_the_quadrotor_to_a_hover(tmp_path):
    # The table of quadrotor-hover reaches a few percent on six continuous observations.
    out = tmp_path / "run"
    assert main(["train", "quadrotor-network", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["selection"]["largest_workable"] == 0.01
    assert summary["evaluation"]["best"]["success_rate"] >= 0.95


def test_the_same_seed_learns_the_same_and_another_seed_does_not():
    first, second, other = small_learner(3), small_learner(3), small_learner(4)
    for learner in (first, second, other):
        learner.learn(30)
    assert_same_state(first, second)
    assert not np.array_equal(
        first.state_arrays()["net_0_weight"], other.state_arrays()["net_0_weight"]
    )


def test_chunks_learn_what_one_call_learns():
    whole, chunked = small_learner(5), small_learner(5)
    whole.learn(40)
    for _ in range(4):
        chunked.learn(10, chunk=3)
    assert_same_state(whole, chunked)


def test_a_checkpoint_resumes_bit_for_bit(tmp_path):
    whole = small_learner(6).learn(40)
    half = small_learner(6).learn(17)
    half.save(tmp_path / "half.npz")
    from sdql.learn.network import NetworkSDQL

    resumed = NetworkSDQL.load(tmp_path / "half.npz")
    resumed.learn(23)
    assert_same_state(whole, resumed)


def test_the_command_line_resumes_bit_for_bit(tmp_path):
    argv = ["train", CONFIG, *[f"--set={s}" for s in SMALL], "--no-eval"]
    first = tmp_path / "resumed"
    assert main([*argv, "--episodes", "20", "--out", str(first)]) == 0
    assert main([*argv, "--episodes", "45", "--out", str(first), "--resume"]) == 0
    whole = tmp_path / "whole"
    assert main([*argv, "--episodes", "45", "--out", str(whole)]) == 0
    a, b = np.load(first / "checkpoint.npz"), np.load(whole / "checkpoint.npz")
    for key in a.files:
        if key not in ("meta", "wall_time_s"):
            assert np.array_equal(a[key], b[key]), key


def test_a_warm_start_copies_the_head_of_the_source():
    learner = small_learner(0, "sdql.sample_times=[0.02, 0.04]")
    before = learner.state_arrays()
    learner.copy_policy(0, 1)
    after = learner.state_arrays()
    weight, bias = after["net_2_weight"], after["net_2_bias"]
    n = learner.n_actions
    assert np.array_equal(weight[n : 2 * n], before["net_2_weight"][:n])
    assert np.array_equal(bias[n : 2 * n], before["net_2_bias"][:n])
    assert np.array_equal(after["target_2_weight"][n : 2 * n], before["target_2_weight"][:n])


def test_a_confirmed_policy_is_kept_while_the_others_train(tmp_path):
    # The heads share the hidden layers: the workable search's answer must act with the
    # network it was confirmed with, not the one training the next candidate changed.
    learner = small_learner(2, "sdql.sample_times=[0.02, 0.04]")
    learner.learn(10)
    learner.keep_policy(0)
    kept = {k: v for k, v in learner.state_arrays().items() if k.startswith("net_")}
    obs = np.array([[0.01, 0.2, -0.03, -0.1]])
    before = learner._values(obs, learner._acting(0))
    learner.learn(30)
    arrays = learner.state_arrays()
    assert not np.array_equal(arrays["net_0_weight"], kept["net_0_weight"])  # trained on
    for key, value in kept.items():
        assert np.array_equal(arrays["kept0_" + key[len("net_") :]], value)
    assert np.array_equal(learner._values(obs, learner._acting(0)), before)
    learner.save(tmp_path / "run.npz")
    from sdql.learn.network import NetworkSDQL

    loaded = NetworkSDQL.load(tmp_path / "run.npz")
    assert np.array_equal(loaded._values(obs, loaded._acting(0)), before)
    # A warm start from the kept candidate starts from its network.
    learner.copy_policy(0, 1)
    assert np.array_equal(learner.state_arrays()["net_0_weight"], kept["net_0_weight"])


def test_a_loaded_run_predicts_and_evaluates_as_it_did(tmp_path):
    out = tmp_path / "run"
    argv = ["train", CONFIG, *[f"--set={s}" for s in SMALL], "--episodes", "30", "--out", str(out)]
    assert main(argv) == 0
    learner, _ = runner.load_run(out)
    again, _ = runner.load_run(out)
    obs = np.array([0.01, -0.02, 0.03, 0.0])
    assert learner.predict(obs) in (0, 1) and learner.predict(obs) == again.predict(obs)
    one, two = learner.evaluate(30), again.evaluate(30)
    assert np.array_equal(one.outcomes, two.outcomes) and np.array_equal(one.returns, two.returns)
    with pytest.raises(ValueError, match="observation must be 4 numbers"):
        learner.predict([0.0, 0.0])


@pytest.mark.parametrize(
    "override, words",
    [
        ("network.hidden=[]", "network.hidden must list at least one layer width"),
        ("network.hidden=[64, -1]", "network.hidden[1]"),
        ("network.batch_size=512", "network.batch_size = 512 must be <= network.buffer_size"),
        ("network.learning_rate=0.0", "network.learning_rate"),
        ("network.gradient_steps=0", "network.gradient_steps must be an integer >= 1, or -1"),
        ("sdql.share=knn", "sdql.share = 'knn' is not for [network]"),
        ("network.vector=async", "network.vector = 'async' is for a Python Gymnasium environment"),
        ("network.double_q=1", "network.double_q"),
    ],
)
def test_bad_network_values_are_one_line_and_exit_2(tmp_path, capsys, override, words):
    out = tmp_path / "run"
    extra = ["--set", "network.buffer_size=256"] if "batch_size" in override else []
    assert main(["train", CONFIG, "--set", override, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdql: error:") and words in err, err
    assert not out.exists()


def test_without_the_extra_a_network_config_names_it(tmp_path, capsys, monkeypatch):
    from sdql.learn.network import torch_setup

    torch_setup.torch.cache_clear()
    monkeypatch.setitem(sys.modules, "torch", None)  # as if PyTorch were not installed
    try:
        out = tmp_path / "run"
        assert main(["train", CONFIG, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err == (
            "sdql: error: a [network] config needs PyTorch, an optional extra: "
            "pip install 'sdql[network]'\n"
        )
        assert not out.exists()
    finally:
        torch_setup.torch.cache_clear()


# ---------------------------------------------------------------- Python environments
PYTHON = [*SMALL, "system.compiled=false", "network.copies=3"]


def python_learner(seed: int = 0, *extra: str):
    return cfg.build_learner(cfg.load(CONFIG, [*PYTHON, f"run.seed={seed}", *extra]))


class Plane(gymnasium.Env):
    """A point to bring within 0.15 of a target on a line: observation a 2 × 2 Box
    ([[position, velocity], [target, 0]], finite bounds), action a force in [-1, 1]."""

    def __init__(self):
        self.observation_space = gymnasium.spaces.Box(-2.0, 2.0, (2, 2), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def _obs(self):
        return np.array([[self.x, self.v], [self.target, 0.0]], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.v = float(self.np_random.uniform(-1, 1)), 0.0
        self.target = float(self.np_random.uniform(-1, 1))
        return self._obs(), {}

    def step(self, action):
        self.v = float(np.clip(0.8 * self.v + 0.1 * float(action[0]), -2, 2))
        self.x = float(np.clip(self.x + self.v + self.np_random.normal(0, 0.01), -2, 2))
        reached = abs(self.x - self.target) < 0.15
        return self._obs(), (1.0 if reached else -0.01), reached, False, {}


PLANE_ID = "sdql-test/Plane-v0"
gymnasium.register(PLANE_ID, entry_point=Plane, max_episode_steps=40)
PLANE = f"""
name = "plane"
[system]
kind = "gymnasium"
id = "{PLANE_ID}"
inner_dt = 0.1
action_bins = 3
[task]
success = "terminated"
[learning]
episodes = 40
gamma = 0.95
epsilon = {{ schedule = "linear", start = 1.0, end = 0.05, episodes = 30 }}
[sdql]
sample_times = [0.1, 0.2]
[network]
hidden = [16]
batch_size = 16
buffer_size = 500
learning_starts = 32
train_every = 8
gradient_steps = 2
target_update = 50
copies = 2
"""


def test_cartpole_through_the_python_path_trains_and_is_the_same_for_a_seed():
    from sdql.learn.network.gym_learner import GymNetworkSDQL

    first, second, other = python_learner(3), python_learner(3), python_learner(4)
    assert isinstance(first, GymNetworkSDQL)
    for learner in (first, second, other):
        learner.learn(25)
    assert_same_state(first, second)
    assert first.counters_[0] == first.counters_[1] > 0  # a one-step hold: one env step each
    assert not np.array_equal(
        first.state_arrays()["net_0_weight"], other.state_arrays()["net_0_weight"]
    )
    one, two = first.evaluate(12), second.evaluate(12)
    assert np.array_equal(one.returns, two.returns) and one.state_names == first.obs_names


def test_a_python_env_resumes_bit_for_bit_sync_and_async(tmp_path):
    from sdql.learn.network.gym_learner import GymNetworkSDQL

    whole = python_learner(6).learn(30)
    half = python_learner(6, 'network.vector="async"').learn(13)  # processes, the same run
    half.save(tmp_path / "half.npz")
    half.close()
    resumed = GymNetworkSDQL.load(tmp_path / "half.npz")
    assert resumed.vector == "async"
    resumed.learn(17)
    assert_same_state(whole, resumed)
    resumed.close()


def test_a_python_env_resumes_from_the_command_line(tmp_path):
    argv = ["train", CONFIG, *[f"--set={s}" for s in PYTHON], "--no-eval"]
    first = tmp_path / "resumed"
    assert main([*argv, "--episodes", "15", "--out", str(first)]) == 0
    assert main([*argv, "--episodes", "35", "--out", str(first), "--resume"]) == 0
    whole = tmp_path / "whole"
    assert main([*argv, "--episodes", "35", "--out", str(whole)]) == 0
    a, b = np.load(first / "checkpoint.npz"), np.load(whole / "checkpoint.npz")
    for key in a.files:
        if key not in ("meta", "wall_time_s"):
            assert np.array_equal(a[key], b[key]), key
    summary = json.loads((whole / "summary.json").read_text())
    assert summary["env_steps"] == summary["decisions"] > 0


def test_a_box_of_any_shape_and_binned_actions_train_from_a_config(tmp_path):
    path = tmp_path / "plane.toml"
    path.write_text(PLANE)
    out = tmp_path / "run"
    assert main(["train", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    # Decisions at T = 0.2 s hold two steps of 0.1 s.
    assert summary["episodes"] == 40 and summary["env_steps"] > summary["decisions"]
    learner, config = runner.load_run(out)
    # The bounds of the 2 x 2 Box scale the input (no learning.grid), as config.toml states.
    assert config["learning"]["grid"]["low"] == [-2.0] * 4
    assert learner.grid.high == (2.0,) * 4
    # An observation as the environment gives it, or flattened; an action of the
    # config's environment (its actions binned: an index of a bin).
    obs = np.array([[0.5, 0.0], [-0.5, 0.0]], dtype=np.float32)
    action = learner.predict(obs)
    assert action in (0, 1, 2) and learner.predict(obs.reshape(-1)) == action
    assert learner.predict(np.stack([obs, obs])).tolist() == [action, action]
    with pytest.raises(ValueError, match="observation must be 4 numbers"):
        learner.predict(np.zeros(3))
    again, _ = runner.load_run(out)
    assert np.array_equal(learner.evaluate(10).returns, again.evaluate(10).returns)


@pytest.mark.parametrize(
    "overrides, words",
    [
        (
            [
                "sdql.selection=adaptive",
                "sdql.sample_times=[0.02, 0.04]",
                "sdql.decision_cost=auto",
            ],
            'sdql.decision_cost = "auto" does not run on [network] yet',
        ),
        (["dynamics.noise=0.0"], "[dynamics] does not run on [network] yet"),
        (["sdql.sample_times=[0.03]"], "a whole multiple (>= 1) of the environment step"),
        (["system.action_bins=3"], "system.action_bins bins a Box action space"),
    ],
)
def test_python_env_refusals_are_one_line_and_exit_2(tmp_path, capsys, overrides, words):
    out = tmp_path / "run"
    argv = ["train", CONFIG, "--set", "system.compiled=false"]
    for override in overrides:
        argv += ["--set", override]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdql: error:") and words in err, err
    assert not out.exists()


def test_infinite_bounds_without_a_grid_are_refused(tmp_path, capsys):
    # CartPole-v1's velocities are unbounded: nothing to scale them by.
    path = tmp_path / "cartpole.toml"
    path.write_text(
        'name = "cartpole"\n[system]\nkind = "gymnasium"\nid = "CartPole-v1"\n'
        "[sdql]\nsample_times = [0.02]\n[network]\nhidden = [8]\n"
    )
    assert main(["train", str(path), "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == (
        "sdql: error: learning.grid is required: obs[1], obs[3] of 4 observation dimensions "
        "have no finite bounds to scale the network's input by; give low and high per "
        "dimension (bins are unused), e.g. from `sdql grid suggest`\n"
    )


def test_the_lunarlander_config_without_box2d_names_the_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "Box2D", None)  # as if Box2D were not installed
    for name in [m for m in sys.modules if m.startswith("gymnasium.envs.box2d")]:
        monkeypatch.delitem(sys.modules, name)
    out = tmp_path / "run"
    assert main(["train", "lunarlander-v3-network", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        "sdql: error: system.id 'LunarLander-v3' needs Box2D, which is not installed: "
        'pip install "gymnasium[box2d]" (not a dependency of sdql)\n'
    )
    assert not out.exists()


@pytest.mark.expensive
def test_the_lunarlander_config_trains_and_evaluates(tmp_path):
    pytest.importorskip("Box2D")
    out = tmp_path / "run"
    argv = ["train", "lunarlander-v3-network", "--episodes", "30", "--out", str(out)]
    assert main([*argv, "--set", "evaluation.episodes=10"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 30 and summary["evaluation"]["best"]["episodes"] == 10
