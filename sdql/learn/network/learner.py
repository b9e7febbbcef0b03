"""SDQL with DQN in place of the table, on N copies of a plant or environment at once.

The learner is :class:`~sdql.learn.base.SampledDataLearner` (V_T, the choice of T, the
workable search, ``learn``, evaluation, persistence) with the table replaced:

* **The Q-function** is a network with one head of action values per candidate T
  (:func:`~sdql.learn.network.model.q_network`), read on the observation scaled to
  [−1, 1] by the grid's ``low`` and ``high`` (its ``bins`` and ``k`` are unused). Its
  targets are r + γ max_a' Q_target(s', T, a') from a target network copied every
  ``target_update`` transitions, with no bootstrap at a goal or a boundary (a timeout
  bootstraps, as in the table's loop); the loss is the Huber loss, the optimiser Adam
  (fused), the gradient clipped to ``max_grad_norm``: DQN as Stable-Baselines3 trains
  it. With ``double_q`` the online network chooses a' and the target network values it
  (double DQN, van Hasselt et al., 2016). PyTorch runs on ``threads`` threads meanwhile.
* **The episodes** run on ``copies`` copies of the plant in one
  :class:`~sdql.envs.vector.SampledDataVectorEnv` (of a Python Gymnasium environment in
  a Gymnasium vector env: :class:`~sdql.learn.network.gym_learner.GymNetworkSDQL`),
  each copy its own episode at its own
  T (chosen at its start by ε_T-greedy on V_T, Alg. 3.1, or given by the workable
  search). Episodes are counted as they end; one that ends beyond the range asked for
  is counted at the start of the next, and the copies' episodes in flight carry over,
  so learning a run in chunks gives the same result as in one call, and a checkpoint
  (which holds every copy's state, the buffer, both networks, Adam's moments and every
  generator) resumes bit for bit.
* **Exploration** is ε-greedy with ε of the episode's number (``learning.epsilon``, its
  schedule counted in episodes as for the table).

* **A confirmed policy is kept.** The heads share the hidden layers, so training one
  candidate changes what every head computes. When the workable search confirms a
  candidate, the learner keeps a copy of the network as it was (:meth:`keep_policy`);
  that candidate then acts, is evaluated and warm-starts the next one with the copy.

* **A hold chosen per state** (``sdql.selection = "adaptive"``): the heads are then
  the candidate holds, each a whole number of primitive steps (the smallest T), and the
  network's outputs Q(s, hold, action). A copy decides by ε-greedy over every pair,
  holds the action for the hold's primitive steps, and every shorter candidate inside
  the hold enters the buffer as its own transition
  (:mod:`sdql.learn.network.holding`); targets bootstrap from the best pair, discounted
  by γ per primitive step, minus ``decision_cost`` per decision. With one candidate it
  is the fixed-T learner bit for bit. ``"temporl"`` is TempoRL's t-DQN: the network
  then has one head, the action values at the primitive step, and a skip network
  chooses the hold given the action (:mod:`sdql.learn.network.temporl`).

What the table does that this does not do yet: ``sdql.decision_cost = "auto"``,
``sdql.share = "knn"`` and FODL/SODL; each is refused in one line.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sdql import settings
from sdql.envs.vector import SampledDataVectorEnv, _vector_kernel
from sdql.learn import checkpoint, streams
from sdql.learn.base import SampledDataLearner
from sdql.learn.choice import epsilon_greedy
from sdql.learn.evaluation import Evaluation
from sdql.learn.network import model
from sdql.learn.network.holding import ARRAYS as HOLD_ARRAYS
from sdql.learn.network.holding import HoldTraces
from sdql.learn.network.replay import FIELDS, ReplayBuffer
from sdql.learn.network.temporl import SkipNetwork
from sdql.learn.network.torch_setup import threads, torch
from sdql.learn.qtable import QGrid
from sdql.learn.records import ADAPTIVE, DECISIONS, FIXED, PLANT_STEPS, TEMPORL, Curves
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.selection import AutoCost, Workable
from sdql.learn.selection import parse as parse_selection
from sdql.settings import VALUE_RETURNS, Namer, argument_name
from sdql.tasks import is_success
from sdql.tasks.base import check_problem
from sdql.tasks.kinds import adapted
from sdql.tasks.pair import pair_for
from sdql.tasks.probe import probe
from sdql.tasks.shaping import form_code, shaping_code, shaping_factor

#: The network learner's own stream of ``SeedSequence(seed)`` (see :mod:`sdql.learn.streams`).
NETWORK = streams.Stream(
    4, "the network's weights, exploration, T choices, replay draws and starts"
)
#: Copies of the plant a greedy evaluation steps together, at most.
EVALUATION_COPIES = 64


def _generator(sequence: np.random.SeedSequence) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(sequence))


def generator_words(generator: np.random.Generator) -> np.ndarray:
    """A PCG64 generator's whole state as 6 uint64 words (state, increment, buffer)."""
    state = generator.bit_generator.state
    words = []
    for big in (state["state"]["state"], state["state"]["inc"]):
        words += [big >> 64, big & (2**64 - 1)]
    words += [state["has_uint32"], state["uinteger"]]
    return np.array(words, dtype=np.uint64)


def set_generator_words(generator: np.random.Generator, words: np.ndarray) -> None:
    w = [int(x) for x in words]
    generator.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (w[0] << 64) | w[1], "inc": (w[2] << 64) | w[3]},
        "has_uint32": w[4],
        "uinteger": w[5],
    }


@settings.learner_signature(settings.COMMON, settings.COMPILED, settings.NETWORK)
class NetworkSDQL(SampledDataLearner):
    """SDQL on a neural Q-function (see the module docstring).

    Parameters
    ----------
    plant, task : dataclasses
        A compiled plant and its task (a compiled twin included).
    grid : QGrid
        Each observation's scale: its ``low`` and ``high`` map to −1 and 1 at the
        network's input.

    Notes
    -----
    The other keyword arguments are the settings of :mod:`sdql.settings` (groups
    ``common``, ``compiled`` and ``network``; ``inspect.signature(NetworkSDQL)`` lists
    them): those of the table's learner, and ``hidden``, ``learning_rate``,
    ``batch_size``, ``buffer_size``, ``learning_starts``, ``train_every``,
    ``gradient_steps``, ``target_update``, ``max_grad_norm`` and ``copies``.
    """

    replays_evaluation = False  # its copies step together: see evaluation_pair

    h: float
    hold: str
    hidden: tuple[int, ...]
    learning_rate: float
    batch_size: int
    buffer_size: int
    learning_starts: int
    train_every: int
    gradient_steps: int
    target_update: int
    max_grad_norm: float
    copies: int
    double_q: bool
    vector: str
    threads: int

    _fixed_shapes: ClassVar[tuple[str, ...]] = ()
    #: The checkpoint's arrays beyond the table-free layout (see ``checkpoint.read``).
    _layout: ClassVar[tuple[str, ...]] = tuple(
        name for name in checkpoint.LAYOUT if name != "q_table"
    )
    _extra_state: ClassVar[tuple[str, ...]] = (
        "generator_words",
        "learning_counters",
        # hold_steps: a checkpoint written before holds per state ran here has none
        *(f"replay_{name}" for name in (*FIELDS, "cursor") if name != "hold_steps"),
    )

    def _init(self, plant: Any, task: Any, grid: Any, **values: Any):
        torch()  # the extra, or one line naming it
        super().__init__(grid, **values)
        self.hidden = tuple(int(w) for w in self.hidden)
        self.plant = plant
        self.task = adapted(task, plant)
        self.check_settings(self.plant, self.task, self.settings_values())
        self._workable = parse_selection(self.selection)
        low, high = np.asarray(grid.low, dtype=np.float64), np.asarray(grid.high, dtype=np.float64)
        self._center, self._half = (high + low) / 2.0, (high - low) / 2.0
        self.reset_learning()

    # BEGIN NetworkSDQL.__init__: generated from sdql.settings by `python -m sdql._signatures --write`
    if TYPE_CHECKING:

        def __init__(
            self,
            plant: Any,
            task: Any,
            grid: Any,
            *,
            alpha: float = 0.1,
            gamma: float = 0.9,
            epsilon: EpsilonSchedule | float = 0.1,
            h: float = 0.01,
            memory_budget: int = 2147483648,
            hold: str = "exact",
            record_curves: bool = True,
            sample_times: Sequence[float] = (0.01,),
            shaping: str = "none",
            shaping_form: str = "multiplicative",
            epsilon_sample_time: EpsilonSchedule | float = 0.7,
            alpha_sample_time: float | None = None,
            selection: str | Workable = "value",
            share: str = "none",
            sample_time_width: float | None = None,
            decision_cost: float | str | AutoCost = 0.0,
            value_return: str = "average",
            seed: int = 0,
            hidden: Sequence[int] = (256, 256),
            learning_rate: float = 0.00063,
            batch_size: int = 128,
            buffer_size: int = 50000,
            learning_starts: int = 0,
            train_every: int = 4,
            gradient_steps: int = -1,
            target_update: int = 250,
            max_grad_norm: float = 10.0,
            copies: int = 8,
            double_q: bool = False,
            vector: str = "sync",
            threads: int = 1,
        ) -> None: ...

    else:
        __init__ = _init
    # END NetworkSDQL.__init__

    # ------------------------------------------------------------------ setup
    @property
    def n_actions(self) -> int:
        return int(self.task.n_actions)

    @property
    def obs_names(self) -> tuple[str, ...]:
        return tuple(self.task.obs_names)

    @property
    def _n_heads(self) -> int:
        """Heads of action values: one per candidate, or TempoRL's one action network
        (its holds have a network of their own, :mod:`sdql.learn.network.temporl`)."""
        return 1 if self.hold_rule == TEMPORL else len(self.sample_times)

    @classmethod
    def check_settings(
        cls, plant: Any, task: Any, values: dict[str, Any], name: Namer = argument_name
    ) -> None:
        """Every check of a network learner's settings, without building one."""
        from sdql.integrate import check_step

        check_problem(plant, task)
        cls.check_network(values, int(task.n_actions), tuple(task.obs_names), name)
        check_step(plant, values["sample_times"], values["h"], values["hold"], name("h"))
        cls.check_time_limit(values["sample_times"], float(task.max_time), "task.max_time", name)
        probe(plant, task, float(min(values["sample_times"])))
        if values["hold"] == "rounded":
            raise ValueError(
                f"{name('hold')} = 'rounded' is not for [network]: the network's plant is held "
                "exactly"
            )
        if values["vector"] == "async":
            raise ValueError(
                f"{name('vector')} = 'async' is for a Python Gymnasium environment: a compiled "
                "plant's copies step in one compiled call"
            )

    @classmethod
    def check_network(
        cls, values: dict[str, Any], n_actions: int, obs_names: tuple[str, ...], name: Namer
    ) -> None:
        """The checks of every network learner, whatever its environment: the common
        ones (no memory budget: a network holds no table, so its grid's cells cost
        nothing), then :meth:`check_network_values`."""
        grid, times = values["grid"], values["sample_times"]
        if isinstance(grid, QGrid) and not isinstance(times, str):
            table = grid.n_cells * len(times) * n_actions * 8
            values = {**values, "memory_budget": max(values["memory_budget"], table)}
        cls.check_common(values, cls.settings_groups, n_actions, obs_names, name)
        cls.check_network_values(values, name)

    @staticmethod
    def check_network_values(values: dict[str, Any], name: Namer) -> None:
        """The checks that need no environment: the layers, the updates, and what a
        network does not do (``share = "knn"``, a hold per state)."""
        if not values["hidden"]:
            raise ValueError(f"{name('hidden')} must list at least one layer width, got []")
        steps = values["gradient_steps"]
        if isinstance(steps, bool) or not isinstance(steps, int) or (steps < 1 and steps != -1):
            raise ValueError(
                f"{name('gradient_steps')} must be an integer >= 1, or -1, got {steps!r}"
            )
        if values["batch_size"] > values["buffer_size"]:
            raise ValueError(
                f"{name('batch_size')} = {values['batch_size']} must be <= "
                f"{name('buffer_size')} = {values['buffer_size']}: a batch is drawn from the buffer"
            )
        if values["share"] == "knn":
            raise ValueError(
                f"{name('share')} = 'knn' is not for [network]: a network shares what it "
                "learns across T through its weights"
            )
        if isinstance(values.get("decision_cost"), str | AutoCost):
            raise ValueError(
                f'{name("decision_cost")} = "auto" does not run on [network] yet; give '
                "a number, or use the table (no [network] section)"
            )

    def reset_learning(self) -> None:
        """Forget everything: fresh networks, optimiser, buffer, copies and generators."""
        n_t = len(self.sample_times)
        self.v_sample_time_ = np.zeros(n_t)
        self.sample_time_visits_ = np.zeros(n_t, dtype=np.int64)
        self.counters_ = np.zeros(2, dtype=np.int64)
        self.curves_ = {
            "sample_time_index": np.zeros(0, dtype=np.int64),
            "average_reward": np.zeros(0),
            "steps": np.zeros(0, dtype=np.int64),
            "outcome": np.zeros(0, dtype=np.int64),
        }
        self.wall_time_s_ = 0.0
        self.compile_time_s_ = 0.0
        self._episodes_done = 0
        from sdql.learn.selection import Search

        self.search_ = None if self._workable is None else Search(self._workable, self.sample_times)
        root = streams.child(self.seed, NETWORK)
        weights, draws, starts = root.spawn(3)
        self.rng_state_ = np.zeros(4, dtype=np.uint64)  # the table's generator: unused here
        self._generator = _generator(draws)
        n_heads = self._n_heads
        seed = int(weights.generate_state(1, np.uint32)[0])
        self._online = model.q_network(
            len(self.obs_names), self.hidden, n_heads, self.n_actions, seed
        )
        self._target = model.q_network(
            len(self.obs_names), self.hidden, n_heads, self.n_actions, seed
        )
        self._target.load_state_dict(self._online.state_dict())
        # Fused: one kernel for every parameter's update (0.3 ms a step here, against
        # 0.7 ms for foreach on the Zoo's 256 x 256 network).
        self._optimizer = torch().optim.Adam(
            self._online.parameters(), lr=self.learning_rate, fused=True
        )
        self._replay = ReplayBuffer(self.buffer_size, len(self.obs_names))
        # [transitions, since the last update, at the last target copy, episodes started]
        self.learning_counters_ = np.zeros(4, dtype=np.int64)
        self._env = self._start_copies(
            [int(s.generate_state(1, np.uint32)[0]) for s in starts.spawn(self.copies)]
        )
        n = self.copies
        self.copy_sample_time_ = np.zeros(n, dtype=np.int64)
        self.copy_total_ = np.zeros(n)
        self.copy_steps_ = np.zeros(n, dtype=np.int64)
        self.copy_episode_ = np.zeros(n, dtype=np.int64)
        # Episodes that ended beyond the range asked for: (i_T, total, steps, outcome).
        self.pending_ = np.zeros((0, 4))
        # The network as the workable search confirmed each candidate (see keep_policy).
        self._kept: dict[int, Any] = {}
        # TempoRL's skip network, of a seed of its own.
        skip_seed = int(weights.generate_state(2, np.uint32)[1])
        self._skip = SkipNetwork(self, skip_seed) if self.hold_rule == TEMPORL else None
        # Under a hold chosen per state, the hold each copy is in.
        self._holds = (
            None
            if self.hold_rule == FIXED
            else HoldTraces(n, self.holds(), len(self.obs_names), float(self.gamma))
        )

    # ------------------------------------------------------------ the copies
    def _start_copies(self, seeds: list[int]) -> Any:
        """The training copies, seeded with ``seeds``, each to start its first episode
        at the first step (its T chosen before it)."""
        env = SampledDataVectorEnv(self.plant, self.task, self.sample_times[0], self.copies, self.h)
        env.reset(seed=seeds)
        env._resetting[:] = True
        return env

    def _evaluation_copies(self, n: int, run_t: float) -> Any:
        """``n`` copies sampled at ``run_t`` for greedy rollouts, not yet reset."""
        return SampledDataVectorEnv(self.plant, self.task, run_t, n, self.h)

    @property
    def _state_names(self) -> tuple[str, ...]:
        """What a kept rollout's states are: the plant's states."""
        return tuple(self.plant.state_names)

    def _copies_arrays(self) -> dict[str, np.ndarray]:
        """The training copies' state, as the checkpoint holds it."""
        env = self._env
        return {
            "env_states": env.states,
            "env_prev": env._prev,
            "env_ctrls": env._ctrls,
            "env_us": env._us,
            "env_obs": env._obs,
            "env_times": env.times,
            "env_sample_times": env.sample_times,
            "env_resetting": env._resetting,
            "env_generators": np.stack([generator_words(g) for g in env._generators]),
        }

    def _restore_copies(self, arrays: dict[str, np.ndarray]) -> None:
        """The training copies as :meth:`_copies_arrays` saved them."""
        env = self._env
        for key, target in (
            ("env_states", env.states),
            ("env_prev", env._prev),
            ("env_ctrls", env._ctrls),
            ("env_us", env._us),
            ("env_obs", env._obs),
            ("env_times", env.times),
            ("env_sample_times", env.sample_times),
            ("env_resetting", env._resetting),
        ):
            if arrays[key].shape != target.shape:
                raise ValueError(
                    f"checkpoint {key} has shape {arrays[key].shape}, the config gives "
                    f"{target.shape} (network.copies)"
                )
            target[...] = arrays[key]
        for g, words in zip(env._generators, arrays["env_generators"], strict=True):
            set_generator_words(g, words)

    # ---------------------------------------------------------------- the network
    def _values(self, obs: np.ndarray, network: Any = None) -> np.ndarray:
        """Q of every head for a batch of observations: (batch, n_T, actions), from the
        online network or ``network``."""
        x = torch().from_numpy(self._scaled(obs))
        with torch().no_grad():
            out = (self._online if network is None else network)(x).numpy()
        return out.reshape(obs.shape[0], self._n_heads, self.n_actions)

    def _acting(self, i_t: int) -> Any:
        """The network candidate ``i_t`` acts with: the one kept when it was confirmed
        workable, else the online network."""
        return self._kept.get(i_t, self._online)

    def keep_policy(self, i: int) -> None:
        """Keep a copy of the network as candidate ``i`` was confirmed with. The heads
        share the hidden layers, so training another candidate afterwards changes what
        ``i``'s head computes: the search's answer acts, and is evaluated, with this copy."""
        kept = model.q_network(len(self.obs_names), self.hidden, self._n_heads, self.n_actions, 0)
        kept.load_state_dict(self._online.state_dict())
        self._kept[i] = kept

    def _gradient_steps(self, count: int) -> None:
        """``count`` updates of the online network on batches from the buffer. The
        target bootstraps from the next observation's best action of the transition's
        head at a fixed T, and from its best (hold, action) pair under a hold chosen per
        state, discounted by γ to the transition's primitive steps there (SMDP
        Q-learning, as the table's ``learn_sub_step``)."""
        th = torch()
        scale = (self._center.astype(np.float32), self._half.astype(np.float32))
        per_state = self.hold_rule == ADAPTIVE
        for _ in range(count):
            obs, actions, rewards, next_obs, terminal, heads, powers = self._replay.sample(
                self._generator, self.batch_size
            )
            rows = th.arange(self.batch_size)
            heads_t, actions_t = th.from_numpy(heads), th.from_numpy(actions)
            x = th.from_numpy((obs - scale[0]) / scale[1])
            x_next = th.from_numpy((next_obs - scale[0]) / scale[1])
            shape = (self.batch_size, self._n_heads, self.n_actions)
            with th.no_grad():
                values_next = self._bootstrap_choices(self._target, x_next, heads_t)
                if self.double_q:  # van Hasselt et al. (2016): the online network chooses
                    chosen = self._bootstrap_choices(self._online, x_next, heads_t).argmax(dim=1)
                    following = values_next[rows, chosen]
                else:
                    following = values_next.max(dim=1).values
                goes_on = th.from_numpy((~terminal).astype(np.float32))
                if per_state:
                    discount = th.from_numpy(np.power(self.gamma, powers).astype(np.float32))
                    target = th.from_numpy(rewards) + discount * goes_on * following
                else:
                    target = th.from_numpy(rewards) + float(self.gamma) * goes_on * following
            q = self._online(x).reshape(shape)[rows, heads_t, actions_t]
            loss = th.nn.functional.smooth_l1_loss(q, target)
            self._optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self._online.parameters(), self.max_grad_norm, foreach=True)
            self._optimizer.step()
        if self._skip is not None:  # as many steps of the skip network, from the actions'
            for _ in range(count):
                self._skip.update(self, self._generator)

    def _scaled(self, obs: np.ndarray) -> np.ndarray:
        """Observations as the networks read them: ``learning.grid``'s low and high at
        −1 and 1, float32."""
        return ((obs - self._center) / self._half).astype(np.float32)

    def _bootstrap_choices(self, network: Any, x_next: Any, heads: Any) -> Any:
        """What a target bootstraps from, per transition of a batch: the actions of its
        head at a fixed T, every (hold, action) pair under a hold chosen per state."""
        batch = x_next.shape[0]
        out = network(x_next).reshape(batch, self._n_heads, self.n_actions)
        if self.hold_rule == ADAPTIVE:
            return out.reshape(batch, -1)
        return out[torch().arange(batch), heads]

    def copy_policy(self, source: int, target: int) -> None:
        """Start candidate ``target`` from ``source``'s policy (a warm start): the
        network ``source`` was confirmed with, if kept, and its head copied to
        ``target``'s, in the online and the target network."""
        a = self.n_actions
        if source in self._kept:
            self._online.load_state_dict(self._kept[source].state_dict())
            self._target.load_state_dict(self._kept[source].state_dict())
        for net in (self._online, self._target):
            last = net[-1]
            with torch().no_grad():
                last.weight[target * a : (target + 1) * a] = last.weight[
                    source * a : (source + 1) * a
                ]
                last.bias[target * a : (target + 1) * a] = last.bias[source * a : (source + 1) * a]

    def _decide(
        self, obs: np.ndarray, i_t: int, draws: np.ndarray | None, epsilon: float
    ) -> tuple[int, int]:
        """One decision under head ``i_t`` (see ``SampledDataLearner.predict``): greedy,
        the lowest among ties, or ε-greedy drawn from ``draws``. Each observation is its
        own forward pass, so an action does not depend on the batch it came in (a
        batched float32 product may round otherwise)."""
        with threads(self.threads):
            values = self._values(obs[None, :], self._acting(i_t))[0].astype(np.float64)
        if self._skip is not None:  # TempoRL: the action, then its hold given it
            action = self._choose_one(values[0], draws, epsilon)
            with threads(self.threads):
                skips = self._skip.values(self._scaled(obs[None, :]), np.array([action]))[0]
            return self._choose_one(skips.astype(np.float64), draws, epsilon), action
        if self.hold_rule == FIXED:
            values = values[i_t]
        # Under a hold per state, one choice over every (hold, action) pair, flattened
        # hold-major as the training copies choose.
        choice = self._choose_one(values.reshape(-1), draws, epsilon)
        if self.hold_rule == FIXED:
            return i_t, choice
        return choice // self.n_actions, choice % self.n_actions

    @staticmethod
    def _choose_one(values: np.ndarray, draws: np.ndarray | None, epsilon: float) -> int:
        """The greedy index of ``values`` (the lowest among ties), or ε-greedy drawn
        from ``draws``."""
        if draws is None:
            return int(np.argmax(values))
        return int(epsilon_greedy(values, values.shape[0], epsilon, draws))

    # --------------------------------------------------------------- learning
    def _run_episodes(self, start: int, stop: int, curves: Curves, candidate: int) -> None:
        done = self._count_ended(start, stop, curves)
        with threads(self.threads):
            while done < stop:
                self._step(candidate)
                done = self._count_ended(done, stop, curves)

    def _count_ended(self, done: int, stop: int, curves: Curves) -> int:
        """Count ended episodes, oldest first, until ``stop``: their curves, V_T and visits."""
        counted = 0
        alpha_t = float(self.alpha if self.alpha_sample_time is None else self.alpha_sample_time)
        kind = VALUE_RETURNS.index(self.value_return)
        while done < stop and counted < self.pending_.shape[0]:
            i_t, total, steps, outcome = self.pending_[counted]
            i_t, steps = int(i_t), int(steps)
            t = self.sample_times[i_t]
            value = total / steps if kind == 0 else total if kind == 1 else total / (steps * t)
            self.v_sample_time_[i_t] += alpha_t * (value - self.v_sample_time_[i_t])
            self.sample_time_visits_[i_t] += 1
            row = done % curves.steps.shape[0]
            curves.sample_time_index[row] = i_t
            curves.average_reward[row] = total / steps
            curves.steps[row] = steps
            curves.outcome[row] = int(outcome)
            counted += 1
            done += 1
        self.pending_ = self.pending_[counted:]
        return done

    def _choose_sample_times(self, starting: np.ndarray, candidate: int) -> None:
        n_t = len(self.sample_times)
        for i in starting:
            if candidate >= 0:
                i_t = candidate
            elif n_t > 1 and self._generator.random() < self.epsilon_sample_time(
                int(self.learning_counters_[3])
            ):
                i_t = int(self._generator.integers(0, n_t))
            else:
                best = np.flatnonzero(self.v_sample_time_ == self.v_sample_time_.max())
                i_t = int(best[0] if best.size == 1 else self._generator.choice(best))
            self.copy_sample_time_[i] = i_t
            self.copy_episode_[i] = self.learning_counters_[3]
            self.learning_counters_[3] += 1
        self._env.sample_times[starting] = np.asarray(self.sample_times)[
            self.copy_sample_time_[starting]
        ]

    def _step(self, candidate: int) -> None:
        """One step of every copy: act, store the transitions, learn when due. At a
        fixed T each step is a decision and one transition; under a hold chosen per
        state a copy decides when its last hold has ended, and each primitive step
        stores the transitions it completes (:mod:`sdql.learn.network.holding`)."""
        env = self._env
        starting = np.flatnonzero(env._resetting)
        self._choose_sample_times(starting, candidate)
        acting = ~env._resetting
        holds = self._holds
        deciding = acting if holds is None else holds.deciding(acting)
        obs = env._obs.copy()
        heads = self.copy_sample_time_
        actions = np.zeros(self.copies, dtype=np.int64) if holds is None else holds.action.copy()
        if acting.any():
            eps = np.array([self.epsilon(int(e)) for e in self.copy_episode_])
            explore = self._generator.random(self.copies) < eps
            if holds is None:
                greedy = self._values(obs)[np.arange(self.copies), heads].argmax(axis=1)
                random_actions = self._generator.integers(0, self.n_actions, self.copies)
                actions = np.where(explore, random_actions, greedy)
            elif self._skip is not None:  # TempoRL: the action, then its hold, each ε-greedy
                greedy = self._values(obs)[:, 0].argmax(axis=1)
                random_actions = self._generator.integers(0, self.n_actions, self.copies)
                chosen = np.where(explore, random_actions, greedy)
                explore_hold = self._generator.random(self.copies) < eps
                random_holds = self._generator.integers(0, len(self.sample_times), self.copies)
                skip = self._skip.values(self._scaled(obs), chosen).argmax(axis=1)
                hold = np.where(explore_hold, random_holds, skip)
                now = np.flatnonzero(deciding)
                holds.start(now, hold[now], chosen[now], obs[now])
                actions[now] = chosen[now]
            else:  # ε-greedy over every (hold, action) pair, as the table's decide_hold
                pairs = len(self.sample_times) * self.n_actions
                greedy = self._values(obs).reshape(self.copies, pairs).argmax(axis=1)
                chosen = np.where(explore, self._generator.integers(0, pairs, self.copies), greedy)
                now = np.flatnonzero(deciding)
                holds.start(
                    now, chosen[now] // self.n_actions, chosen[now] % self.n_actions, obs[now]
                )
                actions[now] = chosen[now] % self.n_actions
        next_obs, rewards, terminated, truncated, info = env.step(actions)
        if not acting.any():
            return
        times = np.asarray(self.sample_times)[heads]
        factors = np.array([shaping_factor(shaping_code(self.shaping), t) for t in times])
        shaped = rewards * factors if form_code(self.shaping_form) == 0 else rewards + factors
        if holds is None:
            self._replay.add(
                obs[acting], actions[acting], shaped[acting], next_obs[acting],
                terminated[acting], heads[acting],
            )  # fmt: skip
        else:
            cost = self.decision_cost_
            held = holds.after_step(acting, shaped, next_obs, terminated, truncated, cost)
            if self._skip is None:
                self._replay.add(*held)
            else:  # TempoRL: every hold to the skip network, each primitive step to the actions
                self._skip.replay.add(*held)
                o, a, r, o_next, end, hold, steps = held
                one = (steps == 1) & (hold == self.primitive_index)
                head = np.zeros(int(one.sum()), dtype=np.int64)  # the action network's one
                self._replay.add(o[one], a[one], r[one], o_next[one], end[one], head)
        self.copy_total_[acting] += shaped[acting]
        self.copy_steps_[deciding] += 1
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            rows = np.column_stack(
                [
                    heads[ended],
                    self.copy_total_[ended],
                    self.copy_steps_[ended],
                    info["outcome"][ended],
                ]
            )
            self.pending_ = np.vstack([self.pending_, rows])
            self.copy_total_[ended] = 0.0
            self.copy_steps_[ended] = 0
        collected = int(acting.sum())  # environment steps: the updates' clock, as SB3's
        self.counters_[DECISIONS] += int(deciding.sum())
        self.counters_[PLANT_STEPS] += int(info["rk4_steps"][acting].sum())
        counters = self.learning_counters_
        counters[0] += collected
        counters[1] += collected
        if (
            counters[0] >= max(self.learning_starts, self.batch_size)
            and counters[1] >= self.train_every
        ):
            self._gradient_steps(
                int(counters[1]) if self.gradient_steps == -1 else self.gradient_steps
            )
            counters[1] = 0
        if counters[0] - counters[2] >= self.target_update:
            self._target.load_state_dict(self._online.state_dict())
            counters[2] = counters[0]

    def compiled_functions(self) -> list[Any]:
        return [_vector_kernel(), *pair_for(self.plant, self.task, "exact").values()]

    # ------------------------------------------------------------- evaluating
    def _rollouts(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int, backend: Any
    ) -> Evaluation:
        """Greedy rollouts of head ``i_t`` with the plant sampled at ``run_t``, on up to
        :data:`EVALUATION_COPIES` copies; the first ``episodes`` to end, in the order
        they ended. ``backend`` is not used: the copies step together here."""
        with threads(self.threads):
            return self._greedy_copies(i_t, run_t, episodes, stream, keep)

    def _success(self, outcome: int, info: dict[str, Any], i: int) -> bool:
        """Whether copy ``i``'s episode, ended with ``outcome`` at this step, succeeded."""
        return bool(is_success(self.task, outcome))

    def _greedy_choices(
        self, obs: np.ndarray, network: Any, i_t: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(holds, actions)``: the greedy choice at each observation of a batch, as
        :meth:`predict_hold` makes it: head ``i_t``'s best action at a fixed T, the best
        (hold, action) pair under ``adaptive``, TempoRL's best action then its best hold."""
        values = self._values(obs, network)
        if self._skip is not None:
            actions = values[:, 0].argmax(axis=1)
            return self._skip.values(self._scaled(obs), actions).argmax(axis=1), actions
        if self.hold_rule == FIXED:
            return np.full(obs.shape[0], i_t), values[:, i_t].argmax(axis=1)
        pairs = values.reshape(obs.shape[0], -1).argmax(axis=1)
        return pairs // self.n_actions, pairs % self.n_actions

    def _greedy_copies(
        self, i_t: int, run_t: float, episodes: int, stream: Any, keep: int
    ) -> Evaluation:
        n = min(episodes, EVALUATION_COPIES)
        env = self._evaluation_copies(n, run_t)
        seeds = [int(s.generate_state(1, np.uint32)[0]) for s in stream.spawn(n)]
        obs, _ = env.reset(seed=seeds)
        factor = shaping_factor(shaping_code(self.shaping), run_t)
        multiplicative = form_code(self.shaping_form) == 0
        total, steps = np.zeros(n), np.zeros(n, dtype=np.int64)
        started = np.arange(n)  # the number of each copy's episode, in start order
        next_start = n
        # Per kept episode: its states, actions, and the steps that decided and their holds.
        tracks: dict[int, tuple[list[np.ndarray], list[int], list[int], list[int]]] = {
            int(i): ([env.states[i].copy()], [], [], []) for i in range(min(keep, n))
        }
        kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        restarting = np.zeros(n, dtype=bool)
        network = self._acting(i_t)
        # Each copy's held action, the primitive steps left of its hold, and per episode
        # its decisions and primitive steps (equal at a fixed T: each hold is one step).
        per_state = self.hold_rule != FIXED
        hold_steps = self.holds()
        held, left = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        primitive = np.zeros(n, dtype=np.int64)
        hold_counts = np.zeros(len(self.sample_times), dtype=np.int64)
        copy_counts = np.zeros((n, len(self.sample_times)), dtype=np.int64)  # this episode's
        # (outcome, decisions, return, episode, success, primitive steps)
        results: list[tuple[int, int, float, int, bool, int]] = []
        while len(results) < episodes:
            live = ~restarting
            deciding = np.flatnonzero(live & (left == 0))
            chosen_hold, chosen = self._greedy_choices(obs, network, i_t)
            copy_counts[deciding, chosen_hold[deciding]] += 1
            for i in deciding:
                track = tracks.get(int(started[i]))
                if track is not None:
                    track[2].append(len(track[1]))
                    track[3].append(int(chosen_hold[i]))
            held[deciding] = chosen[deciding]
            left[deciding] = hold_steps[chosen_hold[deciding]]
            steps[deciding] += 1
            actions = held.copy()
            obs, rewards, terminated, truncated, info = env.step(actions)
            total[live] += rewards[live] * factor if multiplicative else rewards[live] + factor
            left[live] -= 1
            primitive[live] += 1
            for i in np.flatnonzero(restarting):
                started[i] = next_start
                if next_start < keep:
                    tracks[int(next_start)] = ([env.states[i].copy()], [], [], [])
                next_start += 1
            for i in np.flatnonzero(live):
                track = tracks.get(int(started[i]))
                if track is not None:
                    track[0].append(env.states[i].copy())
                    track[1].append(int(actions[i]))
            restarting = terminated | truncated
            for i in np.flatnonzero(restarting):
                episode, outcome = int(started[i]), int(info["outcome"][i])
                success = self._success(outcome, info, int(i))
                if len(results) < episodes:  # the decisions of the episodes reported
                    hold_counts += copy_counts[i]
                results.append(
                    (outcome, int(steps[i]), float(total[i]), episode, success, int(primitive[i]))
                )
                copy_counts[i] = 0
                if episode in tracks:
                    states, acts, steps_at, chose = tracks.pop(episode)
                    kept[episode] = (
                        np.array(states),
                        np.array(acts, dtype=np.int64),
                        np.array(steps_at, dtype=np.int64),
                        np.array(chose, dtype=np.int64),
                    )
                total[i], steps[i], primitive[i], left[i] = 0.0, 0, 0, 0
        results = results[:episodes]
        outcomes = np.array([r[0] for r in results], dtype=np.int64)
        ended = {r[3] for r in results}
        reported = [e for e in sorted(kept) if e < keep and e in ended]
        return Evaluation(
            run_t,
            outcomes,
            np.array([r[4] for r in results], dtype=bool),
            np.array([r[1] for r in results], dtype=np.int64),
            np.array([r[2] for r in results]),
            [kept[e][:2] for e in reported],
            self._state_names,
            primitive_steps=np.array([r[5] for r in results], dtype=np.int64),
            hold_counts=hold_counts if per_state else None,
            holds=self.holds_in_seconds(run_t),
            decisions=[kept[e][2:] for e in reported] if per_state else None,
        )

    # ---------------------------------------------------------- persistence
    def state_arrays(self) -> dict[str, np.ndarray]:
        arrays = super().state_arrays()
        arrays.update(model.parameters_as_arrays(self._online, "net_"))
        arrays.update(model.parameters_as_arrays(self._target, "target_"))
        arrays.update(model.optimizer_as_arrays(self._optimizer, "adam_"))
        arrays.update({f"replay_{k}": v for k, v in self._replay.arrays().items()})
        arrays.update(self._copies_arrays())
        arrays["generator_words"] = generator_words(self._generator)
        arrays["kept_candidates"] = np.array(sorted(self._kept), dtype=np.int64)
        for i, kept in self._kept.items():
            arrays.update(model.parameters_as_arrays(kept, f"kept{i}_"))
        if self._holds is not None:
            arrays.update({f"holds_{k}": v for k, v in self._holds.arrays().items()})
        if self._skip is not None:
            arrays.update(self._skip.arrays())
        return arrays

    def set_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        super().set_state_arrays(arrays)
        model.load_arrays(self._online, arrays, "net_")
        model.load_arrays(self._target, arrays, "target_")
        model.load_optimizer(self._optimizer, arrays, "adam_")
        self._replay.restore(
            {k[len("replay_") :]: v for k, v in arrays.items() if k.startswith("replay_")}
        )
        self._restore_copies(arrays)
        set_generator_words(self._generator, arrays["generator_words"])
        self.pending_ = np.array(arrays["pending"]).reshape(-1, 4)
        self._kept = {}
        for i in arrays.get("kept_candidates", np.zeros(0, dtype=np.int64)):
            kept = model.q_network(
                len(self.obs_names), self.hidden, self._n_heads, self.n_actions, 0
            )
            model.load_arrays(kept, arrays, f"kept{int(i)}_")
            self._kept[int(i)] = kept
        if self._holds is not None:
            missing = [f"holds_{k}" for k in HOLD_ARRAYS if f"holds_{k}" not in arrays]
            if missing:
                raise ValueError(f"checkpoint lacks {', '.join(missing)}, the holds in flight")
            self._holds.restore({k: arrays[f"holds_{k}"] for k in HOLD_ARRAYS})
        if self._skip is not None:
            self._skip.restore(arrays)

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> NetworkSDQL:
        p = dict(params)
        return cls(
            plant=checkpoint.dataclass_from_dict(p.pop("plant")),
            task=checkpoint.dataclass_from_dict(p.pop("task")),
            grid=cls._grid_from_params(p.pop("grid")),
            **p,
        )
