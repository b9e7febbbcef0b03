"""First- and second-order dynamics learning (FODL, SODL; Alg. 4.1–4.4).

:mod:`~sdql.learn.dynamics.learning` says which plant states are learned on which
candidate grids and reads the results back; :mod:`~sdql.learn.dynamics.kernels` is the
compiled side the episode loop calls at every sample step;
:mod:`~sdql.learn.dynamics.identify` fits the same transitions by least squares, the
baseline; :mod:`~sdql.learn.dynamics.refine` estimates between grid points.
"""

from sdql.learn.dynamics.learning import (
    DEFAULT_OMEGAS,
    DEFAULT_TAUS,
    DEFAULT_ZETAS,
    STATES,
    DynamicsLearning,
    DynamicsState,
    results,
)

__all__ = [
    "DEFAULT_OMEGAS",
    "DEFAULT_TAUS",
    "DEFAULT_ZETAS",
    "STATES",
    "DynamicsLearning",
    "DynamicsState",
    "results",
]
