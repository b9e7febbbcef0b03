"""The search space of ``sdql tune``: ``--space KEY=SPEC`` and the defaults per learner.

A :class:`Dimension` is one searched value: a config key (``learning.alpha``), an
element of a list setting (``learning.grid.bins[1]``) or a part of an ε schedule
(``learning.epsilon.start``, ``.end``, ``.episodes``, ``.schedule``). A trial's values
become ``--set`` overrides (:func:`overrides_for`), only where they differ from the
config, so trial 0, the config's own values, is the config itself. Nothing here needs
Optuna but :meth:`Dimension.suggest`, which is handed an Optuna trial.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sdql import settings
from sdql.errors import ConfigError
from sdql.experiments import config as cfg
from sdql.experiments import toml_out
from sdql.experiments.sweep import split_values

#: What ``--space`` accepts, for messages.
FORMS = (
    "float:LOW:HIGH, log:LOW:HIGH (LOW > 0), int:LOW:HIGH, logint:LOW:HIGH (LOW >= 1), "
    "cat:V1,V2,... (TOML values) or fixed (not searched)"
)
#: The meta entries that must match for a tune folder to be continued.
_SCHEDULE_PARTS = ("schedule", "start", "end", "episodes")
_INDEX = re.compile(r"^(?P<key>.+)\[(?P<index>\d+)\]$")


@dataclass(frozen=True)
class Dimension:
    """One searched value: a config key and the values it may take.

    ``key`` is a config key (``learning.alpha``), an element of a list setting
    (``learning.grid.bins[1]``) or a part of an ε schedule (``learning.epsilon.start``).
    ``kind`` is ``float``, ``log``, ``int``, ``logint`` or ``cat`` (``choices`` are TOML
    texts). ``default`` is trial 0's value: the config's own.
    """

    key: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    choices: tuple[str, ...] = ()
    default: Any = None

    def spec(self) -> str:
        """The ``--space`` text of this dimension."""
        if self.kind == "cat":
            return "cat:" + ",".join(self.choices)
        return f"{self.kind}:{_number(self.low)}:{_number(self.high)}"

    def suggest(self, trial: Any) -> Any:
        """Optuna's suggestion for this dimension in ``trial`` (a cat's TOML text)."""
        if self.kind in ("float", "log"):
            return trial.suggest_float(self.key, self.low, self.high, log=self.kind == "log")
        if self.kind in ("int", "logint"):
            return trial.suggest_int(
                self.key, int(self.low), int(self.high), log=self.kind == "logint"
            )
        return trial.suggest_categorical(self.key, list(self.choices))

    def value(self, suggested: Any) -> Any:
        """The config value of a suggestion (a cat's text read as TOML)."""
        return _toml(self.key, suggested) if self.kind == "cat" else suggested

    def internal(self, value: Any) -> Any:
        """What Optuna stores for a config value (a cat's text)."""
        if self.kind != "cat":
            return value
        return next(text for text in self.choices if _toml(self.key, text) == value)

    def contains(self, value: Any) -> bool:
        if self.kind == "cat":
            return any(_toml(self.key, text) == value for text in self.choices)
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if self.kind in ("int", "logint") and value != int(value):
            return False
        return self.low <= value <= self.high


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def _toml(key: str, text: str) -> Any:
    return cfg.parse_override(f"{key}={text}")[1]


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def _around(key: str, kind: str, low: float, high: float, value: Any) -> Dimension:
    """A default dimension: ``[low, high]`` rounded, and widened to hold ``value``."""
    low, high = _round(low), _round(high)
    if kind in ("int", "logint"):
        low, high = math.floor(low), math.ceil(high)
    return Dimension(key, kind, min(low, value), max(high, value), default=value)


def default_space(config: dict[str, Any]) -> list[Dimension]:
    """The search space of a resolved config when no ``--space`` is given.

    - a Q table: ``learning.alpha`` log-uniform over a decade either side; ``learning.gamma``
      for a horizon 1/(1 − γ) between a third and three times the config's; ε's schedule
      (``learning.epsilon.start`` in [0, 1], ``.end`` in [0, 0.2], ``.episodes``
      log-uniform in [E/100, E], E = ``learning.episodes``; start = end is a constant ε);
      with a grid, its ``bins`` per dimension in [b/2, 2b] (at least 2) and ``learning.k``
      in [1, max(4, 2k)];
    - a ``[network]``: γ and ε as above, ``network.learning_rate`` log-uniform over a
      decade either side, ``network.batch_size`` among half, once and twice the config's,
      ``network.target_update`` log-uniform in [t/4, 4t].
    """
    learning = config["learning"]
    alpha, gamma = learning["alpha"], learning["gamma"]
    space: list[Dimension] = []
    network = config.get("network")
    if network is None:
        space.append(
            _around("learning.alpha", "log", max(alpha / 10, 1e-6), min(alpha * 10, 1.0), alpha)
        )
    horizon = 1.0 - gamma
    space.append(
        _around("learning.gamma", "float", max(1.0 - 3 * horizon, 0.0), 1.0 - horizon / 3, gamma)
    )
    space.extend(_schedule_space("learning.epsilon", learning["epsilon"], learning["episodes"]))
    if network is not None:
        rate, batch, target = (
            network["learning_rate"],
            network["batch_size"],
            network["target_update"],
        )
        space.append(_around("network.learning_rate", "log", rate / 10, rate * 10, rate))
        sizes = sorted({max(1, batch // 2), batch, 2 * batch})
        space.append(
            Dimension("network.batch_size", "cat", choices=tuple(map(str, sizes)), default=batch)
        )
        space.append(
            _around("network.target_update", "logint", max(1, target // 4), 4 * target, target)
        )
        return space
    grid = learning["grid"]
    if grid is not None:
        for i, bins in enumerate(grid["bins"]):
            space.append(
                _around(
                    f"learning.grid.bins[{i}]", "int", max(2, math.ceil(bins / 2)), 2 * bins, bins
                )
            )
        k = learning["k"]
        space.append(_around("learning.k", "int", 1, max(4, 2 * k), k))
    return space


def _schedule_space(key: str, value: Any, episodes: int) -> list[Dimension]:
    from sdql.learn.schedules import EpsilonSchedule

    schedule = EpsilonSchedule.parse(value, key)
    constant = schedule.schedule == "constant"
    span_low, span_high = max(1, episodes // 100), episodes
    start = _around(f"{key}.start", "float", 0.0, 1.0, schedule.start)
    # A constant ε is start = end; its span is unused, so trial 0 takes the range's low.
    end = _around(f"{key}.end", "float", 0.0, 0.2, schedule.start if constant else schedule.end)
    if constant:
        span = Dimension(f"{key}.episodes", "logint", span_low, span_high, default=span_low)
    else:
        span = _around(f"{key}.episodes", "logint", span_low, span_high, schedule.episodes)
    return [start, end, span]


def parse_spec(item: str) -> tuple[str, Dimension | None]:
    """``KEY=SPEC`` as (key, dimension), or (key, None) for ``fixed``; the dimension's
    default is filled in later. :class:`ConfigError` names the item and the forms."""

    def bad(problem: str) -> ConfigError:
        return ConfigError(f"--space {item}: {problem}; allowed: KEY={FORMS.replace(', ', ' | ')}")

    if "=" not in item:
        raise bad("takes KEY=SPEC")
    key, text = (part.strip() for part in item.split("=", 1))
    if not key or not all(_INDEX.sub(r"\g<key>", key).split(".")) or "." not in key:
        raise bad(f"the key must be section.key, got {key!r}")
    kind, _, rest = text.partition(":")
    if kind == "fixed" and not rest:
        return key, None
    if kind == "cat":
        choices = split_values(rest)
        if not rest or any(not c for c in choices):
            raise bad("cat needs one or more values")
        values = [toml_out.value(_toml(key, c)) for c in choices]
        if len(set(values)) != len(values):
            raise bad("cat lists a value twice")
        return key, Dimension(key, "cat", choices=tuple(choices))
    if kind not in ("float", "log", "int", "logint"):
        raise bad(f"unknown form {kind!r}")
    bounds = rest.split(":")
    if len(bounds) != 2:
        raise bad(f"{kind} takes LOW:HIGH")
    try:
        low, high = (float(b) if kind in ("float", "log") else int(b) for b in bounds)
    except ValueError:
        number = "numbers" if kind in ("float", "log") else "integers"
        raise bad(f"{kind} takes LOW:HIGH as {number}, got {rest!r}") from None
    if not (math.isfinite(low) and math.isfinite(high)) or low >= high:
        raise bad(f"LOW must be below HIGH, got {rest!r}")
    if (kind == "log" and low <= 0) or (kind == "logint" and low < 1):
        raise bad(f"{kind} needs LOW {'> 0' if kind == 'log' else '>= 1'}, got {bounds[0]}")
    return key, Dimension(key, kind, low, high)


def _overlap(a: str, b: str) -> bool:
    """Whether two keys name the same value or one holds the other."""
    return a == b or any(x.startswith(y + sep) for x, y in ((a, b), (b, a)) for sep in ".[")


def build_space(
    config: dict[str, Any], raw: dict[str, Any], items: Sequence[str]
) -> list[Dimension]:
    """The default space of ``config`` with the ``--space`` items applied, each checked:
    its key is a setting of the config, the config's value lies in it (trial 0 is the
    config), and the config resolves at every bound and choice."""
    space = default_space(config)
    seen: list[str] = []
    for item in items:
        key, dim = parse_spec(item)
        if any(_overlap(key, k) for k in seen):
            raise ConfigError(f"--space {key} overlaps another --space; give each key once")
        seen.append(key)
        kept = [d for d in space if not _overlap(d.key, key)]
        if dim is None and len(kept) == len(space):
            raise ConfigError(
                f"--space {item}: {key} is not searched by default; "
                f"the defaults: {', '.join(d.key for d in space)}"
            )
        space = kept
        if dim is None:
            continue
        value = base_value(config, key)
        if isinstance(value, list) and dim.kind != "cat":  # a range per element
            dims = [
                Dimension(f"{key}[{i}]", dim.kind, dim.low, dim.high, default=v)
                for i, v in enumerate(value)
            ]
        else:
            dims = [Dimension(key, dim.kind, dim.low, dim.high, dim.choices, value)]
        for d in dims:
            _check_dimension(item, d, config, raw)
        space.extend(dims)
    if not space:
        raise ConfigError("--space leaves nothing to search; search at least one key")
    return space


def _check_dimension(
    item: str, dim: Dimension, config: dict[str, Any], raw: dict[str, Any]
) -> None:
    if not dim.contains(dim.default):
        raise ConfigError(
            f"--space {item}: the config's {dim.key} = {toml_out.value(dim.default)} is "
            f"outside {dim.spec()}; trial 0 is the config itself, so include its value"
        )
    values = [_toml(dim.key, c) for c in dim.choices] if dim.kind == "cat" else [dim.low, dim.high]
    for value in values:
        if dim.kind in ("int", "logint"):
            value = int(value)
        try:
            cfg.resolve(cfg.apply_overrides(raw, overrides_for(config, [dim], {dim.key: value})))
        except ConfigError as error:
            raise ConfigError(f"--space {item}: at {toml_out.value(value)}, {error}") from None


def _split(key: str) -> tuple[str, int | None, str | None]:
    """(the config key, a list index or None, a schedule part or None)."""
    match = _INDEX.match(key)
    if match:
        return match["key"], int(match["index"]), None
    head, _, part = key.rpartition(".")
    if part in _SCHEDULE_PARTS and _is_schedule(head):
        return head, None, part
    return key, None, None


def _is_schedule(key: str) -> bool:
    section, _, name = key.partition(".")
    cls = settings.SECTIONS.get(section)
    spec = settings.settings(cls).get(name) if cls is not None else None
    return spec is not None and isinstance(spec.check, settings.Schedule)


def _lookup(config: dict[str, Any], key: str) -> Any:
    section = key.split(".")[0]
    if section in settings.SECTIONS and section not in config:
        raise ConfigError(f"--space {key}: {config['name']} has no [{section}] section")
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"--space {key}: {config['name']} has no setting {key}")
        node = node[part]
    return node


def _schedule_table(value: Any, key: str) -> dict[str, Any]:
    from sdql.learn.schedules import EpsilonSchedule

    s = EpsilonSchedule.parse(value, key)
    return {"schedule": s.schedule, "start": s.start, "end": s.end, "episodes": s.episodes}


def base_value(config: dict[str, Any], key: str) -> Any:
    """The resolved config's value at a dimension's key; :class:`ConfigError` if it has
    none (a section it lacks, or a setting it leaves out)."""
    head, index, part = _split(key)
    value = _lookup(config, head)
    if part is not None:
        return _schedule_table(value, head)[part]
    if index is not None:
        if not isinstance(value, list) or index >= len(value):
            raise ConfigError(f"--space {key}: {head} has no element {index}")
        return value[index]
    if value is None:
        raise ConfigError(f"--space {key}: the config leaves {key} out; set it with --set first")
    return value


def overrides_for(
    config: dict[str, Any], space: Sequence[Dimension], params: dict[str, Any]
) -> list[str]:
    """The ``--set`` overrides of a trial's values: only those that differ from the
    config (trial 0 has none). An ε schedule with start = end is the constant ε."""
    from sdql.learn.schedules import EpsilonSchedule

    lists: dict[str, list[Any]] = {}
    schedules: dict[str, dict[str, Any]] = {}
    plain: dict[str, Any] = {}
    for dim in space:
        head, index, part = _split(dim.key)
        value = params[dim.key]
        if part is not None:
            table = schedules.setdefault(head, _schedule_table(_lookup(config, head), head))
            table[part] = value
        elif index is not None:
            lists.setdefault(head, list(_lookup(config, head)))[index] = value
        else:
            plain[head] = value
    overrides = [f"{k}={toml_out.value(v)}" for k, v in plain.items() if v != _lookup(config, k)]
    overrides += [f"{k}={toml_out.value(v)}" for k, v in lists.items() if v != _lookup(config, k)]
    for key, table in schedules.items():
        if table["start"] == table["end"]:
            epsilon: Any = table["start"]
        else:
            epsilon = {**table, "schedule": "linear"} if table["schedule"] == "constant" else table
        if EpsilonSchedule.parse(epsilon, key) != EpsilonSchedule.parse(_lookup(config, key), key):
            overrides.append(f"{key}={toml_out.value(epsilon)}")
    return overrides
