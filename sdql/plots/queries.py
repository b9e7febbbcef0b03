"""Greedy paths of new queries (``sdql adapt``): the arena, its goal box and obstacles."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql._figure import subplots


def path_record(learner: Any, task: dict[str, Any], rollouts: int, seed: int = 7) -> dict[str, Any]:
    """``rollouts`` greedy paths of ``learner`` and the task's goal and obstacles (``task``:
    the config's ``[task]``), every 5th sample and the last: a figure's worth."""
    evaluation = learner.evaluate(rollouts, seed=seed, keep=rollouts)
    return {
        "goal": list(task["goal"]),
        "goal_tolerance": task["goal_tolerance"],
        "obstacles": [list(o) for o in task.get("obstacles", [])],
        "paths": [
            np.round(np.vstack([states[:-1:5, :2], states[-1:, :2]]), 2).tolist()
            for states, _ in evaluation.trajectories
        ],
        "successes": [bool(x) for x in evaluation.successes],
    }


def query_paths(records: dict[str, dict[str, Any]], title: str | None = None) -> Any:
    """One panel per query (``records``: name -> :func:`path_record`): the paths, blue
    where the goal was reached and red where not, each start a dot."""
    import matplotlib.patches as patches

    fig, axes = subplots(1, len(records), figsize=(3.8 * len(records), 3.8))
    for ax, (name, p) in zip(np.atleast_1d(axes), records.items(), strict=True):
        for x, y, radius in p["obstacles"]:
            ax.add_patch(patches.Circle((x, y), radius, color="tab:grey", alpha=0.5))
        (gx, gy), tol = p["goal"], p["goal_tolerance"]
        ax.add_patch(patches.Rectangle((gx - tol, gy - tol), 2 * tol, 2 * tol,
                                       color="tab:green", alpha=0.3))  # fmt: skip
        for path, ok in zip(p["paths"], p["successes"], strict=True):
            xy = np.asarray(path)
            ax.plot(xy[:, 0], xy[:, 1], lw=1, color="tab:blue" if ok else "tab:red")
            ax.plot(xy[0, 0], xy[0, 1], "k.", ms=4)
        ax.set_xlim(-10, 10)
        ax.set_ylim(-10, 10)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
