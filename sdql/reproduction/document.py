"""The report's building blocks: a document rendered to Markdown and HTML, the claims
checklist, and small formatting helpers."""

from __future__ import annotations

import base64
import html
import io
import json
import re
import statistics
import textwrap
from collections import Counter
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from sdql import _io

#: "k = 1", "T = 0.02 s": kept on one line by :func:`wrap`.
_KEEP = re.compile(r"\S+ [=>≥] \S+( s\b)?")
#: A line that Markdown would read as a list item, heading, quote, table row or rule.
_STRUCTURE = re.compile(r"([-+*] |\d+[.)] |#|>|\||=+$|-+$)")


def wrap(text: str, width: int = 88) -> str:
    """``text`` wrapped as the hand-written docs' prose is (for a generated block of
    ``benchmarks/docs.py``), no line starting a Markdown structure and "k = 1" or
    "T = 0.02 s" never split."""
    text = _KEEP.sub(lambda m: m[0].replace(" ", "\N{NO-BREAK SPACE}"), text)
    lines: list[str] = []
    for line in textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False):
        if lines and _STRUCTURE.match(line):
            lines[-1] += " " + line
        else:
            lines.append(line)
    return "\n".join(lines).replace("\N{NO-BREAK SPACE}", " ")


def dissertation() -> dict[str, Any]:
    """The dissertation's reported parameters and tables (the yardstick, never an output)."""
    text = (resources.files("sdql.reproduction") / "dissertation.json").read_text("utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def spread(values: list[Any]) -> str:
    """The median [min, max] of the values that are not None (one value alone)."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    med = statistics.median(vals)
    if len(vals) == 1:
        return f"{med:.4g}"
    return f"{med:.4g} [{min(vals):.4g}, {max(vals):.4g}]"


def mode(values: list[Any]) -> tuple[Any, int]:
    """The most common value (compared as JSON) and how often it occurs."""
    counts = Counter(json.dumps(v) for v in values)
    key, n = counts.most_common(1)[0]
    return json.loads(key), n


def on_seeds(k: int, n: int, unit: str = "seed") -> str:
    """How many of ``n`` seeds (or runs): "every seed", "no seed" or "k/n seeds"."""
    if n and k == n:
        return f"every {unit}" if n > 1 else f"the one {unit}"
    if k == 0:
        return f"no {unit}"
    return f"{k}/{n} {unit}s"


def share(k: int, n: int) -> str:
    """A share of seeds in words, with the count: "every seed", "most seeds (4/5)"…"""
    if n and k == n:
        return "every seed"
    if k == 0:
        return "no seed"
    if 2 * k > n:
        return f"most seeds ({k}/{n})"
    return f"half the seeds ({k}/{n})" if 2 * k == n else f"a minority of seeds ({k}/{n})"


def times(values: list[float]) -> str:
    """Sample times as text: "0.1 s", or "0.09–0.1 s" for a range."""
    lo, hi = min(values), max(values)
    return f"{lo:g} s" if lo == hi else f"{lo:g}–{hi:g} s"


def workable_criterion(study: dict[str, Any]) -> str:
    """A range study's criterion of a workable T (``sdql range``'s), in words, with the
    study's ``confidence`` and ``target``."""
    return (
        "the median over the seeds of the one-sided Clopper–Pearson lower bound of the greedy "
        f"success at {study['confidence']:g} confidence reaches {study['target']:g}"
    )


def candidates_clause(candidates: list[float]) -> str:
    """A range study's candidate T, "0.05, 0.1, …, 2 s": the grid whose largest workable
    member is the study's largest workable T (a finer grid may find another)."""
    return ", ".join(f"{t:g}" for t in candidates) + " s"


class Document:
    """Blocks rendered to both Markdown and HTML."""

    def __init__(self) -> None:
        self.blocks: list[tuple[str, Any]] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, head: list[str], rows: list[list[Any]]) -> None:
        self.blocks.append(("table", (head, rows)))

    def image(self, name: str, png: bytes, caption: str) -> None:
        self.blocks.append(("img", (name, png, caption)))

    def markdown(self) -> str:
        out: list[str] = []
        for kind, data in self.blocks:
            if kind == "h":
                out.append("#" * data[0] + " " + data[1])
            elif kind == "p":
                out.append(data)
            elif kind == "table":
                head, rows = data
                out.append("| " + " | ".join(head) + " |")
                out.append("|" + "---|" * len(head))
                out.extend("| " + " | ".join(str(c) for c in row) + " |" for row in rows)
            else:
                out.append(f"![{data[2]}]({data[0]})")
            out.append("")
        return "\n".join(out)

    def html(self) -> str:
        out = [
            "<!doctype html><meta charset='utf-8'><title>sdql reproduction</title>",
            "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
            "img{max-width:100%}</style>",
        ]
        for kind, data in self.blocks:
            if kind == "h":
                out.append(f"<h{data[0]}>{html.escape(data[1])}</h{data[0]}>")
            elif kind == "p":
                out.append(f"<p>{html.escape(data)}</p>")
            elif kind == "table":
                head, rows = data
                out.append(
                    "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"
                )
                out.extend(
                    "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                    for row in rows
                )
                out.append("</table>")
            else:
                b64 = base64.b64encode(data[1]).decode()
                out.append(
                    f"<figure><img src='data:image/png;base64,{b64}'>"
                    f"<figcaption>{html.escape(data[2])}</figcaption></figure>"
                )
        return "\n".join(out)


#: The checklist's columns, in order (the summary picks some of them by name).
CHECK_COLUMNS = [
    "claim",
    "holds when",
    "seeds agreeing",
    "verdict",
    "diagnosis where it does not hold",
]


class Checklist:
    """The dissertation's claims, each with what holding requires (in numbers), how many
    seeds agree and, where not all do, why."""

    def __init__(self) -> None:
        self.rows: list[list[Any]] = []

    def add(self, claim: str, criterion: str, agree: int, total: int, diagnosis: str) -> None:
        """One claim; ``criterion`` says what one seed (or run) must show for it to agree."""
        verdict = "holds" if total and agree == total else ("partly" if agree else "does not hold")
        self.rows.append(
            [claim, criterion, f"{agree}/{total}", verdict, "" if agree == total else diagnosis]
        )

    def column(self, row: list[Any], name: str) -> Any:
        return row[CHECK_COLUMNS.index(name)]


@dataclass
class Report:
    """What a section renders into: the document, the checklist, the dissertation's
    values and the reproduction folder (run folders are read relative to it)."""

    out: Path
    doc: Document = field(default_factory=Document)
    checks: Checklist = field(default_factory=Checklist)
    ref: dict[str, Any] = field(default_factory=dissertation)

    def figure(self, fig: Any, name: str, caption: str) -> None:
        """Save ``fig`` as ``name`` in the reproduction folder and add it to the document."""
        png = png_bytes(fig)
        _io.atomic_write_bytes(self.out / name, png)
        self.doc.image(name, png, caption)

    def existing(self, name: str, caption: str) -> bool:
        """Add the figure ``name`` already in the reproduction folder, if it is there (a
        report rendered from ``results.json`` alone cannot redraw what needs the runs)."""
        path = self.out / name
        if not path.is_file():
            return False
        self.doc.image(name, path.read_bytes(), caption)
        return True

    def run_figures(
        self, folder: str, stem: str, caption: str, states: list[str] | None = None
    ) -> None:
        """Greedy rollouts (and dynamics figures) of one run folder, saved and added.

        Without the run folder (a report rendered from ``results.json`` alone), the
        figures of an earlier render are reused from the reproduction folder: the
        rollouts, then per learned state in ``states``' order its value and history."""
        from sdql.experiments import runner
        from sdql.plots.runs import dynamics_figures

        if not (self.out / folder).is_dir():
            names = [f"{stem}-rollouts.png"]
            for state in states or []:
                found = sorted(self.out.glob(f"{stem}-{state}_*.png"))
                names += [p.name for p in found if "_value_" in p.name]
                names += [p.name for p in found if p.name.endswith("history.png")]
            for name in names:
                shown = name[len(stem) + 1 : -len(".png")].replace("_", " ")
                self.existing(name, f"{caption}: {shown} (seed 0)")
            return
        learner, _ = runner.load_run(self.out / folder)
        evaluation = learner.evaluate(20, keep=8)
        figures = {"rollouts": evaluation.plot()}
        for name, fig in dynamics_figures(learner).items():
            if name.endswith("history") or name.endswith(f"_value_{learner.episodes_}"):
                figures[name] = fig
        for name, fig in figures.items():
            self.figure(fig, f"{stem}-{name}.png", f"{caption}: {name.replace('_', ' ')} (seed 0)")


def png_bytes(fig: Any) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    return buffer.getvalue()
