"""Multiagent scenarios (Chapter 5): goals, agents' true plants and starts, as TOML.

A scenario file has ``name``, ``description``, ``time_limit`` (s), a ``[goals]`` table
``G1 = [x, y]`` (m) and one ``[agents.NAME]`` table per agent with ``initial =
[x m, y m, ψ deg]`` (at rest) and ``plant = {max_speed, tau_speed, heading_order,
tau_heading | omega_heading, zeta_heading}``: the *true* speed-and-heading robot. The
supervisor knows only ``max_speed`` and ``heading_order``; the rest it learns. An agent
may also carry ``learned = {tau_speed, tau_heading | omega_heading, zeta_heading,
sample_times = {G1 = T, ...}}``, a profile written by hand instead of trained.

An optional ``[layers]`` table puts layers of supervisors over regions
(:mod:`sdql.multiagent.layers`): ``split = [[2, 1]]`` (a grid per layer) or
``[[layers.regions]]`` tables with ``name``, ``bounds = [x0, x1, y0, y1]`` and ``parent``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from sdql import _validate
from sdql._io import parse_text, read_toml_file
from sdql.errors import ConfigError
from sdql.systems import SpeedHeadingRobotParams

_PLANT_KEYS = {
    "max_speed",
    "tau_speed",
    "heading_order",
    "tau_heading",
    "omega_heading",
    "zeta_heading",
}
_LEARNED_KEYS = {"tau_speed", "tau_heading", "omega_heading", "zeta_heading", "sample_times"}


@dataclass(frozen=True)
class AgentSpec:
    """An agent of a scenario: its true plant, its start and any hand-written profile."""

    name: str
    plant: SpeedHeadingRobotParams
    initial: tuple[float, float, float]  # x [m], y [m], ψ [deg]
    learned: dict[str, Any] | None = None


@dataclass(frozen=True)
class Scenario:
    """Goals and agents of one multiagent mission."""

    name: str
    description: str
    goals: dict[str, tuple[float, float]]
    agents: tuple[AgentSpec, ...]
    time_limit: float = 30.0
    goal_tolerance: float = 1.0
    arena: float = 10.0
    extra: dict[str, Any] = field(default_factory=dict)

    def agent(self, name: str) -> AgentSpec:
        return next(a for a in self.agents if a.name == name)


def _table(name: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{name} must be a table, got {value!r}")
    return value


def _check_name(what: str, name: str) -> None:
    # Agent and goal names become folder names (training/AGENT-GOAL).
    if not name or name.startswith(".") or any(c in name for c in "/\\"):
        raise ConfigError(
            f"{what} name {name!r} must be non-empty, without / or \\ and not start with '.'"
        )


def _learned(name: str, learned: Any, order: int, goals: dict[str, Any]) -> dict[str, Any]:
    """Validate a hand-written profile against the agent's heading order and the goals."""
    where = f"agents.{name}.learned"
    learned = _table(where, learned)
    bad = sorted(set(learned) - _LEARNED_KEYS)
    if bad:
        raise ConfigError(
            f"unknown key {where}.{bad[0]}; allowed: {', '.join(sorted(_LEARNED_KEYS))}"
        )
    # The heading model must match the plant's heading order, as the supervisor reads it so.
    needed = (
        ["tau_speed", "tau_heading"]
        if order == 1
        else ["tau_speed", "omega_heading", "zeta_heading"]
    )
    wrong = ["omega_heading", "zeta_heading"] if order == 1 else ["tau_heading"]
    for key in needed:
        if key not in learned:
            raise ConfigError(
                f"{where} lacks {key}; a heading-order-{order} agent needs "
                f"{', '.join(needed)} and sample_times = {{GOAL = T, ...}}"
            )
    for key in wrong:
        if key in learned:
            raise ConfigError(
                f"{where}.{key} does not apply to a heading-order-{order} agent; give "
                f"{', '.join(needed)} and sample_times"
            )
    out: dict[str, Any] = {
        key: _validate.positive(f"{where}.{key}", learned[key]) for key in needed
    }
    times = _table(f"{where}.sample_times", learned.get("sample_times", {}))
    unknown = sorted(set(times) - set(goals))
    if unknown:
        raise ConfigError(
            f"{where}.sample_times.{unknown[0]} is not a goal; goals: {', '.join(goals)}"
        )
    missing = [g for g in goals if g not in times]
    if missing:
        raise ConfigError(
            f"{where}.sample_times lacks {missing[0]}; give a sample time in s for every goal "
            f"({', '.join(goals)})"
        )
    out["sample_times"] = {
        g: _validate.positive(f"{where}.sample_times.{g}", times[g]) for g in goals
    }
    return out


def parse(raw: dict[str, Any], origin: str) -> Scenario:
    """Validate a parsed scenario; raise :class:`ConfigError` naming the key."""
    allowed = {"name", "description", "time_limit", "goals", "agents", "layers"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ConfigError(
            f"unknown key {unknown[0]} in {origin}; allowed: {', '.join(sorted(allowed))}"
        )
    scenario_name = raw.get("name", Path(origin).stem)
    if not isinstance(scenario_name, str) or not scenario_name:
        raise ConfigError(f"name must be a non-empty string, got {scenario_name!r}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"description must be a string, got {description!r}")
    try:
        time_limit = _validate.positive("time_limit", raw.get("time_limit", 30.0))
        goals_raw = _table("goals", raw.get("goals", {}))
        for g in goals_raw:
            _check_name("goal", g)
        goals = {g: _validate.point(f"goals.{g}", v) for g, v in goals_raw.items()}
        for g, (x, y) in goals.items():
            if abs(x) > 10.0 or abs(y) > 10.0:
                raise ConfigError(f"goals.{g} must lie inside the ±10 m arena, got {[x, y]}")
        agents_raw = _table("agents", raw.get("agents", {}))
        if not agents_raw:
            raise ConfigError(f"{origin} must define at least one [agents.NAME] table")
        agents = []
        for name, spec in agents_raw.items():
            _check_name("agent", name)
            spec = _table(f"agents.{name}", spec)
            bad = sorted(set(spec) - {"initial", "plant", "learned", "selection"})
            if bad:
                raise ConfigError(
                    f"unknown key agents.{name}.{bad[0]}; allowed: initial, learned, plant, selection"
                )
            selection = spec.get("selection", "value")
            if selection != "value":
                # A hold chosen per state has no one T per goal for the supervisor to
                # simulate the learned dynamics at.
                raise ConfigError(
                    f"agents.{name}.selection must be 'value', got {selection!r}: allocate "
                    "predicts an agent's time to each goal by simulating its learned dynamics "
                    "at its one learned T per goal, which an adaptive or TempoRL hold does "
                    "not have; it would need time-to-goal predictions from the agent's own rollouts"
                )
            plant_raw = _table(f"agents.{name}.plant", spec.get("plant", {}))
            kind = plant_raw.pop("kind", "speed_heading_robot")
            if kind != "speed_heading_robot":
                # A linear agent's learned modes (dynamics.modes) do not yet give a time
                # to goal: the supervisor simulates a robot in the plane.
                raise ConfigError(
                    f"agents.{name}.plant.kind must be speed_heading_robot, got {kind!r}: the "
                    "supervisor predicts time to goal by simulating a robot in (x, y, ψ); a "
                    "linear agent would need goals in its output space and a time-to-band "
                    "prediction from its learned modes, which allocate does not have"
                )
            bad = sorted(set(plant_raw) - _PLANT_KEYS)
            if bad:
                raise ConfigError(
                    f"unknown key agents.{name}.plant.{bad[0]}; allowed: {', '.join(sorted(_PLANT_KEYS))}"
                )
            try:
                plant = SpeedHeadingRobotParams(**plant_raw)
            except ValueError as error:
                raise ConfigError(f"agents.{name}.plant.{error}") from None
            initial = spec.get("initial")
            if not isinstance(initial, list) or len(initial) != 3:
                raise ConfigError(
                    f"agents.{name}.initial must be [x m, y m, heading deg], got {initial!r}"
                )
            x, y, psi = (_validate.finite(f"agents.{name}.initial", v) for v in initial)
            if abs(x) > 10.0 or abs(y) > 10.0:
                raise ConfigError(
                    f"agents.{name}.initial must lie inside the ±10 m arena, got {[x, y]}"
                )
            learned = spec.get("learned")
            if learned is not None:
                learned = _learned(name, learned, plant.heading_order, goals)
            agents.append(AgentSpec(str(name), plant, (x, y, psi), learned))
    except ConfigError:
        raise
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if not goals:
        raise ConfigError(f"{origin} must define at least one goal: [goals] G1 = [x, y]")
    if len(goals) > len(agents):
        raise ConfigError(
            f"{origin} has {len(goals)} goals but only {len(agents)} agents; each goal needs its own agent"
        )
    extra: dict[str, Any] = {}
    if "layers" in raw:
        from sdql.multiagent.layers import regions

        root = regions.from_table(raw["layers"])
        regions.check(root, {a.name: (a.initial[0], a.initial[1]) for a in agents}, goals)
        extra["layers"] = root
    return Scenario(scenario_name, description, goals, tuple(agents), time_limit, extra=extra)


def builtin_names() -> list[str]:
    folder = resources.files("sdql.multiagent") / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str) -> Scenario:
    """A shipped scenario by name, or a scenario TOML file by path."""
    if name_or_path in builtin_names():
        text = (
            resources.files("sdql.multiagent") / "scenarios" / f"{name_or_path}.toml"
        ).read_text("utf-8")
        return parse(parse_text(text, name_or_path), name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"unknown scenario {name_or_path!r}: not a file and not one of {', '.join(builtin_names())}"
        )
    raw = read_toml_file(path, "scenario file")
    origin = str(path)
    return parse(raw, origin)
