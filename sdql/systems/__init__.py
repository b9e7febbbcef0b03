"""Continuous-time plants: compiled state derivatives with validated parameter dataclasses."""

from sdql.systems.base import Plant, PlantBase
from sdql.systems.cartpole import CartPoleParams
from sdql.systems.heading_robot import HeadingRobotParams
from sdql.systems.planar_robot import PlanarRobotParams
from sdql.systems.speed_heading_robot import SpeedHeadingRobotParams

__all__ = [
    "CartPoleParams",
    "HeadingRobotParams",
    "PlanarRobotParams",
    "Plant",
    "PlantBase",
    "SpeedHeadingRobotParams",
]
