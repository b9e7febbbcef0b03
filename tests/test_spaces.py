"""Gymnasium environments a tabular learner can take, from a config with no code:
discrete observations (``sdql.envs.spaces``), binned Box actions
(``system.action_bins``), the success rules (``sdql.envs.success``), the import error
of a ``module:EnvId`` id, ``grid suggest`` on integer-valued dimensions, and the
value-iteration optimum the shipped toy-text configs are compared with.
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli

from sdql.envs import spaces, success
from sdql.envs.optimum import value_iteration
from sdql.experiments import config as cfg
from sdql.learn import checkpoint
from sdql.learn.gym_loop import GymSDQL

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

D = gym.spaces.Discrete
BOX = gym.spaces.Box(-1.0, 1.0, shape=(2,))


def _config(env_id: str, **sections: dict[str, Any]) -> dict[str, Any]:
    """A tiny config of ``env_id``; a section's None values remove its defaults here."""
    raw: dict[str, Any] = {
        "name": "t",
        "system": {"kind": "gymnasium", "id": env_id, "inner_dt": 1.0},
        "learning": {"episodes": 5},
        "sdql": {"sample_times": [1.0]},
        "evaluation": {"episodes": 3},
    }
    for name, values in sections.items():
        table = raw.setdefault(name, {})
        table.update(values)
        for key in [k for k, v in table.items() if v is None]:
            del table[key]
    return raw


#: Pendulum-v1 (its own dt, 0.05 s) with a small grid over (cos θ, sin θ, θ̇).
PENDULUM = {
    "system": {"inner_dt": None},
    "learning": {"grid": {"low": [-1, -1, -8], "high": [1, 1, 8], "bins": [5, 5, 5]}},
    "sdql": {"sample_times": [0.05]},
}


def _pendulum(system: dict[str, Any], task: dict[str, Any]) -> dict[str, Any]:
    return _config(
        "Pendulum-v1",
        system={**PENDULUM["system"], **system},
        task=task,
        learning=PENDULUM["learning"],
        sdql=PENDULUM["sdql"],
    )


def _write(path: Path, raw: dict[str, Any]) -> Path:
    from sdql.experiments import toml_out

    path.write_text(toml_out.dumps(raw), "utf-8")
    return path


# --------------------------------------------------------- observation kinds
@pytest.mark.parametrize(
    ("space", "obs", "flat", "grid"),
    [
        (D(500), 42, [42.0], ([0.0], [499.0], [500])),
        (D(3, start=-1), -1, [-1.0], ([-1.0], [1.0], [3])),
        (D(1), 0, [0.0], ([0.0], [1.0], [2])),  # one value: two points, the grid's least
        (
            gym.spaces.MultiDiscrete([4, 2]),
            np.array([3, 1]),
            [3.0, 1.0],
            ([0.0, 0.0], [3.0, 1.0], [4, 2]),
        ),
        (
            gym.spaces.Tuple((D(32), D(11), D(2))),  # Blackjack-v1
            (14, 10, 1),
            [14.0, 10.0, 1.0],
            ([0.0, 0.0, 0.0], [31.0, 10.0, 1.0], [32, 11, 2]),
        ),
    ],
)
def test_a_discrete_space_is_its_values_with_one_cell_each(space, obs, flat, grid):
    layout = spaces.observation_layout(space)
    assert layout.discrete
    assert spaces.flatten(space, obs) == flat
    exact = spaces.grid_for(layout, None)
    assert (exact["low"], exact["high"], exact["bins"]) == grid
    # Every value is a grid point, so the nearest point of each is itself.
    for low, high, bins in zip(*grid, strict=True):
        assert np.allclose(
            np.linspace(low, high, bins)[: int(high - low) + 1], np.arange(low, high + 1)
        )


def test_a_box_with_discrete_parts_needs_a_grid_that_is_exact_on_them():
    space = gym.spaces.Dict({"flag": D(2), "pos": BOX})  # keys sorted: flag, pos
    layout = spaces.observation_layout(space)
    assert not layout.discrete
    assert layout.exact == ((0.0, 1.0, 2), None, None)
    assert spaces.flatten(space, {"flag": 1, "pos": np.array([0.5, -0.25])}) == [1.0, 0.5, -0.25]
    with pytest.raises(ValueError, match=r"learning.grid is required.*continuous: obs\['pos'\]"):
        spaces.grid_for(layout, None)
    good = {"low": [0, -1, -1], "high": [1, 1, 1], "bins": [2, 5, 5]}
    assert spaces.grid_for(layout, good) is good
    with pytest.raises(ValueError, match=r"does not fit obs\['flag'\] \(Discrete\(2\)\)"):
        spaces.grid_for(layout, {**good, "bins": [3, 5, 5]})
    tuple_space = gym.spaces.Tuple((BOX, gym.spaces.MultiDiscrete([3])))
    assert spaces.observation_layout(tuple_space).exact == (None, None, (0.0, 2.0, 3))


@pytest.mark.parametrize(
    "space",
    [gym.spaces.Box(0, 255, shape=(4, 4, 3), dtype=np.uint8), gym.spaces.Text(5)],
)
def test_an_unsupported_observation_space_is_one_line(space):
    with pytest.raises(ValueError, match="observation_space must be a 1-D Box, Discrete") as info:
        spaces.observation_layout(space)
    assert "\n" not in str(info.value)


def test_index_observation_feeds_gymsdql_and_survives_save_and_load(tmp_path):
    env = spaces.adapt(success.with_rule(gym.make("Blackjack-v1"), "auto"))
    assert isinstance(env, spaces.IndexObservation)
    obs, _ = env.reset(seed=3)
    assert obs.dtype == np.float64 and obs.shape == (3,) and env.observation_space.contains(obs)
    layout = spaces.layout_of(env)
    grid = spaces.grid_for(layout, None)
    from sdql.learn import QGrid

    learner = GymSDQL(
        env,
        QGrid(tuple(grid["low"]), tuple(grid["high"]), tuple(grid["bins"])),
        sample_times=(1.0,),
        inner_dt=1.0,
        success="info",
    ).learn(20)
    path = tmp_path / "bj.npz"
    learner.save(path)
    loaded = checkpoint.load(path)  # the env is made again with its wrappers
    assert isinstance(loaded.env, spaces.IndexObservation)
    assert np.array_equal(loaded.q_table_, learner.q_table_)


def test_a_discrete_config_needs_no_grid_and_states_the_exact_one(tmp_path):
    resolved = cfg.resolve(_config("CliffWalking-v1", system={"kwargs": {"max_episode_steps": 50}}))
    assert resolved["learning"]["grid"] is None  # validation makes no environment
    stated = cfg.stated(resolved, cfg.build_learner(resolved))
    assert stated["learning"]["grid"] == {"low": [0.0], "high": [47.0], "bins": [48]}
    assert stated["task"]["success"] == "terminated"  # what "auto" chose, written down
    assert cfg.resolve(stated) == stated  # the stated config reads back the same
    out = tmp_path / "run"
    path = _write(
        tmp_path / "cw.toml",
        _config("CliffWalking-v1", system={"kwargs": {"max_episode_steps": 50}}),
    )
    code, _, stderr = run_cli(["train", str(path), "--out", str(out)])
    assert code == 0, stderr
    written = tomllib.loads((out / "config.toml").read_text("utf-8"))
    assert written["learning"]["grid"]["bins"] == [48]


def test_a_grid_that_does_not_fit_a_discrete_space_is_one_line(tmp_path, monkeypatch):
    raw = _config("Taxi-v4", learning={"grid": {"low": [0], "high": [400], "bins": [40]}})
    path = _write(tmp_path / "taxi.toml", raw)
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", str(path)]),
            "learning.grid does not fit obs (Discrete(500))",
            "bins = 500",
            "leave learning.grid out",
        )


def test_an_env_without_a_time_limit_is_one_line(tmp_path, monkeypatch):
    path = _write(tmp_path / "cw.toml", _config("CliffWalking-v1"))
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(
            *run_cli(["train", str(path)]),
            "CliffWalking-v1 registers no time limit",
            "system.kwargs = { max_episode_steps = N }",
        )


# --------------------------------------------------------------- action_bins
def test_pendulum_with_action_bins_trains_and_evaluates(tmp_path):
    raw = _pendulum({"action_bins": 5}, {"success_return": -400.0})
    learner = cfg.build_learner(cfg.resolve(raw))
    assert learner.n_actions == 5
    layer = learner.env
    while not isinstance(layer, gym.wrappers.DiscretizeAction):
        layer = layer.env  # Gymnasium's own wrapper, not a copy
    assert np.allclose(layer.bin_centers[0], [-1.6, -0.8, 0.0, 0.8, 1.6], atol=1e-6)
    out = tmp_path / "pendulum"
    path = _write(tmp_path / "pendulum.toml", raw)
    code, _, stderr = run_cli(["train", str(path), "--out", str(out)])
    assert code == 0, stderr
    code, stdout, stderr = run_cli(["evaluate", str(out), "--episodes", "2"])
    assert code == 0, stderr
    assert ", 2 rollouts; " in stdout


@pytest.mark.parametrize(
    ("system", "needles"),
    [
        ({}, ("env.action_space is Box(-2.0, 2.0, (1,), float32)", "system.action_bins = N")),
        ({"action_bins": [5, 5]}, ("system.action_bins must have 1 entries",)),
        ({"action_bins": 1}, ("system.action_bins must be an int >= 2",)),
    ],
)
def test_a_box_action_space_without_fitting_bins_is_one_line(
    tmp_path, monkeypatch, system, needles
):
    raw = _pendulum(system, {"success_return": -400.0})
    path = _write(tmp_path / "p.toml", raw)
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", str(path)]), *needles)


def test_action_bins_on_a_discrete_action_space_is_refused():
    with pytest.raises(cfg.ConfigError, match=r"system\.action_bins bins a Box action space"):
        cfg.build_learner(cfg.resolve(_config("Taxi-v4", system={"action_bins": 4})))


# ------------------------------------------------------------- success rules
def _frozen(rule: str, threshold: float | None = None) -> gym.Env:
    return success.SuccessRule(gym.make("FrozenLake-v1", is_slippery=False), rule, threshold)


# 4x4 map SFFF / FHFH / FFFH / HFFG; actions 0 left, 1 down, 2 right, 3 up.
INTO_HOLE = [1, 2]  # 0 -> 4 -> 5, a hole
TO_GOAL = [1, 1, 2, 1, 2, 2]  # 0 -> 4 -> 8 -> 9 -> 13 -> 14 -> 15


def _play(env: gym.Env, actions: list[int]) -> tuple[bool, bool, dict[str, Any]]:
    env.reset(seed=0)
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
    return terminated, truncated, info


@pytest.mark.parametrize(
    ("rule", "threshold", "hole", "goal"),
    [
        ("terminated", None, True, True),  # the rule that counted holes as goals
        ("return", 1.0, False, True),
        ("terminal_reward", 1.0, False, True),
        ("truncated", None, False, False),
        ("info", None, False, False),  # FrozenLake sets no info["success"]
    ],
)
def test_each_success_rule_on_a_frozenlake_hole_and_goal(rule, threshold, hole, goal):
    terminated, _, info = _play(_frozen(rule, threshold), INTO_HOLE)
    assert terminated and info["success"] is hole
    assert info["outcome"] == ("goal" if hole else "boundary")  # never "goal" on a failure
    terminated, _, info = _play(_frozen(rule, threshold), TO_GOAL)
    assert terminated and info["success"] is goal
    assert info["outcome"] == ("goal" if goal else "boundary")


def test_a_truncated_episode_is_a_timeout_under_every_rule():
    env = success.SuccessRule(
        gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=3), "return", 0.0
    )
    terminated, truncated, info = _play(env, [0, 0, 0])  # left into the wall, three times
    assert truncated and not terminated
    assert info["success"] is True and info["outcome"] == "timeout"  # return 0 >= 0
    env = success.SuccessRule(
        gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=3), "truncated"
    )
    assert _play(env, [0, 0, 0])[2]["success"] is True


def test_slippery_frozenlake_reports_the_true_goal_rate(tmp_path):
    """With success_return = 1.0 the success rate is the mean return (1 at the goal, 0
    elsewhere), and the outcome counts add up to the goals and the failures."""
    out = tmp_path / "fl"
    code, _, stderr = run_cli(
        [
            "train",
            "frozenlake-v1",
            "--episodes",
            "300",
            "--set",
            "evaluation.episodes=300",
            "--out",
            str(out),
        ]
    )
    assert code == 0, stderr
    best = json.loads((out / "summary.json").read_text("utf-8"))["evaluation"]["best"]
    goals = round(best["mean_return"] * best["episodes"])
    assert round(best["success_rate"] * best["episodes"]) == goals
    assert best["outcomes"]["goal"] == goals
    assert best["outcomes"]["boundary"] + best["outcomes"]["timeout"] == best["episodes"] - goals
    assert 0 < goals < best["episodes"]  # holes happen, and are not counted


@pytest.mark.parametrize(
    ("env_id", "rule", "threshold"),
    [
        ("FrozenLake-v1", "terminal_reward", 1.0),
        ("Taxi-v4", "terminated", None),
        ("Blackjack-v1", "terminal_reward", 1.0),
        ("MountainCar-v0", "terminated", None),
    ],
)
def test_auto_chooses_a_rule_it_knows_and_writes_it_down(env_id, rule, threshold):
    grid = {"low": [-1.2, -0.07], "high": [0.6, 0.07], "bins": [3, 3]}
    learning = {"grid": grid} if env_id == "MountainCar-v0" else {}
    resolved = cfg.resolve(_config(env_id, learning=learning))
    resolved = cfg.stated(resolved, cfg.build_learner(resolved))
    assert resolved["task"]["success"] == rule
    key = success.THRESHOLD_KEYS.get(rule)
    if key is not None:
        assert resolved["task"][key] == threshold


@pytest.mark.parametrize(
    ("raw", "needles"),
    [
        (
            _pendulum({"action_bins": 3}, {}),
            (
                'task.success = "auto" cannot tell success from failure for Pendulum-v1',
                "task.success_return = X",
            ),
        ),
        (
            _config("FrozenLake-v1", system={"kwargs": {"reward_schedule": [1, -1, 0]}}),
            ("cannot tell", "system.kwargs change reward_schedule", "success_terminal_reward"),
        ),
        (
            _config("FrozenLake-v1", task={"success_return": 1.0, "success_terminal_reward": 1.0}),
            ("more than one success rule",),
        ),
        (
            _config("FrozenLake-v1", task={"success": "terminated", "success_return": 1.0}),
            ("more than one success rule",),
        ),
        (
            _config("FrozenLake-v1", task={"success": "return"}),
            ('task.success = "return" needs task.success_return',),
        ),
        (_config("FrozenLake-v1", task={"success": "goal"}), ("task.success", "terminal_reward")),
    ],
)
def test_a_success_rule_sdql_cannot_apply_is_one_line(tmp_path, monkeypatch, raw, needles):
    path = _write(tmp_path / "c.toml", raw)
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["train", str(path)]), *needles)


def test_reward_threshold_is_named_as_an_average_not_used_per_episode():
    if "Threshold27-v0" not in gym.registry:
        gym.register(
            id="Threshold27-v0", entry_point=FlagEnv, max_episode_steps=40, reward_threshold=200
        )
    with pytest.raises(
        ValueError, match="reward_threshold = 200 is for the average return"
    ) as info:
        success.auto_rule(gym.make("Threshold27-v0"))
    assert "\n" not in str(info.value)


# --------------------------------------------------------- import errors
MODULE = """import gymnasium as gym
gym.register(id="Cliff27-v0", entry_point="gymnasium.envs.toy_text:CliffWalkingEnv", max_episode_steps=50)
"""


def test_an_env_module_that_cannot_be_imported_is_one_line_from_train_and_evaluate(
    tmp_path, monkeypatch
):
    folder = tmp_path / "mods"
    folder.mkdir()
    (folder / "cliff27_envs.py").write_text(MODULE, "utf-8")
    path = _write(
        tmp_path / "c.toml", _config("cliff27_envs:Cliff27-v0", task={"success": "terminated"})
    )
    out = tmp_path / "run"
    monkeypatch.syspath_prepend(str(folder))
    code, _, stderr = run_cli(["train", str(path), "--out", str(out)])
    assert code == 0, stderr
    # A later process without the module on its path: train and evaluate refuse alike.
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(folder)])
    monkeypatch.delitem(sys.modules, "cliff27_envs")
    needles = (
        "system.id 'cliff27_envs:Cliff27-v0'",
        "module 'cliff27_envs' cannot be imported",
        "sys.path",
    )
    monkeypatch.chdir(tmp_path)
    with nothing_written(tmp_path):
        assert_refused(*run_cli(["evaluate", str(out), "--episodes", "2"]), *needles)
        assert_refused(*run_cli(["train", str(path), "--out", str(tmp_path / "again")]), *needles)


# ------------------------------------------------------------- grid suggest
class FlagEnv(gym.Env):
    """A random walk x with a 0/1 flag (x > 0), bounded like LunarLander's legs by -0."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(
            np.array([-5.0, -0.0], dtype=np.float32), np.array([5.0, 1.0], dtype=np.float32)
        )
        self.action_space = gym.spaces.Discrete(2)
        self.x = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.5, 0.5))
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.x, float(self.x > 0)], dtype=np.float32)

    def step(self, action: Any):
        self.x += 0.3 if int(action) == 1 else -0.3
        return self._obs(), 0.0, abs(self.x) > 3.0, False, {}


def test_grid_suggest_gives_a_binary_dimension_two_bins_and_no_minus_zero(tmp_path):
    if "Flag27-v0" not in gym.registry:
        gym.register(id="Flag27-v0", entry_point=FlagEnv, max_episode_steps=40)
    raw = _config(
        "Flag27-v0",
        task={"success": "terminated"},
        learning={"grid": {"low": [-5, 0], "high": [5, 1], "bins": [5, 2]}},
    )
    path = _write(tmp_path / "flag.toml", raw)
    code, stdout, stderr = run_cli(["grid", "suggest", str(path), "--episodes", "30"])
    assert code == 0, stderr
    grid = tomllib.loads(stdout.splitlines()[-1])["grid"]
    assert grid["bins"] == [9, 2]
    assert (grid["low"][1], grid["high"][1]) == (0, 1)
    assert "-0 " not in stdout and "-0," not in stdout and "-0]" not in stdout


def test_grid_suggest_gives_a_discrete_space_its_exact_values():
    code, stdout, stderr = run_cli(["grid", "suggest", "blackjack-v1", "--episodes", "20"])
    assert code == 0, stderr
    grid = tomllib.loads(stdout.splitlines()[-1])["grid"]
    assert grid == {"low": [0, 0, 0], "high": [31, 10, 1], "bins": [32, 11, 2]}


# ----------------------------------------------------------- the optimum
def test_value_iteration_reads_the_transition_table_right():
    """CliffWalking's shortest safe path is 13 moves; a slippery FrozenLake policy from
    value iteration reaches the goal in simulation as often as it predicts."""
    assert value_iteration(gym.make("CliffWalking-v1"), 200).start_value == -13.0
    # Holding each move twice: up two, right (one move wasted at the wall), down two.
    assert value_iteration(gym.make("CliffWalking-v1"), 200, hold=2).start_value == -16.0
    env = gym.make("FrozenLake-v1", is_slippery=True)
    opt = value_iteration(env, 100)
    assert 0.0 < opt.start_value < 1.0
    # The stationary policy of the first decision is (near) optimal here; simulate it.
    n, goals = 2000, 0
    for i in range(n):
        s, _ = env.reset(seed=i)
        for _ in range(100):
            s, r, terminated, truncated, _ = env.step(int(opt.policy[s]))
            if terminated or truncated:
                goals += int(r == 1.0)
                break
    rate = goals / n
    assert abs(rate - opt.start_value) < 4 * np.sqrt(opt.start_value * (1 - opt.start_value) / n)


class DictFlagEnv(FlagEnv):
    """FlagEnv observed as a Dict of a Discrete flag and a 1-D Box position."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = gym.spaces.Dict(
            {"flag": D(2), "x": gym.spaces.Box(-5.0, 5.0, shape=(1,), dtype=np.float32)}
        )

    def _obs(self) -> dict[str, Any]:
        return {"flag": int(self.x > 0), "x": np.array([self.x], dtype=np.float32)}


def test_a_box_with_a_discrete_part_learns_from_a_config():
    if "DictFlag27-v0" not in gym.registry:
        gym.register(id="DictFlag27-v0", entry_point=DictFlagEnv, max_episode_steps=40)
    raw = _config("DictFlag27-v0", task={"success": "terminated"})
    with pytest.raises(
        cfg.ConfigError, match=r"learning.grid is required.*continuous: obs\['x'\]\[0\]"
    ):
        cfg.build_learner(cfg.resolve(raw))
    raw["learning"]["grid"] = {"low": [0, -3], "high": [1, 3], "bins": [2, 7]}
    learner = cfg.build_learner(cfg.resolve(raw)).learn(5)
    assert learner.episodes_ == 5 and learner.grid.bins == (2, 7)
