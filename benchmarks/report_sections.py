"""Sections of the reproduction report quoted in a hand-written doc, as the report has them.

A doc that shows a study of ``sdql reproduce`` quotes the report's own tables and
sentences through a ``<!-- generated: report:NAME -->`` block instead of a copy, so it
always reads what ``docs/reproduction/results.json`` renders. Relative image links are
rewritten to resolve from ``docs/`` (the quoting docs sit one folder above the report).
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

DOCS = Path(__file__).resolve().with_name("docs.py")


def _docs() -> ModuleType:
    """``benchmarks/docs.py`` as the process rendering the docs runs it (``__main__`` or
    ``_benchmarks_docs``, the name its tests and its own loader give it), so the report
    is rendered once per process, in its cache."""
    main = sys.modules.get("__main__")
    if getattr(main, "__file__", None) and Path(main.__file__).resolve() == DOCS:
        return main
    if "_benchmarks_docs" not in sys.modules:
        spec = importlib.util.spec_from_file_location("_benchmarks_docs", DOCS)
        assert spec is not None and spec.loader is not None
        sys.modules[spec.name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules["_benchmarks_docs"]


def report_section(root: Path, heading: str, images: str) -> str:
    return _docs().report_section(root, heading, images=images)


#: Quoted from ``docs/`` (every quoting doc is a ``docs/*.md``).
IMAGES = "reproduction/"

MODES = {
    "aircraft": "aircraft-pitch: the Boeing 747's short period and phugoid",
    "heading-lag": "linear-heading-lag: where one second-order mode stops being adequate",
    "measurement-noise": "Measurement noise: recovery error of τ, ω_n and ζ",
    "process-disturbance": "Process disturbance: the largest workable T",
}


def section(heading: str) -> Callable[[Path], str]:
    """The whole body of the report's section ``heading``, between blank lines."""
    return lambda root: "\n\n" + report_section(root, heading, images=IMAGES) + "\n\n"


def without_tables(heading: str) -> Callable[[Path], str]:
    """The section's paragraphs and figures, its tables left out (a doc that shows the
    same measurement in a table of its own quotes the report's sentences and figures)."""

    def render(root: Path) -> str:
        paragraphs = report_section(root, heading, images=IMAGES).split("\n\n")
        kept = [p for p in paragraphs if not p.lstrip().startswith("|")]
        return "\n\n" + "\n\n".join(kept) + "\n\n"

    return render


def adequate(_root: Path) -> str:
    """What makes a second-order description adequate in the report's sweep."""
    from sdql.reproduction.beyond_modes import ADEQUATE

    return f"within {ADEQUATE[0]:.0%} in ω_n and {ADEQUATE[1]:g} in ζ (absolute)"


def mission_legs(root: Path) -> str:
    """The README's clause on Chapter 5: how many mission legs flew on what was learned."""
    import json

    from sdql.reproduction.chapter5 import legs_by_controller, training_records

    results = json.loads((root / "docs" / "reproduction" / "results.json").read_text("utf-8"))
    legs = legs_by_controller(results)
    off = sum(legs.values()) - legs["policy"]
    text = (
        f"in the reproduction, {legs['policy']} of its {sum(legs.values())} mission legs fly "
        "on a learned policy"
    )
    if off:
        text += (
            f" and {off} off it ({legs['pursuit']} on a hand-written pursuit law), where the "
            "learned policy, simulated on the agent's learned dynamics, does not reach its goal"
        )
    # Said only when the results record it (the training until flown writes the records).
    if training_records(results):
        text += (
            ", each agent–goal pair trained on in chunks of episodes until its policy reaches "
            "its goal from its missions' starts, or up to a cap"
        )
    return text + " (the report's Chapter 5 section)"


BLOCKS: dict[str, Callable[[Path], str]] = {
    "report:mission-legs": mission_legs,
    "report:modes-adequate": adequate,
    "report:modes-aircraft-sentences": without_tables(MODES["aircraft"]),
    "report:modes-heading-lag": section(MODES["heading-lag"]),
    "report:modes-measurement-noise": section(MODES["measurement-noise"]),
    "report:modes-process-disturbance": section(MODES["process-disturbance"]),
}
