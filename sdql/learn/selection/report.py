"""What a search says about itself: the printed lines (the workable search's and the
decision-cost search's) and the figure of the workable search's tries.

Every sentence here is made from ``summary.json``'s numbers, so the printed answer, its
confirmation and the final evaluation always appear with the reason they may differ.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sdql._figure import subplots
from sdql.learn.selection import cost
from sdql.learn.selection.search import ENDED_NAMES, TOP_WORKABLE
from sdql.progress import percent, plural


def _pct(x: float) -> str:
    return percent(x)


def seconds(t: float) -> str:
    return f"{t:g} s"


def answer(
    selection: dict[str, Any], best_sample_time: float, hold: Callable[[float], str] = seconds
) -> str:
    """``largest workable T = …`` with its confirmation, or why there is none; ``hold``
    writes a sample time (seconds, or an environment's steps)."""
    workable = selection["largest_workable"]
    if workable is None:
        text = f"no workable T (reporting {hold(best_sample_time)}, measured best)"
        text += f"; {shorter(selection, hold)}"
    else:
        record = selection["candidates"][f"{workable:g}"]
        text = f"largest workable T = {hold(workable)}"
        if record["measured_by"] == "confirmation":
            text += (
                f" (confirmed {_pct(record['success'])} on {record['rollouts']} rollouts, "
                f"lower bound {_pct(record['lower_bound'])} >= target "
                f"{selection['target']:g} at {selection['confidence']:g} confidence)"
            )
        else:
            text += f" (screened {_pct(record['success'])} on {record['rollouts']} rollouts)"
    above = selection.get("first_unworkable_above")
    if workable is not None and above is not None:
        text += f", first unworkable above it {hold(above)}"
    if not selection["finished"]:
        text += ", search unfinished"
    return text


def shorter(selection: dict[str, Any], hold: Callable[[float], str] = seconds) -> str:
    """Where shorter candidates come from, for a search that found none workable."""
    smallest = min(float(t) for t in selection["candidates"])
    if selection["search"] == "auto":
        return (
            f"the search started at {hold(smallest)}: lower sdql.sample_time_low (by default "
            "the larger of learning.h and 0.1 / the plant's fastest rate) to try shorter T, "
            "and learning.h with it if T is to go below it"
        )
    return (
        f"the smallest candidate was {hold(smallest)}: add shorter ones to sdql.sample_times "
        "(and lower learning.h if they go below it)"
    )


def evaluation_note(selection: dict[str, Any], best: dict[str, Any]) -> str | None:
    """Why a final evaluation below the target stands beside a workable T, or None."""
    target = selection["target"]
    if selection["largest_workable"] is None or best["success_rate"] >= target:
        return None
    low, high = best["success_ci95"]
    inside = high >= target
    why = (
        f"its 95% interval {_pct(low)}–{_pct(high)} still holds the target, so a fresh "
        f"sample of {best['episodes']} rollouts can land below it by chance"
        if inside
        else f"its 95% interval {_pct(low)}–{_pct(high)} lies below the target: the "
        f"confirmation may be one of the {1 - selection['confidence']:.0%} errors its "
        "confidence allows, or the evaluation draws other starts; evaluate more rollouts "
        "(sdql evaluate --episodes)"
    )
    return f"final evaluation {_pct(best['success_rate'])} is below the target {target:g}: {why}"


def hint(selection: dict[str, Any], hold: Callable[[float], str] = seconds) -> str | None:
    """One line when the largest candidate is workable: a longer T may work too."""
    if selection.get("ended") != ENDED_NAMES[TOP_WORKABLE]:
        return None
    top = selection["largest_candidate"]
    if selection["search"] == "auto":
        return (
            f"T grew to sdql.sample_time_high = {hold(top)} (by default the episode's time "
            "limit) and is workable there"
        )
    return (
        f"the largest candidate T = {hold(top)} is workable: a longer T may work too; "
        'extend sdql.sample_times or use sdql.sample_times = "auto"'
    )


def lines(summary: dict[str, Any], hold: Callable[[float], str] = seconds) -> tuple[str, list[str]]:
    """The answer of a run's summary, and the notes printed under it."""
    selection = summary["selection"]
    notes = []
    if "evaluation" in summary:
        note = evaluation_note(selection, summary["evaluation"]["best"])
        if note:
            notes.append(note)
    extra = hint(selection, hold)
    if extra:
        notes.append(extra)
    return answer(selection, summary["best_sample_time"], hold), notes


def plot(selection: dict[str, Any], ax: Any = None) -> Any:
    """Measured success (with its Wilson interval) against T over the candidates tried,
    numbered in the order of trial; the target and the answer marked."""
    fig = None
    if ax is None:
        fig, ax = subplots(figsize=(6.4, 4.0))
    tried = [(float(t), c) for t, c in selection["candidates"].items() if c["rollouts"]]
    colours = {"workable": "tab:green", "unworkable": "tab:red"}
    for t, c in tried:
        low, high = c["success_ci95"]
        colour = colours.get(c["status"], "tab:grey")
        ax.errorbar([t], [c["success"]], yerr=[[c["success"] - low], [high - c["success"]]],
                    fmt="o", color=colour, capsize=3)  # fmt: skip
        ax.annotate(str(c["tried"]), (t, c["success"]), textcoords="offset points",
                    xytext=(4, 4), fontsize=7)  # fmt: skip
    ax.axhline(selection["target"], color="tab:red", ls="--", lw=1, label="target")
    if selection["largest_workable"] is not None:
        ax.axvline(selection["largest_workable"], color="tab:green", ls=":", lw=1.5,
                   label=f"largest workable {selection['largest_workable']:g} s")  # fmt: skip
    times = [t for t, _ in tried]
    if times and max(times) / min(times) > 10:
        ax.set_xscale("log")
    ax.set_xlabel("sample time T [s]")
    ax.set_ylabel("greedy success (last check)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"workable search ({selection['search']}): the T tried, in order")
    ax.legend(fontsize=7, loc="lower left")
    return fig if fig is not None else ax.figure


# ------------------------------------------------------- decision_cost = "auto"
def cost_answer(search: dict[str, Any]) -> str:
    """``decision cost auto = …`` beside the cost-0 policy's decisions, with its
    confirmation, or why there is none (``search``: the summary's
    ``selection["decision_cost_search"]``)."""
    tried = search["tried"]
    chosen = None  # the answer's record, when it has a confirmation to show
    if search["cost"] is None:
        zero = tried[0]
        measured = "" if zero["success"] is None else f", measured {_pct(zero['success'])}"
        text = (
            f"decision cost auto: cost 0 was not confirmed at the target "
            f"{search['target']:g} within {zero['episodes']:,} episodes{measured}, so no "
            "cost was searched; train longer (learning.episodes, each cost's probe)"
        )
    elif search.get("fixed_hold") is not None:
        costs = [r for r in tried if r["fixed_hold"] is None and r["status"] == "confirmed"]
        fewest = min(costs, key=lambda r: (r["decisions"], r["cost"]))
        chosen = next(r for r in tried if r["fixed_hold"] == search["fixed_hold"])
        text = (
            f"decision cost auto: no decision cost pays for itself: holding "
            f"{search['fixed_hold']:g} s at every decision makes {search['decisions']:.1f} "
            f"decisions per episode, fewer than any cost's (the fewest {fewest['decisions']:.1f}, "
            f"at cost {fewest['cost']:.3g}; cost 0: {search['cost_0_decisions']:.1f}), "
        )
    elif search["cost"] == 0.0:
        text = (
            f"decision cost auto = 0: no raised cost was confirmed with fewer decisions "
            f"than cost 0's {search['decisions']:.1f} per episode"
        )
    else:
        chosen = next(r for r in tried if r["cost"] == search["cost"] and r["fixed_hold"] is None)
        text = (
            f"decision cost auto = {search['cost']:.3g}: {search['decisions']:.1f} decisions "
            f"per episode against {search['cost_0_decisions']:.1f} at cost 0 "
            f"({search['decisions_ratio']:.2f}x), "
        )
    if chosen is not None:
        if chosen["measured_by"] == "confirmation":
            text += (
                f"confirmed {_pct(chosen['success'])} on {chosen['rollouts']} rollouts (lower "
                f"bound {_pct(chosen['lower_bound'])} >= target {search['target']:g} at "
                f"{search['confidence']:g} confidence)"
            )
        else:
            text += f"screened {_pct(chosen['success'])} on {chosen['rollouts']} rollouts"
    n_fixed = sum(r.get("fixed_hold") is not None for r in tried)
    text += f"; {plural(len(tried) - n_fixed, 'cost')}"
    if n_fixed:
        text += f" and {plural(n_fixed, 'fixed hold')}"
    text += f" tried in {search['training_episodes']:,} episodes"
    if search["finished"]:
        text += f", ended: {search['ended']}"
    else:
        text += f", search unfinished (training cost {search['training']:.3g})"
    return text


def cost_notes(search: dict[str, Any], best: dict[str, Any] | None = None) -> list[str]:
    """The lines under :func:`cost_answer`: a budget that ran out, and a final evaluation
    (``best``, the summary's ``evaluation["best"]``) below the target."""
    notes = []
    if search["ended"] == cost.ENDED_NAMES[cost.BUDGET]:
        last = search["tried"][-1]
        where = (
            f"cost {last['cost']:.3g}"
            if last.get("fixed_hold") is None
            else f"the fixed hold {last['fixed_hold']:g} s"
        )
        kept = (
            "no cost was confirmed"
            if search["cost"] is None
            else f"the confirmed cost with the fewest decisions, {search['cost']:.3g}, is kept"
            if search.get("fixed_hold") is None
            else f"the confirmed answer with the fewest decisions, holding "
            f"{search['fixed_hold']:g} s at every decision, is kept"
        )
        notes.append(
            f"the search budget of {search['budget_episodes']:,} episodes "
            f"(sdql.decision_cost_episodes) ran out at {where} "
            f"({last['status']}); {kept}"
        )
    target = search["target"]
    if best is not None and search["cost"] is not None and best["success_rate"] < target:
        low, high = best["success_ci95"]
        notes.append(
            f"final evaluation {_pct(best['success_rate'])} (95% interval {_pct(low)}–"
            f"{_pct(high)}) is below the target {target:g}: the confirmation may be one of "
            f"the {1 - search['confidence']:.0%} errors its confidence allows, or a fresh "
            "sample landed below it; evaluate more rollouts (sdql evaluate --episodes)"
        )
    return notes


def cost_lines(summary: dict[str, Any]) -> tuple[str, list[str]]:
    """The decision-cost search's answer in a run's summary, and the notes under it."""
    search = summary["selection"]["decision_cost_search"]
    best = summary.get("evaluation", {}).get("best")
    return cost_answer(search), cost_notes(search, best)
