"""The compiled twins of Gymnasium's classic control, as a config selects them, and the
check that they still are twins.

``[system] kind = "gymnasium"`` with ``compiled = true`` runs ``CartPole-v1``,
``MountainCar-v0`` or ``Acrobot-v1`` as a plant and task of the compiled loop
(:mod:`sdql.systems.gym_twins`, :mod:`sdql.tasks.gym_twins`) instead of stepping the
environment from Python. :func:`compare` steps a twin beside the installed Gymnasium
environment from the same seeds and the same random actions and reports the largest
differences; the test suite runs it over 10⁴ steps per twin. A twin was verified
against one Gymnasium version (:data:`VERIFIED_GYMNASIUM`); another installed version
is refused in one line (:func:`check_version`), as its equations may have changed.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from sdql import compiled
from sdql.integrate import work_array
from sdql.systems.gym_twins import TWINS, TwinPlant, twin_hold
from sdql.tasks.base import RUNNING
from sdql.tasks.gym_twins import TWIN_TASKS, TwinTask

#: The Gymnasium version every twin was checked against (:func:`compare`).
VERIFIED_GYMNASIUM = "1.4.0"


def check_version(installed: str | None = None) -> None:
    """ValueError, in one line, when the installed Gymnasium is not the verified one."""
    installed = gym.__version__ if installed is None else installed
    if installed != VERIFIED_GYMNASIUM:
        raise ValueError(
            f"system.compiled = true: the twins were verified against gymnasium "
            f"{VERIFIED_GYMNASIUM}, and gymnasium {installed} is installed; set "
            "system.compiled = false to step the environment itself"
        )


def twin(
    env_id: str, kwargs: dict[str, Any] | None = None, step: float | None = None
) -> tuple[TwinPlant, TwinTask, float]:
    """The plant and task twinning ``gymnasium.make(env_id, **kwargs)`` and the length
    in s of its step (``step``, default the env's own ``tau`` or ``dt``); ValueError
    naming the config key for an id without a twin or a ``gymnasium.make`` argument it
    lacks."""
    if env_id not in TWINS:
        raise ValueError(
            f"system.compiled = true needs system.id in {sorted(TWINS)}, got {env_id!r}"
        )
    kwargs = dict(kwargs or {})
    unknown = sorted(set(kwargs) - {"max_episode_steps"})
    if unknown:
        raise ValueError(
            f"system.kwargs {unknown} have no compiled twin: system.compiled = true takes "
            "only max_episode_steps"
        )
    plant_cls = TWINS[env_id]
    plant = plant_cls(**kwargs) if kwargs else plant_cls()
    step = plant_cls.env_dt if step is None else step
    if step is None:
        raise ValueError(f"system.inner_dt must be given: {env_id} has no dt")
    return plant, TWIN_TASKS[env_id](max_time=plant.max_steps * step), float(step)


def stepper(plant: TwinPlant) -> Any:
    """The twin's hold, compiled to be called from Python:
    ``hold(state, u, params, sample_time, h, work) -> steps``."""
    bindings = {k: v for k, v in plant.hold_bindings.items() if k != "plant_hold"}
    return compiled.specialise([twin_hold], bindings, type(plant).__name__)["twin_hold"]


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare` found: the steps and episodes run and the largest
    differences between the twin and the environment."""

    env_id: str
    steps: int
    episodes: int
    state: float  # largest |twin state - env.unwrapped.state|, resets included
    observation: float  # largest |twin observation - env observation|
    reward: float  # largest |twin reward - env reward|
    ends_differ: int  # steps whose terminated or truncated differ

    def ok(self, tolerance: float = 1e-9) -> bool:
        worst = max(self.state, self.observation, self.reward)
        return worst <= tolerance and self.ends_differ == 0


def compare(
    env_id: str,
    steps: int = 10_000,
    seed: int = 0,
    hold: int = 1,
    plant: TwinPlant | None = None,
) -> Comparison:
    """Step the twin of ``env_id`` beside ``gymnasium.make(env_id)`` for ``steps``
    decisions of random actions (drawn from ``seed``), each held ``hold`` environment
    steps as :class:`~sdql.envs.SampleTimeWrapper` holds them. The twin runs on its own
    from each reset: its start is drawn from the same draws as the environment's
    (a copy of ``np_random``), never copied from it. ``plant`` replaces the twin's own
    (a test gives it a perturbed one)."""
    from sdql.envs.wrappers import SampleTimeWrapper

    own, task, _ = twin(env_id, step=1.0)
    plant = own if plant is None else plant
    env = SampleTimeWrapper(gym.make(env_id), hold)
    base: Any = env.unwrapped  # its state is the twin's, entry for entry
    reset, observe, command, evaluate = task.kernels
    hold_fn = stepper(plant)
    params, tp = plant.as_array(), task.as_array()
    n_env = len(plant.env_state_names)
    state = np.zeros(len(plant.state_names))
    work = work_array(state.size)
    u, ctrl = np.zeros(1), np.zeros(1)
    obs = np.zeros(task.n_obs)
    actions = np.random.default_rng(seed)
    worst = {"state": 0.0, "observation": 0.0, "reward": 0.0}
    ends_differ = episodes = 0

    def note(key: str, a: Any, b: Any) -> None:
        worst[key] = max(
            worst[key], float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))
        )

    def start(env_seed: int | None) -> None:
        nonlocal episodes
        episodes += 1
        if env_seed is not None:  # reset(seed) seeds np_random afresh before it draws
            draws, _ = gym.utils.seeding.np_random(env_seed)
        else:
            draws = copy.deepcopy(base.np_random)
        env_obs, _ = env.reset(seed=env_seed)
        reset(draws.random(task.n_uniforms), tp, state, ctrl)
        observe(state, state, ctrl, 1.0, tp, obs)
        note("state", state[:n_env], base.state)
        note("observation", obs, env_obs)

    start(seed)
    for _ in range(steps):
        action = int(actions.integers(task.n_actions))
        env_obs, env_reward, terminated, truncated, _ = env.step(action)
        command(action, state, ctrl, tp, u)
        hold_fn(state, u, params, float(hold), 1.0, work)
        reward, status = evaluate(state, tp)
        observe(state, state, ctrl, 1.0, tp, obs)
        twin_ended = status != RUNNING
        twin_truncated = state[-3] >= plant.max_steps
        ends_differ += int(twin_ended != terminated or twin_truncated != truncated)
        note("state", state[:n_env], base.state)
        note("observation", obs, env_obs)
        note("reward", reward, env_reward)
        if terminated or truncated:
            start(None)
    env.close()
    return Comparison(env_id, steps, episodes, ends_differ=ends_differ, **worst)
