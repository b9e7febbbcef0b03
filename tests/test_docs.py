"""The docs quote their measurements as rendered from the stored results, and nothing else.

``benchmarks/docs.py`` renders every generated page (a benchmark's page from its JSON,
the reproduction report from its ``results.json``) and every ``<!-- generated: NAME -->``
block of the hand-written docs. These tests fail when a doc was not rendered again
after its results changed, and when a measured number is typed outside a block.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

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
