"""Chapter 2: Q-learning on the planar robot (§2.4)."""

from __future__ import annotations

from typing import Any

from sdql.reproduction.document import Report, spread
from sdql.reproduction.section import Section, collect_seeds, plan_seeds


def render(report: Report, results: dict[str, Any]) -> None:
    for name in ("planar-robot-coarse", "planar-robot-fine"):
        if name in results:
            rows = results[name]["seeds"]
            report.doc.h(2, f"§2.4 {name}")
            report.doc.p(
                f"Greedy success at T = 0.05 s: {spread([r['success'] for r in rows])} "
                "(the dissertation shows example paths only)."
            )


SECTIONS = [
    Section(
        "§2.4 planar robot",
        ("planar-robot-coarse", "planar-robot-fine"),
        plan_seeds,
        collect_seeds,
        render,
    )
]
