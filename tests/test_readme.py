"""The README's commands stay valid: every ``sdql`` line of its bash blocks parses and
names a config or scenario that exists, and the lines run.

The quick lines (``list``, ``config show``, ``grid suggest``, ``cache info``,
``cache clear`` and ``--help``-like ones) run in the default suite; every line of every
bash block runs, in order and as written, in the expensive one. Both run in a scratch
folder holding copies of ``examples/`` and ``docs/``, as ``tests/test_guide.py`` runs the
guide (``sdql reproduce --render-only --out docs/reproduction`` re-renders the copy, and
the run folders land in the scratch folder, not in the checkout). ``sdql cache clear``
only ever clears a fresh, empty ``NUMBA_CACHE_DIR``, never the developer's cache.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from importlib import resources
from pathlib import Path

import pytest

from sdql.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BLOCK = re.compile(r"```bash\n(.*?)```", re.S)

#: README lines the expensive test does not run, and why: each acts on this interpreter
#: or on the checkout rather than showing the tool. Any other line that is not an
#: ``sdql`` command fails ``test_every_readme_command_is_run_or_says_why_not``.
NOT_RUN = {
    r"python -m pip install\b": "installs into this interpreter, over the editable install",
    r"python -m pytest\b": "the test suite itself, from inside the test suite",
}

#: Subcommands that are quick by nature, run by the default suite.
QUICK = {
    ("list", None),
    ("config", "show"),
    ("grid", "suggest"),
    ("cache", "info"),
    ("cache", "clear"),
}
HELP = {"-h", "--help", "--version"}


def readme_lines() -> list[tuple[int, str]]:
    """(line number, command) of every command line of the README's bash blocks."""
    text = README.read_text("utf-8")
    found = []
    for block in BLOCK.finditer(text):
        first = text.count("\n", 0, block.start(1)) + 1
        for offset, line in enumerate(block[1].splitlines()):
            if line.strip() and not line.strip().startswith("#"):
                found.append((first + offset, line.strip()))
    return found


def sdql_argv(line: str) -> list[str] | None:
    """The arguments of an ``sdql`` command line (after ``VAR=value`` prefixes), else None."""
    words = shlex.split(line, comments=True)
    while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # VAR=value prefixes
        words = words[1:]
    return words[1:] if words and words[0] == "sdql" else None


def commands() -> list[list[str]]:
    return [argv for _, line in readme_lines() if (argv := sdql_argv(line)) is not None]


def subcommand(argv: list[str]) -> tuple[str, str | None]:
    """(``train``, None), (``cache``, ``clear``), ...: what an ``sdql`` command does."""
    args = build_parser().parse_args(argv)
    return args.command, getattr(args, f"{args.command}_command", None)


def is_quick(argv: list[str]) -> bool:
    return bool(HELP & set(argv)) or subcommand(argv) in QUICK


def test_the_readme_shows_sdql_commands():
    assert len(commands()) >= 20


@pytest.mark.parametrize("argv", commands(), ids=lambda argv: " ".join(argv)[:60])
def test_a_readme_command_parses_and_names_what_exists(argv):
    args = build_parser().parse_args(argv)
    name = getattr(args, "config", None) or getattr(args, "scenario", None)
    if name is None or args.command in ("evaluate",):
        return
    shipped = {
        p.name.removesuffix(".toml")
        for folder in (
            resources.files("sdql.experiments") / "configs",
            resources.files("sdql.multiagent") / "scenarios",
        )
        for p in folder.iterdir()
    }
    assert name in shipped or (ROOT / name).is_file(), f"{name} is neither shipped nor a file"


def test_every_readme_command_is_run_or_says_why_not():
    unplaced = [
        f"README.md:{number}: {line}"
        for number, line in readme_lines()
        if sdql_argv(line) is None and not any(re.match(p, line) for p in NOT_RUN)
    ]
    assert not unplaced, "neither an sdql command nor in NOT_RUN:\n" + "\n".join(unplaced)


def default_run_folder(args) -> str:
    """Where ``sdql train`` puts a run without ``--out``: ``runs/NAME-seedSEED``
    (``runner.default_out``), read from the raw config so a plant module of one's own
    need not be imported."""
    from sdql import settings
    from sdql.experiments.config.loading import apply_overrides, load_raw

    name = str(ROOT / args.config) if (ROOT / args.config).is_file() else args.config
    raw = apply_overrides(load_raw(name), list(args.overrides))
    seed = raw.get("run", {}).get("seed", settings.defaults(settings.Run)["seed"])
    seed = seed if args.seed is None else args.seed
    return f"runs/{raw.get('name', 'experiment')}-seed{seed}"


def test_the_readme_commands_in_order_find_the_run_folders_they_need():
    # The expensive test runs the lines in order in one folder: a train into a folder an
    # earlier line filled is refused ("already holds a run") unless it resumes, and an
    # evaluate or a resume needs an earlier train into its folder.
    filled: dict[str, int] = {}
    problems = []
    for number, line in readme_lines():
        argv = sdql_argv(line)
        if argv is None or HELP & set(argv):
            continue
        args = build_parser().parse_args(argv)
        if args.command == "train":
            out = Path(args.out).as_posix() if args.out else default_run_folder(args)
            if args.resume and out not in filled:
                problems.append(f"README.md:{number}: resumes {out}, which no earlier line trains")
            elif not args.resume and out in filled:
                problems.append(
                    f"README.md:{number}: trains into {out}, which line {filled[out]} filled: "
                    "refused, 'already holds a run' (give it an --out of its own)"
                )
            filled.setdefault(out, number)
        elif args.command == "evaluate" and Path(args.run_dir).as_posix() not in filled:
            problems.append(
                f"README.md:{number}: evaluates {args.run_dir}, which no earlier line trains"
            )
    assert not problems, "\n".join(problems)


def scratch(folder: Path) -> Path:
    """A project-root-like folder: copies of ``examples/`` and ``docs/``."""
    shutil.copytree(ROOT / "examples", folder / "examples")
    shutil.copytree(ROOT / "docs", folder / "docs")
    return folder


def run_lines(lines: list[tuple[int, str]], folder: Path, timeout: float) -> None:
    env = dict(os.environ)
    # `sdql` and `python` are the ones of the interpreter running the tests.
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)
    for number, command in lines:
        argv = sdql_argv(command)
        line_env = env
        if argv is not None and not HELP & set(argv) and subcommand(argv) == ("cache", "clear"):
            # Only ever a fresh, empty cache: never the developer's compiled code.
            assert "NUMBA_CACHE_DIR" not in command, f"README.md:{number} names its own cache"
            fresh = tempfile.mkdtemp(prefix="numba-cache-", dir=folder)
            line_env = {**env, "NUMBA_CACHE_DIR": fresh}
        if command.startswith("python "):  # this interpreter, whatever it is called
            command = f"{sys.executable} {command[len('python ') :]}"
        result = subprocess.run(
            ["bash", "-c", command],
            cwd=folder,
            env=line_env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        assert result.returncode == 0, (
            f"README.md:{number}: {command}\nexit status {result.returncode}\n"
            f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
        )


def test_the_quick_readme_commands_run(tmp_path):
    quick = [
        (number, line)
        for number, line in readme_lines()
        if (argv := sdql_argv(line)) is not None and is_quick(argv)
    ]
    assert len(quick) >= 3, quick
    run_lines(quick, scratch(tmp_path), timeout=300)


@pytest.mark.expensive
def test_every_readme_command_runs_in_order(tmp_path):
    lines = [
        (number, line)
        for number, line in readme_lines()
        if not any(re.match(p, line) for p in NOT_RUN)
    ]
    run_lines(lines, scratch(tmp_path), timeout=7200)


def test_the_readme_python_example_runs(tmp_path):
    """The README's ```python block, as written, in a scratch folder."""
    import subprocess
    import sys

    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text("utf-8"), re.S)
    assert blocks, "the README shows no Python"
    for code in blocks:
        done = subprocess.run(
            [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, done.stderr[-2000:]
