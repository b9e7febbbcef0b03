"""What every plant offers: a compiled state derivative and its parameters as an array.

A plant is a frozen dataclass of physical parameters (validated on construction) that
knows its compiled derivative ``f(state, u, params, out)``. The derivative writes
d(state)/dt into ``out`` and allocates nothing, so the integrator, the training loop,
the Gymnasium environments and the supervisor's simulations all call the same code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from sdql import compiled
from sdql.errors import UserCodeError

#: The arguments sdql calls a plant's derivative with.
DERIVATIVE_ARGUMENTS = ("state", "u", "params", "out")

#: Signature of a compiled derivative: ``f(state, u, params, out) -> None``.
Derivative = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@runtime_checkable
class Plant(Protocol):
    """A continuous-time plant ``ds/dt = f(s, u; params)``."""

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state entries, in order."""
        ...

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the input entries, in order."""
        ...

    @property
    def derivative(self) -> Any:
        """The compiled ``f(state, u, params, out)``."""
        ...

    def as_array(self) -> np.ndarray:
        """Parameters packed as a float64 array in the order ``derivative`` reads them."""
        ...


class PlantBase:
    """A base for a plant of your own: subclass it as a frozen dataclass.

    Give the class ``state_names`` and ``input_names`` (class variables), one field per
    physical parameter (floats), and a ``derivative`` property returning your compiled
    ``f(state, u, params, out)``; ``as_array`` then packs the fields in their order,
    which is the order ``params`` holds them in. Define ``fastest_rate`` (1/s) too if
    you know it, and RK4 steps too long for the plant are refused (see
    :func:`sdql.integrate.check_step`). See ``docs/your-own-system.md``.
    """

    state_names: ClassVar[tuple[str, ...]] = ()
    input_names: ClassVar[tuple[str, ...]] = ()

    @property
    def derivative(self) -> Any:
        raise NotImplementedError(f"{type(self).__name__} must define its derivative")

    def as_array(self) -> np.ndarray:
        if not dataclasses.is_dataclass(self):
            raise TypeError(f"{type(self).__name__} must be a dataclass to pack its fields")
        values = [getattr(self, f.name) for f in dataclasses.fields(self) if f.init]
        return np.array(values, dtype=np.float64)


def check_plant(plant: Any) -> None:
    """Refuse a plant that lacks what the loop reads (state and input names, a compiled
    derivative of four arguments, a float parameter array) with a
    :class:`~sdql.errors.UserCodeError` naming the class and the field or function.

    A built-in discrete-time plant (a Gymnasium twin, :mod:`sdql.systems.gym_twins`)
    has ``hold_bindings`` instead of a derivative: its hold of T is its own."""
    owner = type(plant).__name__
    for name in ("state_names", "input_names"):
        names = getattr(plant, name, None)
        if not isinstance(names, tuple) or not names or not all(isinstance(n, str) for n in names):
            raise UserCodeError(
                f"{owner}.{name} must be a non-empty tuple of names (a class variable), "
                f"got {names!r}"
            )
    if not hasattr(plant, "hold_bindings"):  # a discrete-time plant holds T itself
        try:
            derivative = plant.derivative
        except (AttributeError, NotImplementedError):
            raise UserCodeError(
                f"{owner} has no derivative: give it a property returning the compiled "
                "f(state, u, params, out)"
            ) from None
        compiled.check_kernel(owner, "derivative", derivative, DERIVATIVE_ARGUMENTS)
    values = np.asarray(plant.as_array())
    if values.ndim != 1 or values.dtype != np.float64:
        raise UserCodeError(
            f"{owner}.as_array() must return a 1-D float64 array, got {values.dtype} of "
            f"shape {values.shape}"
        )
