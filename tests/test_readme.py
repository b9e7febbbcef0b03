"""The README's commands stay valid: every ``sdql`` line of its bash blocks parses, and
every config or scenario it names exists (running them all is the reproduction's job,
and the guide's commands are run by ``tests/test_guide.py``)."""

from __future__ import annotations

import re
import shlex
from importlib import resources
from pathlib import Path

import pytest

from sdql.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"```bash\n(.*?)```", re.S)


def commands() -> list[list[str]]:
    found = []
    for body in BLOCK.findall((ROOT / "README.md").read_text("utf-8")):
        for line in body.splitlines():
            words = shlex.split(line, comments=True)
            while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # VAR=value prefixes
                words = words[1:]
            if words and words[0] == "sdql":
                found.append(words[1:])
    return found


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
