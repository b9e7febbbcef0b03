"""What the supervisor knows of an agent, and how it is learned (Chapter 5).

A profile holds the agent's known top speed and heading order, its *learned* dynamics
(τ_V, and τ_ψ or (ω_n, ζ)), its learned sample time and policy for each goal, and its
start. :func:`sdql.multiagent.training.train_profiles` learns them: one SDQL run with
FODL/SODL per agent and goal (the dissertation trains per goal), each trained until its
policy flies its legs; :func:`training_specs` and :func:`profile_from_runs` are its parts.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sdql.distribute import spawn_seeds
from sdql.errors import ConfigError
from sdql.experiments import config as cfg
from sdql.experiments.sweep import RunSpec
from sdql.multiagent.scenario import AgentSpec, Scenario
from sdql.systems import SpeedHeadingRobotParams

#: The experiment config each agent-goal training starts from (§4.3.3: SDQL with FODL on
#: speed and SODL on heading).
TRAINING_CONFIG = "robot-multistate"


@dataclass(frozen=True)
class AgentProfile:
    """The supervisor's model of one agent.

    ``heading`` is ``{"tau": τ_ψ}`` (order 1) or ``{"omega_n": ω_n, "zeta": ζ}`` (order 2);
    ``sample_times`` and ``policies`` map a goal name to the learned T in s and to the run
    folder holding its greedy policy (a goal without a policy uses the pursuit law).
    ``policy_mode = "goal_relative"`` serves every goal with the first goal's policy,
    fed the position relative to the goal (the dissertation trains one policy per goal,
    ``"per_goal"``; the comparison is in the closing notes). ``training`` maps a goal to
    how its policy was trained (episodes, extra chunks, whether it flies every leg it was
    checked on, the legs it fails; :mod:`sdql.multiagent.training`), empty for a
    hand-written profile.
    """

    name: str
    initial: tuple[float, float, float]
    max_speed: float
    heading_order: int
    tau_speed: float
    heading: dict[str, float]
    sample_times: dict[str, float]
    policies: dict[str, str] = field(default_factory=dict)
    policy_mode: str = "per_goal"
    training: dict[str, dict[str, Any]] = field(default_factory=dict)

    def learned_plant(self) -> SpeedHeadingRobotParams:
        """The plant as the agent's learned dynamics describe it (never the true one)."""
        if self.heading_order == 1:
            return SpeedHeadingRobotParams(self.max_speed, self.tau_speed, 1, self.heading["tau"])
        return SpeedHeadingRobotParams(
            self.max_speed,
            self.tau_speed,
            2,
            omega_heading=self.heading["omega_n"],
            zeta_heading=self.heading["zeta"],
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentProfile:
        return cls(**{**data, "initial": tuple(data["initial"])})


def profile_from_spec(agent: AgentSpec, goals: list[str]) -> AgentProfile | None:
    """A hand-written profile (``[agents.NAME] learned = {...}``), or None."""
    learned = agent.learned
    if learned is None:
        return None
    order = agent.plant.heading_order
    try:
        heading = (
            {"tau": float(learned["tau_heading"])}
            if order == 1
            else {
                "omega_n": float(learned["omega_heading"]),
                "zeta": float(learned["zeta_heading"]),
            }
        )
        times = {g: float(learned["sample_times"][g]) for g in goals}
        tau_speed = float(learned["tau_speed"])
    except KeyError as missing:
        raise ConfigError(f"agents.{agent.name}.learned lacks {missing}") from None
    return AgentProfile(
        agent.name, agent.initial, agent.plant.max_speed, order, tau_speed, heading, times
    )


def _training_overrides(
    agent: AgentSpec, goal: tuple[float, float], seed: int, episodes: int | None
) -> list[str]:
    plant = agent.plant
    heading_state = (
        '{name="heading", order=1}'
        if plant.heading_order == 1
        else '{name="heading", order=2, rate_source="model"}'
    )
    out = [
        f"system.max_speed={plant.max_speed}",
        f"system.tau_speed={plant.tau_speed}",
        f"system.heading_order={plant.heading_order}",
        f"system.tau_heading={plant.tau_heading}",
        f"system.omega_heading={plant.omega_heading}",
        f"system.zeta_heading={plant.zeta_heading}",
        f"task.goal=[{goal[0]}, {goal[1]}]",
        f"run.seed={seed}",
        f'dynamics.states=[{{name="speed", order=1}}, {heading_state}]',
        f'name="{agent.name}"',
    ]
    if episodes is not None:
        out.append(f"learning.episodes={episodes}")
    return out


def training_specs(
    scenario: Scenario,
    out: Path,
    episodes: int | None = None,
    seed: int = 0,
    figures: bool = True,
    episodes_by_run: dict[str, int] | None = None,
) -> list[RunSpec]:
    """One run per agent and goal, under ``out/training``; agent ``i`` trains with the
    ``i``-th seed of ``SeedSequence(seed)`` for all its goals. ``figures`` draws each
    run's figures into its folder (about 2 s a run). ``episodes_by_run`` gives a run
    (``"A1-G2"``) its own episodes in place of ``episodes``."""
    specs = []
    root = out / "training"
    agent_seeds = spawn_seeds(seed, len(scenario.agents))
    for agent, agent_seed in zip(scenario.agents, agent_seeds, strict=True):
        for goal_name, goal in scenario.goals.items():
            run_episodes = (episodes_by_run or {}).get(f"{agent.name}-{goal_name}", episodes)
            overrides = _training_overrides(agent, goal, agent_seed, run_episodes)
            specs.append(
                RunSpec(
                    f"{agent.name}-{goal_name}",
                    cfg.load(TRAINING_CONFIG, overrides),
                    {"agent": agent.name, "goal": goal_name},
                    str(root),
                    figures=figures,
                )
            )
    return specs


def profile_from_runs(agent: AgentSpec, scenario: Scenario, out: Path) -> AgentProfile:
    times: dict[str, float] = {}
    policies: dict[str, str] = {}
    speed_v = heading_v = None
    speed_grid: list[float] | None = None
    heading_grid: list[list[float]] | None = None
    for goal_name in scenario.goals:
        folder = out / "training" / f"{agent.name}-{goal_name}"
        summary = json.loads((folder / "summary.json").read_text())
        times[goal_name] = float(summary["best_sample_time"])
        policies[goal_name] = str(folder)
        speed = summary["dynamics"]["speed"]["values"]
        heading = summary["dynamics"]["heading"]["values"]
        speed_grid = speed["tau"]
        sv = np.array(speed["V1"])
        speed_v = sv if speed_v is None else speed_v + sv
        if agent.plant.heading_order == 1:
            heading_grid = [heading["tau"]]
            hv = np.array(heading["V1"])
        else:
            heading_grid = [heading["omega_n"], heading["zeta"]]
            hv = np.array(heading["V2"])
        heading_v = hv if heading_v is None else heading_v + hv
    assert speed_v is not None and heading_v is not None and speed_grid and heading_grid
    tau_speed = float(speed_grid[int(np.argmax(speed_v))])
    if agent.plant.heading_order == 1:
        heading_est = {"tau": float(heading_grid[0][int(np.argmax(heading_v))])}
    else:
        wi, zi = np.unravel_index(int(np.argmax(heading_v)), heading_v.shape)
        heading_est = {"omega_n": float(heading_grid[0][wi]), "zeta": float(heading_grid[1][zi])}
    return AgentProfile(
        agent.name,
        agent.initial,
        agent.plant.max_speed,
        agent.plant.heading_order,
        tau_speed,
        heading_est,
        times,
        policies,
    )


def load_profiles(path: Path) -> dict[str, AgentProfile]:
    """The profiles of a ``profiles.json``; :class:`ConfigError` naming the file if not one."""
    expected = "a profiles.json written by sdql allocate --train"
    try:
        data = json.loads(path.read_text("utf-8"))
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise ConfigError(f"profiles file {path} cannot be read ({reason})") from None
    except ValueError as error:  # not JSON, or not UTF-8
        raise ConfigError(f"profiles file {path} is not {expected} ({error})") from None
    try:
        return {str(k): AgentProfile.from_dict(v) for k, v in data.items()}
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise ConfigError(
            f"profiles file {path} is not {expected} ({type(error).__name__}: {error})"
        ) from None
