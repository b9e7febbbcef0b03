"""The settings schema: every setting of a config, written once.

One frozen dataclass per config section (:class:`Learning`, :class:`SDQLSection`,
:class:`DynamicsSection`, :class:`Run`, :class:`EvaluationSection`, and
:class:`GymnasiumSystem` / :class:`GymnasiumTask` for ``system.kind = "gymnasium"``; a
built-in plant's ``[system]`` and ``[task]`` are its plant and task dataclasses). Each
field is a :func:`setting`: its default, its check (type and allowed range or values),
its unit, one line of help, and the learner argument it feeds, if any. From it come:

- config validation (:func:`check_section`), messages naming the config key;
- the comments of ``sdql config show`` (:func:`describe`);
- the learners' keyword arguments, defaults and checks (:func:`learner_signature`,
  :func:`check_arguments`), messages naming the argument;
- what a learner saves (every argument, see ``SampledDataLearner.get_params``);
- the mapping between config keys and argument names (:func:`config_key`), so a check
  is written once and told which name to use, never rewritten afterwards.

Adding a setting (the recipe):

1. One field in its section's dataclass below::

       q_init: float = setting(0.0, Real(), "initial value of every Q entry",
                               argument="q_init", annotation="float")

   ``check`` is one of the checks below (or a new one with ``__call__(name, value)``
   and ``describe()``); ``unit=`` if it has one; ``argument=`` the learner argument it
   feeds (``None`` for a setting only the runner reads), ``"selection.<field>"`` or
   ``"grid.<field>"`` for a field of the Workable or QGrid the config builds, and
   ``learners=`` COMMON (every learner), COMPILED (SDQL) or GYM (GymSDQL).
2. Its user: declare ``q_init: float`` on the learner class that reads it (for the
   type checker) and use ``self.q_init``; a Workable or QGrid field is added to that
   dataclass.
3. ``python -m sdql._signatures --write``: the learners' constructor signatures that
   type checkers and IDEs read, written out from this schema (``tests/test_signatures.py``
   fails while one is stale).

Nothing else: the config default and validation, ``sdql config show``, the signatures
of the learners of its group, their checks and messages (by argument or by config
key), ``get_params`` and so the checkpoint, and the config-key mapping follow.
"""

# setting() returns a dataclasses.field (with its Setting in the metadata), which is
# what RUF009 cannot see.
# ruff: noqa: RUF009
from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from sdql import _validate
from sdql.envs.success import RULES as SUCCESS_RULES
from sdql.integrate import DEFAULT_STEP
from sdql.tasks.shaping import SHAPING_FORMS, SHAPINGS

#: Default memory budget of a Q table (float64 entries over all sample times), in bytes.
DEFAULT_MEMORY_BUDGET = 2 * 1024**3

#: How the candidates enter the k-NN estimate (``sdql.share``).
SHARES = ("none", "knn")
#: The return R of an episode in the V_T update, in the order of their compiled codes.
VALUE_RETURNS = ("average", "total", "per_second")
#: How the plant is held over a sample time during training (``learning.hold``).
HOLDS = ("exact", "rounded")
#: Which T a learner reports (``sdql.selection``; see :mod:`sdql.learn.selection`), or,
#: for the last two, that it chooses the hold per state among the candidates.
SELECTIONS = ("value", "workable", "adaptive", "temporl")
#: Most candidate sample times a config may list (each is a whole Q-table slice).
MAX_SAMPLE_TIMES = 100_000
_MIB = 1024**2

#: Learner groups: which learners take a setting as an argument.
COMMON, COMPILED, GYM, NETWORK = "common", "compiled", "gym", "network"


# ----------------------------------------------------------------------- checks
# A check is called as check(name, value) and returns the value (a range table of
# sample times comes back expanded); ``name`` is the config key or the argument name,
# whichever the caller's audience knows.
@dataclass(frozen=True)
class Real:
    """A finite real number in an interval."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def __call__(self, name: str, value: Any) -> Any:
        if self.low == 0.0 and self.low_open and self.high == math.inf:
            _validate.positive(name, value)
        elif self.low == 0.0 and self.high == math.inf:
            _validate.non_negative(name, value)
        elif self.low == -math.inf and self.high == math.inf:
            _validate.finite(name, value)
        else:
            _validate.in_range(
                name, value, self.low, self.high, low_open=self.low_open, high_open=self.high_open
            )
        return value

    def describe(self) -> str:
        if self.low == 0.0 and self.low_open and self.high == math.inf:
            return "> 0"
        if self.low == 0.0 and self.high == math.inf:
            return ">= 0"
        if self.low == -math.inf and self.high == math.inf:
            return "finite"
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"in {left}{self.low:g}, {self.high:g}{right}"


@dataclass(frozen=True)
class Integer:
    """An integer >= ``minimum``."""

    minimum: int = 1

    def __call__(self, name: str, value: Any) -> Any:
        _validate.positive_int(name, value, minimum=self.minimum)
        return value

    def describe(self) -> str:
        return f"integer >= {self.minimum}"


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of values."""

    choices: tuple[Any, ...]

    def __call__(self, name: str, value: Any) -> Any:
        return _validate.one_of(name, value, self.choices)

    def describe(self) -> str:
        return "one of " + ", ".join(repr(c) for c in self.choices)


@dataclass(frozen=True)
class OfType:
    """A value of one Python type, ``what`` saying it in words."""

    kind: type
    what: str

    def __call__(self, name: str, value: Any) -> Any:
        if not isinstance(value, self.kind):
            raise ValueError(f"{name} must be {self.what}, got {value!r}")
        return value

    def describe(self) -> str:
        return self.what


BOOLEAN = OfType(bool, "true or false")
TEXT = OfType(str, "a string")


@dataclass(frozen=True)
class Optional:
    """``None`` (left out of a config), or what ``inner`` allows."""

    inner: Any
    absent: str = "left out"

    def __call__(self, name: str, value: Any) -> Any:
        return None if value is None else self.inner(name, value)

    def describe(self) -> str:
        if self.absent == "required":
            return f"{self.inner.describe()} (required)"
        return f"{self.inner.describe()}, or {self.absent}"


@dataclass(frozen=True)
class Schedule:
    """ε: a number in [0, 1] or a schedule table (see :class:`EpsilonSchedule`)."""

    def __call__(self, name: str, value: Any) -> Any:
        # Imported here: sdql.learn's package imports the learners, which import this.
        from sdql.learn.schedules import EpsilonSchedule

        EpsilonSchedule.parse(value, name)
        return value

    def describe(self) -> str:
        return "in [0, 1], or { schedule, start, end, episodes }"


@dataclass(frozen=True)
class Seconds:
    """A non-empty list of distinct sample times > 0, or ``{start, stop, step}``."""

    def __call__(self, name: str, value: Any) -> Any:
        if value == AUTO:  # a config's continuous search, resolved when it is built
            return value
        return expand_sample_times(name, value)

    def describe(self) -> str:
        return 'a list of distinct values > 0, { start, stop, step }, or "auto"'


#: ``sdql.sample_times`` of the continuous search (``sdql.selection = "workable"``), and
#: ``sdql.decision_cost`` of the decision-cost search (``sdql.selection = "adaptive"``).
AUTO = "auto"


@dataclass(frozen=True)
class Cost:
    """A decision cost >= 0, or ``"auto"`` (its search; in the Python API also its
    settings, an ``AutoCost`` or the table a checkpoint saved of one)."""

    def __call__(self, name: str, value: Any) -> Any:
        if value == AUTO:
            return value
        if isinstance(value, dict) or hasattr(value, "to_config"):
            return value  # the search's settings, checked by their own class (AutoCost)
        try:
            _validate.non_negative(name, value)
        except ValueError:
            raise ValueError(f'{name} must be a number >= 0 or "auto", got {value!r}') from None
        return value

    def describe(self) -> str:
        return '>= 0, or "auto"'


@dataclass(frozen=True)
class Values:
    """A list (possibly empty) of values each allowed by ``each``."""

    each: Any
    what: str = "values"

    def __call__(self, name: str, value: Any) -> Any:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{name} must be {self.describe()}, got {value!r}")
        for i, item in enumerate(value):
            self.each(f"{name}[{i}]", item)
        return value

    def describe(self) -> str:
        return f"a list of {self.what} {self.each.describe()}"


@dataclass(frozen=True)
class Table:
    """A TOML table (its keys are checked by whoever reads it)."""

    what: str = "a table"

    def __call__(self, name: str, value: Any) -> Any:
        if not isinstance(value, dict):
            raise ValueError(f"{name} must be {self.what}, got {value!r}")
        return value

    def describe(self) -> str:
        return self.what


@dataclass(frozen=True)
class Anything:
    """Checked where it is used (a composite read by its own builder)."""

    what: str

    def __call__(self, name: str, value: Any) -> Any:
        return value

    def describe(self) -> str:
        return self.what


def expand_sample_times(name: str, value: Any) -> list[float]:
    """A list of T, or ``{start, stop, step}`` expanded inclusively and rounded to 1e-9 s."""
    if isinstance(value, dict):
        unknown = sorted(set(value) - {"start", "stop", "step"})
        if unknown:
            raise ValueError(f"unknown key {name}.{unknown[0]}; allowed: start, step, stop")
        try:
            start = _validate.positive(f"{name}.start", value["start"])
            stop = _validate.positive(f"{name}.stop", value["stop"])
            step = _validate.positive(f"{name}.step", value["step"])
        except KeyError as missing:
            raise ValueError(f"{name} needs start, stop and step; {missing} is missing") from None
        if stop < start:
            raise ValueError(f"{name}.stop must be >= start = {start:g}, got {stop:g}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_SAMPLE_TIMES:
            # Checked before the list is built: {step = 1e-12} would otherwise exhaust
            # memory long before the Q-table budget is consulted.
            raise ValueError(
                f"{name} {{start = {start:g}, stop = {stop:g}, step = {step:g}}} "
                f"gives {count} sample times; at most {MAX_SAMPLE_TIMES} are allowed, use a larger step"
            )
        return [round(start + i * step, 9) for i in range(count)]
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ValueError(
            f'{name} must be a non-empty list of seconds, {{start, stop, step}} or "auto", '
            f"got {value!r}"
        )
    times = [_validate.positive(f"{name}[{i}]", t) for i, t in enumerate(value)]
    if len(set(times)) != len(times):
        raise ValueError(f"{name} must not repeat a value, got {list(value)}")
    return times


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Setting:
    """What the schema knows about one setting."""

    default: Any
    check: Any
    unit: str
    help: str
    #: The learner argument it feeds: a name, ``"part.name"`` for a field of a composite
    #: argument (``grid.k``, ``selection.target``), or ``None``.
    argument: str | None
    #: Which learners take the argument: COMMON, COMPILED (SDQL) or GYM (GymSDQL).
    learners: str
    #: Config value -> argument value (e.g. MiB -> bytes).
    to_argument: Callable[[Any], Any] | None
    #: The argument's type, as the learners' signatures show it.
    annotation: str


def setting(
    default: Any,
    check: Any,
    help: str,
    *,
    unit: str = "",
    argument: str | None = None,
    learners: str = COMMON,
    to_argument: Callable[[Any], Any] | None = None,
    annotation: str = "Any",
) -> Any:
    """A dataclass field carrying its :class:`Setting` (mutable defaults are copied)."""
    meta = {
        "setting": Setting(default, check, unit, help, argument, learners, to_argument, annotation)
    }
    if isinstance(default, list | dict):
        return field(default_factory=functools.partial(_copy, default), metadata=meta)
    return field(default=default, metadata=meta)


def _copy(value: Any) -> Any:
    return type(value)(value)


@dataclass(frozen=True)
class Learning:
    """``[learning]``: Q-learning, its state grid and the simulation step."""

    episodes: int = setting(
        1000,
        Integer(),
        "training episodes (under sdql.selection = workable: what each candidate may train)",
        unit="episodes",
        argument="selection.probe_episodes",
    )
    alpha: float = setting(
        0.1,
        Real(0.0, 1.0, low_open=True),
        "Q-learning step size α",
        argument="alpha",
        annotation="float",
    )
    gamma: float = setting(
        0.9, Real(0.0, 1.0, high_open=True), "discount γ", argument="gamma", annotation="float"
    )
    epsilon: Any = setting(
        0.1,
        Schedule(),
        "ε for actions",
        argument="epsilon",
        annotation="EpsilonSchedule | float",
    )
    h: float = setting(
        DEFAULT_STEP,
        Real(0.0, low_open=True),
        "largest RK4 step",
        unit="s",
        argument="h",
        learners=COMPILED,
        annotation="float",
    )
    k: int = setting(1, Integer(), "neighbours averaged by the k-NN lookup", argument="grid.k")
    knn_widths: Any = setting(
        None,
        Optional(Values(Real(0.0, low_open=True), "widths"), "left out for the grid spacing"),
        "k-NN distance scale per observation dimension (Eq. 2.8)",
        argument="grid.widths",
    )
    grid: Any = setting(
        None,
        Optional(Table("a table of low, high and bins per observation dimension"), "required"),
        "the state grid of the Q table: { low = [...], high = [...], bins = [...] }",
        argument="grid",
    )
    memory_budget_mb: int = setting(
        DEFAULT_MEMORY_BUDGET // _MIB,
        Integer(),
        "largest Q table allowed",
        unit="MiB",
        argument="memory_budget",
        to_argument=lambda mib: mib * _MIB,
        annotation="int",
    )
    hold: str = setting(
        "exact",
        Choice(HOLDS),
        "the plant's hold over T in training: exact, or round(T/h) whole steps of h",
        argument="hold",
        learners=COMPILED,
        annotation="str",
    )
    record_curves: bool = setting(
        True,
        BOOLEAN,
        "keep one row of learning curves per episode (false keeps memory flat)",
        argument="record_curves",
        annotation="bool",
    )


@dataclass(frozen=True)
class SDQLSection:
    """``[sdql]``: the candidate sample times, V_T (Eq. 3.1) and the choice of T."""

    sample_times: Any = setting(
        [0.01],
        Seconds(),
        "candidate sample times T",
        unit="s",
        argument="sample_times",
        annotation="Sequence[float]",
    )
    shaping: str = setting(
        "none",
        Choice(SHAPINGS),
        "f(T) of the reward shaping",
        argument="shaping",
        annotation="str",
    )
    shaping_form: str = setting(
        "multiplicative",
        Choice(SHAPING_FORMS),
        "r = r_c f(T) (Eq. 3.27) or r = r_c + f(T)",
        argument="shaping_form",
        annotation="str",
    )
    epsilon: Any = setting(
        0.7,
        Schedule(),
        "ε for the choice of T at each episode's start",
        argument="epsilon_sample_time",
        annotation="EpsilonSchedule | float",
    )
    alpha: Any = setting(
        None,
        Optional(Real(0.0, 1.0, low_open=True), "left out for learning.alpha"),
        "step size α_T of the V_T update (Eq. 3.1)",
        argument="alpha_sample_time",
        annotation="float | None",
    )
    selection: str = setting(
        "value",
        Choice(SELECTIONS),
        "which T is reported: argmax V_T (Alg. 3.1) or the largest workable candidate; "
        "or a hold chosen per state: adaptive (SMDP Q over hold and action) or temporl",
        argument="selection",
        annotation="str | Workable",
    )
    success_target: float = setting(
        0.95,
        Real(0.0, 1.0, low_open=True, high_open=True),
        "greedy success a candidate must reach (selection = workable)",
        argument="selection.target",
    )
    check_every: int = setting(
        250,
        Integer(),
        "training episodes between two checks (selection = workable)",
        unit="episodes",
        argument="selection.check_every",
    )
    check_episodes: int = setting(
        100,
        Integer(),
        "rollouts of a screening check (selection = workable)",
        unit="episodes",
        argument="selection.check_episodes",
    )
    confirm_episodes: int = setting(
        500,
        Integer(0),
        "fresh rollouts confirming a passed screening, 0 for none",
        unit="episodes",
        argument="selection.confirm_episodes",
    )
    confidence: float = setting(
        0.95,
        Real(0.0, 1.0, low_open=True, high_open=True),
        "workable: the one-sided lower bound of the success at this confidence reaches "
        "success_target (see sdql.learn.selection.confidence)",
        argument="selection.confidence",
    )
    search_episodes: Any = setting(
        None,
        Optional(Integer(), "left out for 3 × learning.episodes"),
        "training episodes the whole workable search may spend",
        unit="episodes",
        argument="selection.search_episodes",
    )
    sample_time_low: Any = setting(
        None,
        Optional(
            Real(0.0, low_open=True),
            "left out for max(learning.h, 0.1 / the plant's fastest rate), or one env step",
        ),
        'smallest T of sample_times = "auto"',
        unit="s",
    )
    sample_time_high: Any = setting(
        None,
        Optional(Real(0.0, low_open=True), "left out for the episode's time limit"),
        'largest T of sample_times = "auto"',
        unit="s",
    )
    sample_time_tolerance: float = setting(
        0.1,
        Real(0.0, 1.0, low_open=True, high_open=True),
        'relative precision of the largest workable T under sample_times = "auto"',
    )
    share: str = setting(
        "none",
        Choice(SHARES),
        "none: a Q slice per T; knn: T is a k-NN dimension (Eq. 3.3 with Alg. 2.3)",
        argument="share",
        annotation="str",
    )
    sample_time_width: Any = setting(
        None,
        Optional(Real(0.0, low_open=True), "left out for the smallest candidate gap"),
        "width w_T of the T dimension under share = knn",
        unit="s",
        argument="sample_time_width",
        annotation="float | None",
    )
    decision_cost: Any = setting(
        0.0,
        Cost(),
        "cost subtracted per decision under selection = adaptive (TaCoS/TARC): larger "
        'makes fewer, longer holds; "auto": the cost of the fewest decisions whose success '
        "is confirmed at success_target (see sdql.learn.selection.cost)",
        unit="reward",
        argument="decision_cost",
        annotation="float | str | AutoCost",
    )
    decision_cost_low: Any = setting(
        None,
        Optional(
            Real(0.0, low_open=True),
            "left out for the cost-0 policy's mean |return| per decision",
        ),
        'the first cost above 0 of decision_cost = "auto"',
        unit="reward",
        argument="decision_cost.low",
    )
    decision_cost_tolerance: float = setting(
        0.25,
        Real(0.0, 1.0, low_open=True, high_open=True),
        'relative precision of the cost of decision_cost = "auto": its bisection ends when '
        "the last cost confirmed and the first that failed are a factor 1 + this apart",
        argument="decision_cost.tolerance",
    )
    decision_cost_settle: Any = setting(
        None,
        Optional(Integer(), "left out for learning.episodes / 4"),
        'training episodes of each raised cost of decision_cost = "auto" before its first check',
        unit="episodes",
        argument="decision_cost.settle",
    )
    decision_cost_episodes: Any = setting(
        None,
        Optional(Integer(), "left out for 10 × learning.episodes"),
        'training episodes the whole search of decision_cost = "auto" may spend',
        unit="episodes",
        argument="decision_cost.search_episodes",
    )
    value_return: str = setting(
        "average",
        Choice(VALUE_RETURNS),
        "R in Eq. 3.1: average per decision (Alg. 3.1), total, or total per second",
        argument="value_return",
        annotation="str",
    )


@dataclass(frozen=True)
class DynamicsSection:
    """``[dynamics]``: FODL/SODL (Alg. 4.1-4.4); its values are checked by
    :class:`~sdql.learn.dynamics.DynamicsLearning`."""

    states: Any = setting(
        None,
        Anything("a list of { name, order, taus | omegas and zetas, ... }"),
        "the states whose dynamics are learned",
        argument="dynamics.states",
    )
    epsilon: Any = setting(
        0.1, Schedule(), "ε for the choice of a candidate", argument="dynamics.epsilon"
    )
    alpha: float = setting(
        0.1,
        Real(0.0, 1.0, low_open=True),
        "step size of the local value",
        argument="dynamics.alpha",
    )
    noise: float = setting(
        0.0, Real(0.0), "σ of Gaussian noise on the measured states", argument="dynamics.noise"
    )
    record: int = setting(
        20_000, Integer(0), "transitions recorded for least squares", argument="dynamics.record"
    )
    modes: int = setting(
        0,
        Integer(0),
        "the N dominant modes of the whole plant to learn (sdql.learn.dynamics.modes), 0: none",
        argument="dynamics.modes",
    )
    policy: str = setting(
        "", TEXT, 'a finished SDQL run folder whose greedy policy is frozen, or "" (learn it)'
    )


@dataclass(frozen=True)
class NetworkSection:
    """``[network]``: a neural Q-function in place of the table (``sdql[network]``, see
    :mod:`sdql.learn.network`); its defaults are the RL Zoo's DQN on LunarLander."""

    hidden: Any = setting(
        [256, 256],
        Values(Integer(1), "layer widths"),
        "widths of the hidden layers (ReLU), at least one",
        argument="hidden",
        learners=NETWORK,
        annotation="Sequence[int]",
    )
    learning_rate: float = setting(
        6.3e-4,
        Real(0.0, low_open=True),
        "Adam's step size",
        argument="learning_rate",
        learners=NETWORK,
        annotation="float",
    )
    batch_size: int = setting(
        128, Integer(), "transitions per gradient step", argument="batch_size",
        learners=NETWORK, annotation="int",
    )  # fmt: skip
    buffer_size: int = setting(
        50_000, Integer(), "transitions the replay buffer holds", argument="buffer_size",
        learners=NETWORK, annotation="int",
    )  # fmt: skip
    learning_starts: int = setting(
        0, Integer(0), "transitions collected before the first gradient step",
        unit="transitions", argument="learning_starts", learners=NETWORK, annotation="int",
    )  # fmt: skip
    train_every: int = setting(
        4, Integer(), "transitions between gradient updates", unit="transitions",
        argument="train_every", learners=NETWORK, annotation="int",
    )  # fmt: skip
    gradient_steps: int = setting(
        -1, Anything("an integer >= 1, or -1 for one per transition collected"),
        "gradient steps per update", argument="gradient_steps", learners=NETWORK,
        annotation="int",
    )  # fmt: skip
    target_update: int = setting(
        250, Integer(), "transitions between copies of the network into its target",
        unit="transitions", argument="target_update", learners=NETWORK, annotation="int",
    )  # fmt: skip
    max_grad_norm: float = setting(
        10.0, Real(0.0, low_open=True), "largest gradient norm (clipped beyond)",
        argument="max_grad_norm", learners=NETWORK, annotation="float",
    )  # fmt: skip
    copies: int = setting(
        8, Integer(), "copies of the environment stepped together (a vector env)",
        argument="copies", learners=NETWORK, annotation="int",
    )  # fmt: skip
    double_q: bool = setting(
        False, BOOLEAN, "double DQN: the online network picks the next action, the target "
        "network values it", argument="double_q", learners=NETWORK, annotation="bool",
    )  # fmt: skip
    vector: str = setting(
        "sync", Choice(("sync", "async")), "how a Python Gymnasium environment's copies step: "
        "gymnasium.vector.SyncVectorEnv, or AsyncVectorEnv (a process per copy)",
        argument="vector", learners=NETWORK, annotation="str",
    )  # fmt: skip
    threads: int = setting(
        1, Integer(), "PyTorch threads while the network learns or acts (set, then given back)",
        argument="threads", learners=NETWORK, annotation="int",
    )  # fmt: skip


@dataclass(frozen=True)
class Run:
    """``[run]``: the seed and the checkpoints."""

    seed: int = setting(
        0, Integer(0), "root seed of every random stream", argument="seed", annotation="int"
    )
    checkpoint_every: int = setting(500, Integer(), "episodes between checkpoints", unit="episodes")


@dataclass(frozen=True)
class EvaluationSection:
    """``[evaluation]``: the final Monte Carlo evaluation."""

    episodes: int = setting(200, Integer(), "greedy rollouts", unit="episodes")
    sample_times: Any = setting(
        [], Values(Real(0.0, low_open=True), "seconds"), "further T to evaluate at", unit="s"
    )
    keep: int = setting(10, Integer(0), "rollouts whose trajectories are kept")


@dataclass(frozen=True)
class GymnasiumSystem:
    """``[system]`` of ``kind = "gymnasium"``: any registered Gymnasium environment."""

    kind: str = setting("gymnasium", TEXT, "the system kind")
    id: Any = setting(None, Anything("a registered Gymnasium id"), "the environment's id")
    kwargs: Any = setting(
        {}, Table("a table of gymnasium.make arguments"), "arguments of gymnasium.make"
    )
    inner_dt: Any = setting(
        None,
        Optional(Real(0.0, low_open=True), "left out for the env's dt or tau"),
        "the environment's own step",
        unit="s",
        argument="inner_dt",
        learners=GYM,
        annotation="float | None",
    )
    action_bins: Any = setting(
        None,
        Optional(Anything("an integer >= 2, or one per action dimension"), "left out"),
        "bins per dimension of a Box action space (gymnasium.wrappers.DiscretizeAction)",
    )
    compiled: bool = setting(
        False,
        BOOLEAN,
        "run the environment's compiled twin in the compiled loop (CartPole-v1, "
        "MountainCar-v0, Acrobot-v1; see sdql.envs.twins)",
    )


@dataclass(frozen=True)
class GymnasiumTask:
    """``[task]`` of a Gymnasium system: what counts as a success."""

    success: str = setting(
        "auto",
        Choice(SUCCESS_RULES),
        "what makes an episode a success (a threshold set alone is the rule)",
        argument="success",
        learners=GYM,
        annotation="str",
    )
    success_return: Any = setting(
        None,
        Optional(Real(), "left out"),
        "success: the episode's return is at least this",
    )
    success_terminal_reward: Any = setting(
        None,
        Optional(Real(), "left out"),
        "success: terminated with a last reward of at least this",
    )


#: The sections every config has (system and task depend on system.kind).
SECTIONS: dict[str, type] = {
    "learning": Learning,
    "sdql": SDQLSection,
    "run": Run,
    "evaluation": EvaluationSection,
    "dynamics": DynamicsSection,
    "network": NetworkSection,
}
GYMNASIUM_SECTIONS: dict[str, type] = {"system": GymnasiumSystem, "task": GymnasiumTask}


def settings(section: type) -> dict[str, Setting]:
    """``{key: Setting}`` of a section's dataclass, in their order."""
    return {f.name: f.metadata["setting"] for f in dataclasses.fields(section)}


def defaults(section: type) -> dict[str, Any]:
    """``{key: default}`` of a section (fresh copies of list and table defaults)."""
    return dataclasses.asdict(section())


def check_section(section: str, cls: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """Every value of a section checked under its config key; returns them (sample-time
    ranges expanded)."""
    specs = settings(cls)
    return {key: specs[key].check(f"{section}.{key}", value) for key, value in values.items()}


def describe(spec: Setting) -> str:
    """``config show``'s comment for a setting: help, unit and what is allowed."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    return f"{spec.help}{unit}; {spec.check.describe()}"


# ------------------------------------------------------- config keys and arguments
def _all_sections() -> dict[str, type]:
    return {**SECTIONS, **GYMNASIUM_SECTIONS}


@functools.cache
def argument_setting(argument: str) -> Setting | None:
    """The setting an argument (``alpha``, ``selection.target``) comes from, or None."""
    for cls in _all_sections().values():
        for spec in settings(cls).values():
            if spec.argument == argument:
                return spec
    return None


def _argument_keys() -> dict[str, str]:
    out: dict[str, str] = {}
    for section, cls in _all_sections().items():
        for key, spec in settings(cls).items():
            if spec.argument is not None:
                out[spec.argument] = f"{section}.{key}"
    return out


def config_key(argument: str) -> str:
    """The config key an argument (``alpha``, ``grid.k``) comes from; an argument the
    schema does not map (``grid.bins``, a learner's own) is named ``learning.<it>`` for
    the grid's parts, else as it is."""
    keys = _argument_keys()
    head, _, rest = argument.partition("[")
    suffix = f"[{rest}" if rest else ""
    if head in keys:
        return keys[head] + suffix
    if head.startswith("grid."):
        return f"learning.{argument}"
    return argument


def argument_name(argument: str) -> str:
    """The Python API's name: the argument itself (for :func:`check_arguments`)."""
    return argument


#: A naming function: argument -> the name a message uses.
Namer = Callable[[str], str]


@functools.cache
def learner_settings(groups: tuple[str, ...]) -> dict[str, Setting]:
    """``{argument: Setting}`` of the plain (non-composite) arguments of learners taking
    the settings of ``groups``, in schema order."""
    out: dict[str, Setting] = {}
    for cls in _all_sections().values():
        for spec in settings(cls).values():
            if spec.argument and "." not in spec.argument and spec.learners in groups:
                out[spec.argument] = spec
    return out


def argument_default(spec: Setting) -> Any:
    """A setting's default as its argument takes it (lists become tuples)."""
    value = spec.default if spec.to_argument is None else spec.to_argument(spec.default)
    return tuple(value) if isinstance(value, list) else value


def check_arguments(
    groups: tuple[str, ...], values: Mapping[str, Any], name: Namer = argument_name
) -> None:
    """The schema's check of each plain argument in ``values`` (``None`` passes where the
    setting is optional), named by ``name``."""
    specs = learner_settings(groups)
    for argument, value in values.items():
        spec = specs.get(argument)
        if spec is None or argument in _COMPOSITE_CHECKS:
            continue
        if spec.to_argument is not None:  # the argument is in another unit than the key
            _validate.positive_int(name(argument), value)
            continue
        spec.check(name(argument), list(value) if isinstance(value, tuple) else value)


#: Arguments whose values are objects checked by their own class (Workable, QGrid).
_COMPOSITE_CHECKS = ("selection", "grid")

# The decorated class itself, so that a type checker that applies class decorators
# (Pyright) still sees the class, and its generated signature (sdql._signatures).
_Learner = TypeVar("_Learner", bound=type)


def learner_signature(*groups: str) -> Callable[[_Learner], _Learner]:
    """Class decorator: the constructor takes every plain argument of ``groups`` as an
    explicit keyword argument with the schema's default.

    The class's ``__init__(self, ..., **settings)`` receives them all, defaults filled
    in; an unknown keyword is a ``TypeError`` as for any Python call, and
    ``inspect.signature`` (``help``) shows each with its default and type. Type checkers
    and IDEs read the same signature written out in the class by :mod:`sdql._signatures`.
    """

    def decorate(cls: _Learner) -> _Learner:
        init = cls.__dict__["__init__"]
        specs = learner_settings(tuple(groups))
        own = [
            p
            for p in inspect.signature(init).parameters.values()
            if p.kind is not inspect.Parameter.VAR_KEYWORD
        ]
        taken = {p.name for p in own}
        extra = [
            inspect.Parameter(
                argument,
                inspect.Parameter.KEYWORD_ONLY,
                default=argument_default(spec),
                annotation=spec.annotation,
            )
            for argument, spec in specs.items()
            if argument not in taken
        ]
        signature = inspect.Signature([*own, *extra])

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                bound = signature.bind(self, *args, **kwargs)
            except TypeError as error:
                raise TypeError(f"{cls.__name__}(): {error}") from None
            bound.apply_defaults()
            init(*bound.args, **bound.kwargs)

        __init__.__signature__ = signature  # type: ignore[attr-defined]
        # The constructor, whatever the body's own name (``_init``, see sdql._signatures).
        __init__.__name__, __init__.__qualname__ = "__init__", f"{cls.__qualname__}.__init__"
        cls.__init__ = __init__  # type: ignore[misc]
        cls.settings_groups = tuple(groups)  # type: ignore[attr-defined]
        return cls

    return decorate
