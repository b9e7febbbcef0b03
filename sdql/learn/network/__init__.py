"""SDQL on a neural Q-function, for the systems a table cannot hold.

:class:`~sdql.learn.network.learner.NetworkSDQL` learns T and the policy as
:class:`~sdql.learn.SDQL` does (Alg. 3.1's V_T, the workable search), with DQN (Mnih et
al., 2015) in place of the k-NN table: a multilayer perceptron with one head of action
values per candidate T, a target network, a replay buffer and Adam, all from PyTorch,
an optional extra (``pip install 'sdql[network]'``). It steps N copies of a compiled
plant at once in :class:`~sdql.envs.vector.SampledDataVectorEnv`;
:class:`~sdql.learn.network.gym_learner.GymNetworkSDQL` steps N copies of a Python
Gymnasium environment in Gymnasium's ``SyncVectorEnv`` or ``AsyncVectorEnv``
(:mod:`sdql.learn.network.copies`). Nothing here is imported by ``import sdql``: a
config asks for it with a ``[network]`` section.
"""

from __future__ import annotations

from sdql.learn.network.gym_learner import GymNetworkSDQL
from sdql.learn.network.learner import NetworkSDQL

__all__ = ["GymNetworkSDQL", "NetworkSDQL"]
