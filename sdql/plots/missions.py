"""Mission figures of the dissertation's kinds (Figures 5.3–5.38): paths, states,
commands and speeds of every agent."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql._figure import subplots


def mission_figures(allocation: Any) -> dict[str, Any]:
    """``{name: Figure}`` for an :class:`~sdql.multiagent.supervisor.Allocation`."""
    from matplotlib.patches import Rectangle

    scenario = allocation.scenario
    assigned = {agent: goal for goal, agent in allocation.goal_to_agent().items()}
    figs: dict[str, Any] = {}

    fig, ax = subplots(figsize=(5.5, 5.5))
    for name, traj in allocation.trajectories.items():
        goal = assigned.get(name)
        rest = (
            "" if goal is None else (", at rest inside" if traj.rest_inside else ", ended outside")
        )
        line = ax.plot(
            traj.states[:, 0],
            traj.states[:, 1],
            lw=1.5,
            label=f"{name} → {goal or 'idle'}{rest}",
        )[0]
        ax.plot(traj.states[0, 0], traj.states[0, 1], "o", mfc="none", color=line.get_color())
        # Where it ended: a star inside its goal box, a cross outside it.
        end = "*" if goal is None or traj.rest_inside else "X"
        ax.plot(traj.states[-1, 0], traj.states[-1, 1], end, ms=9, color=line.get_color())
        if traj.stopped is not None and goal is not None:
            k = int(np.searchsorted(traj.times, traj.stopped))
            ax.plot(traj.states[k, 0], traj.states[k, 1], "|", ms=10, color=line.get_color())
    for goal, (gx, gy) in scenario.goals.items():
        ax.add_patch(
            Rectangle(
                (gx - scenario.goal_tolerance, gy - scenario.goal_tolerance),
                2 * scenario.goal_tolerance,
                2 * scenario.goal_tolerance,
                fill=False,
                ls="--",
                color="gray",
            )
        )
        ax.annotate(goal, (gx, gy), ha="center", va="center", color="gray")
    ax.set_xlim(-scenario.arena, scenario.arena)
    ax.set_ylim(-scenario.arena, scenario.arena)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: paths (stop at {allocation.stop}; | where V_c = 0)")
    figs["paths"] = fig

    fig, axes = subplots(3, 1, figsize=(6.5, 6), sharex=True)
    for name, traj in allocation.trajectories.items():
        axes[0].plot(traj.times, traj.states[:, 0], label=name)
        axes[1].plot(traj.times, traj.states[:, 1], label=name)
        axes[2].plot(traj.times, np.degrees(traj.states[:, 3]), label=name)
    for ax, label in zip(axes, ("x [m]", "y [m]", "ψ [deg]"), strict=True):
        ax.set_ylabel(label)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: states")
    figs["states"] = fig

    fig, ax = subplots(figsize=(6.5, 3))
    for name, traj in allocation.trajectories.items():
        ax.step(traj.times, np.degrees(traj.commands[:, 1]), where="post", label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ψ_c [deg]")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: commanded heading")
    figs["commands"] = fig

    fig, ax = subplots(figsize=(6.5, 3))
    for name, traj in allocation.trajectories.items():
        ax.plot(traj.times, traj.states[:, 2], label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V [m/s]")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: speeds")
    figs["speeds"] = fig
    return figs
