"""Every measured figure of the docs, rendered from the results it was measured in.

Usage::

    python benchmarks/docs.py            # write every generated page and block again
    python benchmarks/docs.py --check    # write nothing; exit 1 naming each doc not current

A number a benchmark or a study measured is never typed into prose: it goes stale the
day the code or the criterion moves. Two kinds of text are generated instead:

- **pages**: a benchmark's whole Markdown page (``docs/gym-twins.md``, ...), rendered by
  that benchmark's own renderer from the JSON stored beside it, and the reproduction
  report, rendered from ``docs/reproduction/results.json``;
- **blocks** in the hand-written docs (README, the guide, ``docs/*.md``): the text between
  ``<!-- generated: NAME -->`` and ``<!-- end generated -->`` is what ``BLOCKS[NAME]``
  renders from a stored JSON. A block may sit inside a sentence or span paragraphs (a
  block of several lines keeps its markers on lines of their own).

``tests/test_docs.py`` runs :func:`stale` in the default suite (so CI fails on a doc
that was not re-rendered after its JSON changed) and checks that no measured number
stands outside a generated block.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = Path(__file__).resolve().parent

#: The hand-written docs whose blocks are rendered (every other ``docs/*.md`` is a page).
HAND_WRITTEN = ["README.md", "docs/your-own-system.md", "docs/linear-and-modes.md"]

BLOCK = re.compile(
    r"(?P<open><!-- generated: (?P<name>[\w.:-]+) -->)(?P<body>.*?)(?P<close><!-- end generated -->)",
    re.S,
)


@cache
def benchmark(name: str) -> ModuleType:
    """``benchmarks/NAME.py`` as a module (the folder is scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"_benchmarks_{name}", BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def stored(root: Path, path: str) -> Any:
    return json.loads((root / path).read_text("utf-8"))


def report(root: Path) -> str:
    """The reproduction report from its ``results.json``, rendered in a scratch copy of its
    folder (rendering redraws figures; the committed ones are not touched by a check).
    Blocks that quote one of its sections take it from here (:func:`report_section`)."""
    results = root / "docs" / "reproduction" / "results.json"
    return _report(root, results.stat().st_mtime_ns)


@cache
def _report(root: Path, _mtime_ns: int) -> str:
    from sdql.reproduction import report

    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) / "reproduction"
        shutil.copytree(root / "docs" / "reproduction", folder)
        report.render(folder)
        return (folder / "report.md").read_text("utf-8")


def report_section(root: Path, heading: str, images: str = "") -> str:
    """The body of the report's section titled ``heading`` (any level), without its
    heading line, up to the next heading of the same or a higher level. ``images``
    prefixes its relative links (``"reproduction/"``: they resolve from ``docs/``)."""
    text = report(root)
    if images:  # every relative link: not a URL, an absolute path or an anchor
        text = re.sub(r"\]\((?![\w+.-]+:|[/#])", lambda _: f"]({images}", text)
    lines = text.splitlines()
    for i, line in enumerate(lines):
        level = len(line) - len(line.lstrip("#"))
        if level and line[level:].strip() == heading:
            body = []
            for later in lines[i + 1 :]:
                depth = len(later) - len(later.lstrip("#"))
                if depth and depth <= level and later[depth:].startswith(" "):
                    break
                body.append(later)
            return "\n".join(body).strip("\n")
    raise ValueError(f"the reproduction report has no section {heading!r}")


#: page -> its text rendered from the results under ``root``.
PAGES: dict[str, Callable[[Path], str]] = {
    "docs/adaptive-hold.md": lambda root: benchmark("adaptive_hold").render(
        stored(root, "docs/adaptive-hold.json")
    ),
    "docs/gym-twins.md": lambda root: benchmark("gym_twins").render(
        stored(root, "docs/gym-twins.json")
    ),
    "docs/layers.md": lambda root: benchmark("layers").render(stored(root, "docs/layers.json")),
    "docs/network-q.md": lambda root: benchmark("network_q").render(
        stored(root, "docs/network-q.json")
    ),
    "docs/network-holds.md": lambda root: benchmark("network_holds").render(
        stored(root, "docs/network-holds.json")
    ),
    "docs/reuse.md": lambda root: benchmark("reuse").render(stored(root, "docs/reuse.json")),
    "docs/vector-env.md": lambda root: benchmark("vector_env").render(
        stored(root, "docs/vector-env.json")
    ),
    "docs/workable-range.md": lambda root: benchmark("workable_range").page(
        stored(root, "docs/workable-range.json")
    ),
    "docs/mountaincar-20-seeds/workable-range.md": lambda root: benchmark("workable_range").page(
        stored(root, "docs/mountaincar-20-seeds/workable-range.json")
    ),
    "docs/reproduction/report.md": report,
}


def blocks() -> dict[str, Callable[[Path], str]]:
    """Every block renderer: ``BLOCKS`` of each benchmark module that has one."""
    found: dict[str, Callable[[Path], str]] = {}
    for path in sorted(BENCHMARKS.glob("*.py")):
        if path.stem == "docs":
            continue
        source = path.read_text("utf-8")
        if "\nBLOCKS" not in source:  # import only the modules that render blocks
            continue
        for name, render in benchmark(path.stem).BLOCKS.items():
            if name in found:
                raise ValueError(f"block {name!r} is rendered by two benchmarks")
            found[name] = render
    return found


def render_blocks(text: str, root: Path, where: str) -> str:
    """``text`` with every generated block rendered again from the results under ``root``."""
    renderers = blocks()

    def one(match: re.Match[str]) -> str:
        name = match["name"]
        if name not in renderers:
            raise ValueError(
                f"{where}: no renderer for block {name!r} (known: {sorted(renderers)})"
            )
        body = renderers[name](root).strip("\n")
        if "\n" in body:  # a table or paragraphs: the markers on lines of their own
            body = f"\n{body}\n"
        return match["open"] + body + match["close"]

    opened = text.count("<!-- generated:")
    if opened != len(BLOCK.findall(text)):
        raise ValueError(
            f"{where}: a '<!-- generated: NAME -->' without its '<!-- end generated -->'"
        )
    return BLOCK.sub(one, text)


def rendered(root: Path = ROOT) -> dict[str, str]:
    """Every generated doc under ``root`` as it should read: path -> text."""
    out = {page: render(root) for page, render in PAGES.items()}
    for path in HAND_WRITTEN:
        out[path] = render_blocks((root / path).read_text("utf-8"), root, path)
    return out


def stale(root: Path = ROOT) -> list[str]:
    """The generated docs under ``root`` whose committed text differs from a render."""
    return [
        path for path, text in rendered(root).items() if (root / path).read_text("utf-8") != text
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    args = parser.parse_args()
    if args.check:
        behind = stale()
        for path in behind:
            print(f"{path} is not current: run python benchmarks/docs.py", file=sys.stderr)
        return 1 if behind else 0
    for path, text in rendered().items():
        if (ROOT / path).read_text("utf-8") != text:
            (ROOT / path).write_text(text, "utf-8")
            print(f"rendered {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
