"""Control problems over the plants: rewards, termination, starts and f(T) shaping."""

from sdql.tasks.balance import BalanceTask
from sdql.tasks.base import (
    BOUNDARY,
    GOAL,
    OUTCOME_NAMES,
    RUNNING,
    TIMEOUT,
    Task,
    TaskBase,
    is_success,
)
from sdql.tasks.kinds import Kind, register_system
from sdql.tasks.navigation import HeadingGoalTask, PlanarGoalTask
from sdql.tasks.shaping import SHAPING_FORMS, SHAPINGS, f_of_t

__all__ = [
    "BOUNDARY",
    "GOAL",
    "OUTCOME_NAMES",
    "RUNNING",
    "SHAPINGS",
    "SHAPING_FORMS",
    "TIMEOUT",
    "BalanceTask",
    "HeadingGoalTask",
    "Kind",
    "PlanarGoalTask",
    "Task",
    "TaskBase",
    "f_of_t",
    "is_success",
    "register_system",
]
