"""The figure of a decision-cost search (``sdql.decision_cost = "auto"``)."""

from __future__ import annotations

from typing import Any

from sdql._figure import subplots

#: Colour of a cost by its status in the search's summary.
_COLOURS = {"confirmed": "tab:green", "not confirmed": "tab:red"}


def decision_cost_search(search: dict[str, Any], ax: Any = None) -> Any:
    """Greedy decisions per episode against greedy success, one point per cost (or
    fixed hold, step 5 of :mod:`sdql.learn.selection.cost`) tried.

    ``search`` is ``summary.json["selection"]["decision_cost_search"]``. Each point is a
    cost's last measurement (its confirmation's rollouts, else its screening's) with its
    Wilson 95% interval, coloured by status (confirmed, not confirmed, other) and
    labelled with the cost and its place in the order of trial; the success target is
    a dashed line, the cost-0 policy's decisions a dotted one, and the cost chosen a
    ring. Returns the figure (drawn on ``ax`` if given).
    """
    fig = None
    if ax is None:
        fig, ax = subplots(figsize=(6.4, 4.0))
    measured = [r for r in search["tried"] if r["rollouts"]]
    for r in measured:
        low, high = r["success_ci95"]
        colour = _COLOURS.get(r["status"], "tab:grey")
        ax.errorbar([r["decisions"]], [r["success"]], fmt="o", color=colour, capsize=3,
                    yerr=[[r["success"] - low], [high - r["success"]]])  # fmt: skip
        label = (f"c={r['cost']:.3g}" if r.get("fixed_hold") is None
                 else f"hold {r['fixed_hold']:g} s")  # fmt: skip
        ax.annotate(f"{r['order']}: {label}", (r["decisions"], r["success"]),
                    textcoords="offset points", xytext=(4, 4), fontsize=7)  # fmt: skip
    ax.axhline(search["target"], color="tab:red", ls="--", lw=1, label="target")
    if search["cost_0_decisions"] is not None:
        ax.axvline(search["cost_0_decisions"], color="tab:grey", ls=":", lw=1,
                   label=f"cost 0: {search['cost_0_decisions']:.1f} decisions")  # fmt: skip
    if search["cost"] is not None:
        chosen = (f"cost {search['cost']:.3g}" if search.get("fixed_hold") is None
                  else f"hold {search['fixed_hold']:g} s throughout")  # fmt: skip
        ax.plot([search["decisions"]], [search["success"]], "o", ms=13, mfc="none",
                color="tab:green", label=f"chosen: {chosen}")  # fmt: skip
    decisions = [r["decisions"] for r in measured]
    if decisions and min(decisions) > 0 and max(decisions) / min(decisions) > 10:
        ax.set_xscale("log")
    ax.set_xlabel("greedy decisions per episode (mean)")
    ax.set_ylabel("greedy success (last check)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("decision cost auto: the costs (and fixed holds) tried, in order")
    ax.legend(fontsize=7, loc="lower right")
    return fig if fig is not None else ax.figure
