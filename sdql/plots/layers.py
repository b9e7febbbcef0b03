"""A layered mission drawn: the regions, each agent's path in its region's colour, the
hand-overs between regions and, after a fault, the region lost and where its agents
stopped."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql._figure import subplots


def layered_mission_figure(mission: Any) -> Any:
    """One panel: leaf regions as outlined rectangles (the lost one hatched), goals as
    squares of the goal box, each leg's path in the colour of the leaf that sent its
    agent, dashed where the goal lies in another region (a hand-over), cut with an ×
    where the fault stopped it."""
    import matplotlib.patches as patches

    scenario = mission.scenario
    fig, ax = subplots(1, 1, figsize=(6.4, 6.4))
    leaves = [r for r in mission.root.walk() if r.is_leaf]
    colours = {r.name: f"C{i % 10}" for i, r in enumerate(leaves)}
    lost = mission.fault["region"] if mission.fault else None
    for region in mission.root.walk():
        x0, x1, y0, y1 = region.bounds
        ax.add_patch(
            patches.Rectangle(
                (x0, y0), x1 - x0, y1 - y0, fill=False,
                lw=2.0 if region.is_leaf else 3.0,
                edgecolor=colours.get(region.name, "k"),
                hatch="//" if region.name == lost else None, alpha=0.6,
            )
        )  # fmt: skip
        if region.is_leaf:
            ax.text(x0 + 0.3, y1 - 0.8, region.name + (" (lost)" if region.name == lost else ""),
                    color=colours[region.name], fontsize=8)  # fmt: skip
    tol = scenario.goal_tolerance
    for name, (gx, gy) in scenario.goals.items():
        ax.add_patch(patches.Rectangle((gx - tol, gy - tol), 2 * tol, 2 * tol,
                                       color="tab:green", alpha=0.25))  # fmt: skip
        if len(scenario.goals) <= 30:
            ax.text(gx, gy, name, ha="center", va="center", fontsize=7)
    for leg in mission.legs:
        traj = leg.trajectory
        times = leg.depart + traj.times
        keep = times <= leg.cut_at if leg.cut_at is not None else np.ones(times.size, bool)
        xy = traj.states[keep][:, :2]
        style = "--" if mission.home.get(leg.goal, leg.region) != leg.region else "-"
        ax.plot(xy[:, 0], xy[:, 1], style, lw=1.2, color=colours.get(leg.region, "k"))
        ax.plot(xy[0, 0], xy[0, 1], "o", ms=3, color=colours.get(leg.region, "k"))
        if leg.cut_at is not None and len(xy):
            ax.plot(xy[-1, 0], xy[-1, 1], "x", ms=8, mew=2, color="k")
    ax.set_xlim(-scenario.arena, scenario.arena)
    ax.set_ylim(-scenario.arena, scenario.arena)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    reached = mission.reached
    once = sum(1 for v in reached.values() if len(v) == 1)
    title = (
        f"{scenario.name}: {len(leaves)} regions, {len(mission.handovers())} hand-overs, "
        f"{once}/{len(reached)} goals reached once"
    )
    if lost:
        title += f"; {lost} lost at {mission.fault['at']:.1f} s"
    ax.set_title(title, fontsize=9)
    return fig
