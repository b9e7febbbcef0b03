"""The names a user imports from the top of the package, and what importing it costs."""

from __future__ import annotations

import subprocess
import sys

import sdql


def test_the_learners_and_their_parts_import_from_the_top():
    from sdql import SDQL as Learner
    from sdql import GymSDQL, QGrid, SampledDataVectorEnv, Workable
    from sdql.learn import SDQL
    from sdql.learn import GymSDQL as Gym

    assert Learner is SDQL and GymSDQL is Gym
    assert {"SDQL", "GymSDQL", "NetworkSDQL", "QGrid", "Workable"} <= set(sdql.__all__)
    assert QGrid and SampledDataVectorEnv and Workable
    assert "SDQL" in dir(sdql)


def test_a_name_sdql_does_not_have_is_an_attribute_error():
    try:
        sdql.NoSuchLearner  # noqa: B018
    except AttributeError as error:
        assert "no attribute 'NoSuchLearner'" in str(error)
    else:
        raise AssertionError("expected an AttributeError")


def test_importing_sdql_imports_no_learner_and_no_torch():
    code = "import sys, sdql; print('sdql.learn' in sys.modules, 'torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False", "False"]


def test_pettingzoo_is_an_extra_named_when_missing():
    # As on an install without the extra: the missions import, the world names its extra.
    code = (
        "import sys; sys.modules['pettingzoo'] = None\n"
        "import sdql.multiagent.mission, sdql.multiagent.supervisor\n"
        "try:\n    import sdql.multiagent.world\n"
        "except ModuleNotFoundError as e:\n    print(e)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == (
        'sdql.multiagent.world is a PettingZoo environment: python -m pip install "sdql[pettingzoo]"'
    )
