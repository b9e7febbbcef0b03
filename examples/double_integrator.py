"""SDQL on a plant of your own: a double integrator pushed to the origin.

The plant is a mass on a frictionless line, ẍ = F/m, driven by a force of −1, 0 or
+1 N held for one sample time T; the task is to bring it to rest near x = 0. It takes
two short classes and five compiled functions (see ``docs/your-own-system.md``):

* ``DoubleIntegrator``: the plant, a frozen dataclass of its parameters with its
  compiled derivative ``f(state, u, params, out)``;
* ``ReachOrigin``: the task, a frozen dataclass with its four compiled kernels (reset,
  observe, command, evaluate) and the numbers they read, packed by ``as_array``.

``register_system`` names the pair, so configs can say ``system.kind =
"double_integrator:KIND"`` (see ``double_integrator.toml`` beside this file).

Run it from this folder (``python double_integrator.py``): it trains SDQL with the
workable rule over five sample times, saves, loads and evaluates the learner. With
``DOUBLE_INTEGRATOR_JSON=PATH`` set it also writes what it printed to PATH as JSON
(the search's summary and the evaluation), which ``benchmarks/guide_examples.py`` stores.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from numba import njit

from sdql.learn import SDQL, QGrid
from sdql.learn.selection import Workable
from sdql.systems import PlantBase
from sdql.tasks import BOUNDARY, GOAL, RUNNING, TaskBase, register_system


# ------------------------------------------------------------------------------ plant
@njit
def double_integrator(state, u, params, out):  # pragma: no cover - compiled
    """State (x [m], v [m/s]), input (F [N]), params (m [kg],): ẋ = v, v̇ = F/m."""
    out[0] = state[1]
    out[1] = u[0] / params[0]


@dataclass(frozen=True)
class DoubleIntegrator(PlantBase):
    """A mass ``mass`` [kg] on a frictionless line."""

    mass: float = 1.0  # kg

    state_names: ClassVar[tuple[str, ...]] = ("x", "v")
    input_names: ClassVar[tuple[str, ...]] = ("force",)

    @property
    def derivative(self):
        return double_integrator


# ------------------------------------------------------------------------------- task
@njit
def reach_reset(uniforms, tp, state, ctrl):  # pragma: no cover - compiled
    """At rest, x uniform in ±tp[2] m."""
    state[0] = tp[2] * (2.0 * uniforms[0] - 1.0)
    state[1] = 0.0


@njit
def reach_observe(state, prev_state, ctrl, sample_time, tp, obs):  # pragma: no cover
    obs[0] = state[0]
    obs[1] = state[1]


@njit
def reach_command(action, state, ctrl, tp, u):  # pragma: no cover - compiled
    """Actions 0, 1, 2: a force of −F, 0, +F with F = tp[3] N."""
    u[0] = (action - 1) * tp[3]


@njit
def reach_evaluate(state, tp):  # pragma: no cover - compiled
    """+100 at rest near the origin (|x| < tp[0], |v| < tp[1]), −10 beyond ±2 tp[2]."""
    x, v = state[0], state[1]
    if not (np.isfinite(x) and np.isfinite(v)) or abs(x) > 2.0 * tp[2]:
        return -10.0, BOUNDARY
    if abs(x) < tp[0] and abs(v) < tp[1]:
        return 100.0, GOAL
    return 0.0, RUNNING


@dataclass(frozen=True)
class ReachOrigin(TaskBase):
    """Bring the mass to rest within ``tolerance`` of x = 0."""

    tolerance: float = 0.1  # m
    speed_tolerance: float = 0.2  # m/s
    start: float = 1.0  # m: starts uniform in ±start
    force: float = 1.0  # N
    max_time: float = 10.0  # s

    obs_names: ClassVar[tuple[str, ...]] = ("x", "v")
    n_actions: ClassVar[int] = 3
    n_uniforms: ClassVar[int] = 1

    @property
    def kernels(self):
        return reach_reset, reach_observe, reach_command, reach_evaluate


# A config names this kind as "double_integrator:KIND".
KIND = register_system("double_integrator", DoubleIntegrator, ReachOrigin)

GRID = QGrid((-2.0, -2.0), (2.0, 2.0), (17, 17))
SAMPLE_TIMES = (0.05, 0.1, 0.2, 0.4, 0.8)


def main(seed: int = 0) -> int:
    learner = SDQL(
        DoubleIntegrator(),
        ReachOrigin(),
        GRID,
        sample_times=SAMPLE_TIMES,
        gamma=0.99,
        seed=seed,
        # Each candidate gets at most 3000 episodes to reach 95% greedy success.
        selection=Workable(probe_episodes=3000),
    )
    learner.learn(50_000)
    summary = learner.selection_summary()
    print(
        f"largest workable T = {learner.best_sample_time_:g} s after {learner.episodes_} episodes"
    )
    for t, candidate in summary["candidates"].items():
        print(f"  T = {t} s: {candidate['status']}, {candidate['episodes']} episodes")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "learner.npz"
        learner.save(path)
        loaded = SDQL.load(path)  # the checkpoint names these classes by import path
    evaluation = loaded.evaluate(500)
    low, high = evaluation.interval
    print(
        f"greedy success {100 * evaluation.success_rate:.1f}% "
        f"(95% CI {100 * low:.1f}-{100 * high:.1f}%) at T = {evaluation.sample_time:g} s"
    )
    if os.environ.get("DOUBLE_INTEGRATOR_JSON"):
        result = {
            "best_sample_time": learner.best_sample_time_,
            "episodes": learner.episodes_,
            "selection": summary,
            "evaluation": evaluation.to_dict(),
        }
        Path(os.environ["DOUBLE_INTEGRATOR_JSON"]).write_text(json.dumps(result, indent=2))
    return 0 if evaluation.success_rate >= 0.9 else 1


if __name__ == "__main__":
    sys.exit(main())
