"""The Markdown docs point at what exists: links, anchors and the files and tests they cite.

Each doc (``README.md``, ``NOTES.md`` and every page under ``docs/``, the generated ones
included) is checked on its own, and a failure lists every broken item of that doc with
its line number:

- a relative link or image, ``[text](target)``, ``![alt](target)`` or a reference
  definition ``[label]: target``, names a file or folder of the checkout, relative to the
  doc's folder (``#anchor`` and ``?query`` stripped); an anchor into a Markdown file is
  the slug of one of its headings, by GitHub's rule. Links inside fenced code blocks and
  code spans are not links; ``http(s)://`` and ``mailto:`` ones are not checked.
- a ``tests/...`` path, wherever it is written (prose, code span, code block), exists,
  and so does every ``::name`` after it in that file; a bare ```test_...``` code span
  names a test of the test file its line cites, or of some file under ``tests/`` when the
  line cites none.
- a ``benchmarks/``, ``examples/`` or ``sdql/`` path in a code span or code block exists
  (a ``sdql/`` one only when it is a folder, ``sdql/learn/``, or a file with an
  extension: ``sdql/CartPole-v0`` is an environment id, and a dotted module path such as
  ``sdql.envs.twins.compare`` is not a path).
"""

from __future__ import annotations

import ast
import bisect
import difflib
import functools
import os
import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]


def doc_files(root: Path = ROOT) -> list[Path]:
    """The Markdown docs: the top-level pages and every page under ``docs/``."""
    return sorted([*root.glob("*.md"), *(root / "docs").rglob("*.md")])


# ------------------------------------------------------------------ reading a doc
FENCE = re.compile(r"^[ \t]*(`{3,}|~{3,})")
# A code span: a run of backticks, then the shortest text (within one paragraph) up to a
# run of as many.
CODE_SPAN = re.compile(r"(?<![`\\])(`+)(?!`)((?:(?!\n[ \t]*\n).)+?)(?<!`)\1(?!`)", re.S)


@dataclass(frozen=True)
class Doc:
    path: Path
    text: str
    lines: list[str]
    # 1-based numbers of the lines inside fenced code blocks, fence lines included.
    fenced: frozenset[int]
    # The text with fenced blocks and code spans blanked (same lines, same columns).
    prose: str
    # (line, content) of every code span.
    spans: list[tuple[int, str]]
    starts: list[int]  # offset of each line's first character

    def line_of(self, offset: int) -> int:
        return bisect.bisect_right(self.starts, offset)


def fenced_lines(lines: list[str]) -> frozenset[int]:
    inside: set[int] = set()
    fence = ""
    for number, line in enumerate(lines, 1):
        match = FENCE.match(line)
        if not fence:
            if match:
                fence = match[1]
                inside.add(number)
        else:
            inside.add(number)
            closing = match is not None and match[1][0] == fence[0] and len(match[1]) >= len(fence)
            if closing and not line.strip().strip(fence[0]):
                fence = ""
    return frozenset(inside)


def blank(text: str) -> str:
    """``text`` with every character but newlines replaced by a space."""
    return re.sub(r"[^\n]", " ", text)


@functools.cache
def read(path: Path) -> Doc:
    text = path.read_text("utf-8")
    lines = text.split("\n")
    fenced = fenced_lines(lines)
    unfenced = "\n".join(blank(line) if n in fenced else line for n, line in enumerate(lines, 1))
    starts = [0]
    for line in lines[:-1]:
        starts.append(starts[-1] + len(line) + 1)
    doc = Doc(path, text, lines, fenced, "", [], starts)
    spans = [(doc.line_of(m.start()), m[2]) for m in CODE_SPAN.finditer(unfenced)]
    prose = CODE_SPAN.sub(lambda m: blank(m[0]), unfenced)
    return Doc(path, text, lines, fenced, prose, spans, starts)


def rel(path: Path, root: Path = ROOT) -> str:
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return str(path)


# ------------------------------------------------------------------ headings and slugs
ATX = re.compile(r"^ {0,3}#{1,6}(?:[ \t]+(.*?))??(?:[ \t]+#+)?[ \t]*$")
SETEXT = re.compile(r"^ {0,3}(?:=+|-+)[ \t]*$")
HTML_ANCHOR = re.compile(r"<a\s[^>]*\b(?:name|id)\s*=\s*[\"']([^\"']+)[\"']", re.I)


def heading_text(raw: str) -> str:
    """The text GitHub renders for a heading's Markdown (what its slug is made from)."""
    out = []
    for match in re.finditer(r"(`+)(.+?)(?<!`)\1(?!`)|[^`]+|`+", raw):
        if match[1]:  # a code span: its content, as written
            content = match[2]
            if content.startswith(" ") and content.endswith(" ") and content.strip():
                content = content[1:-1]
            out.append(content)
            continue
        part = match[0]
        part = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", part)  # links and images: the text
        part = re.sub(r"\[([^\]]*)\]\[[^\]]*\]", r"\1", part)
        part = re.sub(r"<[^>]+>", "", part)  # HTML tags
        # Emphasis with underscores renders without them (snake_case does not).
        part = re.sub(r"(?<![^\W_])(_+)(?=\S)(.+?)(?<=\S)\1(?![^\W_])", r"\2", part)
        part = re.sub(r"\\([!-/:-@\[-`{-~])", r"\1", part)  # backslash escapes
        out.append(part)
    return "".join(out).strip()


def slug(text: str) -> str:
    """GitHub's anchor of a heading's text: lowercase; letters (any script), marks,
    digits, underscores, hyphens and spaces kept, everything else dropped; each space a
    hyphen."""
    kept = (
        c
        for c in text.lower()
        if c in " -_" or unicodedata.category(c)[0] in "LMN" or unicodedata.category(c) == "Pc"
    )
    return "".join(kept).replace(" ", "-")


def headings(path: Path) -> list[tuple[int, str]]:
    """(line, rendered text) of every ATX and setext heading outside code blocks."""
    doc = read(path)
    found = []
    for number, line in enumerate(doc.lines, 1):
        if number in doc.fenced:
            continue
        match = ATX.match(line)
        if match:
            found.append((number, heading_text(match[1] or "")))
            continue
        previous = doc.lines[number - 2] if number > 1 else ""
        if (
            SETEXT.match(line)
            and previous.strip()
            and number - 1 not in doc.fenced
            and not ATX.match(previous)
            and not re.match(r"^\s*([-*+>|]|\d+[.)])", previous)
        ):
            found.append((number - 1, heading_text(previous.strip())))
    return found


@functools.cache
def anchors(path: Path) -> frozenset[str]:
    """Every anchor a link may name in ``path``: its headings' slugs, a repeated slug
    numbered -1, -2, ... as GitHub does, and ``<a name|id="...">`` anchors."""
    occurrences: dict[str, int] = {}
    for _, text in headings(path):
        base = result = slug(text)
        while result in occurrences:
            occurrences[base] += 1
            result = f"{base}-{occurrences[base]}"
        occurrences[result] = 0
    return frozenset([*occurrences, *HTML_ANCHOR.findall(read(path).prose)])


# ------------------------------------------------------------------ links
# [text](target "title") and ![alt](target); the text may hold one level of brackets,
# the target one level of parentheses.
LINK = re.compile(
    r"!?\[(?P<text>(?:[^\[\]\\]|\\.|\[(?:[^\[\]\\]|\\.)*\])*)\]"
    r"\(\s*(?P<target><[^<>\n]*>|(?:[^\s()\\]|\\.|\((?:[^\s()\\]|\\.)*\))*)"
    r"(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^()]*\)))?\s*\)"
)
DEFINITION = re.compile(r"^ {0,3}\[(?P<text>[^\]]+)\]:[ \t]*(?P<target><[^<>\n]*>|\S+)", re.M)
EXTERNAL = re.compile(r"^(https?://|mailto:)", re.I)


def links(path: Path) -> list[tuple[int, str]]:
    """(line, target) of every link, image and reference definition outside code."""
    doc = read(path)
    found = [
        (doc.line_of(m.start("target")), m["target"])
        for pattern in (LINK, DEFINITION)
        for m in pattern.finditer(doc.prose)
    ]
    return sorted(found)


def link_problem(path: Path, target: str, root: Path = ROOT) -> str | None:
    """What is wrong with the link ``target`` written in ``path``, or None."""
    target = target.strip()
    if target.startswith("<") and target.endswith(">"):
        target = target[1:-1].strip()
    if EXTERNAL.match(target):
        return None
    if not target:
        return "an empty target"
    file_part, _, anchor = target.partition("#")
    file_part = unquote(file_part.partition("?")[0])
    if not file_part:
        file = path
    elif file_part.startswith("/"):  # GitHub reads /x as the repository's x
        file = root / file_part.lstrip("/")
    else:
        file = path.parent / file_part
    file = Path(os.path.normpath(file))
    if not file.is_relative_to(root):
        return f"{file_part} leads out of the repository"
    if not file.exists():
        return f"no file or folder {rel(file, root)}"
    anchor = unquote(anchor)
    if anchor and file.suffix.lower() == ".md" and file.is_file():
        known = anchors(file)
        if anchor not in known:
            close = difflib.get_close_matches(anchor.lower(), sorted(known), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join('#' + c for c in close)}?" if close else ""
            return f"no heading of {rel(file, root)} has the anchor #{anchor}{hint}"
    return None


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    return [
        f"{rel(path, root)}:{line}: ({target}) -> {problem}"
        for line, target in links(path)
        if (problem := link_problem(path, target, root)) is not None
    ]


# ------------------------------------------------------------------ cited paths and tests
TEST_PATH = re.compile(r"(?<![\w/.-])(tests/(?:[\w.-]+/)*[\w.-]*)((?:::[A-Za-z_]\w*)*)")
CODE_PATH = re.compile(r"(?<![\w/.-])((?:benchmarks|examples|sdql)/(?:[\w.-]+/)*[\w.-]*)")
BARE_TEST = re.compile(r"(test_\w+)(?:\[.*\])?(?:\(\))?")


@functools.cache
def defined_names(path: Path) -> frozenset[str]:
    """Every function and class a Python file defines (at any depth), and its module-level
    assignments (a test made by a factory)."""
    tree = ast.parse(path.read_text("utf-8"))
    names = {
        node.name
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
    }
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
    return frozenset(names)


def cited_tests(text: str) -> list[tuple[str, list[str]]]:
    """(path, [::names]) of every ``tests/...`` path in ``text``; a sentence's full stop
    is not part of the path."""
    return [(m[1].rstrip("."), m[2].split("::")[1:]) for m in TEST_PATH.finditer(text)]


def broken_citations(path: Path, root: Path = ROOT) -> list[str]:
    doc = read(path)
    where = rel(path, root)
    broken = []
    for number, line in enumerate(doc.lines, 1):
        for cited, names in cited_tests(line):
            file = root / cited
            if not file.exists():
                broken.append(f"{where}:{number}: {cited} does not exist")
            elif names and not (file.is_file() and file.suffix == ".py"):
                broken.append(f"{where}:{number}: {cited} is not a Python file, for ::{names[0]}")
            else:
                missing = [n for n in names if n not in defined_names(file)]
                broken.extend(
                    f"{where}:{number}: {cited} defines no {n} (cited as {cited}::{'::'.join(names)})"
                    for n in missing
                )
    every_test_file = sorted((root / "tests").rglob("*.py"))
    for number, content in doc.spans:
        match = BARE_TEST.fullmatch(content.strip())
        if match is None:
            continue
        name = match[1]
        beside = [root / p for p, _ in cited_tests(doc.lines[number - 1]) if p.endswith(".py")]
        beside = [f for f in beside if f.is_file()]
        files = beside or every_test_file
        if not any(name in defined_names(f) for f in files):
            places = ", ".join(rel(f, root) for f in beside) if beside else "any file of tests/"
            broken.append(f"{where}:{number}: `{name}` is not a test of {places}")
    code = [*doc.spans, *((n, doc.lines[n - 1]) for n in sorted(doc.fenced))]
    for number, content in sorted(code):
        for match in CODE_PATH.finditer(content):
            cited = match[1].rstrip(".")
            last = cited.rstrip("/").rsplit("/", 1)[-1]
            is_path = cited.endswith("/") or "." in last
            if cited.startswith("sdql/") and not is_path:
                continue  # an environment id such as sdql/CartPole-v0
            if not (root / cited).exists():
                broken.append(f"{where}:{number}: {cited} does not exist")
    return broken


# ------------------------------------------------------------------ the tests
DOCS = doc_files()
IDS = [rel(p) for p in DOCS]


def test_every_doc_is_checked():
    assert {"README.md", "NOTES.md", "docs/your-own-system.md"} <= set(IDS)
    assert any(name.count("/") >= 2 for name in IDS), "the pages in docs/*/ are checked too"
    generated = [p for p in DOCS if "Generated by" in "".join(read(p).lines[:5])]
    assert len(generated) >= 3, "the benchmark-generated pages are checked too"
    # The checks are not vacuous: the docs do link and cite.
    assert sum(len(links(p)) for p in DOCS) >= 50
    assert sum(len(cited_tests(read(p).text)) for p in DOCS) >= 3


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_every_link_of_a_doc_resolves(path):
    broken = broken_links(path)
    assert not broken, f"{len(broken)} broken link(s) in {rel(path)}:\n" + "\n".join(broken)


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_every_path_and_test_a_doc_cites_exists(path):
    broken = broken_citations(path)
    assert not broken, f"{len(broken)} broken citation(s) in {rel(path)}:\n" + "\n".join(broken)


# ------------------------------------------------------------------ the checker itself
@pytest.mark.parametrize(
    ("heading", "anchor"),
    [
        ("Choosing T", "choosing-t"),
        ("A hold chosen per state", "a-hold-chosen-per-state"),
        ("§2.4 planar-robot-coarse", "24-planar-robot-coarse"),
        ("Tables 4.7–4.12: dynamics learning", "tables-47412-dynamics-learning"),
        ("`cartpole-v1`", "cartpole-v1"),
        (
            "double-integrator: `examples/double_integrator.toml`",
            "double-integrator-examplesdouble_integratortoml",
        ),
        (
            "Robot SDQL picks a non-minimal T with ≈ 85% success (Table 3.4)",
            "robot-sdql-picks-a-non-minimal-t-with--85-success-table-34",
        ),
        (
            "Measurement noise: recovery error of τ, ω_n and ζ",
            "measurement-noise-recovery-error-of-τ-ω_n-and-ζ",
        ),
        ("What **`sdql allocate`** does", "what-sdql-allocate-does"),
        ("A [link](other.md) and _emphasis_ in snake_case", "a-link-and-emphasis-in-snake_case"),
        ("Dynamics learning (FODL, SODL)", "dynamics-learning-fodl-sodl"),
    ],
)
def test_slugs_follow_githubs_rule(heading, anchor):
    assert slug(heading_text(heading)) == anchor


def test_the_checker_reports_each_broken_item_and_nothing_else(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_a.py").write_text(
        "import pytest\n\n@pytest.mark.parametrize('x', [1])\ndef test_here(x):\n    pass\n"
    )
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "other.md").write_text("# Other page\n\n## Part one\n")
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "b.py").write_text("")
    page = tmp_path / "docs" / "page.md"
    page.write_text(
        "\n".join(
            [
                "# Title",  # 1
                "## Same",  # 2
                "## Same",  # 3
                "[ok](other.md#part-one) [ok](#same-1) ![ok](../tests/test_a.py) [ok](#title)",
                "[no file](missing.md) and [no anchor](other.md#part-two)",  # 5
                "[ok](https://example.com/x.md) [ok](mailto:a@b.c) [up](../../x.md)",  # 6
                "`[in code](missing.md)`",  # 7
                "```bash",  # 8
                "[in a block](missing.md) `benchmarks/nope.py`",  # 9: a block's path counts
                "```",  # 10
                "tests/test_a.py::test_here[1] and tests/test_a.py::test_gone, tests/none.py.",
                "`test_here` in `tests/test_a.py`; `test_elsewhere` here.",  # 12
                "`benchmarks/b.py` `examples/none.toml` `sdql/Some-v0` `sdql/none.py`",  # 13
                "[broken same-file](#nowhere)",  # 14
            ]
        )
    )
    assert broken_links(page, tmp_path) == [
        "docs/page.md:5: (missing.md) -> no file or folder docs/missing.md",
        "docs/page.md:5: (other.md#part-two) -> no heading of docs/other.md has the anchor "
        "#part-two; did you mean #part-one?",
        "docs/page.md:6: (../../x.md) -> ../../x.md leads out of the repository",
        "docs/page.md:14: (#nowhere) -> no heading of docs/page.md has the anchor #nowhere",
    ]
    assert broken_citations(page, tmp_path) == [
        "docs/page.md:11: tests/test_a.py defines no test_gone (cited as tests/test_a.py::test_gone)",
        "docs/page.md:11: tests/none.py does not exist",
        "docs/page.md:12: `test_elsewhere` is not a test of tests/test_a.py",
        "docs/page.md:9: benchmarks/nope.py does not exist",
        "docs/page.md:13: examples/none.toml does not exist",
        "docs/page.md:13: sdql/none.py does not exist",
    ]
