"""Figures of a hold chosen per state: the greedy hold over the state space, the holds
chosen in an evaluation, and decisions against success over a sweep of decision costs."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from sdql._figure import subplots
from sdql.learn.records import TEMPORL

#: Pairs of observation names a hold map prefers, in this order.
_PREFERRED = (("theta", "theta_dot"), ("x", "y"))


def greedy_holds(learner: Any) -> np.ndarray:
    """The greedy hold in s at every grid point (shape ``grid.bins``), NaN at points whose
    Q values were never updated; as the greedy rollouts choose at k = 1."""
    q = learner.q_table_
    times = np.asarray(learner.holds(), dtype=np.float64) * learner.best_sample_time_
    if learner.hold_rule == TEMPORL:
        action = np.argmax(q[0], axis=1)
        skips = q[1:, np.arange(q.shape[1]), action]  # (holds, cells)
        hold = np.argmax(skips, axis=0)
        visited = np.any(skips != 0.0, axis=0)
    else:
        offered = learner.offered_holds() > 0  # all, unless one candidate is held throughout
        values = np.where(offered[:, None, None], q, -np.inf)
        flat = values.transpose(1, 0, 2).reshape(q.shape[1], -1)  # (cells, holds x actions)
        hold = np.argmax(flat, axis=1) // q.shape[2]
        visited = np.any(q != 0.0, axis=(0, 2))
    out = np.where(visited, times[hold], np.nan)
    return out.reshape(learner.grid.bins)


#: Points per dimension of a network's hold map.
CUT_POINTS = 41


def network_cut(learner: Any) -> tuple[np.ndarray, list[str], list[float], list[float]]:
    """A network learner's greedy hold on a plane of :data:`CUT_POINTS` × CUT_POINTS
    points over two observation dimensions (a preferred pair, else the first two), the
    others at the middle of their scale (``learning.grid``'s low and high): ``(holds,
    names, lows, highs)`` of that plane, as :func:`hold_map` draws it."""
    names = list(learner.obs_names)
    low, high = np.asarray(learner.grid.low, float), np.asarray(learner.grid.high, float)
    pair = next(
        ((names.index(f), names.index(s)) for f, s in _PREFERRED if f in names and s in names), None
    )
    a, b = pair if pair is not None else (0, min(1, len(names) - 1))
    if a == b:  # one observation: a line
        rows = np.tile((low + high) / 2.0, (CUT_POINTS, 1))
        rows[:, a] = np.linspace(low[a], high[a], CUT_POINTS)
        return np.asarray(learner.predict_hold(rows)[0]), [names[a]], [low[a]], [high[a]]
    mesh_a, mesh_b = np.meshgrid(
        np.linspace(low[a], high[a], CUT_POINTS),
        np.linspace(low[b], high[b], CUT_POINTS),
        indexing="ij",
    )
    rows = np.tile((low + high) / 2.0, (CUT_POINTS * CUT_POINTS, 1))
    rows[:, a], rows[:, b] = mesh_a.reshape(-1), mesh_b.reshape(-1)
    holds = np.asarray(learner.predict_hold(rows)[0]).reshape(CUT_POINTS, CUT_POINTS)
    return holds, [names[a], names[b]], [low[a], low[b]], [high[a], high[b]]


def map_dimensions(names: Sequence[str], holds: np.ndarray) -> tuple[int, int]:
    """The two dimensions a hold map spans: a preferred pair of names, else the two
    along which the greedy hold varies most."""
    for first, second in _PREFERRED:
        if first in names and second in names:
            return names.index(first), names.index(second)
    spread = []
    with warnings.catch_warnings():  # a never-learned line has no spread: NaN, ranked last
        warnings.simplefilter("ignore", RuntimeWarning)
        for d in range(holds.ndim):
            moved = np.moveaxis(holds, d, 0).reshape(holds.shape[d], -1)
            value = float(np.nanmean(np.nanstd(moved, axis=0))) if moved.size else 0.0
            spread.append(0.0 if np.isnan(value) else value)
    order = np.argsort(spread)[::-1]
    return int(order[0]), int(order[1])


def map_cut(holds: np.ndarray, a: int, b: int) -> dict[int, int]:
    """Where the dimensions other than ``a`` and ``b`` sit in a hold map: at the grid
    points whose (a, b) plane holds the most learned points (the first such). Their
    middle points may be a plane no state visits: Acrobot's cosines and sines at the
    middle of [-1, 1] are no angle at all."""
    others = [d for d in range(holds.ndim) if d not in (a, b)]
    if not others:
        return {}
    learned = np.isfinite(np.moveaxis(holds, (a, b), (0, 1))).sum(axis=(0, 1))
    best = np.unravel_index(int(np.argmax(learned)), learned.shape)
    return {d: int(i) for d, i in zip(others, best, strict=True)}


def hold_map(learner: Any, panels: int = 4) -> Any:
    """The greedy hold over two observation dimensions (see :func:`map_dimensions`).
    The others sit where that plane was learned most (:func:`map_cut`), except that
    with (x, y) the first other dimension (a robot's heading) gets ``panels`` panels
    across its grid."""
    grid = learner.grid
    if getattr(learner, "q_table_", None) is None:  # a network: no cells to read
        holds, names, lows, highs = network_cut(learner)
    else:
        holds = greedy_holds(learner)
        names = list(learner.obs_names)
        lows, highs = list(grid.low), list(grid.high)
    if holds.ndim == 1:
        holds = holds[:, None]
        names, lows, highs = [names[0], ""], [lows[0], 0.0], [highs[0], 1.0]
    a, b = map_dimensions(names, holds)
    others = [d for d in range(holds.ndim) if d not in (a, b)]
    cuts: list[dict[int, int]] = [map_cut(holds, a, b)]
    if names[a] == "x" and others:
        sweep = others[0]
        steps = np.linspace(0, holds.shape[sweep] - 1, min(panels, holds.shape[sweep]))
        cuts = [{**cuts[0], sweep: round(float(i))} for i in steps]
    fig, axes = subplots(1, len(cuts), figsize=(4.2 * len(cuts), 3.8), squeeze=False)
    vmax = float(np.nanmax(holds)) if np.isfinite(holds).any() else 1.0
    for ax, cut in zip(axes[0], cuts, strict=True):
        index = tuple(slice(None) if d in (a, b) else cut[d] for d in range(holds.ndim))
        plane = holds[index]
        if a > b:
            plane = plane.T
        image = ax.imshow(
            plane.T,
            origin="lower",
            aspect="auto",
            extent=(lows[a], highs[a], lows[b], highs[b]),
            vmin=0.0,
            vmax=vmax,
            cmap="viridis",
        )
        ax.set_xlabel(names[a])
        ax.set_ylabel(names[b])
        fixed = ", ".join(
            f"{names[d]} = {np.linspace(lows[d], highs[d], holds.shape[d])[i]:.3g}"
            for d, i in cut.items()
        )
        if getattr(learner, "q_table_", None) is None and len(learner.obs_names) > 2:
            fixed = "the other observations at the middle of their scale"
        ax.set_title(fixed or "greedy hold", fontsize=9)
    fig.colorbar(image, ax=axes[0].tolist(), label="greedy hold [s] (blank: never learned)")
    fig.suptitle(f"Greedy hold ({learner.selection}) over {names[a]} and {names[b]}")
    return fig


def hold_histogram(evaluation: Any) -> Any:
    """Decisions per candidate hold in an evaluation's rollouts."""
    fig, ax = subplots(figsize=(5, 3))
    labels = [f"{t:g}" for t in evaluation.holds]
    ax.bar(labels, evaluation.hold_counts)
    ax.set_xlabel("hold [s]")
    ax.set_ylabel("decisions")
    ax.set_title(f"Holds chosen in {evaluation.n} greedy rollouts")
    fig.tight_layout()
    return fig


def decisions_against_success(
    points: Sequence[dict[str, Any]], title: str, target: float | None = None
) -> Any:
    """Mean decisions per episode against greedy success, one point per decision cost
    (``{"cost", "decisions", "success"}``), any reference points (``"label"``), and the
    success target as a dashed line."""
    fig, ax = subplots(figsize=(5.5, 3.8))
    if target is not None:
        ax.axhline(target, color="grey", ls="--", lw=0.8, label=f"target {target:g}")
    swept = [p for p in points if "cost" in p]
    ax.plot([p["decisions"] for p in swept], [p["success"] for p in swept], "o-", label="adaptive")
    for p in swept:
        ax.annotate(f"c={p['cost']:g}", (p["decisions"], p["success"]), fontsize=8)
    for p in points:
        if "label" in p:
            ax.plot(p["decisions"], p["success"], "s", label=p["label"])
    ax.set_xlabel("decisions per episode (mean)")
    ax.set_ylabel("greedy success")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
