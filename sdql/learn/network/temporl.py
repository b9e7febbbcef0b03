"""TempoRL's skip network for ``sdql.selection = "temporl"`` on the network learner.

A port of the featurized t-DQN of Biedenkapp et al., "TempoRL: Learning When to Act"
(ICML 2021): class ``TQN`` of ``run_featurized_experiments.py`` in ``automl/TempoRL``
(its featurized default, ``--agent tqn``), written here, not copied. As there:

* the **action network** is a DQN over the primitive step (the smallest candidate),
  trained on one-step transitions with its target network (the learner's own network,
  with one head);
* the **skip network** Q(s, j | a) takes the observation and the chosen action as its
  input and gives one value per candidate hold j; a decision takes the action
  ε-greedy from the action network, then the hold ε-greedy from the skip network given
  that action;
* every shorter hold inside an executed one, from every state it passed, enters the
  skip network's own replay buffer (:mod:`sdql.learn.network.holding`), and its target
  is the discounted reward of the hold plus γ to the hold's primitive steps times the
  action target network's value of the online action network's choice at its end
  (double DQN), with no bootstrap at a goal or a boundary.

Where this differs, and why:

* the candidates are the config's holds (whole multiples of the primitive step), not
  TempoRL's every skip 1 … J, so that it runs on the same candidates as the other rules;
* the action enters the skip network scaled to [−1, 1], as the observations do (TempoRL
  appends the raw action index);
* both networks take the config's layers, optimiser, batch, update schedule and a hard
  target copy every ``target_update`` transitions (TempoRL: 50 units, Adam at 1e-3,
  batch 64, an update of each per step and a soft target update, τ = 0.01), so that
  t-DQN and the other rules differ only in how they choose holds; the loss is the
  Huber loss of the action network (TempoRL: mean squared error);
* each sub-hold enters the buffer as its own candidate, with its own primitive steps
  and its discounted reward, as the paper's n-step target describes; the listing gives
  every start state skip 0 and length 1 (its skip counter advances after the loop over
  start states) and sums the rewards from the chosen skip's index on.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sdql.learn.network import model
from sdql.learn.network.replay import ReplayBuffer
from sdql.learn.network.torch_setup import torch


class SkipNetwork:
    """Q(s, j | a): a network of the observation and the action (``n_obs + 1`` inputs,
    one output per candidate hold), its Adam and its replay buffer of hold transitions."""

    def __init__(self, learner: Any, seed: int):
        self.n_actions = learner.n_actions
        self.n_holds = len(learner.sample_times)
        n_in = len(learner.obs_names) + 1
        self.online = model.q_network(n_in, learner.hidden, 1, self.n_holds, seed)
        self.optimizer = torch().optim.Adam(
            self.online.parameters(), lr=learner.learning_rate, fused=True
        )
        self.replay = ReplayBuffer(learner.buffer_size, len(learner.obs_names))

    def inputs(self, scaled_obs: np.ndarray, actions: np.ndarray) -> Any:
        """The skip network's input: the scaled observations and the action in [−1, 1]."""
        span = max(self.n_actions - 1, 1)
        action = (2.0 * np.asarray(actions, dtype=np.float32) / span - 1.0)[:, None]
        return torch().from_numpy(np.hstack([scaled_obs.astype(np.float32), action]))

    def values(self, scaled_obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(s, j | a) of every hold j, for each row: ``(batch, holds)``."""
        with torch().no_grad():
            return self.online(self.inputs(scaled_obs, actions)).numpy()

    def update(self, learner: Any, generator: np.random.Generator) -> None:
        """One gradient step on a batch of hold transitions, bootstrapping from the
        learner's action networks."""
        th = torch()
        obs, actions, rewards, next_obs, terminal, holds, powers = self.replay.sample(
            generator, learner.batch_size
        )
        center, half = learner._center.astype(np.float32), learner._half.astype(np.float32)
        x, x_next = (obs - center) / half, th.from_numpy((next_obs - center) / half)
        rows = th.arange(learner.batch_size)
        with th.no_grad():
            chosen = learner._online(x_next).argmax(dim=1)
            following = learner._target(x_next)[rows, chosen]
            goes_on = th.from_numpy((~terminal).astype(np.float32))
            discount = th.from_numpy(np.power(learner.gamma, powers).astype(np.float32))
            target = th.from_numpy(rewards) + discount * goes_on * following
        q = self.online(self.inputs(x, actions))[rows, th.from_numpy(holds)]
        loss = th.nn.functional.smooth_l1_loss(q, target)
        self.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.online.parameters(), learner.max_grad_norm, foreach=True)
        self.optimizer.step()

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            **model.parameters_as_arrays(self.online, "skip_net_"),
            **model.optimizer_as_arrays(self.optimizer, "skip_adam_"),
            **{f"skip_replay_{k}": v for k, v in self.replay.arrays().items()},
        }

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        model.load_arrays(self.online, arrays, "skip_net_")
        model.load_optimizer(self.optimizer, arrays, "skip_adam_")
        prefix = "skip_replay_"
        self.replay.restore(
            {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
        )
