"""The learners' signatures as type checkers see them (issue 36, item 5).

Each learner class carries its constructor's signature written out from the settings
schema by ``python -m sdql._signatures --write``. The default tests read the source and
build nothing (about 1.5 s with the imports): the blocks are current (a setting added
to the schema fails here until ``--write`` runs), each equals ``inspect.signature`` of
its class, and the names they use resolve where they stand. The expensive test runs
mypy on a user's script, as the issue's "done when" says: a misspelt argument is an
error and a correct script passes (cold, mypy reads all of sdql and its dependencies:
35-40 s on 2 cores; with the project's ``.mypy_cache`` warm from ``mypy sdql/``, 2 s).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import textwrap
from pathlib import Path
from typing import Any

import pytest

import sdql
from sdql import _signatures

ROOT = Path(__file__).resolve().parents[1]
LEARNERS = [pytest.param(module, name, id=name) for module, name in _signatures.LEARNERS]


def _stub(name: str, module: str) -> tuple[ast.FunctionDef, ast.If]:
    """The ``__init__`` type checkers read in class ``name``, and its ``if`` block."""
    source = Path(inspect.getfile(importlib.import_module(module))).read_text(encoding="utf-8")
    tree = ast.parse(textwrap.dedent(_signatures.current_block(source, name)))
    (block,) = tree.body
    assert isinstance(block, ast.If) and ast.unparse(block.test) == "TYPE_CHECKING"
    (init,) = block.body
    assert isinstance(init, ast.FunctionDef) and init.name == "__init__"
    return init, block


def _stub_parameters(init: ast.FunctionDef) -> list[tuple[str, Any, Any, str]]:
    """``(name, kind, default, annotation)`` of each parameter after ``self``."""
    args = init.args
    positional = [*args.posonlyargs, *args.args]
    defaults: list[Any] = [None] * (len(positional) - len(args.defaults)) + list(args.defaults)
    rows = [
        (a.arg, inspect.Parameter.POSITIONAL_OR_KEYWORD, d, a.annotation)
        for a, d in zip(positional, defaults, strict=True)
    ]
    rows += [
        (a.arg, inspect.Parameter.KEYWORD_ONLY, d, a.annotation)
        for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True)
    ]
    assert rows[0][0] == "self" and args.vararg is None and args.kwarg is None
    empty = inspect.Parameter.empty
    return [
        (
            name,
            kind,
            empty if default is None else ast.literal_eval(default),
            ast.unparse(annotation) if annotation is not None else empty,
        )
        for name, kind, default, annotation in rows[1:]
    ]


def test_the_blocks_are_current():
    stale = [str(path) for path, (old, new) in _signatures.updates().items() if old != new]
    assert not stale, f"stale signature blocks in {stale}: run {_signatures.COMMAND}"
    assert _signatures.main(["--check"]) == 0


@pytest.mark.parametrize(("module", "name"), LEARNERS)
def test_each_block_is_the_runtime_signature(module, name):
    cls = getattr(importlib.import_module(module), name)
    init, block = _stub(name, module)
    runtime = [
        (p.name, p.kind, p.default, _normal(p.annotation))
        for p in inspect.signature(cls).parameters.values()
    ]
    assert _stub_parameters(init) == runtime
    # Every setting of the class's groups is there (``grid`` as the class's own).
    schema = _signatures.settings.learner_settings(cls.settings_groups)
    assert set(schema) <= {p[0] for p in runtime}
    # At run time the class's constructor is the implementation the stub stands for.
    (bind,) = block.orelse
    assert ast.unparse(bind) == "__init__ = _init"
    assert cls.__init__.__wrapped__ is cls.__dict__["_init"]
    assert cls.__init__.__qualname__ == f"{name}.__init__"  # as help() shows it


def _normal(annotation: Any) -> Any:
    """An annotation string as ``ast.unparse`` writes it."""
    if annotation is inspect.Parameter.empty:
        return annotation
    return ast.unparse(ast.parse(annotation, mode="eval"))


@pytest.mark.parametrize(("module", "name"), LEARNERS)
def test_the_names_each_block_uses_are_imported_where_it_stands(module, name):
    # A name the module does not import is mypy's name-defined error in sdql itself.
    namespace = vars(importlib.import_module(module))
    init, _ = _stub(name, module)
    for arg in [*init.args.args, *init.args.kwonlyargs]:
        if arg.annotation is None:
            continue
        try:
            eval(ast.unparse(arg.annotation), dict(namespace))
        except NameError as error:
            pytest.fail(f"{module} must import {error.name}, for {name}'s signature ({arg.arg})")


def test_check_names_a_stale_block_and_write_mends_it(monkeypatch, capsys):
    module, name = _signatures.LEARNERS[0]
    cls = getattr(importlib.import_module(module), name)
    path = Path(inspect.getfile(cls))
    source = path.read_text(encoding="utf-8")
    misspelt = source.replace(
        "            alpha: float = 0.1,\n", "            alpah: float = 0.1,\n"
    )
    assert misspelt != source
    assert _signatures.regenerated(misspelt, cls) == _signatures.regenerated(source, cls)

    real = _signatures.block
    monkeypatch.setattr(_signatures, "block", lambda c, indent: real(c, indent) + "\n")
    assert _signatures.main(["--check"]) == 1
    assert f"{path}: a stale signature block" in capsys.readouterr().err
    assert path.read_text(encoding="utf-8") == source  # --check writes nothing


def test_every_learner_taking_the_schema_has_a_block():
    import pkgutil

    import sdql.learn
    from sdql.learn.base import SampledDataLearner

    for info in pkgutil.walk_packages(sdql.learn.__path__, "sdql.learn."):
        importlib.import_module(info.name)

    def every(cls: type) -> list[type]:
        return [c for s in cls.__subclasses__() for c in (s, *every(s))]

    decorated = {
        (c.__module__, c.__name__)
        for c in every(SampledDataLearner)
        if hasattr(c.__dict__.get("__init__"), "__signature__")  # settings.learner_signature
    }
    missing = sorted(decorated - set(_signatures.LEARNERS))
    assert not missing, (
        f"{missing} take the schema's settings but type checkers see **values: Any; "
        "see 'Adding a learner' in sdql._signatures"
    )


def test_missing_markers_are_named():
    with pytest.raises(ValueError, match=r"# BEGIN SDQL.__init__.*in the body of class SDQL"):
        _signatures.current_block("class SDQL:\n    pass\n", "SDQL")


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.1, "0.1"),
        ("exact", '"exact"'),
        ((0.01,), "(0.01,)"),
        ((256, 256), "(256, 256)"),
        (None, "None"),
        (True, "True"),
        (float("inf"), "..."),  # not a literal: the stub says only that there is a default
        (object(), "..."),
    ],
)
def test_defaults_are_written_as_the_formatter_keeps_them(value, text):
    assert _signatures.literal(value) == text


def test_the_top_level_exports_are_typed():
    # ``from sdql import SDQL`` goes through the package's __getattr__ at run time; a
    # type checker reads the TYPE_CHECKING imports instead, one for every export.
    tree = ast.parse((ROOT / "sdql" / "__init__.py").read_text(encoding="utf-8"))
    (block,) = [
        node
        for node in tree.body
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING"
    ]
    typed = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom)
        for alias in node.names:
            assert alias.asname == alias.name  # re-exported, by the typing convention
            typed[alias.name] = node.module
    assert typed == sdql._EXPORTS
    from sdql import SDQL, GymSDQL
    from sdql.learn.gym_loop import GymSDQL as gym_sdql
    from sdql.learn.sdql import SDQL as sdql_class

    assert (SDQL, GymSDQL) == (sdql_class, gym_sdql)


GOOD = """\
from typing import Any, assert_type

import gymnasium as gym

from sdql import SDQL, GymSDQL, NetworkSDQL, QGrid


def main(plant: Any, task: Any, grid: QGrid, env: gym.Env) -> None:
    learner = SDQL(plant, task, grid, alpha=0.1, sample_times=[0.02, 0.05], seed=1)
    assert_type(learner.learn(10), SDQL)
    assert_type(SDQL.load("run.npz"), SDQL)
    other = GymSDQL(env, None, inner_dt=0.02, success="truncated", epsilon=0.2)
    assert_type(other.learn(10, chunk=5), GymSDQL)
    assert_type(GymSDQL.load("run.npz", env=env), GymSDQL)
    network = NetworkSDQL(plant, task, grid, hidden=[64, 64], learning_rate=1e-3)
    assert_type(network.learn(1), NetworkSDQL)
"""

BAD = """\
from typing import Any

import gymnasium as gym

from sdql import SDQL, GymSDQL, NetworkSDQL, QGrid


def main(plant: Any, task: Any, grid: QGrid, env: gym.Env) -> None:
    SDQL(plant, task, grid, alpah=0.1)
    SDQL(plant, task, grid, gamma="0.9")
    GymSDQL(env, grid, sample_time=[0.02])
    NetworkSDQL(plant, task, grid, learning_rat=1e-3)
"""


@pytest.mark.expensive
def test_mypy_reports_a_misspelt_learner_argument(tmp_path, monkeypatch):
    from mypy import api

    good, bad = tmp_path / "good.py", tmp_path / "bad.py"
    good.write_text(GOOD, encoding="utf-8")
    bad.write_text(BAD, encoding="utf-8")
    # From the project's root, with its config and cache, as `mypy sdql/` runs; sdql is
    # found there (an editable install's import hook is invisible to mypy).
    monkeypatch.chdir(ROOT)
    out, err, _ = api.run([str(good), str(bad), "--config-file", str(ROOT / "pyproject.toml")])
    assert not err, err
    # Errors in sdql's own modules are `mypy sdql/`'s to report; these are the user's.
    errors = [line for line in out.splitlines() if ": error: " in line]
    assert not [line for line in errors if line.startswith(str(good))], out
    mine = "\n".join(line for line in errors if line.startswith(str(bad)))
    assert (
        f'{bad}:9: error: Unexpected keyword argument "alpah" for "SDQL"; did you mean "alpha"?'
        in mine
    )
    assert (
        f'{bad}:10: error: Argument "gamma" to "SDQL" has incompatible type "str"; expected "float"'
        in mine
    )
    assert f'{bad}:11: error: Unexpected keyword argument "sample_time" for "GymSDQL"' in mine
    assert f'{bad}:12: error: Unexpected keyword argument "learning_rat" for "NetworkSDQL"' in mine
    assert len(mine.splitlines()) == 4, mine
