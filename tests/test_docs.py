"""The docs quote their measurements as rendered from the stored results, and nothing else.

``benchmarks/docs.py`` renders every generated page (a benchmark's page from its JSON,
the reproduction report from its ``results.json``) and every ``<!-- generated: NAME -->``
block of the hand-written docs. These tests fail when a doc was not rendered again
after its results changed, and when a measured number is typed outside a block.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _docs_tool():
    spec = importlib.util.spec_from_file_location(
        "_benchmarks_docs", ROOT / "benchmarks" / "docs.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


docs = _docs_tool()


def test_every_generated_page_and_block_is_current():
    behind = docs.stale()
    assert not behind, f"not rendered from their results: {behind}; run python benchmarks/docs.py"


def test_every_block_names_a_renderer_and_is_closed():
    renderers = docs.blocks()
    for path in docs.HAND_WRITTEN:
        text = (ROOT / path).read_text("utf-8")
        names = [m["name"] for m in docs.BLOCK.finditer(text)]
        assert text.count("<!-- generated:") == len(names), path
        assert set(names) <= set(renderers), (path, set(names) - set(renderers))


def _scratch_root(tmp_path: Path) -> Path:
    root = tmp_path / "root"
    shutil.copytree(ROOT / "docs", root / "docs")
    for path in docs.HAND_WRITTEN:
        if not (root / path).exists():
            shutil.copy(ROOT / path, root / path)
    return root


# A measured number: a percentage, a ratio ("161×", "0.62x"), or seconds on a line that
# says they were measured or taken. A "×" between two numbers is a product (a grid's
# bins), not a ratio.
MEASURED = re.compile(r"\d[\d,.]*\s?%|\d[\d,.]*\s?[×x](?!\s?\d)(?!\w)")
SECONDS = re.compile(r"\d[\d,.]*\s?(?:s|min|ms|µs)\b")
TIMED = re.compile(r"measured|took|takes|wall|about|machine", re.I)

#: Numbers in the hand-written docs that are not measurements: (doc, text on the line, why).
NOT_MEASURED = [
    ("README.md", "(default 3 × ", "a setting: the search's budget"),
    ("README.md", "its 95% interval", "a definition: the interval's level"),
    ("README.md", "5 × the episodes) varied", "a setting of the sensitivity study"),
    ("README.md", "(sized to about 0.3 s)", "a setting: the training chunk between checks"),
    ("README.md", "Gymnasium 1.x", "a version"),
    ("docs/your-own-system.md", "0.01 s by default", "a setting: learning.h"),
    ("docs/your-own-system.md", "to reach 95% greedy", "a setting: the success target"),
    ("docs/your-own-system.md", "middle 99% of what", "a setting of grid suggest"),
    ("docs/your-own-system.md", "slippery 4×4", "FrozenLake's map size"),
]


def _prose(text: str) -> str:
    """``text`` without generated blocks, fenced code and inline code (line numbers kept)."""
    blank = lambda m: "\n" * m[0].count("\n")  # noqa: E731
    text = docs.BLOCK.sub(blank, text)
    text = re.sub(r"```.*?```", blank, text, flags=re.S)
    return re.sub(r"`[^`\n]*`", "``", text)


@pytest.mark.parametrize("path", docs.HAND_WRITTEN)
def test_no_measured_number_outside_a_generated_block(path):
    allowed = [(text, why) for doc, text, why in NOT_MEASURED if doc == path]
    raw = (ROOT / path).read_text("utf-8").splitlines()
    found = []
    for number, line in enumerate(_prose((ROOT / path).read_text("utf-8")).splitlines(), 1):
        hits = MEASURED.findall(line) + (SECONDS.findall(line) if TIMED.search(line) else [])
        if hits and not any(text in raw[number - 1] for text, _ in allowed):
            found.append(f"{path}:{number}: {hits}: {line.strip()}")
    assert not found, "measured numbers typed outside a generated block:\n" + "\n".join(found)


#: A comparison word, and what a doc that uses it must also say once: its criterion.
CRITERIA = {
    "workable": re.compile(r"lower bound"),
    "neighbour": re.compile(r"\*?neighbour\*?\W{0,4}(when|: the cell|means)"),
    "bit for bit": re.compile(r"bit for bit \(every difference exactly 0\)|exactly 0"),
    "equal or better": re.compile(r"equal or better success \("),
}
EVERY_DOC = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("docs/**/*.md"))]


@pytest.mark.parametrize("path", EVERY_DOC)
def test_every_comparison_word_names_its_criterion(path):
    text = _prose((ROOT / path).read_text("utf-8")) + "".join(
        m["body"] for m in docs.BLOCK.finditer((ROOT / path).read_text("utf-8"))
    )
    used = [w for w in CRITERIA if re.search(rf"\b{w}\b", text)]
    missing = [w for w in used if not CRITERIA[w].search(text)]
    assert not missing, f"{path} uses {missing} without saying what they mean"


def _scratch_root(tmp_path: Path) -> Path:
    """A copy of the docs a render can change (the hand-written ones and every result)."""
    root = tmp_path / "root"
    shutil.copytree(ROOT / "docs", root / "docs")
    shutil.copy(ROOT / "README.md", root / "README.md")
    return root


def test_a_changed_result_leaves_every_doc_that_quotes_it_stale(tmp_path):
    root = _scratch_root(tmp_path)
    assert docs.stale(root) == []
    path = root / "docs" / "gym-twins.json"
    result = json.loads(path.read_text("utf-8"))
    for run in result["configs"]["cartpole-v1"]["runs"]:  # measured again, on a slower day
        run["wall_time_s"] *= 3
        run["env_steps_per_s"] /= 3
    path.write_text(json.dumps(result), "utf-8")
    # The page of the benchmark, and the guide's sentences that quote it.
    assert docs.stale(root) == ["docs/gym-twins.md", "docs/your-own-system.md"]
