"""Drawing leaves the user's matplotlib alone: sdql's figures are Figures it builds itself
(:mod:`sdql._figure`), so a figure neither switches the backend (``Evaluation.plot()``
once turned a user's ``svg`` into ``Agg``) nor lands in pyplot's registry of figures.

Each test runs under the svg backend, which no library default would choose, and checks
after drawing that the backend is still svg and that pyplot holds no new figure (and, if
pyplot was not imported before the test, that drawing did not import it).
"""

from __future__ import annotations

import io
import sys
from collections.abc import Callable, Iterator
from typing import Any

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure


@pytest.fixture
def untouched() -> Iterator[Callable[[], None]]:
    """Run a test under the svg backend; the test ends by calling the check it is given.
    Afterwards the backend is what it was before."""
    # Read without resolving: rcParams["backend"] would pick a default, importing pyplot.
    previous = matplotlib.rcParams._get("backend")
    fallback = matplotlib.rcParams["backend_fallback"]
    pyplot = sys.modules.get("matplotlib.pyplot")
    figures = None if pyplot is None else pyplot.get_fignums()
    matplotlib.use("svg")

    def check() -> None:
        assert matplotlib.get_backend() == "svg"
        if pyplot is None:
            assert "matplotlib.pyplot" not in sys.modules, "drawing imported pyplot"
        else:
            assert pyplot.get_fignums() == figures, "a figure was registered with pyplot"

    try:
        yield check
    finally:
        if "matplotlib.pyplot" in sys.modules:
            matplotlib.use(previous)  # pyplot switches back (or picks its default again)
        else:
            # Without pyplot a backend is only an rcParam, and use() cannot unset a choice.
            matplotlib.rcParams._set("backend", previous)
        matplotlib.rcParams["backend_fallback"] = fallback


def assert_figure(fig: Any) -> None:
    assert isinstance(fig, Figure)
    assert fig.axes, "nothing drawn"
    # Saving needs no backend: the format picks the renderer.
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=30)
    assert buffer.getvalue().startswith(b"\x89PNG")


def test_evaluation_plot(untouched):
    from sdql.experiments import config as cfg
    from sdql.learn.evaluation import Evaluation

    learner = cfg.build_learner(cfg.load("planar-robot-coarse", ["learning.episodes=20"]))
    evaluation = learner.learn(20).evaluate(5)
    assert evaluation.state_names[:2] == ("x", "y")
    assert_figure(evaluation.plot())  # the x-y paths
    states = np.column_stack([np.linspace(0.0, 1.0, 6), np.zeros(6)])
    by_hand = Evaluation(
        0.1,
        outcomes=np.zeros(1, dtype=int),
        successes=np.ones(1, dtype=bool),
        steps=np.array([5]),
        returns=np.array([1.0]),
        trajectories=[(states, np.zeros(5, dtype=int))],
        state_names=("theta", "theta_dot"),
    )
    fig = by_hand.plot()  # one panel per state, sharing the time axis
    assert_figure(fig)
    assert len(fig.axes) == 2
    untouched()


def test_selection_and_range_plots(untouched):
    from sdql.experiments import range_study as rs
    from sdql.learn.selection import report

    def tried(status: str, order: int | None, success: float | None) -> dict[str, Any]:
        interval = None if success is None else [success - 0.05, min(success + 0.05, 1.0)]
        rollouts = 0 if success is None else 100
        return {
            "status": status,
            "tried": order,
            "success": success,
            "success_ci95": interval,
            "rollouts": rollouts,
        }

    selection = {
        "search": "ladder",
        "target": 0.9,
        "largest_workable": 0.1,
        "candidates": {
            "0.1": tried("workable", 0, 0.95),
            "0.2": tried("unworkable", 1, 0.5),
            "0.5": tried("untried", None, None),
        },
    }
    assert_figure(report.plot(selection))
    study = rs.RangeStudy("demo", [0.1, 0.2], 1, 0.9, 10)
    study.rows = [
        {"sample_time": t, "seed": 0, "run_seed": 1, "success": s, "success_ci95_low": s - 0.1,
         "success_ci95_high": min(s + 0.05, 1.0), "mean_return": 0.0,
         "decisions_per_episode": 2.0, "rollouts": 100}
        for t, s in ((0.1, 1.0), (0.2, 0.5))
    ]  # fmt: skip
    assert_figure(study.plot())
    untouched()


def test_dynamics_and_hold_figures(untouched):
    from sdql.plots import dynamics, holds

    taus = np.linspace(0.05, 1.0, 12)  # more than ten lines: the colour map's colours
    omega, zeta = np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.7])
    values = np.arange(6.0).reshape(3, 2)
    assert_figure(dynamics.plot_value_1d(taus, np.sin(taus), title="V_1", true_value=0.2))
    assert_figure(dynamics.plot_value_history(taus, np.ones((4, taus.size))))
    assert_figure(dynamics.plot_value_2d(omega, zeta, values, true_value=(2.0, 0.7)))
    assert_figure(dynamics.plot_value_2d(omega, zeta, values, kind="surface"))
    assert_figure(dynamics.plot_marginals(omega, zeta, values))
    assert_figure(dynamics.plot_marginal_history(omega, zeta, np.stack([values, 2 * values])))

    class Held:
        holds, hold_counts, n = (0.1, 0.2), np.array([3, 5]), 2

    assert_figure(holds.hold_histogram(Held()))
    points = [
        {"cost": 0.0, "decisions": 8.0, "success": 0.9},
        {"label": "T = 0.1 s", "decisions": 10.0, "success": 0.95},
    ]
    assert_figure(holds.decisions_against_success(points, "demo", target=0.9))
    untouched()


def test_mission_figures(untouched):
    from sdql.multiagent import scenario as sc
    from sdql.multiagent.profiles import AgentProfile
    from sdql.multiagent.supervisor import allocate

    scenario = sc.load("homogeneous-sim1")
    profiles = {}
    for agent in scenario.agents:  # the true dynamics as the learned ones, T = 0.05 s
        plant = agent.plant
        heading = (
            {"tau": plant.tau_heading}
            if plant.heading_order == 1
            else {"omega_n": plant.omega_heading, "zeta": plant.zeta_heading}
        )
        profiles[agent.name] = AgentProfile(
            agent.name,
            agent.initial,
            plant.max_speed,
            plant.heading_order,
            plant.tau_speed,
            heading,
            {goal: 0.05 for goal in scenario.goals},
        )
    figures = allocate(scenario, profiles).plot()
    assert set(figures) == {"paths", "states", "commands", "speeds"}
    for fig in figures.values():
        assert_figure(fig)
    untouched()


def test_reproduction_figures(untouched):
    from sdql.reproduction import modes_render

    n = 2001  # 0.05 s samples over 100 s: past the 10 s of the short-period panel
    t = 0.05 * np.arange(n)
    true = np.exp(-t / 20) * np.sin(t)
    response = {
        "sample_time": 0.05,
        "output": "θ",
        "true": true,
        "sdql": 0.9 * true,
        "grid": 1.1 * true,
    }
    assert_figure(modes_render.response_figure(response))
    studies = [
        {
            "sigma": sigma,
            "sample_times": [0.1, 0.2],
            "median_success": [1.0, 0.5 - sigma],
            "target": 0.9,
            "largest_workable": 0.1,
        }
        for sigma in (0.0, 0.2)
    ]
    assert_figure(modes_render.disturbance_figure(studies))
    untouched()
