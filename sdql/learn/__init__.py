"""Learners: discretized k-NN Q tables, ε-greedy, Q-learning and SDQL."""

from sdql.learn.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnSuccessThreshold,
)
from sdql.learn.evaluation import Evaluation, wilson_interval
from sdql.learn.gym_loop import GymSDQL
from sdql.learn.qtable import QGrid
from sdql.learn.schedules import EpsilonSchedule
from sdql.learn.sdql import SDQL
from sdql.logs import CSVLogger

__all__ = [
    "SDQL",
    "BaseCallback",
    "CSVLogger",
    "CallbackList",
    "CheckpointCallback",
    "EpsilonSchedule",
    "EvalCallback",
    "Evaluation",
    "GymSDQL",
    "QGrid",
    "StopTrainingOnSuccessThreshold",
    "wilson_interval",
]
