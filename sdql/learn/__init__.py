"""Learners: discretized k-NN Q tables, ε-greedy, Q-learning and SDQL."""

from sdql.learn.evaluation import Evaluation, wilson_interval
from sdql.learn.qtable import QGrid
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.sdql import SDQL

__all__ = ["SDQL", "EpsilonSchedule", "Evaluation", "QGrid", "wilson_interval"]
