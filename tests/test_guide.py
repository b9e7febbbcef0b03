"""Every command of ``docs/your-own-system.md`` runs, as written, from a project root.

The guide's ```bash blocks are run in order in a scratch folder that holds the
``examples/`` folder (so the run folders they write land there, not in the checkout);
a block after a ``<!-- slow -->`` line runs only in the expensive suite.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "your-own-system.md"
BLOCK = re.compile(r"(<!-- slow -->\n)?```bash\n(.*?)```", re.S)


def blocks(slow: bool) -> list[str]:
    return [body for mark, body in BLOCK.findall(GUIDE.read_text("utf-8")) if bool(mark) == slow]


def test_the_guide_has_commands_of_both_kinds():
    assert len(blocks(slow=False)) >= 5 and len(blocks(slow=True)) >= 1
    # The names of the guide's reference table exist where it says they do.
    from sdql.envs import SampledDataEnv  # noqa: F401
    from sdql.learn import SDQL, GymSDQL  # noqa: F401
    from sdql.systems import PlantBase  # noqa: F401
    from sdql.tasks import (  # noqa: F401
        BOUNDARY,
        GOAL,
        RUNNING,
        TIMEOUT,
        Kind,
        TaskBase,
        register_system,
    )
    from sdql.tasks.kinds import lookup  # noqa: F401


def run_blocks(bodies: list[str], folder: Path) -> None:
    shutil.copytree(ROOT / "examples", folder / "examples")
    env = dict(os.environ)
    # `sdql` and `python` are the ones of the interpreter running the tests.
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)
    for body in bodies:
        for command in filter(None, (line.strip() for line in body.splitlines())):
            if command.startswith("python "):  # this interpreter, whatever it is called
                command = f"{sys.executable} {command[len('python ') :]}"
            result = subprocess.run(
                ["bash", "-c", command],
                cwd=folder,
                env=env,
                capture_output=True,
                text=True,
                timeout=3600,
            )
            assert result.returncode == 0, f"{command}\n{result.stdout}\n{result.stderr}"


def test_every_command_of_the_guide_runs(tmp_path):
    run_blocks(blocks(slow=False), tmp_path)


@pytest.mark.expensive
def test_every_slow_command_of_the_guide_runs(tmp_path):
    run_blocks(blocks(slow=True), tmp_path)


def test_the_guide_covers_every_rule_for_t_and_the_checks_of_user_code():
    # A first user found auto, adaptive, decision_cost and temporl only in the README,
    # and nothing on adapt, the index checks or failure limits.
    text = GUIDE.read_text("utf-8")
    for words in (
        'sdql.sample_times = "auto"',
        "sdql.sample_time_low",
        'sdql.selection = "adaptive"',
        "sdql.decision_cost",
        '"temporl"',
        "adapt=",
        "failure_limits",
        "n_uniforms = 1",
    ):
        assert words in text, words
