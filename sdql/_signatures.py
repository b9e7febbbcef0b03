"""The learners' constructor signatures as type checkers read them, generated from the schema.

At run time a learner's keyword arguments come from :mod:`sdql.settings`
(:func:`~sdql.settings.learner_signature` binds them and ``inspect.signature`` lists
them). A type checker or an IDE reads the source instead, so each learner class also
carries the same signature written out, between two marker comments::

    # BEGIN SDQL.__init__: generated from sdql.settings by `python -m sdql._signatures --write`
    if TYPE_CHECKING:

        def __init__(self, plant: Any, ..., *, alpha: float = 0.1, ...) -> None: ...

    else:
        __init__ = _init
    # END SDQL.__init__

The constructor's body is the method ``_init`` above the block, which type checkers
check as any method. The ``if``/``else`` is the one form mypy and Pyright read alike:
mypy takes the first of two definitions of a name and Pyright the last, and a body in
the ``else`` branch alone would go unchecked (and its attributes unknown to both).

Commands::

    python -m sdql._signatures --write   # rewrite every block from the schema
    python -m sdql._signatures --check   # exit 1 and name the stale files

``tests/test_signatures.py`` checks that the blocks are current and that each equals
``inspect.signature`` of its class: a setting added to the schema is a stale block
until ``--write`` runs.

Adding a learner (a class under :func:`~sdql.settings.learner_signature`): rename its
``def __init__`` to ``def _init``, copy another learner's block below it with the class
name in both markers changed (the block binds ``__init__`` at run time, so the class
imports before the generator has run), add ``(module, class)`` to :data:`LEARNERS`, and
run ``--write``.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sdql import settings

#: ``(module, class)`` of every learner whose constructor takes the schema's settings.
LEARNERS: tuple[tuple[str, str], ...] = (
    ("sdql.learn.sdql", "SDQL"),
    ("sdql.learn.gym_loop", "GymSDQL"),
    ("sdql.learn.network.learner", "NetworkSDQL"),
    ("sdql.learn.network.gym_learner", "GymNetworkSDQL"),
)

COMMAND = "python -m sdql._signatures --write"


def begin_marker(name: str) -> str:
    return f"# BEGIN {name}.__init__: generated from sdql.settings by `{COMMAND}`"


def end_marker(name: str) -> str:
    return f"# END {name}.__init__"


def learner(module: str, name: str) -> type:
    cls: type = getattr(importlib.import_module(module), name)
    return cls


def implementation(cls: type) -> Any:
    """The constructor's own function (``_init``), under the schema's wrapper."""
    return cls.__dict__["__init__"].__wrapped__


def literal(value: Any) -> str:
    """``value`` as source the formatter keeps (double quotes), or ``...`` when it is not
    a literal that reads back equal."""
    text = repr(value)
    if isinstance(value, str) and text.startswith("'") and '"' not in value:
        text = '"' + text[1:-1].replace("\\'", "'") + '"'  # the formatter's quotes
    elif isinstance(value, tuple):
        items = [literal(v) for v in value]
        text = f"({items[0]},)" if len(items) == 1 else f"({', '.join(items)})"
    try:
        same = ast.literal_eval(text) == value and type(ast.literal_eval(text)) is type(value)
    except (ValueError, SyntaxError):
        same = False
    return text if same else "..."


def parameters(cls: type) -> list[inspect.Parameter]:
    """The constructor's parameters for the type checker: the implementation's own (its
    ``**values`` left out), then every plain argument of the class's schema groups not
    already among them, keyword-only, with its default and annotation."""
    own = [
        p
        for p in inspect.signature(implementation(cls)).parameters.values()
        if p.kind is not inspect.Parameter.VAR_KEYWORD
    ]
    taken = {p.name for p in own}
    specs = settings.learner_settings(tuple(cls.settings_groups))  # type: ignore[attr-defined]
    extra = [
        inspect.Parameter(
            argument,
            inspect.Parameter.KEYWORD_ONLY,
            default=settings.argument_default(spec),
            annotation=spec.annotation,
        )
        for argument, spec in specs.items()
        if argument not in taken
    ]
    return [*own, *extra]


def _parameter_line(p: inspect.Parameter) -> str:
    text = p.name
    if p.annotation is not inspect.Parameter.empty:
        # A string under ``from __future__ import annotations``: the source as written.
        annotation = p.annotation
        text += f": {annotation if isinstance(annotation, str) else inspect.formatannotation(annotation)}"
    if p.default is not inspect.Parameter.empty:
        text += f" = {literal(p.default)}"
    return text


def block(cls: type, indent: str = "    ") -> str:
    """The generated lines of ``cls``'s class body, markers included (each line ends in a
    newline)."""
    lines = [begin_marker(cls.__name__), "if TYPE_CHECKING:", "", "    def __init__("]
    star = False
    for p in parameters(cls):
        if p.kind is inspect.Parameter.KEYWORD_ONLY and not star:
            lines.append("        *,")
            star = True
        lines.append(f"        {_parameter_line(p)},")
    lines += [
        "    ) -> None: ...",
        "",
        "else:",
        f"    __init__ = {implementation(cls).__name__}",
        end_marker(cls.__name__),
    ]
    return "".join(f"{indent}{line}\n" if line else "\n" for line in lines)


def _span(lines: list[str], name: str) -> tuple[int, int]:
    """The indices of class ``name``'s two marker lines."""
    begin = [i for i, line in enumerate(lines) if line.strip() == begin_marker(name)]
    end = [i for i, line in enumerate(lines) if line.strip() == end_marker(name)]
    if len(begin) != 1 or len(end) != 1 or end[0] < begin[0]:
        raise ValueError(
            f"expected one line '{begin_marker(name)}' and, below it, one line "
            f"'{end_marker(name)}' in the body of class {name}"
        )
    return begin[0], end[0]


def current_block(source: str, name: str) -> str:
    """Class ``name``'s block in ``source``, its marker lines included."""
    lines = source.splitlines(keepends=True)
    begin, end = _span(lines, name)
    return "".join(lines[begin : end + 1])


def regenerated(source: str, cls: type) -> str:
    """``source`` with ``cls``'s block generated afresh, at the indent of its markers."""
    lines = source.splitlines(keepends=True)
    begin, end = _span(lines, cls.__name__)
    indent = lines[begin][: len(lines[begin]) - len(lines[begin].lstrip())]
    return "".join([*lines[:begin], block(cls, indent), *lines[end + 1 :]])


def updates() -> dict[Path, tuple[str, str]]:
    """``{file: (its text, its text with every block generated afresh)}``."""
    out: dict[Path, tuple[str, str]] = {}
    for module, name in LEARNERS:
        cls = learner(module, name)
        path = Path(inspect.getfile(cls))
        current, updated = out.get(path, (path.read_text(encoding="utf-8"),) * 2)
        out[path] = (current, regenerated(updated, cls))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sdql._signatures",
        description="Write or check the learners' constructor signatures for type checkers, "
        "generated from sdql.settings.",
    )
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--write", action="store_true", help="rewrite the stale blocks")
    what.add_argument("--check", action="store_true", help="exit 1 if a block is stale")
    args = parser.parse_args(argv)
    stale = {path: new for path, (old, new) in updates().items() if old != new}
    for path, new in stale.items():
        if args.write:
            path.write_text(new, encoding="utf-8")
            print(f"wrote {path}")
        else:
            print(f"{path}: a stale signature block; run {COMMAND}", file=sys.stderr)
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
