"""A hold chosen per state: what ``sdql.selection = "adaptive"`` and ``"temporl"`` need.

Both run each decision's hold as whole primitive steps of the smallest candidate T, so
the candidates must be whole multiples of it: every shorter candidate's transition
inside a long hold then starts and ends on a primitive step, and is learned from
exactly (see :mod:`sdql.learn.kernels`). The candidates keep their own Q slices
(``sdql.share = "none"``). ``decision_cost`` is the adaptive rule's price of a decision
(``"auto"``: searched, see :mod:`sdql.learn.selection.cost`); TempoRL has none.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sdql.learn.records import ADAPTIVE, FIXED, TEMPORL
from sdql.learn.selection.settings import parse_cost
from sdql.settings import Namer, argument_name

#: Largest relative distance between a candidate and its multiple of the smallest.
_MULTIPLE_TOLERANCE = 1e-9


def q_slices(rule: int, n_times: int) -> int:
    """Q-table slices: one per candidate, and TempoRL's action Q besides its skip Qs."""
    return n_times + 1 if rule == TEMPORL else n_times


def hold_multiples(sample_times: Any) -> np.ndarray:
    """Each candidate as a whole number of the smallest (rounded; see :func:`check_holds`)."""
    times = np.asarray(sample_times, dtype=np.float64)
    return np.rint(times / times.min()).astype(np.int64)


def check_holds(rule: int, values: Mapping[str, Any], name: Namer = argument_name) -> None:
    """Refuse, in one line, settings a hold rule cannot use (``values``: argument ->
    value; ``name`` names the arguments, see ``SampledDataLearner.check_common``)."""
    cost = values.get("decision_cost", 0.0)
    selection = values["selection"]
    searched = parse_cost(cost) is not None
    if rule != ADAPTIVE and (searched or float(cost) != 0.0):
        shown = selection if isinstance(selection, str) else "workable"
        given = '"auto"' if searched else f"{float(cost):g}"
        raise ValueError(
            f"{name('decision_cost')} = {given} applies only to {name('selection')} = "
            f"'adaptive', got {name('selection')} = {shown!r}; leave it out or set it to 0"
        )
    if rule == FIXED:
        return
    if values["share"] != "none":
        raise ValueError(
            f"{name('selection')} = {selection!r} needs {name('share')} = 'none' (each hold "
            f"its own Q slice), got {values['share']!r}"
        )
    times = np.asarray(values["sample_times"], dtype=np.float64)
    smallest = float(times.min())
    multiples = hold_multiples(times)
    for i, (t, m) in enumerate(zip(times, multiples, strict=True)):
        if abs(t - m * smallest) > _MULTIPLE_TOLERANCE * max(t, 1.0):
            raise ValueError(
                f"{name('sample_times')}[{i}] = {t:g} s is not a whole multiple of the "
                f"smallest candidate {smallest:g} s, which {name('selection')} = "
                f"{selection!r} needs (a hold runs as whole primitive steps)"
            )
