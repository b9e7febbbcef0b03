"""Learners: discretized k-NN Q tables, ε-greedy, Q-learning and SDQL."""

from sdql.learn.evaluation import Evaluation, wilson_interval
from sdql.learn.gym_loop import GymSDQL
from sdql.learn.qtable import QGrid
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.sdql import SDQL

__all__ = ["SDQL", "EpsilonSchedule", "Evaluation", "GymSDQL", "QGrid", "wilson_interval"]
