"""Experiment configs: TOML files validated into a resolved config, then built.

A config has the sections ``[system]`` (plant parameters and ``kind``), ``[task]``,
``[learning]``, ``[sdql]``, ``[run]``, ``[evaluation]`` and, for dynamics learning,
``[dynamics]``; every setting, its default and its check is in :mod:`sdql.settings`.
Three steps, one module each:

- :mod:`.loading`: a shipped config by name or a TOML file, and ``--set`` overrides;
- :mod:`.validation`: :func:`resolve` checks every value and fills every default in
  (so the ``config.toml`` of a run folder states every choice), building nothing but
  the plant and task dataclasses; every problem is a :class:`ConfigError` naming the
  key and what is allowed;
- :mod:`.building`: :func:`build_learner`, the learner of a resolved config, built once.
"""

from sdql._io import parse_text
from sdql.errors import ConfigError
from sdql.experiments.config.building import (
    build_learner,
    build_plant_task,
    is_gymnasium,
    learner_arguments,
    make_env,
    stated,
    unstated,
)
from sdql.experiments.config.loading import (
    annotated_text,
    apply_overrides,
    builtin_names,
    builtin_text,
    load,
    load_raw,
    parse_override,
)
from sdql.experiments.config.validation import expand_sample_times, resolve
from sdql.settings import AUTO, MAX_SAMPLE_TIMES

__all__ = [
    "AUTO",
    "MAX_SAMPLE_TIMES",
    "ConfigError",
    "annotated_text",
    "apply_overrides",
    "build_learner",
    "build_plant_task",
    "builtin_names",
    "builtin_text",
    "expand_sample_times",
    "is_gymnasium",
    "learner_arguments",
    "load",
    "load_raw",
    "make_env",
    "parse_override",
    "parse_text",
    "resolve",
    "stated",
    "unstated",
]
