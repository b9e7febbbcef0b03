"""What every plant offers: a compiled state derivative and its parameters as an array.

A plant is a frozen dataclass of physical parameters (validated on construction) that
knows its compiled derivative ``f(state, u, params, out)``. The derivative writes
d(state)/dt into ``out`` and allocates nothing, so the integrator, the training loop,
the Gymnasium environments and the supervisor's simulations all call the same code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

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
