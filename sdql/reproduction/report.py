"""The reproduction report: our figures beside the dissertation's, section by section.

Reads ``results`` from :func:`sdql.reproduction.run.reproduce` and the dissertation's
values from the copy of ``reference/dissertation.json`` shipped beside this module;
writes ``report.md``, a self-contained ``report.html`` (figures inlined) and the PNG
figures. A claim that does not hold on every seed is said so, with the diagnosis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sdql import _io
from sdql.reproduction.contents import SECTIONS
from sdql.reproduction.document import Document, Report


def build(results: dict[str, Any], out: Path) -> Document:
    """The report document (also writes its figures as PNG files in ``out``)."""
    report = Report(out)
    doc = report.doc
    meta = results.get("meta", {})
    doc.h(1, "sdql reproduction of the dissertation")
    doc.p(
        f"Seeds: {meta.get('seeds')}; quick: {meta.get('quick')}; runs: {meta.get('runs')}; "
        f"this invocation took {meta.get('wall_time_s', 0):.0f} s (runs already in the output "
        "folder are reused, not re-run). Values are the median [min, max] over seeds. The "
        "dissertation's values are read from its reported tables; V magnitudes are not "
        "comparable (reference NOTES items 1 and 2), their order and argmax are."
    )
    for section in SECTIONS:
        section.render(report, results)
    # The summary goes first: what reproduces and what does not, from the checklist.
    rows = report.checks.rows
    held = [r[0] for r in rows if r[2] == "holds"]
    not_held = [r for r in rows if r[2] != "holds"]
    summary = Document()
    summary.h(2, "Summary")
    summary.p(f"{len(held)} of {len(rows)} checked claims hold on every seed.")
    if not_held:
        summary.table(
            ["does not hold on every seed", "seeds agreeing", "why"],
            [[r[0], r[1], r[3]] for r in not_held],
        )
    doc.blocks[2:2] = summary.blocks
    doc.h(2, "Checklist of the dissertation's claims")
    doc.table(["claim", "seeds agreeing", "verdict", "diagnosis where it does not hold"], rows)
    return doc


def write(results: dict[str, Any], out: Path) -> dict[str, Path]:
    """Write ``report.md`` and ``report.html`` (and the figures) into ``out``, the folder
    :func:`~sdql.reproduction.run.reproduce` wrote (run folders are read relative to it)."""
    out.mkdir(parents=True, exist_ok=True)
    doc = build(results, out)
    _io.atomic_write_text(out / "report.md", doc.markdown())
    _io.atomic_write_text(out / "report.html", doc.html())
    return {"markdown": out / "report.md", "html": out / "report.html"}
