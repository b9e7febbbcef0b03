"""``sdql allocate``: a scenario's profiles found, trained or read back, its goals
assigned, its mission flown and written (``allocation.json`` and the figures)."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path
from typing import Any

from sdql import _io, _validate
from sdql.errors import ConfigError
from sdql.multiagent import profiles as prof
from sdql.multiagent import training
from sdql.multiagent.scenario import Scenario
from sdql.multiagent.supervisor import Allocation, allocate

#: The policy modes of ``sdql allocate --policy``.
POLICIES = ("per-goal", "goal-relative")


def find_profiles(
    scenario: Scenario,
    out: Path,
    stored: Path | None,
    train: bool,
    episodes: int | None,
    seed: int,
    address: str | None = None,
    workers: int | None = None,
    chunk_episodes: int | None = None,
    max_chunks: int | None = None,
) -> dict[str, prof.AgentProfile]:
    """Every agent's profile: from the scenario, from ``stored`` (or ``out/profiles.json``
    of an earlier training), or trained now when ``train`` (each pair until its policy
    flies its start here, in chunks of ``chunk_episodes`` up to ``max_chunks``, by default
    those of :mod:`sdql.multiagent.training`); ConfigError if one lacks."""
    if episodes is not None and episodes < 1:
        raise ConfigError(f"--episodes must be an integer >= 1, got {episodes}")
    chunk_episodes = training.CHUNK_EPISODES if chunk_episodes is None else chunk_episodes
    max_chunks = training.MAX_CHUNKS if max_chunks is None else max_chunks
    if chunk_episodes < 1:
        raise ConfigError(f"--chunk-episodes must be an integer >= 1, got {chunk_episodes}")
    if max_chunks < 0:
        raise ConfigError(f"--max-chunks must be an integer >= 0, got {max_chunks}")
    goals = list(scenario.goals)
    profiles = {
        a.name: p for a in scenario.agents if (p := prof.profile_from_spec(a, goals)) is not None
    }
    missing = [a.name for a in scenario.agents if a.name not in profiles]
    if stored is not None and not stored.is_file():
        raise ConfigError(
            f"--profiles {stored} does not exist or is not a file; give the "
            "profiles.json of an earlier sdql allocate --train"
        )
    stored = stored or (out / "profiles.json")
    if missing and stored.is_file():
        known = prof.load_profiles(stored)
        lacking = [m for m in missing if m not in known or set(known[m].sample_times) < set(goals)]
        if lacking:
            raise ConfigError(f"{stored} has no profile for {', '.join(lacking)} and every goal")
        # Profiles describe the agent, not its start: take the start from this scenario.
        for m in missing:
            profiles[m] = dataclasses.replace(known[m], initial=scenario.agent(m).initial)
        missing = []
    if missing:
        if not train:
            raise ConfigError(
                f"agents {', '.join(missing)} have no learned profile; pass --train, "
                "--profiles FILE, or give learned = {...} in the scenario"
            )
        from sdql.distribute import make_backend

        out.mkdir(parents=True, exist_ok=True)
        with make_backend(address, workers) as backend:
            trained = training.train_profiles(
                scenario,
                out,
                episodes=episodes,
                seed=seed,
                backend=backend,
                chunk_episodes=chunk_episodes,
                max_chunks=max_chunks,
            )
        profiles.update({m: trained[m] for m in missing})
    return profiles


def goal_relative(profiles: dict[str, prof.AgentProfile]) -> dict[str, prof.AgentProfile]:
    """One policy per agent, learned at its first goal's sample time, serves every goal."""
    return {
        k: dataclasses.replace(
            p,
            policy_mode="goal_relative",
            sample_times=dict.fromkeys(p.sample_times, next(iter(p.sample_times.values()))),
        )
        for k, p in profiles.items()
    }


def fly(
    scenario: Scenario,
    profiles: dict[str, prof.AgentProfile],
    out: Path,
    objective: str = "makespan",
    policy: str = "per-goal",
    stop: str = "inside",
) -> Allocation:
    """Assign and fly the mission; write ``allocation.json`` and the figures into ``out``."""
    _validate.one_of("policy", policy, POLICIES)
    if policy == "goal-relative":
        profiles = goal_relative(profiles)
    allocation = allocate(scenario, profiles, objective=objective, stop=stop)
    out.mkdir(parents=True, exist_ok=True)
    _io.atomic_write_json(out / "allocation.json", allocation.to_dict())
    for stem, fig in allocation.plot().items():
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=100)
        _io.atomic_write_bytes(out / f"{stem}.png", buffer.getvalue())
    return allocation


def describe(result: dict[str, Any], objective: str, out: Path) -> str:
    """The decision in three lines, for the command line."""
    arrivals = ", ".join(
        f"{a} {t:.2f} s" if t is not None else f"{a} never" for a, t in result["arrivals"].items()
    )
    rested = result["came_to_rest_inside"]
    inside = sum(rested.values())
    return "\n".join(
        [
            f"{result['scenario']} ({objective}, stop at {result['stop']}): {result['assignment']}, "
            f"idle {result['idle']}; predicted makespan {result['makespan_predicted']}, simulated "
            f"mission {result['mission_time_simulated']} s ({arrivals}); at rest inside their "
            f"goals: {inside}/{len(rested)}",
            f"distance-only baseline: {result['distance_baseline']['assignment']}",
            f"output folder: {out}",
        ]
    )
