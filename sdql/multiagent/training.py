"""Training every agent for every goal until its policy flies its legs (Chapter 5).

Each agent and goal is one SDQL run with FODL/SODL (:func:`~sdql.multiagent.profiles.
training_specs`), as the dissertation trains one policy per agent and goal. A fixed
budget of episodes leaves some of those policies unable to reach their goal from the
starts the missions fly them from: each candidate T learns its own Q table, so the
chosen T's table sees only part of the episodes, and the rows along a mission's path may
still be all zero. The dissertation's remedy, when an agent looped (§5.3, Sim 1), was to
give it "an additional 10,000 learning episodes". :func:`train_profiles` does that for
every pair that needs it:

1. train every pair for the configured episodes;
2. fly each pair's greedy policy as the supervisor will check it
   (:func:`~sdql.multiagent.supervisor.policy_trial`) from every start the missions will
   fly it from, on the agent's learned dynamics and on its true plant, under each stop
   rule, within the mission's time limit;
3. resume every pair that failed anywhere for another ``chunk_episodes`` episodes from its
   checkpoint, and go back to 2, at most ``max_chunks`` times per pair.

A pair still failing at the cap keeps its policy, and its record in the profile
(:attr:`~sdql.multiagent.profiles.AgentProfile.training`) lists every failing leg; the
supervisor then flies those legs on the pursuit law and names them in the allocation.

Resuming is bit for bit (the runner's checkpoints), and each round's episodes per pair
are written to ``training/flown.json`` before the round runs, so an interrupted
training, run again, trains the same rounds and ends with the same profiles.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sdql import _io
from sdql.distribute import Backend, PoolBackend
from sdql.errors import ConfigError, RunsFailed
from sdql.experiments import config as cfg
from sdql.experiments import sweep
from sdql.multiagent.profiles import (
    TRAINING_CONFIG,
    AgentProfile,
    profile_from_runs,
    training_specs,
)
from sdql.multiagent.scenario import Scenario
from sdql.multiagent.simulate import STOPS
from sdql.multiagent.supervisor import policy_trial
from sdql.systems import SpeedHeadingRobotParams

#: Episodes of each extra chunk: the dissertation's "additional 10,000 learning episodes".
CHUNK_EPISODES = 10_000
#: Extra chunks a pair may get. Measured on seed 0 (issue 38): the slowest pair of the
#: Chapter 5 agents (heterogeneous A2 to G2) flew its legs at 100,000 episodes, 9 chunks
#: past the configured 10,000; 10 leaves one to spare and bounds a pair at 110,000
#: episodes (about 25 s of training on this machine).
MAX_CHUNKS = 10
_STOP_WORDS = {"entry": "stop at entry", "inside": "stop inside"}
#: Where the rounds are recorded, under ``out/training``.
STATE_FILE = "flown.json"


@dataclass(frozen=True)
class Leg:
    """One start a pair will be flown from, with that mission's limits and true plant, and
    the scenarios that fly it so."""

    scenarios: tuple[str, ...]
    start: tuple[float, float, float]  # x [m], y [m], ψ [deg]
    plant: SpeedHeadingRobotParams  # the agent's true plant there
    time_limit: float  # s
    goal_tolerance: float  # m
    arena: float  # m


def check_settings(chunk_episodes: Any, max_chunks: Any) -> tuple[int, int]:
    """The chunk settings, or :class:`ConfigError` naming the bad one."""
    checks = (("chunk_episodes", chunk_episodes, 1), ("max_chunks", max_chunks, 0))
    out = []
    for name, value, least in checks:
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{name} must be an integer >= {least}, got {value!r}")
        out.append(value)
    return out[0], out[1]


def legs(trained: Scenario, fly_in: Sequence[Scenario]) -> dict[tuple[str, str], list[Leg]]:
    """Per (agent, goal) of ``trained``, the distinct legs the scenarios ``fly_in`` hold.

    An agent or goal of ``fly_in`` must be one of ``trained`` (by name, and a goal at the
    same point), or :class:`ConfigError` names it: a policy is trained for one goal.
    """
    out: dict[tuple[str, str], list[Leg]] = {
        (a.name, g): [] for a in trained.agents for g in trained.goals
    }
    for scenario in fly_in:
        for name, goal in scenario.goals.items():
            if trained.goals.get(name) != goal:
                raise ConfigError(
                    f"{scenario.name}: goal {name} at {list(goal)} is not a goal the profiles "
                    f"of {trained.name} are trained for ({trained.goals})"
                )
        for agent in scenario.agents:
            if agent.name not in {a.name for a in trained.agents}:
                raise ConfigError(f"{scenario.name}: agent {agent.name} is not in {trained.name}")
            leg = Leg(
                (scenario.name,),
                agent.initial,
                agent.plant,
                scenario.time_limit,
                scenario.goal_tolerance,
                scenario.arena,
            )
            for goal_name in scenario.goals:
                known = out[agent.name, goal_name]
                # The same start, plant and limits in another scenario is the same flight.
                same = [
                    i
                    for i, k in enumerate(known)
                    if dataclasses.replace(k, scenarios=())
                    == dataclasses.replace(leg, scenarios=())
                ]
                if same:
                    k = known[same[0]]
                    known[same[0]] = dataclasses.replace(k, scenarios=(*k.scenarios, scenario.name))
                else:
                    known.append(leg)
    return out


def failing_legs(
    profile: AgentProfile,
    goal_name: str,
    goal: tuple[float, float],
    pair_legs: Sequence[Leg],
    stops: Sequence[str] = STOPS,
    first_only: bool = False,
) -> list[str]:
    """Where the pair's greedy policy does not reach its goal: for each leg it fails, one
    sentence naming the first check it fails (the learned dynamics before the true plant,
    each stop rule in turn, as the supervisor predicts before the mission flies); empty
    when it flies every leg. ``first_only`` stops at the first failing leg (enough to
    decide on another chunk)."""
    failures: list[str] = []
    for leg in pair_legs:
        at = dataclasses.replace(profile, initial=leg.start)
        start = ", ".join(f"{v:g}" for v in leg.start)
        checks = [
            (p, stop)
            for p in (("learned dynamics", None), ("true plant", leg.plant))
            for stop in stops
        ]
        for (plant_name, plant), stop in checks:
            limits = (leg.time_limit, leg.goal_tolerance, leg.arena, stop)
            trial = policy_trial(at, goal_name, goal, *limits, plant=plant)
            if trial is None:
                return ["it has no learned policy for this goal"]
            if trial.arrival is None:
                failures.append(
                    f"from ({start}) of {'/'.join(leg.scenarios)} on its {plant_name}, "
                    f"{_STOP_WORDS.get(stop, stop)}: {trial.outcome(leg.time_limit)}"
                )
                break  # one failure names the leg; its other checks would cost as much
        if failures and first_only:
            return failures
    return failures


def _rounds_so_far(out: Path, settings: dict[str, Any]) -> dict[str, int] | None:
    """Extra chunks per run of the last round recorded for these settings, or None."""
    try:
        state = json.loads((out / "training" / STATE_FILE).read_text("utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(state, dict) or state.get("settings") != settings:
        return None  # another budget: its rounds say nothing of this one's
    chunks = state.get("extra_chunks")
    return {str(k): int(v) for k, v in chunks.items()} if isinstance(chunks, dict) else None


def _run_round(
    scenario: Scenario,
    out: Path,
    targets: dict[str, int],
    seed: int,
    figures: bool,
    runner: Backend,
    meta: dict[str, Any],
) -> dict[str, AgentProfile]:
    specs = training_specs(scenario, out, seed=seed, figures=figures, episodes_by_run=targets)
    rows = sweep.run(specs, out / "training", runner, meta=meta)
    failed = [row for row in rows if row["status"] != "ok"]
    if failed:
        first = f"{failed[0]['run']}: {failed[0]['error']}"
        raise RunsFailed(len(failed), len(rows), first, str(out / "training" / "sweep.csv"))
    return {a.name: profile_from_runs(a, scenario, out) for a in scenario.agents}


def train_profiles(
    scenario: Scenario,
    out: Path,
    episodes: int | None = None,
    seed: int = 0,
    backend: Backend | None = None,
    figures: bool = True,
    chunk_episodes: int = CHUNK_EPISODES,
    max_chunks: int = MAX_CHUNKS,
    fly_in: Sequence[Scenario] | None = None,
    stops: Sequence[str] = STOPS,
) -> dict[str, AgentProfile]:
    """Train every agent for every goal until its policy flies its legs; write
    ``profiles.json``.

    Parameters
    ----------
    scenario
        The agents and goals to train (one run per pair, under ``out/training``).
    episodes
        Episodes of every pair's first round (the training config's, 10,000, by default).
    chunk_episodes, max_chunks
        A pair whose policy fails a leg is trained on for ``chunk_episodes`` more
        episodes, at most ``max_chunks`` times (``max_chunks = 0``: the fixed budget).
    fly_in
        The scenarios the profiles will fly, whose starts are the legs checked
        (``[scenario]`` by default); their agents and goals must be ``scenario``'s.
    stops
        The stop rules checked (:data:`~sdql.multiagent.simulate.STOPS`).

    Notes
    -----
    The runs are a sweep (:mod:`sdql.experiments.sweep`) on ``backend`` (a local pool by
    default), with its table in ``out/training/sweep.csv``; finished runs are reused and
    interrupted ones resumed. The agent's dynamics come from all its runs together: the
    sum of their value tables, whose argmax is the profile's estimate (Alg. 4.1/4.3).
    ``out/training/flown.json`` records the episodes per pair, its extra chunks and the
    legs it still fails.
    """
    chunk_episodes, max_chunks = check_settings(chunk_episodes, max_chunks)
    if episodes is not None:
        episodes = _validate_episodes(episodes)
    for stop in stops:
        if stop not in STOPS:
            raise ConfigError(f"stops must be among {', '.join(STOPS)}, got {stop!r}")
    pair_legs = legs(scenario, [scenario] if fly_in is None else fly_in)
    base = episodes if episodes is not None else cfg.load(TRAINING_CONFIG)["learning"]["episodes"]
    settings = {"episodes": base, "chunk_episodes": chunk_episodes, "seed": seed}
    runs = [f"{a}-{g}" for a, g in pair_legs]
    chunks = _rounds_so_far(out, settings) or {}
    chunks = {run: chunks.get(run, 0) for run in runs}
    meta = {"scenario": scenario.name, "seed": seed}
    failures: dict[str, list[str]] = {}
    # A caller's backend stays open for the caller; a pool made here is closed here.
    with PoolBackend() if backend is None else contextlib.nullcontext(backend) as runner:
        while True:
            targets = {run: base + chunks[run] * chunk_episodes for run in runs}
            _write_state(out, settings, max_chunks, chunks, targets, failures)
            profiles = _run_round(scenario, out, targets, seed, figures, runner, meta)
            # A pair that may get another chunk needs only its first failing leg; one at
            # the cap is checked on every leg, for its record and the report.
            failures = {
                f"{a}-{g}": failing_legs(
                    profiles[a],
                    g,
                    scenario.goals[g],
                    pair_legs[a, g],
                    stops,
                    first_only=chunks[f"{a}-{g}"] < max_chunks,
                )
                for a, g in pair_legs
            }
            more = [run for run in runs if failures[run] and chunks[run] < max_chunks]
            if not more:
                break
            for run in more:
                chunks[run] += 1
    _write_state(out, settings, max_chunks, chunks, targets, failures)
    budget = {"chunk_episodes": chunk_episodes, "max_chunks": max_chunks, "stops": list(stops)}
    profiles = {
        name: _with_training(p, out, chunks, targets, failures, budget, pair_legs)
        for name, p in profiles.items()
    }
    _io.atomic_write_json(out / "profiles.json", {k: p.to_dict() for k, p in profiles.items()})
    return profiles


def _validate_episodes(episodes: Any) -> int:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"episodes must be an integer >= 1, got {episodes!r}")
    return episodes


def _write_state(
    out: Path,
    settings: dict[str, Any],
    max_chunks: int,
    chunks: dict[str, int],
    targets: dict[str, int],
    failures: dict[str, list[str]],
) -> None:
    _io.make_folder(out / "training")
    _io.atomic_write_json(
        out / "training" / STATE_FILE,
        {
            "settings": settings,
            "max_chunks": max_chunks,
            "extra_chunks": chunks,
            "episodes": targets,
            "failing_legs": failures,
        },
    )


def _with_training(
    profile: AgentProfile,
    out: Path,
    chunks: dict[str, int],
    targets: dict[str, int],
    failures: dict[str, list[str]],
    budget: dict[str, Any],
    pair_legs: dict[tuple[str, str], list[Leg]],
) -> AgentProfile:
    record = {}
    for goal in profile.sample_times:
        run = f"{profile.name}-{goal}"
        summary = json.loads((out / "training" / run / "summary.json").read_text("utf-8"))
        checked = pair_legs[profile.name, goal]
        record[goal] = {
            "episodes": targets[run],
            "extra_chunks": chunks[run],
            **budget,
            "flown": not failures[run],
            # Greedy success from the training's own uniform starts, at the chosen T.
            "success_rate": summary.get("evaluation", {}).get("best", {}).get("success_rate"),
            "starts_checked": len(checked),
            "scenarios_checked": sorted({name for leg in checked for name in leg.scenarios}),
            "failing_legs": failures[run],
        }
    return dataclasses.replace(profile, training=record)
